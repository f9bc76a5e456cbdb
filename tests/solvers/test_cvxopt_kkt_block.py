"""drake_sparse.solvers.kkt.blocks.Block: the Schur complement block by row
gathers of S (no n_p^2 index arrays), and the skip of the parallel-column
search when no two columns share a row pattern."""

import numpy as np
import pytest
import scipy.sparse as sp

from drake_sparse.solvers.conic_program import PsdBlock
from drake_sparse.solvers.kkt import blocks as kkt_block
from drake_sparse.solvers.kkt import compress as kkt_compress
from drake_sparse.solvers.kkt.blocks import Block


def _random_block(rng, m, n, density, missing=0.3, parallel=False):
    """A PSD block of size m on n variables: a random sparse C over the
    upper-triangle entries, about ``missing`` of the entries in no F_k,
    optionally with columns that are multiples of others."""
    i, j = np.triu_indices(m)
    order = np.lexsort((i, j))  # column by column, as PsdBlock stores
    i, j = i[order], j[order]
    C = sp.random(i.size, n, density=density, random_state=rng,
                  data_rvs=rng.standard_normal).toarray()
    C[rng.random(i.size) < missing] = 0.0
    for k in range(n):  # every column nonzero
        if not np.any(C[:, k]):
            C[rng.integers(i.size), k] = 1.0
    if parallel:
        C[:, n // 2:] = C[:, :n - n // 2] * rng.uniform(
            -2, 2, size=n - n // 2)
    return PsdBlock(m=m, i=i, j=j, f0=np.zeros(i.size),
                    C=sp.csr_matrix(C))


def _dense_reference(blk, cols, R):
    """H_kl = tr(F_k S F_l S), S = R R^T, with the F_k written out as
    dense symmetric matrices (numpy only)."""
    S = R @ R.T
    C = blk.C[:, cols].toarray()
    F = np.zeros((C.shape[1], blk.m, blk.m))
    F[:, blk.i, blk.j] = C.T
    F[:, blk.j, blk.i] = C.T
    SF = np.einsum("ab,kbc->kac", S, F)
    return np.einsum("kab,lba->kl", SF, SF)


def _flat_index_schur(blk, R):
    """The formula as it was before the row gathers: T from four n_p^2
    flat-index takes of S and 2 g_p g_q, then C^T T C densely."""
    a, b, m = blk.a, blk.b, blk.m
    Sf = (R @ R.T).ravel()
    idx = [(x[:, None] * m + y[None, :]).ravel()
           for x, y in ((a, a), (b, b), (a, b), (b, a))]
    T = Sf.take(idx[0]) * Sf.take(idx[1]) + Sf.take(idx[2]) * Sf.take(
        idx[3])
    T *= (2.0 * blk.g[:, None] * blk.g[None, :]).ravel()
    T = T.reshape(a.size, a.size)
    C = blk.C if isinstance(blk.C, np.ndarray) else blk.C.toarray()
    Q = C.T @ T @ C
    if blk.base is not None:
        Q = Q[np.ix_(blk.base, blk.base)] * np.outer(blk.scale, blk.scale)
    return Q


@pytest.mark.parametrize("m, n, density, parallel, rows, dense", [
    (7, 12, 0.15, False, 256, False),   # sparse C, one chunk
    (9, 30, 0.04, False, 5, False),     # sparse C, chunks of 5 rows
    (6, 10, 0.6, False, 4, True),       # dense C
    (8, 16, 0.2, True, 3, False),       # parallel columns, compressed
    (8, 16, 0.2, True, 7, True),        # compressed, dense
])
def test_schur_matches_dense_and_flat_index(monkeypatch, m, n, density,
                                            parallel, rows, dense):
    # Reference: tr(F_k S F_l S) with dense F_k (numpy einsum) and the
    # previous flat-index formula; relative 1e-12 of the largest entry.
    monkeypatch.setattr(kkt_block, "_T_ROWS", rows)
    monkeypatch.setattr(kkt_block, "_DENSE", 0.0 if dense else 1.1)
    rng = np.random.default_rng(m * 100 + n)
    blk = _random_block(rng, m, n, density, parallel=parallel)
    cols = np.arange(n)
    R = rng.standard_normal((m, m)) + 3 * np.eye(m)
    b = Block(blk, cols)
    assert isinstance(b.C, np.ndarray) == dense
    if parallel:
        assert b.base is not None and b.C.shape[1] < b.vars.size
    H = b.schur(R)
    ref = _dense_reference(blk, cols[b.vars], R)
    tol = 1e-12 * np.abs(ref).max()
    np.testing.assert_allclose(H, ref, rtol=0, atol=tol)
    np.testing.assert_allclose(H, _flat_index_schur(b, R), rtol=0,
                               atol=tol)
    # The kept T' is reused: a second scaling gives its own H.
    R2 = rng.standard_normal((m, m)) + 2 * np.eye(m)
    np.testing.assert_allclose(
        b.schur(R2), _dense_reference(blk, cols[b.vars], R2), rtol=0,
        atol=1e-12 * np.abs(_dense_reference(blk, cols[b.vars], R2)).max())


def test_parallel_search_skipped_only_without_shared_patterns(monkeypatch):
    # Distinct row patterns in every column: parallel_columns is not
    # called (it would keep every column); a repeated pattern: called.
    calls = []
    real = kkt_compress.parallel_columns

    def spy(C):
        calls.append(C.shape)
        return real(C)

    monkeypatch.setattr(kkt_block, "parallel_columns", spy)
    C = sp.csr_matrix(np.array([[1.0, 0.0, 2.0],
                                [0.0, 1.0, 3.0],
                                [1.0, 1.0, 0.0]]))
    blk = PsdBlock(m=2, i=np.array([0, 0, 1]), j=np.array([0, 1, 1]),
                   f0=np.zeros(3), C=C)
    b = Block(blk, np.arange(3))
    assert calls == [] and b.base is None
    C2 = C.toarray()
    C2[:, 2] = -4.0 * C2[:, 0]  # the pattern of column 0, parallel
    blk2 = PsdBlock(m=2, i=blk.i, j=blk.j, f0=blk.f0,
                    C=sp.csr_matrix(C2))
    b2 = Block(blk2, np.arange(3))
    assert calls == [(3, 3)]
    assert b2.base.tolist() == [0, 1, 0]
    np.testing.assert_allclose(b2.scale, [1.0, 1.0, -4.0], rtol=1e-15)


@pytest.mark.parametrize("m, n, density, parallel, dense, entries", [
    (7, 12, 0.15, False, False, 2_000_000),  # one chunk of variables
    (9, 30, 0.04, False, False, 200),        # chunks of 2 variables
    (6, 10, 0.6, False, True, 100),          # dense C
    (8, 16, 0.2, True, False, 64),           # compressed, 1 a chunk
])
def test_scaled_rows_match_congruence_rows(monkeypatch, m, n, density,
                                           parallel, dense, entries):
    # Reference: kkt_compress.congruence_rows (pack_sym(R^T F R) of the
    # entries, doctested against R^T F R) times the base columns of C,
    # relative 1e-12 of the largest entry; and the block's reduced rows:
    # Y^T Y is its Schur complement block (C^T T C), Q Y the full rows.
    monkeypatch.setattr(kkt_block, "_GEMM_ENTRIES", entries)
    monkeypatch.setattr(kkt_block, "_DENSE", 0.0 if dense else 1.1)
    rng = np.random.default_rng(7 * m + n)
    blk = _random_block(rng, m, n, density, parallel=parallel)
    b = Block(blk, np.arange(n))
    R = rng.standard_normal((m, m)) + 3 * np.eye(m)
    C = b.C if dense else b.C.toarray()
    ref = kkt_compress.congruence_rows(R, b.a, b.b, b.g) @ C
    Y = b.scaled_rows(R)
    assert Y.shape == ref.shape and Y.flags.f_contiguous
    np.testing.assert_allclose(Y, ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())
    Q, Yr = b.scaled(R)
    H = b.schur(R)
    np.testing.assert_allclose(Yr.T @ Yr, H, rtol=0,
                               atol=1e-11 * np.abs(H).max())
    if Q is not None:
        full = np.column_stack([Q.apply(Yr[:, k]) for k in range(
            Yr.shape[1])])
        Yfull = ref if b.base is None else ref[:, b.base] * b.scale
        np.testing.assert_allclose(full, Yfull, rtol=0,
                                   atol=1e-12 * np.abs(ref).max())
        u = rng.standard_normal(Y.shape[0])
        qtu = Q.t_apply(u)
        qd = np.linalg.qr(Y)[0]  # numpy's thin Q: the same up to signs
        np.testing.assert_allclose(np.abs(qtu), np.abs(qd.T @ u),
                                   rtol=1e-10, atol=1e-12)


def test_block_without_variables():
    # A constant LMI block (F_0 = I, no variable): before, _Block failed
    # in the parallel-column search (ValueError on an empty array). Its
    # part of H is empty, its QR-endgame rows too (Q^T u empty, Q v = 0).
    from pydrake.solvers import MathematicalProgram

    from drake_sparse.solvers.cvxopt_solver import solve_with_cvxopt

    i, j = np.triu_indices(3)
    blk = PsdBlock(m=3, i=i, j=j, f0=np.ones(i.size),
                   C=sp.csr_matrix((i.size, 4)))
    b = Block(blk, np.arange(4))
    assert b.vars.size == 0 and b.schur(np.eye(3)).shape == (0, 0)
    q, y = b.scaled(2.0 * np.eye(3))
    assert y.shape == (0, 0) and q.ncols == 0
    assert q.t_apply(np.ones(6)).shape == (0,)
    np.testing.assert_array_equal(q.apply(np.zeros(0)), np.zeros(6))
    # The doctest program of solve_with_cvxopt (least t = 1) plus the
    # constant block: the same optimum.
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddLinearCost(np.array([1.0, 0.0]), 0.0, x)
    prog.AddLinearMatrixInequalityConstraint(
        [np.zeros((2, 2)), np.eye(2), np.array([[0.0, 1], [1, 0]])], x)
    prog.AddBoundingBoxConstraint(1.0, 1.0, x[1])
    prog.AddLinearMatrixInequalityConstraint(
        [np.eye(3), np.zeros((3, 3)), np.zeros((3, 3))], x)
    r = solve_with_cvxopt(prog)
    assert r.status == "Solved"
    assert r.objective == pytest.approx(1.0, abs=1e-6)
