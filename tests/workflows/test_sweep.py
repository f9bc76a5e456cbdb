"""The sweep: outputs, infeasible rows, resume, folder rules, CLI.

Small grids on the 3-bar LTI wing (solves of a few ms to 0.1 s). The
reference minimum gamma0 of the full set is computed in the test with
:func:`drake_sparse.lmi.synthesis.minimum_gamma0`.
"""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import drake_sparse.workflows.sweep as sweep
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.sparsity.subset_search import search_subsets
from drake_sparse.wing.lpv import wing_lti_model
from drake_sparse.wing.plant import WingParams
from drake_sparse.workflows.sweep import run_sweep
from drake_sparse.workflows.sweep_config import SweepConfig, parse_values

REPO = Path(__file__).resolve().parents[2]


def small(**kw):
    base = dict(models=["lti"], norms=["hinf"], gamma0=[0.05, 0.15, 0.5],
                sqrt_gamma_ub=[14.0], num_bars=3, duration=1.0,
                certificate_samples=4)
    return SweepConfig(**{**base, **kw})


def test_parse_values():
    assert parse_values("0.07,0.1", "--gamma0") == [0.07, 0.1]
    v = parse_values("0.07:0.5:12", "--gamma0")
    assert len(v) == 12 and v[0] == 0.07 and v[-1] == 0.5
    assert parse_values("2:2:1", "--x") == [2.0]
    for bad in ("", "a,b", "0.5:0.1:3", "0.1:0.2", "0.1:0.2:0", "-1,2",
                "0.1,0.1"):
        with pytest.raises(ValueError, match="--gamma0"):
            parse_values(bad, "--gamma0")


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    lines = []
    result = run_sweep(small(), output_dir=out, progress=lines.append)
    return out, result, lines


def test_sweep_writes_every_output(done):
    out, result, _ = done
    files = set(os.listdir(out))
    assert {"sweep.json", "sweep.csv", "sweep_min_actuators.png",
            "sweep_selection.png", "sweep_sum_sqrt_gamma.png",
            sweep.MARKER} <= files
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 == len(result["points"])
    assert [float(r["gamma0"]) for r in rows] == [0.05, 0.15, 0.5]
    marker = json.loads((out / sweep.MARKER).read_text())
    assert set(marker["files"]) == files - {sweep.MARKER}


def test_infeasible_point_is_a_row_with_the_smallest_gamma0(done):
    _, result, _ = done
    row = result["points"][0]
    assert row["status"] == "infeasible"
    assert "gamma0 = 0.05 cannot be met" in row["reason"]
    g_min = minimum_gamma0(wing_lti_model(WingParams(num_bars=3)),
                           norm="hinf", gamma_ub=196.0)
    assert row["feasible_gamma0"] == pytest.approx(g_min, rel=1e-4)


def test_feasible_points_are_certified_and_exact(done):
    out, result, _ = done
    model = wing_lti_model(WingParams(num_bars=3))
    table = search_subsets(model, norm="hinf", gamma_ub=196.0,
                           threshold=0.5)
    for row in result["points"][1:]:
        assert row["status"] == "done"
        design = SparseDesign.load(out / row["design_file"])
        assert design.certificate.passed
        assert design.actuators == row["actuators"]
        expected = table.minimum(row["gamma0"])
        assert row["exact_cardinality"] == expected.cardinality
        assert sorted(row["exact_sets"]) == sorted(expected.sets)
        # The set used is never larger than the exact minimum when the
        # minimum's design certifies, nor than the polished set.
        assert len(row["polished"]) <= len(row["reweighted"])
        assert row["cardinality"] == expected.cardinality
        assert row["peak_u_max"] > 0
        assert row["sum_sqrt_gamma"] > 0


def test_interrupted_sweep_resumes_without_redoing_points(tmp_path,
                                                          monkeypatch):
    calls = []
    real = sweep.point_task

    def counting(task):
        calls.append(task["gamma0"])
        return real(task)

    monkeypatch.setattr(sweep, "point_task", counting)
    out = tmp_path / "out"

    def stop_after_two(line):
        if line.startswith("[sweep] 2/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(small(), output_dir=out, progress=stop_after_two)
    saved = json.loads((out / "sweep.json").read_text())
    assert len(saved["points"]) == 2 and len(calls) == 2
    calls.clear()
    again = run_sweep(small(), output_dir=out, progress=None)
    # Only the third point is computed; the exact search is reused.
    assert len(calls) == 1
    assert (again["computed"], again["reused"], again["searches"]) == (
        1, 2, 0)
    assert [r["status"] for r in again["points"]] == [
        "infeasible", "done", "done"]


def test_output_folder_rules(tmp_path, monkeypatch):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "thesis.tex").write_text("keep me")
    with pytest.raises(ValueError, match="not a sweep output"):
        run_sweep(small(), output_dir=mine, progress=None)
    assert os.listdir(mine) == ["thesis.tex"]
    monkeypatch.chdir(mine)
    for bad in (".", str(tmp_path)):
        with pytest.raises(ValueError, match="can never be an output"):
            run_sweep(small(), output_dir=bad, progress=None)
    assert os.listdir(mine) == ["thesis.tex"]


def test_other_settings_in_the_folder_are_refused(done):
    out, _, _ = done
    with pytest.raises(ValueError, match="other settings"):
        run_sweep(small(duration=2.0), output_dir=out, progress=None)


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", "sweep", *args],
        capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


def test_cli_sweep(tmp_path):
    r = _cli("--model", "lti", "--norm", "h2", "--gamma0", "0.2:0.4:2",
             "--sqrt-gamma-ub", "14", "--num-bars", "2", "--duration", "1",
             "--workers", "1", "-o", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(tmp_path / "out" / "sweep.csv")))
    assert [float(x["gamma0"]) for x in rows] == [0.2, 0.4]
    r = _cli("--gamma0", "0.5:0.1:3", "-o", "out2", cwd=tmp_path)
    assert r.returncode == 2 and "--gamma0" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out2").exists()


def test_lpv_searches_start_from_the_lti_ones(tmp_path):
    # Both models, 3 bars, H-infinity at 14: the LPV exact search gets the
    # LTI search as its relaxation (the LTI wing is the LPV wing at rho =
    # 0). Reference: the plain LPV search (no relaxation), in the test;
    # the same minimum sets at every gamma0 of the grid, with fewer solves.
    from drake_sparse.wing.lpv import wing_lpv_model

    config = small(models=["lti", "lpv"], gamma0=[0.15, 0.5])
    lines = []
    result = run_sweep(config, output_dir=tmp_path / "out",
                       progress=lines.append)
    assert result["searches"] == 2
    saved = json.loads((tmp_path / "out" / "sweep.json").read_text())
    search = saved["searches"]["lpv_hinf_ub14"]
    assert search["table"]["relaxed"] is not None  # the LTI table
    lpv = wing_lpv_model(WingParams(num_bars=3), max_angle=0.5)
    plain = search_subsets(lpv, norm="hinf", gamma_ub=196.0, threshold=0.5)
    assert search["num_solves"] < plain.num_solves
    rows = [r for r in result["points"] if r["model"] == "lpv"]
    assert [r["gamma0"] for r in rows] == [0.15, 0.5]
    for row in rows:
        expected = plain.minimum(row["gamma0"])
        assert expected.conclusive and row["exact_conclusive"]
        assert row["exact_cardinality"] == expected.cardinality
        assert sorted(row["exact_sets"]) == sorted(expected.sets)
    # The LTI search ran first: its line comes before the LPV one's.
    order = [line.split(":")[0] for line in lines
             if line.startswith("[sweep] exact search ")]
    assert order == ["[sweep] exact search lti_hinf_ub14",
                     "[sweep] exact search lpv_hinf_ub14"]
