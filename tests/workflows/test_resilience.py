"""Tolerant designs in the sweep and the study (issue 19, items 6 and 7).

References, independent of the LMIs:

- the small plant of tests/failure_plant.py (two masses, 4 actuators):
  with ``sqrt(gamma_UB) = 100`` (the gamma_i bounds do not bind) a set S
  tolerates one failure in the reconfigure mode at H2 bounds (g0, gf)
  iff the optimal H2 state feedback (LQR, Riccati) of S is below g0 and
  that of S without each one of its actuators below gf (each scenario has
  its own controller). At g0 = 0.85, gf = 1.3 the Riccati values give
  exactly the 3-sets {0, 1, 2} and {0, 2, 3} as the minimum (computed in
  the test);
- the study's 3-bar wing: the closed loops of the written design files,
  eigenvalues and sigma_max(G(j omega)) on a frequency grid (a lower
  bound of the H-infinity norm) computed here with numpy.
"""

import base64
import itertools
import json
import math
import re

import msgpack
import numpy as np
import pytest
from failure_plant import M, riccati_h2

from drake_sparse.cli.main import main
from drake_sparse.common.spec import DesignSpec
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.workflows.study import run_study
from drake_sparse.workflows.study_config import load_study_config
from drake_sparse.workflows.study_tasks import smallest_gamma0_failed
from drake_sparse.workflows.sweep import run_sweep
from drake_sparse.workflows.sweep_config import SweepConfig

G0, GF = 0.85, 1.3


def _tolerant_minimum(g0, gf):
    """The smallest sets tolerating one failure (reconfigure), by Riccati
    over every subset of the 4 actuators."""
    for n in range(2, 5):
        found = [list(s) for s in itertools.combinations(range(4), n)
                 if riccati_h2(s) < g0 and max(
                     riccati_h2([j for j in s if j != i]) for i in s) < gf]
        if found:
            return found
    return []


def test_sweep_of_tolerant_designs_finds_the_brute_force_minimum(tmp_path):
    expected = _tolerant_minimum(G0, GF)
    assert expected == [[0, 1, 2], [0, 2, 3]]
    out = tmp_path / "sweep"
    config = SweepConfig(norms=["h2"], gamma0=[G0], sqrt_gamma_ub=[100.0],
                         failures=1, gamma0_failed=GF,
                         failure_mode="reconfigure", certificate_samples=0)
    (row,) = run_sweep(config, output_dir=out, plant=M,
                       progress=lambda line: None)["points"]
    assert row["status"] == "done"
    assert row["exact_cardinality"] == 3
    assert sorted(row["exact_sets"]) == expected
    assert row["actuators"] in expected
    design = SparseDesign.load(out / row["design_file"])
    assert design.failures.mode == "reconfigure"
    assert design.failure_certificate["passed"] is True
    state = json.loads((out / "sweep.json").read_text())
    assert state["settings"]["failures"] == 1
    assert state["settings"]["gamma0_failed"] == GF
    assert (out / "sweep_min_actuators.png").stat().st_size > 0


def test_nominal_sweep_fingerprint_has_no_failure_fields():
    # Sweeps written before failures were configurable resume.
    from drake_sparse.workflows.sweep_config import settings_fingerprint

    assert "failures" not in settings_fingerprint(SweepConfig())


@pytest.mark.parametrize("flags, match", [
    (["--failures", "5", "--gamma0-failed", "0.6"],
     "--failures = 5 must be at most 4"),
    (["--failures", "1", "--gamma0-failed", "0.1"],
     "--gamma0-failed = 0.1 must be >= every gamma0 of the grid"),
    (["--failures", "1", "--gamma0-failed", "-0.3"],
     "--gamma0-failed must be a finite number > 0"),
    (["--failures", "-1"], "--failures must be an integer >= 0"),
    (["--failures", "1"], "--failures = 1 needs --gamma0-failed"),
])
def test_sweep_refuses_bad_failure_flags_in_one_line(tmp_path, capsys,
                                                     flags, match):
    code = main(["sweep", "--gamma0", "0.15,0.3", "-o",
                 str(tmp_path / "out"), *flags])
    err = capsys.readouterr().err
    assert code == 2 and match in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_what_would_be_feasible_is_the_worst_scenario_alone():
    # Reconfigure, all 4 actuators: each scenario its own controller, so
    # the smallest gamma0_failed is the largest Riccati minimum without
    # one actuator (0.9726, without actuator 2) plus the 1e-3 margin of
    # the feasibility rule; the LMI minimum is within 1 % of Riccati's.
    ref = max(riccati_h2([j for j in range(4) if j != i]) for i in range(4))
    assert ref == pytest.approx(0.9726, abs=1e-4)
    spec = DesignSpec(norm="h2", gamma0=0.8, gamma_ub=1e4, failures=1,
                      gamma0_failed=0.9, failure_mode="reconfigure")
    hint = smallest_gamma0_failed(M, spec)
    assert hint["solves"] == 4
    assert hint["gamma0_failed"] == pytest.approx(ref, rel=1e-2)
    assert hint["gamma0_failed"] >= ref * (1 - 1e-6)


def _hinf_lower_bound(Acl, Bw, Ccl, Dw):
    n = Acl.shape[0]
    return max(
        np.linalg.norm(Ccl @ np.linalg.solve(1j * w * np.eye(n) - Acl, Bw)
                       + Dw, 2)
        for w in np.concatenate([[0.0], np.logspace(-2, 2, 300)]))


def _visible_keys(html, suffix):
    for c in re.findall(
            r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        raw = base64.b64decode(c)
        if b"set_animation" not in raw:
            continue
        anim = msgpack.unpackb(raw, raw=False, strict_map_key=False)
        for a in anim["animations"]:
            if a["path"].endswith(suffix):
                for track in a["clip"]["tracks"]:
                    if track["name"] == ".visible":
                        return [(k["time"], k["value"])
                                for k in track["keys"]]
    raise AssertionError(f"no visibility track for {suffix}")


def test_study_prices_resilience_and_injects_a_failure(tmp_path):
    out = tmp_path / "study"
    t_fail = 1.5
    config = load_study_config(overrides=[
        "norms=[hinf]", "models=[lti]", "sqrt_gamma_ub=[14]",
        "wing.num_bars=3", "certificate_samples=0", "duration=3",
        f"resilience.failure_time={t_fail}",
        "resilience.modes=[reconfigure]"])
    summary = run_study(config, output_dir=out, progress=lambda line: None)
    res = summary["resilience"]
    (price,) = res["price"]
    nominal, bank = price["nominal"], price["reconfigure"]
    assert price["gamma0_failed"] == pytest.approx(0.3)
    assert bank["status"] == "done" and bank["certified"]
    # Tolerance costs: at least as many actuators, more capacity.
    assert bank["num_active"] >= nominal["num_active"]
    assert bank["sum_sqrt_gamma"] > nominal["sum_sqrt_gamma"]
    # Independently of the analysis: every single failure of the bank's
    # design file is stable and (frequency grid) within gamma0_failed;
    # the nominal design's worst failure is unstable (eigenvalues).
    design = SparseDesign.load(out / "design_hinf_lti_ub14_reconfigure.json")
    assert design.actuators == bank["active"]
    m = design.model.evaluate(())
    for i in design.actuators:
        K = design.scenario_gain((i,), ())
        Bu, Du = m.Bu.copy(), m.Du.copy()
        Bu[:, i], Du[:, i] = 0.0, 0.0
        Acl, Ccl = m.A + Bu @ K, m.Cz + Du @ K
        assert np.max(np.linalg.eigvals(Acl).real) < 0.0
        assert _hinf_lower_bound(Acl, m.Bw, Ccl, m.Dw) <= 0.3 * (1 + 1e-6)
    nom = SparseDesign.load(out / "design_hinf_lti_ub14.json")
    (j,) = nominal["worst_failure"]
    Bu = m.Bu.copy()
    Bu[:, j] = 0.0
    unstable = np.max(np.linalg.eigvals(m.A + Bu @ nom.gain(())).real) >= 0
    assert unstable == (not nominal["worst_failure_stable"])
    # The failure-injected runs: the worst actuator of the minimal design
    # fails at t_fail; its force is exactly zero after it in both runs.
    f = res["failure_run"]
    assert f["run"] == "hinf_lti_ub14" and f["actuator"] == j
    assert set(f["runs"]) == {"nominal", "reconfigure"}
    for label, r in f["runs"].items():
        fm = r["metrics"]["failures"]
        assert fm["events"] == [{"actuator": j, "time": t_fail}]
        assert fm["failed_peak_u_after"] == 0.0, label
    # The bank switched to the scenario of actuator j (scenario index:
    # 0 healthy, then the single failures in order of the active set).
    assert f["runs"]["reconfigure"]["metrics"]["failures"][
        "final_scenario"] == 1 + design.actuators.index(j)
    # The replay: the red marker appears at the failure's frame (32 per
    # second), the healthy marker's force rod vanishes there.
    html = (out / "replay_hinf_lti_ub14_failure_reconfigure.html").read_text()
    frame = round(t_fail * 32)
    assert _visible_keys(html, f"actuator_failed_{j}") == [
        (0, False), (frame, True)]
    md = (out / "summary.md").read_text()
    assert "## The price of resilience" in md
    assert "## A failure injected" in md
    for name in ("price_of_resilience.png", "failure_runs.png"):
        assert (out / name).stat().st_size > 0
    assert math.isfinite(bank["worst_failure_norm"])


def test_a_passive_refusal_says_which_bounds_were_reached():
    # The passive synthesis (drake_sparse.lmi.passive) scales both bounds
    # by one factor; its refusal names the point reached, which the
    # price-of-resilience row reports as what would be feasible.
    from drake_sparse.common.errors import InfeasibleSpecificationError
    from drake_sparse.sparsity.reweighting import design_sparse_actuators

    spec = DesignSpec(norm="h2", gamma0=0.8, gamma_ub=1e4, failures=1,
                      gamma0_failed=0.9, failure_mode="passive",
                      num_samples=0, polish=False, exact=False)
    with pytest.raises(InfeasibleSpecificationError) as e:
        design_sparse_actuators(M, spec)
    hint = smallest_gamma0_failed(M, spec, reason=str(e.value))
    assert hint["solves"] == 0
    # One scale s > 1 for both bounds (rounded to 4 digits in the message).
    s = hint["gamma0"] / 0.8
    assert s > 1
    assert hint["gamma0_failed"] == pytest.approx(s * 0.9, rel=1e-3)
