"""Tests of the vertex generation ("cuts", drake_sparse.lmi.cuts) and of
the batched vertex scans it and the certificate use
(drake_sparse.model.box_scan, drake_sparse.certify.box.vertex_lmi_scan).

References: the vertex formulation (every vertex imposed: the cuts form's
optimum must equal it, since the relaxation's optimum that holds at every
vertex is the full problem's), brute-force eigenvalues at every vertex
(numpy, one matrix at a time), and the certificate (vertex enumeration and
closed-loop norms).
"""

import tracemalloc

import numpy as np
import pytest

from drake_sparse.certify.box import vertex_lmi_scan
from drake_sparse.certify.certify import certify_design
from drake_sparse.common.errors import SolverFailureError
from drake_sparse.lmi import cuts
from drake_sparse.lmi.cuts import WorkingSet
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.lmi.solve import Reductions, solve_once
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model import box_scan
from drake_sparse.model.box_scan import (
    AffineFamily,
    QuadraticFamily,
    branch_and_bound,
    reduce_constant_rows,
    scan_quadratic,
    scan_vertices,
    vertex_bits,
)
from drake_sparse.solvers.registry import merged_options
from drake_sparse.wing.lpv import wing_lpv_model
from drake_sparse.wing.plant import WingParams

# Two minimum gamma0 of the same problem by two programs agree to the
# solvers' accuracy (CVXOPT's relative gap 1e-6 and the same margin); the
# issue asks for 1e-4.
RTOL = 1e-4


@pytest.fixture(scope="module")
def wing3():
    return wing_lpv_model(WingParams(num_bars=3))


def _brute(fam):
    """lambda_max of S(theta) at every vertex, one eigvalsh each."""
    lam = []
    for k in range(1 << fam.p):
        S = fam.at(vertex_bits([k], fam.p))[0]
        lam.append(np.linalg.eigvalsh(S)[-1])
    return np.array(lam)


def _planted(p=7, r=4, bad=0b1011001, seed=1):
    """S(theta) < 0 everywhere but at vertex ``bad`` (by construction:
    S_j = u_j c_j for a fixed unit u, so lambda_max depends on the bits
    through sum_j theta_j c_j, which only ``bad`` pushes past 0)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=r)
    u /= np.linalg.norm(u)
    P = np.outer(u, u)
    bits = vertex_bits([bad], p)[0]
    c = np.where(bits > 0, 1.0, -1.0)
    S0 = -np.eye(r) * (bits.sum() - 0.5) - (np.eye(r) - P) * 10
    return AffineFamily(S0, np.array([ci * P for ci in c]))


def test_scans_find_a_planted_violated_vertex():
    fam = _planted()
    lam = _brute(fam)
    assert np.flatnonzero(lam >= 0).tolist() == [0b1011001]
    for res in (scan_vertices(fam), branch_and_bound(fam)):
        assert res.proved and res.num_violated == 1
        assert res.worst[0][1] == 0b1011001
        assert res.worst[0][0] == pytest.approx(lam[0b1011001], rel=1e-12)
    # The branch and bound proves the other 127 vertices with fewer tests.
    assert branch_and_bound(fam).nodes < 2 * (1 << 7)


def test_schur_reduction_and_quadratic_scan_match_brute_force():
    rng = np.random.default_rng(0)
    p, m = 5, 6
    M0 = -5 * np.eye(m) + 0.3 * rng.normal(size=(m, m))
    M0 = M0 + M0.T
    D = np.zeros((p, m, m))
    for j in range(p):
        E = rng.normal(size=(3, 3))
        D[j, :3, :3] = 3 * (E + E.T)  # rows 3..5 constant
    fam = reduce_constant_rows(M0, D)
    assert fam.r == 3
    for k in range(1 << p):
        M = M0 + np.tensordot(vertex_bits([k], p)[0], D, axes=1)
        neg = np.linalg.eigvalsh(M)[-1] < 0
        assert neg == (np.linalg.eigvalsh(fam.at(vertex_bits([k], p))[0])[
            -1] < 0)
    Q = rng.normal(size=(2, p + 1, p + 1))
    Q = np.einsum("aij,akj->aik", Q, Q)
    c = np.array([10.0, 40.0])
    res = scan_quadratic(QuadraticFamily(Q, c))
    for a in range(2):
        vals = [np.r_[1, vertex_bits([k], p)[0]] @ Q[a]
                @ np.r_[1, vertex_bits([k], p)[0]] - c[a]
                for k in range(1 << p)]
        assert res[a].num_violated == int(np.sum(np.array(vals) >= 0))
        if res[a].worst:
            assert res[a].worst[0][0] == pytest.approx(max(vals))


def test_chunked_scan_memory_is_bounded(monkeypatch):
    # p = 16, 8 x 8 matrices: 2**16 of them are 34 MB at once; chunks of
    # 20,000 doubles (312 matrices) keep the scan near 1 MB.
    monkeypatch.setattr(box_scan, "CHUNK_DOUBLES", 20_000)
    rng = np.random.default_rng(2)
    S = 0.01 * rng.normal(size=(16, 8, 8))
    fam = AffineFamily(-np.eye(8), S + S.transpose(0, 2, 1))
    tracemalloc.start()
    res = scan_vertices(fam)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert res.proved and res.num_violated == 0 and res.nodes == 1 << 16
    assert peak < 4e6


def test_cuts_equals_the_vertex_form(wing3):
    kw = dict(norm="hinf", gamma_ub=196.0)
    g_v = minimum_gamma0(wing3, formulation="vertices", **kw)
    ws = WorkingSet(3)
    g_c = minimum_gamma0(wing3, formulation="cuts", working_set=ws, **kw)
    assert g_c == pytest.approx(g_v, rel=RTOL)
    sol_v = solve_sparse_lmi(wing3, gamma0=0.1, formulation="vertices", **kw)
    scans = ws.scans
    sol_c = solve_sparse_lmi(wing3, gamma0=0.1, formulation="cuts",
                             working_set=ws, **kw)
    assert sol_c.objective == pytest.approx(sol_v.objective, rel=RTOL)
    np.testing.assert_allclose(sol_c.gammas, sol_v.gammas, rtol=1e-3,
                               atol=1e-6)
    assert sol_c.formulation == "cuts" and "cuts:" in sol_c.status
    # H2 too (the vertex form's congruence of the output LMI, so the
    # same margin's effect: 2.8 % apart without it).
    kw2 = dict(norm="h2", gamma_ub=196.0)
    assert minimum_gamma0(wing3, formulation="cuts", **kw2) == pytest.approx(
        minimum_gamma0(wing3, formulation="vertices", **kw2), rel=RTOL)
    # The same working set went on (the oracle checked the l1 solve too).
    assert ws.scans > scans
    cert = certify_design(wing3, norm="hinf", gamma0=0.1, X=sol_c.X,
                          W=sol_c.W, gammas=sol_c.gammas,
                          actuators=sol_c.actuators, num_samples=8)
    assert cert.passed
    # The batched scan agrees: every vertex strictly inside.
    scan = vertex_lmi_scan(wing3, norm="hinf", gamma0=0.1, X=sol_c.X,
                           W=sol_c.W, gammas=sol_c.gammas, Z=None,
                           actuators=sol_c.actuators, lmi_rtol=1e-7)
    assert all(d["failing"] == 0 and d["proved"] for d in scan)


def test_a_working_set_missing_a_binding_vertex_is_refused(monkeypatch):
    wing2 = wing_lpv_model(WingParams(num_bars=2))
    # One round: the relaxation on the two extreme corners is solved and
    # the oracle finds vertices it violates; with no second round the
    # point must not come back as a design.
    monkeypatch.setattr(cuts, "MAX_ROUNDS", 1)
    ws = WorkingSet(2)
    with pytest.raises(SolverFailureError, match="cuts"):
        solve_sparse_lmi(wing2, norm="hinf", gamma0=0.0745, gamma_ub=196.0,
                         formulation="cuts", working_set=ws, retries=False)
    # The relaxation's own point fails both the certificate and the scan.
    b = cuts.CutsBuilder(
        wing2, working_set=WorkingSet(2), norm="hinf", gamma0=0.0745,
        gamma_ub=196.0, alpha=np.ones(2), selected=[0, 1], pw=2,
        minimise_gamma0=False, reductions=Reductions())
    att = solve_once(b(1.0, 1e-7), "cvxopt", merged_options("cvxopt", None))
    assert att.ok  # on its working set
    X, W, gammas, _ = att.unpack()
    cert = certify_design(wing2, norm="hinf", gamma0=0.0745, X=X, W=W,
                          gammas=gammas, actuators=[0, 1], num_samples=8)
    assert not cert.passed
    scan = vertex_lmi_scan(wing2, norm="hinf", gamma0=0.0745, X=X, W=W,
                           gammas=gammas, Z=None, actuators=[0, 1],
                           lmi_rtol=1e-7)
    assert sum(d["failing"] for d in scan) > 0


def test_reduced_blocks_and_gram_cuts_keep_the_optimum(wing3, monkeypatch):
    # The structured class (forced here at N = 3) with the SDP-side
    # reductions (the bounded-real LMI's constant rows Schur-reduced with
    # one P, the per-actuator blocks in the Gram form with linear cuts)
    # against the same class without them: the same program up to exact
    # reformulation, so the same optimum (reference: the plain blocks).
    monkeypatch.setattr(cuts, "FULL_W_MAX_VARIABLES", 0)
    monkeypatch.setattr(cuts, "GRAM_ALL_VERTICES", 0)
    kw = dict(norm="hinf", gamma_ub=196.0)
    out = {}
    for on in (False, True):
        monkeypatch.setattr(cuts, "REDUCE_ROWS", on)
        monkeypatch.setattr(cuts, "STRUCTURED_GRAM", on)
        ws = WorkingSet(3)
        sol = solve_sparse_lmi(wing3, gamma0=0.1, formulation="cuts",
                               working_set=ws, **kw)
        out[on] = sol.objective, ws.summary()["per_lmi"]
    assert out[True][0] == pytest.approx(out[False][0], rel=RTOL)
    # The reduced program imposes one P block and Gram LMIs, and the
    # per-actuator vertices are linear cuts (its working sets by actuator).
    assert any(k.startswith("act") for k in out[True][1])
