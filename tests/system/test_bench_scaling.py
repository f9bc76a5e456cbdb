"""benchmarks/bench_scaling.py's conservatism part on the 2-bar wing.

Its numbers are not checked here (they are docs/performance.md's,
measured); this checks that the rows hold both formulations' reweighted and
polished sets and that the table shows them. Reference values: the exact
minimum set by brute force
(:func:`~drake_sparse.sparsity.reweighting.exhaustive_minimum_set`), and the
multiplier form's smallest gamma0 never below the vertex form's (it is a
sufficient condition for the same LMIs; docs/performance.md,
"Formulations": 1.006 at N = 2).
"""

import importlib.util
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_scaling.py"


@pytest.fixture(scope="module")
def bench():
    # The benchmark imports its helper module (scaling_report.py) from its
    # own folder, as when run as a script.
    sys.path.insert(0, str(_PATH.parent))
    try:
        spec = importlib.util.spec_from_file_location("bench_scaling", _PATH)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(_PATH.parent))
    return mod


def test_conservatism_rows_and_table(bench, capsys):
    from drake_sparse.sparsity.baselines import exhaustive_minimum_set
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    rows = bench.run_conservatism([2], max_vertex_bars=5, gamma0=0.15,
                                  gamma_ub=196.0, max_angle=0.5,
                                  forms=("vertices", "multiplier", "cuts"),
                                  exact_forms=("vertices", "multiplier",
                                               "cuts"))
    table = capsys.readouterr().out
    model = wing_lpv_model(WingParams(num_bars=2), max_angle=0.5)
    exact = exhaustive_minimum_set(model, norm="hinf", gamma0=0.15,
                                   gamma_ub=196.0, progress=None)
    by_form = {r["form"]: r for r in rows}
    assert set(by_form) == {"vertices", "multiplier", "cuts"}
    for r in rows:
        assert r["certified"]
        assert r["polished"] in exact.minimum_sets
        # The benchmark's own downward search agrees with the brute force.
        assert r["exact_sets"] == exact.minimum_sets
        assert not r["stop_reason"].startswith("iteration cap")
    ratio = by_form["multiplier"]["min_gamma0"] / by_form["vertices"][
        "min_gamma0"]
    assert 1.0 - 1e-3 <= ratio <= 1.1
    # The vertex generation is exact: the vertex form's minimum (issue 18).
    assert by_form["cuts"]["min_gamma0"] == pytest.approx(
        by_form["vertices"]["min_gamma0"], rel=1e-4)
    head = next(line for line in table.splitlines()
                if line.startswith("| N |"))
    assert "reweighted set" in head and "polished set" in head
    mult = next(line for line in table.splitlines()
                if line.startswith("| 2 | multiplier"))
    assert f"{by_form['multiplier']['polished']} (" in mult


def _slow_row(n, form):
    import time

    time.sleep(30)
    return dict(N=n, form=form)


def test_a_row_past_its_time_limit_says_so(bench, monkeypatch):
    # --row-timeout: the row's child process is ended and the table row
    # says "not finished in T s" (the limit, not a measured time).
    monkeypatch.setattr(bench, "ROW_TIMEOUT", 0.5)
    row = bench._call(False, _slow_row, n=24, form="cuts")
    assert row["error"] == "not finished in 0.5 s" and row["N"] == 24
    assert "not finished in 0.5 s" in bench.scale_table([row])
