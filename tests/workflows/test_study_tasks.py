"""The study through the executor: sets reported, serial = process pool.

A tiny study (3-bar wing, LTI model, H-infinity, sqrt(gamma_UB) = 14,
2 s runs, no replays). Reference for the exact minimum: a brute force over
all subsets with solve_sparse_lmi at the study's gamma0, in the test.
"""

import itertools

import pytest

from drake_sparse.common.errors import InfeasibleSpecificationError
from drake_sparse.common.executor import make_executor
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.wing.lpv import wing_lti_model
from drake_sparse.workflows.study import run_study
from drake_sparse.workflows.study_config import load_study_config

OVERRIDES = ["wing.num_bars=3", "models=[lti]", "norms=[hinf]",
             "sqrt_gamma_ub=[14]", "duration=2", "replays=false",
             "certificate_samples=4"]


@pytest.fixture(scope="module")
def config():
    return load_study_config(overrides=OVERRIDES)


@pytest.fixture(scope="module")
def serial(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "serial"
    return run_study(config, output_dir=out, progress=None), out


def test_summary_reports_every_set(serial, config):
    summary, out = serial
    (row,) = summary["runs"]
    sel = row["selection"]
    model = wing_lti_model(config.wing, weights=config.weights)
    minimum = None
    for k in range(model.nu + 1):
        found = []
        for s in itertools.combinations(range(model.nu), k):
            try:
                solve_sparse_lmi(model, norm="hinf", gamma0=config.gamma0,
                                 gamma_ub=196.0, actuators=list(s))
            except InfeasibleSpecificationError:
                continue
            found.append(list(s))
        if found:
            minimum = found
            break
    assert sorted(sel["exact_sets"]) == minimum
    assert sel["exact_conclusive"] is True
    assert len(sel["polished"]) <= len(sel["reweighted"])
    assert len(row["active"]) == len(minimum[0])
    assert not sel["reweight_stop"].startswith("iteration cap")
    text = (out / "summary.md").read_text()
    assert "## Actuator sets" in text
    assert f"| {row['name']} |" in text


def test_process_pool_gives_the_serial_study(serial, config, tmp_path):
    summary, _ = serial
    with make_executor(workers=2) as ex:
        par = run_study(config, output_dir=tmp_path / "par", progress=None,
                        executor=ex)
    a, b = summary["runs"][0], par["runs"][0]
    assert a["active"] == b["active"]
    assert a["selection"]["exact_sets"] == b["selection"]["exact_sets"]
    # The same solves and simulations: equal to the solver's accuracy.
    assert b["gammas"] == pytest.approx(a["gammas"], rel=1e-6, abs=1e-9)
    assert b["metrics"]["peak_u"] == pytest.approx(a["metrics"]["peak_u"],
                                                   rel=1e-6)
    assert par["open_loop"]["rms_q"] == pytest.approx(
        summary["open_loop"]["rms_q"], rel=1e-9)


def test_design_order_puts_the_lti_designs_and_hinf_first():
    from drake_sparse.workflows.study_tasks import design_order

    names = {f"{n}_{m}_{u}": (n, m, u) for n in ("h2", "hinf")
             for u in (8, 14) for m in ("lpv", "lti")}
    assert design_order(names) == [
        "hinf_lti_8", "hinf_lti_14", "h2_lti_8", "h2_lti_14",
        "hinf_lpv_8", "hinf_lpv_14", "h2_lpv_8", "h2_lpv_14"]


def test_the_lpv_design_starts_from_the_lti_search(tmp_path):
    # 3-bar wing, both models, H-infinity at 14. Reference: the LPV exact
    # minimum from a search without the relaxation, in the test.
    from drake_sparse.sparsity.subset_search import search_subsets
    from drake_sparse.wing.lpv import wing_lpv_model

    config = load_study_config(overrides=[
        "wing.num_bars=3", "models=[lti, lpv]", "norms=[hinf]",
        "sqrt_gamma_ub=[14]", "duration=1", "replays=false",
        "certificate_samples=4"])
    summary = run_study(config, output_dir=tmp_path / "out", progress=None)
    rows = {r["model"]: r for r in summary["runs"]}
    lpv = wing_lpv_model(config.wing, max_angle=config.max_angle,
                         weights=config.weights)
    plain = search_subsets(lpv, norm="hinf", gamma_ub=196.0,
                           threshold=config.gamma0).minimum(config.gamma0)
    sel = rows["lpv"]["selection"]
    assert sel["exact_sets"] == plain.sets
    assert sel["exact_conclusive"] is plain.conclusive is True
    assert rows["lpv"]["certified"] and rows["lti"]["certified"]
    # Every task's CPU time is recorded (positive and finite; a solver with
    # threads may exceed the wall time, so no upper bound).
    for name in ("hinf_lti_ub14", "hinf_lpv_ub14"):
        for kind in ("design", "simulation"):
            assert 0 < summary["cpu_time"][name][kind] < float("inf")
    assert 0 < summary["cpu_time"]["open_loop"]["simulation"]


def test_heartbeat_says_designing_while_a_design_runs(tmp_path,
                                                      monkeypatch):
    # Two designs (H-infinity and H2 on the 2-bar LTI wing), serial: the
    # first design's simulation runs before the second design, and the
    # old heartbeat then said "simulating" for the whole second design.
    # Reference: the task the executor actually starts, recorded here,
    # against what the CLI's heartbeat says at that moment.
    from drake_sparse.cli import main as cli
    from drake_sparse.workflows import study_tasks

    lines, started = [], []
    real = study_tasks.study_task

    def recording(task):
        started.append((task["kind"], task["name"], cli.next_step(lines[-1])))
        return real(task)

    monkeypatch.setattr(study_tasks, "study_task", recording)
    config = load_study_config(overrides=[
        "wing.num_bars=2", "models=[lti]", "norms=[hinf, h2]",
        "sqrt_gamma_ub=[14]", "reweighting.max_iterations=2",
        "certificate_samples=0", "duration=1", "replays=false"])
    run_study(config, output_dir=tmp_path / "out", progress=lines.append)
    kinds = [kind for kind, _, _ in started]
    # (The order that makes the old wording wrong: a simulation between
    # the two designs.)
    assert kinds == ["design", "simulation", "design", "simulation",
                     "simulation"]
    # The second design starts after the first one's simulation: the old
    # heartbeat said "simulating" here.
    second = [doing for kind, _, doing in started if kind == "design"][1]
    assert second == "designing 2 of 2 (1 of 3 simulations done)"
    designs_done = 0
    for kind, name, doing in started:
        if kind == "design":
            assert doing.startswith(f"designing {designs_done + 1} of 2 ("),\
                (name, doing)
            designs_done += 1
        elif designs_done < 2:
            assert doing.startswith("designing "), (name, doing)
        else:
            assert doing.startswith("simulating "), (name, doing)
    assert started[-1][2] == "simulating 3 of 3"
