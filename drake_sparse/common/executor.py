"""One interface for independent tasks: serial, a process pool, or Dask.

Sweep points, the study's designs and simulations and the subsets of the
exact minimum search are independent tasks. :func:`make_executor` returns
an :class:`Executor` whose :meth:`~Executor.map` runs a module-level
function over a list of plain-data arguments (numbers, strings, lists,
dicts, numpy arrays: pydrake objects need not pickle, so a task rebuilds
what it needs from the data it is sent) and returns the results in the
order of the arguments, with a progress bar (tqdm: done/total, elapsed and
time left) over the tasks.

Back ends:

- ``"serial"``: in this process, one task after another;
- ``"process"``: a local process pool (:class:`concurrent.futures.
  ProcessPoolExecutor`, ``workers`` processes, default the number of
  cores). The workers come from a ``forkserver`` that has imported the
  package once, so a worker starts in milliseconds and does not inherit
  this process's threads (a Meshcat server, for one);
- ``"dask"``: a Dask distributed cluster (``distributed.Client(scheduler)``,
  e.g. ``tcp://10.0.0.5:8786``), so that a sweep which outgrows one machine
  runs on many. Every worker needs this package installed. The address
  is checked first (:func:`check_scheduler_address`); the connection is
  made when the executor is made (before any output exists), waits at
  most :data:`CONNECT_TIMEOUT` seconds for the scheduler and
  :data:`WORKER_WAIT` seconds for a first worker, then fails in one line.

The pool's workers die with the process that made the pool (Linux
``PR_SET_PDEATHSIG``), so a killed command leaves no process behind.

Examples
--------
>>> from drake_sparse.common.executor import make_executor
>>> with make_executor(workers=1) as ex:
...     ex.map(abs, [-1, 2, -3], progress=False)
[1, 2, 3]
"""

import argparse
import collections
import contextlib
import logging
import math
import multiprocessing
import os
import re
import signal
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import (
    FIRST_COMPLETED,
    Future,
    ProcessPoolExecutor,
    wait,
)
from typing import Any

from drake_sparse.common import interrupt
from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.untrusted import for_terminal

__all__ = [
    "CONNECT_TIMEOUT",
    "WORKER_WAIT",
    "Executor",
    "add_executor_arguments",
    "check_scheduler_address",
    "default_workers",
    "make_executor",
]

_log = logging.getLogger(__name__)

_BACKENDS = ("serial", "process", "dask")

#: Seconds to wait for a Dask scheduler to answer (the environment
#: variable DRAKE_SPARSE_CONNECT_TIMEOUT overrides it).
CONNECT_TIMEOUT = 10.0
#: Seconds to wait for a first worker of a Dask scheduler that has none
#: (the environment variable DRAKE_SPARSE_WORKER_WAIT overrides it).
WORKER_WAIT = 60.0

# The schemes of distributed's comms that reach another machine (inproc
# is one process only, ucx needs extra packages): scheme://HOST:PORT, HOST
# a name, an IPv4 address or a bracketed IPv6 address.
_ADDRESS = re.compile(
    r"(tcp|tls|ws|wss)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9._-]"
    r"{0,252}))?:([0-9]{1,5})"
)
_ADDRESS_FORM = "tcp://HOST:PORT (or tls://, ws://, wss://)"


def check_scheduler_address(address: str) -> str:
    """``address`` if it is a Dask scheduler address this package connects
    to, ``scheme://HOST:PORT`` with scheme tcp, tls, ws or wss.

    Parameters
    ----------
    address : str
        E.g. ``tcp://10.0.0.5:8786``.

    Returns
    -------
    str
        ``address``, unchanged.

    Raises
    ------
    ValueError
        For anything else (no scheme, another scheme, no host, no port or
        one outside 1..65535), before any connection is tried.
    """
    m = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if m is None or m.group(2) is None or not 1 <= int(m.group(3)) <= 65535:
        raise InvalidArgumentError(
            f"scheduler must be {_ADDRESS_FORM}, the address of a Dask "
            f"scheduler; got {for_terminal(repr(address))}"
        )
    return address


def _seconds(value, name, env):
    """A positive, finite number of seconds: ``value``, else the
    environment variable ``env``, else None."""
    where = name
    if value is None:
        text = os.environ.get(env)
        if text is None or not text.strip():
            return None
        where = f"the environment variable {env}"
        try:
            value = float(text)
        except ValueError:
            value = math.nan
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or value <= 0):
        raise InvalidArgumentError(
            f"{name} must be a number of seconds > 0, got "
            f"{for_terminal(repr(value))}"
            + (f" from {where}" if where != name else "")
        )
    return float(value)


def _die_with_owner(owner):
    """A pool worker's initializer: it dies (SIGKILL) when its parent, the
    fork server, dies, which happens when the pool's owner ``owner`` has
    ended; a worker started after that ends at once."""
    interrupt.die_with_parent(signal.SIGKILL)
    try:
        os.kill(owner, 0)
    except ProcessLookupError:
        os._exit(1)
    except PermissionError:
        pass  # (alive, another user's: cannot be ours, but do not guess)


def _check_supervisor():
    # A result that arrives after the supervisor died is not saved: the
    # command has ended (the SIGTERM it asked for may still be on its way
    # when this process holds the interpreter lock in a long C++ call).
    if interrupt.supervisor_gone():
        raise interrupt.Interrupted(signal.SIGTERM)


def default_workers() -> int:
    """The number of cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _bar(total, desc, enabled):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit="task",
        disable=not enabled,
        dynamic_ncols=True,
        file=sys.stderr,
    )


class Executor:
    """Runs independent tasks on one back end; see the module docstring.

    Use :func:`make_executor` to make one, and close it (or use it as a
    context manager) to stop its pool or cluster connection.

    Attributes
    ----------
    backend : str
        ``"serial"``, ``"process"`` or ``"dask"``.
    workers : int
        Tasks that can run at once (for Dask: the cluster's worker threads
        when connected).
    """

    def __init__(
        self,
        backend: str,
        workers: int,
        scheduler: str | None = None,
        *,
        connect_timeout: float = CONNECT_TIMEOUT,
        worker_wait: float = WORKER_WAIT,
    ) -> None:
        self.backend = backend
        self.workers = int(workers)
        self._scheduler = scheduler
        self._connect_timeout = connect_timeout
        self._worker_wait = worker_wait
        self._pool: ProcessPoolExecutor | None = None
        # A distributed.Client (an optional dependency).
        self._client: Any = None

    def __repr__(self):
        where = f", scheduler={self._scheduler!r}" if self._scheduler else ""
        return (
            f"Executor(backend={self.backend!r}, workers={self.workers}"
            f"{where})"
        )

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        # After an error or an interrupt, do not wait for running tasks.
        self.close(wait=exc_type is None)

    def close(self, wait: bool = True) -> None:
        """Stops the worker pool or disconnects from the cluster.

        Parameters
        ----------
        wait : bool, optional
            Wait for running tasks; False ends the local workers at once
            (after an error or Ctrl-C).
        """
        if self._pool is not None:
            # The pool's worker processes (no public accessor): ended here
            # rather than left to finish a long solve nobody waits for.
            procs = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=wait, cancel_futures=True)
            if not wait:
                for proc in procs:
                    if proc.is_alive():
                        proc.terminate()
            self._pool = None
        if self._client is not None:
            client, self._client = self._client, None
            # Bounded: a scheduler that went away must not hang the exit.
            with contextlib.suppress(OSError, TimeoutError):
                client.close(timeout=self._connect_timeout)

    def _process_pool(self):
        if self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            # Import the package (and pydrake) once in the fork server.
            ctx.set_forkserver_preload(["drake_sparse.lmi.synthesis"])
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx,
                initializer=_die_with_owner, initargs=(os.getpid(),),
            )
        return self._pool

    def _dask_client(self):
        if self._client is None:
            from distributed import Client

            try:
                self._client = Client(
                    self._scheduler, timeout=self._connect_timeout,
                    set_as_default=False,
                )
            except (OSError, TimeoutError) as e:
                raise ConnectionError(
                    f"--scheduler {self._scheduler}: no Dask scheduler "
                    f"answered within {self._connect_timeout:g} s "
                    f"({' '.join(str(e).split())})"
                ) from None
        self._wait_for_workers()
        return self._client

    def _wait_for_workers(self):
        """At least one worker, within the stated wait, or an error (a
        task sent to a scheduler without workers would wait forever)."""
        client = self._client
        threads = sum(client.nthreads().values())
        if not threads:
            _log.warning(
                "no Dask worker is connected to %s; waiting up to %g s "
                "(DRAKE_SPARSE_WORKER_WAIT)", self._scheduler,
                self._worker_wait,
            )
            try:
                client.wait_for_workers(1, timeout=self._worker_wait)
            except (OSError, TimeoutError):
                self.close(wait=False)
                raise ConnectionError(
                    f"--scheduler {self._scheduler}: no Dask worker "
                    f"connected within {self._worker_wait:g} s (the "
                    "environment variable DRAKE_SPARSE_WORKER_WAIT sets "
                    "the wait)"
                ) from None
            threads = sum(client.nthreads().values())
        self.workers = max(1, threads)

    def map(
        self,
        fn: Callable[[Any], Any],
        items: Iterable[Any],
        *,
        desc: str | None = None,
        progress: bool = True,
        on_result: Callable[[int, Any], Iterable[Any] | None] | None = None,
    ) -> list[Any]:
        """``[fn(x) for x in items]``, run on this executor's back end.

        Parameters
        ----------
        fn : callable
            A module-level function (it is sent to the workers by
            reference) taking one argument.
        items : iterable
            The arguments, plain data.
        desc : str, optional
            Label of the progress bar.
        progress : bool, optional
            Show the progress bar (on stderr).
        on_result : callable, optional
            ``on_result(index, result)``, called in this process as each
            result arrives (in completion order), e.g. to save it at once.
            It may return more items (an iterable, or None): they are run
            too, with the next indices, before the items still waiting
            (tasks that depend on an earlier result, e.g. a design's
            simulation, start as soon as a worker is free, without waiting
            for the whole batch).

        Returns
        -------
        list
            The results in the order of ``items`` (then of the items added
            by ``on_result``, in the order they were added).

        Raises
        ------
        Exception
            The first exception a task raised (the remaining tasks are
            cancelled).
        """
        items = list(items)
        results: list[Any] = [None] * len(items)
        if not items:
            return results
        bar = _bar(len(items), desc, progress)
        # Indices still to start: the added ones go first (a task's
        # follow-ups, e.g. a design's long LPV successor, are not queued
        # behind every task of the batch).
        queue = collections.deque(range(len(items)))

        def got(k, r):
            _check_supervisor()
            results[k] = r
            more = on_result(k, r) if on_result is not None else None
            more = list(more or ())
            if more:
                first = len(items)
                results.extend([None] * len(more))
                items.extend(more)
                queue.extendleft(reversed(range(first, len(items))))
                bar.total = len(items)
                bar.refresh()
            bar.update(1)
            return more

        with bar:
            if self.backend == "serial" or (
                self.backend == "process" and self.workers == 1
            ):
                while queue:
                    k = queue.popleft()
                    got(k, fn(items[k]))
                return results
            if self.backend == "process":
                pool = self._process_pool()
                futures: dict[Future[Any], int] = {}
                # At most one task per worker is handed to the pool, so
                # that the order above decides what starts next (the
                # pool's own queue would run in submission order).
                try:
                    while queue or futures:
                        while queue and len(futures) < self.workers:
                            k = queue.popleft()
                            futures[pool.submit(fn, items[k])] = k
                        done, _ = wait(futures, return_when=FIRST_COMPLETED)
                        for fut in sorted(done, key=futures.__getitem__):
                            got(futures.pop(fut), fut.result())
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
                return results
            from distributed import as_completed as dask_completed

            client = self._dask_client()
            dask_futures = client.map(fn, items, pure=False)
            index = {f.key: k for k, f in enumerate(dask_futures)}
            queue.clear()  # (the cluster's scheduler orders the tasks)
            try:
                with client.as_current():
                    running = dask_completed(dask_futures)
                    for fut in running:
                        got(index[fut.key], fut.result())
                        for j in queue:
                            new = client.submit(fn, items[j], pure=False)
                            index[new.key] = j
                            dask_futures.append(new)
                            running.add(new)
                        queue.clear()
            except BaseException:
                client.cancel(dask_futures)
                raise
            return results


def make_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    backend: str | None = None,
    connect_timeout: float | None = None,
    worker_wait: float | None = None,
) -> Executor:
    """An :class:`Executor` for the command line's ``--workers`` and
    ``--scheduler``.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: the number of cores). ``1`` runs in this
        process (the serial back end).
    scheduler : str, optional
        The address of a Dask scheduler (``tcp://HOST:PORT``, see
        :func:`check_scheduler_address`); selects the Dask back end
        (``workers`` is then ignored) and connects now.
    backend : {"serial", "process", "dask"}, optional
        Overrides the choice above.
    connect_timeout : float, optional
        Seconds to wait for the scheduler (default: the environment
        variable DRAKE_SPARSE_CONNECT_TIMEOUT, else
        :data:`CONNECT_TIMEOUT`).
    worker_wait : float, optional
        Seconds to wait for a first worker when the scheduler has none
        (default: DRAKE_SPARSE_WORKER_WAIT, else :data:`WORKER_WAIT`).

    Returns
    -------
    Executor

    Raises
    ------
    ValueError
        For a ``workers`` below 1, an unknown back end, ``"dask"``
        without a scheduler, a malformed scheduler address or a wait that
        is not a positive number of seconds.
    ConnectionError
        No scheduler answered, or no worker connected, in time.
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int)
        or workers < 1
    ):
        raise InvalidArgumentError(
            f"workers must be an integer >= 1, got {workers!r}"
        )
    if backend is None:
        if scheduler:
            backend = "dask"
        elif workers == 1:
            backend = "serial"
        else:
            backend = "process"
    if backend not in _BACKENDS:
        raise InvalidArgumentError(
            f"backend must be one of {_BACKENDS}, got {backend!r}"
        )
    if backend == "dask":
        if not scheduler:
            raise InvalidArgumentError(
                "backend 'dask' needs scheduler (e.g. tcp://127.0.0.1:8786)"
            )
        check_scheduler_address(scheduler)
        connect_timeout = _seconds(
            connect_timeout, "connect_timeout", "DRAKE_SPARSE_CONNECT_TIMEOUT"
        ) or CONNECT_TIMEOUT
        worker_wait = _seconds(
            worker_wait, "worker_wait", "DRAKE_SPARSE_WORKER_WAIT"
        ) or WORKER_WAIT
        ex = Executor("dask", 1, scheduler, connect_timeout=connect_timeout,
                      worker_wait=worker_wait)
        # Connected now, before the caller makes any output.
        ex._dask_client()
        return ex
    if backend == "serial":
        return Executor("serial", 1)
    return Executor("process", workers or default_workers())


def _workers_arg(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(
            f"must be an integer >= 1, got {text!r}")
    return n


def _scheduler_arg(text):
    try:
        return check_scheduler_address(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            str(e).removeprefix("scheduler ")) from None


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds ``--workers`` and ``--scheduler`` to an argparse parser; pass
    ``args.workers`` and ``args.scheduler`` to :func:`make_executor`."""
    parser.add_argument(
        "--workers", type=_workers_arg, default=None,
        help="local worker processes (default: the number of cores; 1: "
        "serial, in this process)")
    parser.add_argument(
        "--scheduler", default=None, type=_scheduler_arg,
        help="address of a Dask scheduler, tcp://HOST:PORT (or tls://, "
        "ws://, wss://): run the tasks on that cluster (every worker needs "
        f"drake_sparse installed); waits {CONNECT_TIMEOUT:g} s for the "
        f"scheduler (DRAKE_SPARSE_CONNECT_TIMEOUT) and {WORKER_WAIT:g} s "
        "for a first worker (DRAKE_SPARSE_WORKER_WAIT)")
