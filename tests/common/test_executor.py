"""The executor's three back ends give the serial results.

A small sweep (2-bar LTI wing, H-infinity, two gamma0, with its exact
search and short simulations) runs serially, on a local process pool and
on a real Dask ``LocalCluster`` (2 worker processes on 127.0.0.1). The same
solves on the same data: the numbers agree to the solver's accuracy
(rtol 1e-6 on gammas and peak controls; the sets exactly).
"""

import os
from pathlib import Path

import pytest

from drake_sparse.common.executor import default_workers, make_executor
from drake_sparse.workflows.sweep import run_sweep
from drake_sparse.workflows.sweep_config import SweepConfig

REPO = Path(__file__).resolve().parents[2]

CONFIG = dict(models=["lti"], norms=["hinf"], gamma0=[0.15, 0.4],
              sqrt_gamma_ub=[14.0], num_bars=2, duration=1.0,
              certificate_samples=4)


def _square(x):
    return x * x


def _fails(x):
    if x == 2:
        raise ArithmeticError("task 2 fails")
    return x


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    return run_sweep(SweepConfig(**CONFIG), output_dir=out, progress=None)


def _same(a, b):
    assert len(a["points"]) == len(b["points"])
    for p, q in zip(a["points"], b["points"], strict=True):
        for key in ("status", "actuators", "reweighted", "polished",
                    "exact_sets"):
            assert p.get(key) == q.get(key), key
        if p["status"] == "done":
            assert q["gammas"] == pytest.approx(p["gammas"], rel=1e-6,
                                                abs=1e-9)
            assert q["peak_u"] == pytest.approx(p["peak_u"], rel=1e-6)


def test_process_pool_matches_serial(serial, tmp_path):
    with make_executor(workers=2) as ex:
        assert ex.backend == "process"
        par = run_sweep(SweepConfig(**CONFIG), output_dir=tmp_path / "out",
                        executor=ex, progress=None)
    _same(serial, par)


def test_dask_local_cluster_matches_serial(serial, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    # The workers import this checkout.
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1,
        host="127.0.0.1", dashboard_address=None,
    ) as cluster:
        with make_executor(scheduler=cluster.scheduler_address) as ex:
            assert ex.backend == "dask"
            assert ex.map(_square, [1, 2, 3], progress=False) == [1, 4, 9]
            assert ex.workers == 2
            # Tasks added by results (as in test_results_may_add_tasks).
            out = ex.map(_square, [2, 3], progress=False,
                         on_result=lambda k, r: [r] if r < 100 else None)
            assert sorted(out) == [4, 9, 16, 81, 256, 6561]
            par = run_sweep(SweepConfig(**CONFIG),
                            output_dir=tmp_path / "out", executor=ex,
                            progress=None)
    _same(serial, par)


@pytest.mark.parametrize("workers", [1, 2])
def test_map_keeps_order_reports_results_and_raises(workers):
    seen = []
    with make_executor(workers=workers) as ex:
        out = ex.map(_square, range(5), progress=False,
                     on_result=lambda k, r: seen.append((k, r)))
        assert out == [0, 1, 4, 9, 16]
        assert sorted(seen) == [(k, k * k) for k in range(5)]
        with pytest.raises(ArithmeticError, match="task 2 fails"):
            ex.map(_fails, range(4), progress=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_results_may_add_tasks(workers):
    # Each result below 100 is squared by one more task: 2 -> 4 -> 16 ->
    # 256, 3 -> 9 -> 81 -> 6561 (derived by hand).
    added = []

    def more(k, r):
        if r < 100:
            added.append(r)
            return [r]
        return None

    with make_executor(workers=workers) as ex:
        out = ex.map(_square, [2, 3], progress=False, on_result=more)
    assert out[:2] == [4, 9]
    # The added tasks' results follow, in the order they were added.
    assert out[2:] == [x * x for x in added]
    assert sorted(out) == [4, 9, 16, 81, 256, 6561]
    if workers == 1:
        # Added tasks run before those still waiting: 2's chain, then 3's.
        assert out == [4, 9, 16, 256, 81, 6561]
        assert added == [4, 16, 9, 81]


def test_make_executor_arguments():
    assert make_executor(workers=1).backend == "serial"
    ex = make_executor()
    assert (ex.backend, ex.workers) == ("process", default_workers())
    assert default_workers() <= (os.cpu_count() or 1)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="workers must be an integer"):
            make_executor(workers=bad)
    with pytest.raises(ValueError, match="needs scheduler"):
        make_executor(backend="dask")
    with pytest.raises(ValueError, match="backend must be one of"):
        make_executor(backend="threads")



def _sleep_or_fail(x):
    import time

    if x == 2:
        time.sleep(1.0)
        raise ArithmeticError("task 2 fails")
    time.sleep(x)
    return x


def test_an_error_ends_the_local_workers_without_waiting():
    import time

    ex = make_executor(workers=2)
    ex.map(_square, [1, 2], progress=False)  # start the pool
    procs = list(ex._pool._processes.values())
    t0 = time.perf_counter()
    with pytest.raises(ArithmeticError):
        with ex:
            # One worker sleeps 60 s while the other's task fails.
            ex.map(_sleep_or_fail, [60, 2], progress=False)
    # No 60 s wait: the running task's worker is ended, not waited for.
    assert time.perf_counter() - t0 < 30
    for p in procs:
        p.join(timeout=10)
        assert not p.is_alive()
