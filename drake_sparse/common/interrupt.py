"""Interrupted runs and long silent steps: a supervisor around the work.

The ``drake-sparse`` command runs its work in a child process and watches
it (:func:`supervise`). The reason: the SDP solvers run inside Drake's C++
``Solve`` while holding Python's global interpreter lock, for minutes on
large problems, so no Python signal handler and no heartbeat thread in
that process can run until the solve returns. The supervisor process is
idle and always responsive:

- it prints ``<prefix> still <step> (<t> s)`` on stderr whenever the work
  has said nothing for :data:`HEARTBEAT_PERIOD` seconds;
- on SIGINT or SIGTERM it passes the signal on; the worker raises
  :class:`Interrupted` at its next Python bytecode, so its ``except``
  blocks remove temporary output as for Ctrl-C; a worker still stuck in
  C++ after :data:`GRACE` seconds is killed with its process group (the
  process pools of parallel runs too), and the supervisor removes
  the temporary folders the worker announced (``work``/``gone`` lines of
  the status pipe, written by :mod:`drake_sparse.workflows.output`);
- it prints one line and exits with ``128 + signal`` (130, 143).

The worker side: :func:`install_worker_handlers`, :func:`notify`,
:func:`deferred_signals` (no interrupt while an output is swapped in).

A supervisor killed outright (``kill -9``) cannot pass anything on, so the
worker asks the kernel for SIGTERM when its parent dies
(:func:`die_with_parent`, Linux ``PR_SET_PDEATHSIG``; its handler removes
the unfinished output as for any SIGTERM), the process pools' workers ask
for SIGKILL, and :func:`deferred_signals` refuses to publish once the
supervisor is gone (:func:`supervisor_gone`).
"""

import contextlib
import ctypes
import ctypes.util
import json
import logging
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = [
    "GRACE",
    "HEARTBEAT_PERIOD",
    "Interrupted",
    "deferred_signals",
    "die_with_parent",
    "install_worker_handlers",
    "notify",
    "supervise",
    "supervisor_gone",
]

_log = logging.getLogger(__name__)

# Seconds a worker gets to clean up after a signal before it is killed.
GRACE = 3.0
# Seconds of silence after which a long step says it is still running
# (the environment variable DRAKE_SPARSE_HEARTBEAT overrides it).
HEARTBEAT_PERIOD = 10.0
# The environment variable naming the worker's status pipe.
STATUS_ENV = "DRAKE_SPARSE_STATUS_FD"
# The environment variable carrying the supervisor's pid to the worker.
SUPERVISOR_ENV = "DRAKE_SPARSE_SUPERVISOR_PID"
# prctl(2): deliver a signal to this process when its parent dies.
_PR_SET_PDEATHSIG = 1

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state: dict[str, Any] = dict(first=None, pending=None, defer=0)
# The supervisor's pid, once install_worker_handlers took it from the
# environment (so that the worker's own children do not inherit it).
_supervisor: list[int] = []


class Interrupted(KeyboardInterrupt):
    """Raised in the worker's main thread on SIGINT or SIGTERM."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """The conventional exit code, ``128 + signum`` (130, 143)."""
        return 128 + self.signum


def _handler(signum, frame):
    if _state["first"] is not None:
        return  # already unwinding: a second signal must not cut cleanup
    if _state["defer"]:
        _state["pending"] = signum
        return
    _state["first"] = signum
    raise Interrupted(signum)


def install_worker_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` (main thread only).

    In a worker started by :func:`supervise`, also asks for SIGTERM when
    the supervisor dies (:func:`die_with_parent`), so that a ``kill -9``
    of the ``drake-sparse`` process ends the run and removes its
    unfinished output.
    """
    for s in _SIGNALS:
        signal.signal(s, _handler)
    pid = _supervisor_pid()
    if pid is not None:
        _supervisor[:] = [pid]
        # Only this process has the supervisor as its parent.
        os.environ.pop(SUPERVISOR_ENV, None)
        die_with_parent(signal.SIGTERM)
        if os.getppid() != pid:
            # Gone before the request: nothing was made yet, end here.
            os._exit(128 + signal.SIGTERM)


def die_with_parent(
    signum: int = signal.SIGTERM, parent: int | None = None
) -> bool:
    """Asks the kernel to send ``signum`` to this process when its parent
    dies (Linux ``prctl(PR_SET_PDEATHSIG)``).

    Parameters
    ----------
    signum : int, optional
        The signal (SIGTERM: the handlers clean up; SIGKILL: at once).
    parent : int, optional
        The pid the parent should have: if it has already changed (the
        parent died before the request), ``signum`` is sent now.

    Returns
    -------
    bool
        True if the request was made (False off Linux or without libc).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6",
                           use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG)")
    except (OSError, AttributeError) as e:
        _log.warning("cannot ask to die with the parent process: %s", e)
        return False
    # The parent may have died between fork and prctl: then no signal
    # will ever come, so deliver it now.
    if parent is not None and os.getppid() != parent:
        os.kill(os.getpid(), signum)
    return True


def _supervisor_pid():
    if _supervisor:
        return _supervisor[0]
    try:
        return int(os.environ.get(SUPERVISOR_ENV, ""))
    except ValueError:
        return None


def supervisor_gone() -> bool:
    """True if this process was started by :func:`supervise` and its
    supervisor is no longer its parent (it died: nothing may be published
    any more). False when not supervised.
    """
    pid = _supervisor_pid()
    return pid is not None and os.getppid() != pid


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Holds :class:`Interrupted` back inside the block, raises after it.

    Raises :class:`Interrupted` (SIGTERM) at once, before the block, if
    the supervisor is gone (:func:`supervisor_gone`): an output is never
    published after the command has ended.
    """
    if supervisor_gone() and _state["first"] is None:
        _state["first"] = signal.SIGTERM
        raise Interrupted(signal.SIGTERM)
    _state["defer"] += 1
    try:
        yield
    finally:
        _state["defer"] -= 1
        pending = _state["pending"]
        if not _state["defer"] and pending is not None:
            _state["pending"] = None
            if _state["first"] is None:
                _state["first"] = pending
                raise Interrupted(pending)


def notify(kind: str, text: str) -> None:
    """Tells the supervisor (if any) one status line; never raises.

    Kinds: ``work`` (a temporary folder now exists), ``gone`` (it was
    published or removed), ``step`` (the heartbeat text of the running
    step).
    """
    fd = os.environ.get(STATUS_ENV)
    if not fd:
        return
    line = f"{kind} {json.dumps(text)}\n"  # one line whatever the path
    try:
        os.write(int(fd), line.encode("utf-8", "replace"))
    except (OSError, ValueError):
        pass


def _heartbeat_period():
    try:
        value = float(os.environ.get("DRAKE_SPARSE_HEARTBEAT", ""))
    except ValueError:
        return HEARTBEAT_PERIOD
    return value if value > 0 else HEARTBEAT_PERIOD


def _signal_name(signum):
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _kill_group(pgid):
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def supervise(
    worker_argv: Sequence[str], *, message: Callable[[str], str]
) -> int:
    """Runs ``worker_argv`` as a child process and watches it.

    Parameters
    ----------
    worker_argv : list of str
        The child's command line (inherits stdin, stdout, stderr).
    message : callable
        ``message(signal_name) -> str``: the line printed when the run was
        interrupted or the worker killed.

    Returns
    -------
    int
        The worker's exit code, or ``128 + signal`` after an interrupt.
    """
    r, w = os.pipe()
    caught: list[int] = []

    def on_signal(signum, frame):
        caught.append(signum)

    old = {s: signal.signal(s, on_signal) for s in _SIGNALS}
    try:
        # Its own process group: the worker and the process pools it
        # starts are killed together, and a terminal's Ctrl-C reaches only
        # this process, which passes it on to the worker alone.
        proc = subprocess.Popen(
            worker_argv, env=dict(os.environ, **{
                STATUS_ENV: str(w), SUPERVISOR_ENV: str(os.getpid())}),
            pass_fds=(w,), process_group=0,
        )
    except BaseException:
        os.close(r)
        os.close(w)
        for s, h in old.items():
            signal.signal(s, h)
        raise
    os.close(w)
    every = _heartbeat_period()
    work: set[str] = set()
    beat: str | None = None
    buf = b""
    since = last = time.monotonic()
    forwarded = None
    kill_at = None
    try:
        while True:
            now = time.monotonic()
            if caught and forwarded is None:
                forwarded = caught[0]
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(forwarded)
                kill_at = now + GRACE
            if kill_at is not None and now >= kill_at:
                _kill_group(proc.pid)
                break
            ready, _, _ = select.select([r], [], [], 0.2)
            if ready:
                data = os.read(r, 65536)
                if not data:
                    break  # the worker closed its end: it has ended
                buf += data
                *lines, buf = buf.split(b"\n")
                for raw in lines:
                    kind, _, text = raw.decode("utf-8", "replace").partition(
                        " "
                    )
                    try:
                        text = json.loads(text)
                    except ValueError:
                        continue
                    if kind == "work":
                        work.add(text)
                    elif kind == "gone":
                        work.discard(text)
                    elif kind == "step":
                        beat = text
                        since = last = time.monotonic()
            elif beat and forwarded is None and now - last >= every:
                last = now
                print(
                    f"{beat} ({now - since:.0f} s)", file=sys.stderr,
                    flush=True,
                )
        code = proc.wait()
        if forwarded is not None:
            _kill_group(proc.pid)  # pool processes still finishing a task
    finally:
        os.close(r)
        for s, h in old.items():
            signal.signal(s, h)
    for path in work:
        # Only folders the worker announced as its temporary output.
        shutil.rmtree(path, ignore_errors=True)
    if forwarded is not None:
        print(message(_signal_name(forwarded)), file=sys.stderr, flush=True)
        return 128 + forwarded
    if code < 0 or code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        signum = -code if code < 0 else code - 128
        print(message(_signal_name(signum)), file=sys.stderr, flush=True)
        return 128 + signum
    return code
