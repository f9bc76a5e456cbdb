"""Passive tolerance with a Lyapunov matrix per failure scenario (issue 19,
Done-when; drake_sparse.lmi.passive): one controller, ``X_F`` per loop;
and the bank's l1 programs (item 4).

On the small plant of tests/failure_plant.py (H2, gamma_UB = inf, the
bounds of test_failure_lmis.py: gamma0 = 0.85, gamma0_failed = 1.3).
Every reference is independent of the LMIs: each loop's H2 norm under a
gain from the Lyapunov equation (``lyapunov_h2``), each actuator set's
optimum from the Riccati equation (``riccati_h2``). With the gain fixed,
Theorem 2 of an LTI loop is exact (X_F the controllability Gramian), so
the descent's certified scale must equal the Lyapunov norms of its gain.
"""

import itertools
import math
import re

import numpy as np
import pytest
from failure_plant import M, lyapunov_h2, riccati_h2

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    InvalidArgumentError,
)
from drake_sparse.common.spec import DesignSpec, FailureSpec
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.failures import build_scenario_problem
from drake_sparse.lmi.gamma0 import minimum_gamma0_design
from drake_sparse.lmi.passive import passive_descent, passive_failures
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.sparsity.reweighting import design_sparse_actuators
from drake_sparse.sparsity.subset_search import search_subsets
from drake_sparse.wing.lpv import OutputWeights, wing_lpv_model
from drake_sparse.wing.plant import WingParams
from drake_sparse.wing.scenario import WING_MAX_ANGLE

G0, GF = 0.85, 1.3
F = FailureSpec(k=1, gamma0_failed=GF, mode="passive")


def true_scale(K, S):
    """max(||healthy|| / gamma0, max_i ||failed i|| / gamma0_failed),
    Lyapunov equation."""
    return max([lyapunov_h2(K) / G0]
               + [lyapunov_h2(K, (i,)) / GF for i in S])


def test_scenario_lyapunov_is_exact_and_never_above_the_common_x():
    S = [0, 1, 2, 3]
    r = passive_descent(M, failures=F, norm="h2", gamma0=G0,
                        gamma_ub=math.inf, selected=S, pw=0,
                        solver="cvxopt", max_steps=1)
    K = r.gain[0]
    # The certified scale is the gain's brute-force one (the LMI margin
    # moves it by < 0.1 %), and no loop beats its own Riccati optimum.
    assert r.scale == pytest.approx(true_scale(K, S), rel=1e-3)
    floor = max([riccati_h2(S) / G0] + [
        riccati_h2([j for j in S if j != i]) / GF for i in S])
    assert floor <= true_scale(K, S) * (1 + 1e-6)
    # Never more conservative than the common X it starts from; here
    # strictly less (measured: common 1.47, per scenario 0.98): the
    # common X misses the spec and one controller with its own X_F per
    # loop meets it.
    assert r.scale < 0.75 * r.common_scale
    assert r.scale < 1.0 < r.common_scale


def test_tolerant_minimum_with_held_lyapunov_equals_a_brute_force():
    f = passive_failures(M, failures=F, norm="h2", gamma0=G0,
                         gamma_ub=math.inf, actuators=None, scheduled=False,
                         solver="cvxopt", max_steps=1)
    assert f.lyapunov is not None and f == F  # (not part of the spec)
    res = search_subsets(M, norm="h2", gamma_ub=math.inf, threshold=G0,
                         failures=f).minimum(G0)
    # Brute force: every set of >= 3 actuators solved (no pruning), each
    # design's loops checked by the Lyapunov equation. No pair is
    # tolerant for any controller: each singleton's Riccati optimum is
    # above gamma0_failed (independent of the LMIs).
    assert min(riccati_h2([i]) for i in range(4)) > GF
    ok = []
    for r in range(3, 5):
        for S in itertools.combinations(range(4), r):
            try:
                sol = minimum_gamma0_design(
                    M, norm="h2", gamma0=G0, gamma_ub=math.inf,
                    actuators=list(S), failures=f)
            except InfeasibleSpecificationError:
                continue
            assert true_scale(sol.gain(), S) < 1.0
            ok.append(list(S))
    smallest = min(len(S) for S in ok)
    assert res.conclusive and res.cardinality == smallest
    assert sorted(res.sets) == [S for S in ok if len(S) == smallest]


def test_passive_design_with_a_lyapunov_matrix_per_scenario(tmp_path):
    spec = DesignSpec(norm="h2", gamma0=G0, gamma_ub=math.inf, failures=1,
                      gamma0_failed=GF, failure_mode="passive",
                      num_samples=0, polish=False, exact=False)
    # (The reweighting; the polish's and the search's minimum-gamma0
    # solves with the held X_F are the brute-force test's.)
    design = design_sparse_actuators(M, spec)
    assert design.certificate.passed
    assert design.failure_certificate["passed"] is True
    # The certificate re-evaluated each scenario's LMIs at its own X_F.
    names = [c["name"] for c in design.failure_certificate["checks"]]
    assert any(": LMI " in n for n in names)
    assert [c.failed for c in design.scenario_lyapunov] == [
        (i,) for i in design.actuators]
    assert true_scale(design.gain(), design.actuators) < 1.0
    back = SparseDesign.load(design.save(tmp_path / "d.json"))
    for a, b in zip(back.scenario_lyapunov, design.scenario_lyapunov,
                    strict=True):
        np.testing.assert_array_equal(a.X, b.X)
        # W_F = K X_F: the one controller (rows of the failed zero).
        K = design.gain()
        K[list(a.failed)] = 0.0
        np.testing.assert_allclose(a.gain_coefficients()[0], K,
                                   rtol=1e-6, atol=1e-6 * np.abs(K).max())


def test_unreached_spec_says_what_was_reached():
    with pytest.raises(InfeasibleSpecificationError,
                       match=r"the best found meets gamma0 = 0\.8[6-7]\d* "
                             r"with gamma0_failed = 1\.3[2-3]") as e:
        # {0, 1, 2}: its descent stops at a scale of 1.019.
        passive_failures(M, failures=F, norm="h2", gamma0=G0,
                         gamma_ub=math.inf, actuators=[0, 1, 2],
                         scheduled=False, solver="cvxopt", max_steps=1)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("kw, match", [
    (dict(fixed="lyapunov", lyapunov={(): np.eye(4)}),
     r"lyapunov must hold an 4 x 4 matrix .* missing or misshapen for "
     r"\[\[0\], \[1\]\]"),
    (dict(fixed="gain", gain=np.zeros((2, 4))), "gain must be K"),
    (dict(fixed="both"), "fixed='both'"),
])
def test_bad_fixed_data_is_refused_in_one_line(kw, match):
    with pytest.raises(InvalidArgumentError, match=match) as e:
        build_scenario_problem(M, failures=F, norm="h2", gamma0=G0,
                               gamma_ub=math.inf, alpha=np.ones(2),
                               selected=[0, 1], pw=0, eps=1e-6, **kw)
    assert "\n" not in str(e.value)


def test_bank_l1_program_solves_where_one_refinement_step_stopped():
    # The 3-bar LPV wing's bank (docs/failures.md, item 4): with CVXOPT's
    # one step of KKT refinement this one attempt stopped on a numerical
    # error; the bank's default of three solves it. Reference: the same
    # program at gamma_UB = 1e6, where it solved with one step too
    # (gamma_i 4.39, 52.12, 21.80): the bound 196 is inactive, so the l1
    # optimum is the same.
    m = wing_lpv_model(WingParams(num_bars=3), max_angle=WING_MAX_ANGLE,
                       weights=OutputWeights())
    sol = solve_sparse_lmi(
        m, norm="hinf", gamma0=0.3, gamma_ub=196.0, scheduled=True,
        solver="cvxopt", retries=False,
        failures=FailureSpec(k=1, gamma0_failed=0.6, mode="reconfigure"))
    np.testing.assert_allclose(sol.gammas, [4.39, 52.12, 21.80], rtol=2e-3)



def test_lti_descent_goes_on_past_one_alternation_by_default():
    # An LTI model has no cheaper centre start, so by default its descent
    # alternates until it stalls (the LTI wing stopped at scale 1.41 after
    # one alternation while it goes on below 1): more solves than with
    # max_steps=1, and never a worse pair reached.
    def reached(**kw):
        with pytest.raises(InfeasibleSpecificationError) as e:
            passive_failures(M, failures=F, norm="h2", gamma0=G0,
                             gamma_ub=math.inf, actuators=[0, 1, 2],
                             scheduled=False, solver="cvxopt", **kw)
        m = re.search(r"meets gamma0 = ([\d.]+) .* (\d+) alternating solves",
                      str(e.value))
        assert m is not None
        return float(m.group(1)), int(m.group(2))

    g_one, n_one = reached(max_steps=1)
    g_def, n_def = reached()
    assert n_def > n_one
    assert g_def <= g_one * (1 + 1e-3)
