"""drake_sparse.solvers.kkt.compress and the compressed Schur complement of
drake_sparse.solvers.kkt.sparse_lmi_kkt."""


import numpy as np
import pytest
import scipy.sparse as sp

from drake_sparse.solvers.kkt import sparse_lmi_kkt as cvxopt_kkt
from drake_sparse.solvers.kkt.blocks import Block
from drake_sparse.solvers.kkt.compress import parallel_columns
from drake_sparse.solvers.kkt.factor_solve import QrSolve


@pytest.mark.parametrize("dense_max", [0, 10 ** 6])
def test_parallel_columns_by_construction(monkeypatch, dense_max):
    # Reference: C built as Cb D with known bases and scales; a column off
    # a base by 1e-8 (relative) and one with another row pattern stay
    # bases of their own. Both the column loop and the dense comparison.
    from drake_sparse.solvers.kkt import compress as kkt_compress

    monkeypatch.setattr(kkt_compress, "_DENSE_MAX", dense_max)
    rng = np.random.default_rng(3)
    Cb = rng.normal(size=(12, 4))
    Cb[rng.random(Cb.shape) < 0.3] = 0.0
    Cb[0] = 1.0  # every column nonzero
    bases = [0, 1, 2, 3, 0, 2, 0, 1]
    scales = [1.0, 1.0, 1.0, 1.0, -2.5, 1e-3, 7.0, -1.0]
    C = Cb[:, bases] * np.array(scales)
    near = Cb[:, 1] * (1.0 + 1e-8 * rng.normal(size=12))
    other = Cb[:, 2].copy()
    other[np.flatnonzero(other == 0.0)[0]] = 1e-3
    C = np.column_stack([C, near, other])
    keep, base, scale = parallel_columns(sp.csr_matrix(C))
    assert keep.tolist() == [0, 1, 2, 3, 8, 9]
    assert base.tolist() == [0, 1, 2, 3, 0, 2, 0, 1, 4, 5]
    np.testing.assert_allclose(scale, scales + [1.0, 1.0], rtol=1e-14)
    np.testing.assert_allclose(C[:, keep][:, base] * scale, C,
                               rtol=1e-14, atol=0)


def test_parallel_columns_bad_input():
    with pytest.raises(ValueError, match="zero column"):
        parallel_columns(np.array([[1.0, 0.0], [2.0, 0.0]]))


def _wing_vertex_program(num_bars):
    from drake_sparse.lmi.formulations import build_lmi_problem
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    model = wing_lpv_model(WingParams(num_bars=num_bars), max_angle=0.5)
    p = build_lmi_problem(model, norm="hinf", gamma0=0.15, gamma_ub=196,
                          formulation="vertices")
    return p.to_program()[0]


def test_compressed_schur_matches_plain_on_wing_vertex_form():
    # The 3-bar wing's vertex program (8 vertex LMIs with the scheduled
    # W(rho)) at the scaling of interior-point iteration 12: every block's
    # H from its base columns against the plain C^T T C (relative 1e-12
    # of the block's largest entry).
    from drake_sparse.solvers.conic_program import read_program

    prog = _wing_vertex_program(3)
    from kkt_programs import captured_kkt

    kkt, W = captured_kkt(prog, 12)
    d = read_program(prog, "test")
    used = np.zeros(d.n, bool)
    for M in [d.A_eq, d.G_l] + [b.C for b in d.blocks]:
        used[sp.csr_matrix(M).indices] = True
    cols = np.flatnonzero(used)
    blocks = [b for b in d.blocks if b.C[:, cols].nnz or np.any(b.f0)]
    R = [np.array(r) for r in W["rti"]]
    assert len(R) == len(blocks) == len(kkt.blocks)
    kept = total = 0
    ratios = []
    for blk, r in zip(blocks, R, strict=True):
        plain = Block(blk, cols, compress=False)
        comp = Block(blk, cols, compress=True)
        np.testing.assert_array_equal(plain.vars, comp.vars)
        H0, H1 = plain.schur(r), comp.schur(r)
        np.testing.assert_allclose(H1, H0, rtol=1e-12,
                                   atol=1e-12 * np.abs(H0).max())
        kept += comp.C.shape[1]
        total += plain.C.shape[1]
        ratios.append(comp.C.shape[1] / plain.C.shape[1])
    # The scheduled W(rho): the vertex blocks' columns of W_j are
    # multiples of W_0's: fewer base columns than variables (477 of 693
    # when written; the other blocks have no parallel columns).
    assert kept < 0.8 * total and min(ratios) < 0.6


def test_qr_solve_matches_dense_numpy():
    # The QR endgame's f(x, y, z) (W^-T G = Q R_Y by blocks) against the
    # KKT system written densely (W^-T G by CVXOPT's own scale(), solved
    # by numpy; as test_cvxopt_direct.test_kkt_solve_matches_dense_numpy)
    # at iteration 6 of the two-oscillator H-inf LMIs.
    from cvxopt import matrix
    from kkt_programs import qr_endgame, symmetrised

    kkt, W, f, bx, bz, ux_ref, wuz_ref = qr_endgame()
    assert isinstance(f, QrSolve)
    # Some blocks are reduced by their own QR (more rows than columns).
    assert any(q is not None for q in f.Qb)
    x, y, z = matrix(bx.copy()), matrix(0.0, (0, 1)), matrix(bz.copy())
    f(x, y, z)
    np.testing.assert_allclose(np.array(x).ravel(), ux_ref, rtol=1e-8,
                               atol=1e-10 * np.linalg.norm(ux_ref))
    got = symmetrised(np.array(z), kkt).ravel()
    np.testing.assert_allclose(got, wuz_ref, rtol=1e-7,
                               atol=1e-9 * np.linalg.norm(wuz_ref))


def test_qr_solve_with_equalities():
    # H ux + A^T uy = r, A ux = by by the QR endgame against the dense
    # saddle-point system of the same H (numpy), on a random LMI program
    # with two equality constraints at iteration 3.
    from cvxopt import matrix
    from kkt_programs import captured_kkt, scaled
    from pydrake.solvers import MathematicalProgram

    rng = np.random.default_rng(5)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(5)
    F = [np.eye(4) * 3.0]
    for _ in range(5):
        M = rng.normal(size=(4, 4))
        F.append(M + M.T)
    prog.AddLinearMatrixInequalityConstraint(F, x)
    prog.AddLinearEqualityConstraint(rng.normal(size=(2, 5)),
                                     rng.normal(size=2) * 0.1, x)
    prog.AddLinearCost(rng.normal(size=5), 0.0, x)
    prog.AddBoundingBoxConstraint(-5.0, 5.0, x)
    kkt, W = captured_kkt(prog, 3)
    G = sp.vstack([kkt.G_l, kkt.G_S]).tocsr()
    A = kkt.A.toarray()
    n, p = G.shape[1], A.shape[0]
    B = scaled(G.toarray(), W, kkt)
    bx, by = rng.normal(size=n), rng.normal(size=p)
    bz = np.zeros(G.shape[0])
    bz[:kkt.ml] = rng.normal(size=kkt.ml)
    Zs = rng.normal(size=(4, 4))
    bz[kkt.ml:] = (Zs + Zs.T).ravel()
    bzs = scaled(bz.reshape(-1, 1), W, kkt).ravel()
    M = np.block([[B.T @ B, A.T], [A, np.zeros((p, p))]])
    sol = np.linalg.solve(M, np.concatenate([bx + B.T @ bzs, by]))
    kkt.switched = True
    f = kkt(W)
    assert isinstance(f, QrSolve)
    xx, yy, zz = matrix(bx.copy()), matrix(by.copy()), matrix(bz.copy())
    f(xx, yy, zz)
    np.testing.assert_allclose(np.array(xx).ravel(), sol[:n], rtol=1e-8,
                               atol=1e-10 * np.linalg.norm(sol))
    np.testing.assert_allclose(np.array(yy).ravel(), sol[n:], rtol=1e-8,
                               atol=1e-10 * np.linalg.norm(sol))


def test_wing_vertex_design_certified_as_clarabel():
    # End to end on the 3-bar wing's vertex form (whose solves reach the
    # QR endgame): the reweighted design by CVXOPT with the compressed
    # Schur complement passes drake_sparse's independent certificate, with
    # Clarabel's actuators and Gamma (reference: Clarabel, relative 1e-3,
    # both solvers stopping at about 1e-6 relative gap).
    from drake_sparse.sparsity.reweighting import design_sparse_actuators
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    model = wing_lpv_model(WingParams(num_bars=3), max_angle=0.5)
    # (The reweighting alone: what the two solvers give is the question.)
    kw = dict(norm="hinf", gamma0=0.15, gamma_ub=196,
              formulation="vertices", progress=None, polish=False,
              exact=False)
    d_cvx = design_sparse_actuators(model, solver="cvxopt", **kw)
    d_cla = design_sparse_actuators(model, solver="clarabel", **kw)
    assert d_cvx.certificate.passed
    assert list(d_cvx.actuators) == list(d_cla.actuators)
    np.testing.assert_allclose(d_cvx.gammas, d_cla.gammas, rtol=1e-3)


def test_own_qr_only_when_affordable():
    # The QR endgame's dense array: 'l' rows plus min(m (m + 1) / 2, base
    # columns) rows per block, times n (counted here from the blocks), on
    # the 3-bar wing's vertex program: allowed at exactly that many
    # entries, not at one fewer.
    from drake_sparse.solvers.conic_program import read_program

    d = read_program(_wing_vertex_program(3), "test")
    cols = np.arange(d.n)
    used = [b for b in d.blocks if b.C.nnz]
    full = cvxopt_kkt.SparseLmiKkt(d.G_l, used, d.A_eq, cols)
    assert full.own_qr
    n_rows = full.ml + sum(min(b.m * (b.m + 1) // 2, b.C.shape[1])
                           for b in full.blocks)
    # The compression shrinks it: fewer rows than the packed blocks'.
    assert n_rows < full.ml + sum(b.m * (b.m + 1) // 2 for b in used)
    assert cvxopt_kkt.SparseLmiKkt(
        d.G_l, used, d.A_eq, cols,
        qr_max_entries=n_rows * d.n).own_qr
    assert not cvxopt_kkt.SparseLmiKkt(
        d.G_l, used, d.A_eq, cols,
        qr_max_entries=n_rows * d.n - 1).own_qr


def test_cvxopt_qr_made_only_at_the_switch(monkeypatch):
    # Without the own QR, CVXOPT's kkt_qr takes over at the switch; the
    # adapter hands over a factory, called once there (kkt_qr allocates
    # its dense array when made; the adapter sets it at each run's
    # reset). Reference: the default solve (own QR), objective within
    # 1e-6 relative.
    from drake_sparse.lmi.formulations import build_lmi_problem
    from drake_sparse.solvers.cvxopt_solver import solve_with_cvxopt
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    model = wing_lpv_model(WingParams(num_bars=3), max_angle=0.5)
    prog = build_lmi_problem(model, norm="hinf", gamma0=0.15,
                             gamma_ub=196.0,
                             formulation="vertices").to_program()[0]
    ref = solve_with_cvxopt(prog)
    made, seen = [], []
    orig = cvxopt_kkt.SparseLmiKkt.reset

    def reset(self, **kwargs):
        factory = kwargs.get("accurate")
        if factory is None:  # (the constructor's own reset)
            return orig(self, **kwargs)

        def counted():
            made.append(True)
            return factory()

        kwargs.update(own_qr=False, accurate=counted)
        orig(self, **kwargs)
        seen.append(self)

    monkeypatch.setattr(cvxopt_kkt.SparseLmiKkt, "reset", reset)
    r = solve_with_cvxopt(prog)
    assert seen[0].switched and made == [True]
    assert r.status == ref.status == "Solved"
    assert r.objective == pytest.approx(ref.objective, rel=1e-6)
