"""Interrupted runs: SIGINT and SIGTERM end cleanly, with one line.

:func:`install` (the command line calls it first thing) makes both signals
raise :class:`Interrupted` (a ``KeyboardInterrupt``) in the main thread, so
the ``try``/``except`` blocks that remove temporary output run as for
Ctrl-C, and the command exits with ``128 + signal`` (130, 143).

Python runs signal handlers only between bytecodes of the main thread; a
long solve inside the solver's C++ code would delay them for minutes, and
a SIGKILL that usually follows a SIGTERM would leave the temporary folder
behind. So a watcher thread wakes on the signal (``signal.set_wakeup_fd``)
and, if the main thread has not finished within :data:`GRACE` seconds (or
at a second signal), removes the registered temporary folders itself
(``drake_sparse.output``), prints the same line and ends the process with
``os._exit``. :func:`deferred_signals` holds an interrupt back while an
output is being swapped into place.
"""

import contextlib
import os
import shutil
import signal
import sys
import threading
import time

__all__ = ["GRACE", "Interrupted", "deferred_signals", "install", "report"]

# Seconds the main thread gets to clean up before the watcher does it.
GRACE = 3.0

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_lock = threading.Lock()
_state = dict(first=None, pending=None, defer=0, reported=False,
              message=None, installed=False)


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread on SIGINT or SIGTERM."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self):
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


@contextlib.contextmanager
def deferred_signals():
    """Holds SIGINT/SIGTERM back inside the block, raises after it."""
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


def report(signum):
    """Prints the interrupt line (once per process) to stderr."""
    with _lock:
        if _state["reported"] or _state["message"] is None:
            return
        _state["reported"] = True
    print(_state["message"](signum), file=sys.stderr, flush=True)


def _hard_exit(signum):
    from drake_sparse.output import _WORK_DIRS

    for work in list(_WORK_DIRS):
        shutil.rmtree(work, ignore_errors=True)
    report(signum)
    sys.stdout.flush()
    os._exit(128 + signum)


def _watch(fd):
    first = None
    deadline = None
    while True:
        timeout = None if deadline is None else deadline - time.monotonic()
        if timeout is not None and timeout <= 0:
            if _state["defer"]:
                deadline = time.monotonic() + 0.05
                continue
            _hard_exit(first)
        import select

        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            continue
        data = os.read(fd, 64)
        for signum in data:
            if signum not in _SIGNALS:
                continue
            if first is None:
                first = signum
                deadline = time.monotonic() + GRACE
            else:
                deadline = time.monotonic()  # second signal: now


def install(message):
    """Installs the handlers and the watcher (main thread, once).

    Parameters
    ----------
    message : callable
        ``message(signum) -> str``: the one line printed on interrupt.
    """
    _state["message"] = message
    if _state["installed"]:
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    for s in _SIGNALS:
        signal.signal(s, _handler)
    threading.Thread(
        target=_watch, args=(r,), name="drake-sparse-interrupt", daemon=True
    ).start()
    _state["installed"] = True
