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
  runs on many. Every worker needs this package installed.

Examples
--------
>>> from drake_sparse.common.executor import make_executor
>>> with make_executor(workers=1) as ex:
...     ex.map(abs, [-1, 2, -3], progress=False)
[1, 2, 3]
"""

import collections
import multiprocessing
import os
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

__all__ = [
    "Executor",
    "add_executor_arguments",
    "default_workers",
    "make_executor",
]

_BACKENDS = ("serial", "process", "dask")


def default_workers():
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

    def __init__(self, backend, workers, scheduler=None):
        self.backend = backend
        self.workers = int(workers)
        self._scheduler = scheduler
        self._pool = None
        self._client = None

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

    def close(self, wait=True):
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
            self._client.close()
            self._client = None

    def _process_pool(self):
        if self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            # Import the package (and pydrake) once in the fork server.
            ctx.set_forkserver_preload(["drake_sparse.lmi.synthesis"])
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx
            )
        return self._pool

    def _dask_client(self):
        if self._client is None:
            from distributed import Client

            self._client = Client(self._scheduler, set_as_default=False)
            threads = sum(self._client.nthreads().values())
            self.workers = max(1, threads)
        return self._client

    def map(self, fn, items, *, desc=None, progress=True, on_result=None):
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
        results = [None] * len(items)
        if not items:
            return results
        bar = _bar(len(items), desc, progress)
        # Indices still to start: the added ones go first (a task's
        # follow-ups, e.g. a design's long LPV successor, are not queued
        # behind every task of the batch).
        queue = collections.deque(range(len(items)))

        def got(k, r):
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
                futures = {}
                # At most one task per worker is handed to the pool, so
                # that the order above decides what starts next (the
                # pool's own queue would run in submission order).
                try:
                    while queue or futures:
                        while queue and len(futures) < self.workers:
                            k = queue.popleft()
                            futures[pool.submit(fn, items[k])] = k
                        done, _ = wait(futures, return_when=FIRST_COMPLETED)
                        for fut in sorted(done, key=futures.get):
                            got(futures.pop(fut), fut.result())
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
                return results
            from distributed import as_completed as dask_completed

            client = self._dask_client()
            futures = client.map(fn, items, pure=False)
            index = {f.key: k for k, f in enumerate(futures)}
            queue.clear()  # (the cluster's scheduler orders the tasks)
            try:
                with client.as_current():
                    running = dask_completed(futures)
                    for fut in running:
                        got(index[fut.key], fut.result())
                        for j in queue:
                            new = client.submit(fn, items[j], pure=False)
                            index[new.key] = j
                            futures.append(new)
                            running.add(new)
                        queue.clear()
            except BaseException:
                client.cancel(futures)
                raise
            return results


def make_executor(workers=None, scheduler=None, *, backend=None):
    """An :class:`Executor` for the command line's ``--workers`` and
    ``--scheduler``.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: the number of cores). ``1`` runs in this
        process (the serial back end).
    scheduler : str, optional
        The address of a Dask scheduler (``tcp://HOST:PORT``); selects the
        Dask back end (``workers`` is then ignored).
    backend : {"serial", "process", "dask"}, optional
        Overrides the choice above.

    Returns
    -------
    Executor

    Raises
    ------
    ValueError
        For a ``workers`` below 1, an unknown back end, or ``"dask"``
        without a scheduler.
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int)
        or workers < 1
    ):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if backend is None:
        if scheduler:
            backend = "dask"
        elif workers == 1:
            backend = "serial"
        else:
            backend = "process"
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
    if backend == "dask":
        if not scheduler:
            raise ValueError(
                "backend 'dask' needs scheduler (e.g. tcp://127.0.0.1:8786)"
            )
        return Executor("dask", 1, scheduler)
    if backend == "serial":
        return Executor("serial", 1)
    return Executor("process", workers or default_workers())


def _workers_arg(text):
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(
            f"must be an integer >= 1, got {text!r}")
    return n


def add_executor_arguments(parser):
    """Adds ``--workers`` and ``--scheduler`` to an argparse parser; pass
    ``args.workers`` and ``args.scheduler`` to :func:`make_executor`."""
    parser.add_argument(
        "--workers", type=_workers_arg, default=None,
        help="local worker processes (default: the number of cores; 1: "
        "serial, in this process)")
    parser.add_argument(
        "--scheduler", default=None,
        help="address of a Dask scheduler, tcp://HOST:PORT: run the tasks "
        "on that cluster (every worker needs drake_sparse installed)")
