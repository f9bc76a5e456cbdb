"""drake_sparse.solvers.kkt.stacked_qr.StackedQr against numpy's dense QR."""

import numpy as np
import pytest

from drake_sparse.solvers.kkt.stacked_qr import StackedQr


def _stack(rng, n_shared, own, rows, wide_cols, l_rows=3):
    """Row blocks like the multiplier program's: an 'l' block and a wide
    block on many columns, and blocks on the shared columns plus ``own[b]``
    columns of their own; returns ``Y`` and the blocks."""
    n = n_shared + sum(own) + 2
    shared = np.arange(n_shared)
    blocks, parts, at, start = [], [], 0, n_shared
    specs = [np.sort(rng.choice(n, size=min(n, l_rows + 2), replace=False))]
    # The wide block also holds the two columns of no other block (Y of
    # full column rank, R unique up to row signs).
    specs.append(np.union1d(rng.choice(n, size=wide_cols, replace=False),
                            [n - 2, n - 1]))
    for k in own:
        specs.append(np.concatenate([shared, np.arange(start, start + k)]))
        start += k
    rws = [l_rows, specs[1].size] + list(rows)
    for cols, r in zip(specs, rws, strict=True):
        Yb = np.zeros((r, n))
        Yb[:, cols] = rng.normal(size=(r, cols.size))
        parts.append(Yb)
        blocks.append((at, at + r, cols))
        at += r
    return np.vstack(parts), blocks


@pytest.mark.parametrize("n_shared, own, rows, wide", [
    (6, [3, 2, 4, 0], [12, 9, 3, 8], 10),   # one block with more own
    (4, [2, 2], [2, 7], 5),                 # columns than rows; one none
    (0, [3, 3, 3], [5, 5, 5], 4),           # nothing shared
])
def test_stacked_qr_matches_dense(n_shared, own, rows, wide):
    # Reference: numpy's QR of the dense stack. R agrees up to row signs
    # (relative 1e-12), R^T R = Y^T Y, Q Q^T fixes Y's columns, Q^T Q = I
    # on R^n, and Q^T u agrees with numpy's thin Q^T u up to those signs.
    rng = np.random.default_rng(len(own) * 10 + n_shared)
    Y, blocks = _stack(rng, n_shared, own, rows, wide)
    n = Y.shape[1]
    f = StackedQr.factor(Y, blocks)
    Qd, Rd = np.linalg.qr(Y)
    sign = np.sign(np.diag(f.R)) * np.sign(np.diag(Rd))
    scale = np.abs(Rd).max()
    np.testing.assert_allclose(f.R, sign[:, None] * Rd, rtol=0,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(f.R.T @ f.R, Y.T @ Y, rtol=0,
                               atol=1e-12 * scale ** 2)
    for j in range(n):
        np.testing.assert_allclose(f.apply(f.t_apply(Y[:, j])), Y[:, j],
                                   rtol=0, atol=1e-12 * scale)
    v = rng.normal(size=n)
    np.testing.assert_allclose(f.t_apply(f.apply(v)), v, rtol=0,
                               atol=1e-12)
    u = rng.normal(size=Y.shape[0])
    np.testing.assert_allclose(f.t_apply(u), sign * (Qd.T @ u), rtol=0,
                               atol=1e-12 * np.linalg.norm(u))


def test_stacked_qr_refuses_blocks_that_miss_rows():
    with pytest.raises(ValueError, match="cover the rows"):
        StackedQr.factor(np.ones((3, 2)), [(0, 2, np.array([0, 1]))])


def test_qr_solve_with_stacked_q_matches_dense_numpy():
    # The QR endgame's f(x, y, z) with Q and R from StackedQr of the
    # stack SparseLmiKkt._factor_qr factors (its 'l' rows, then every
    # block's reduced rows on its variables), at iteration 6 of the
    # two-oscillator H-inf LMIs: the dense numpy solution (as
    # test_cvxopt_kkt_compress.test_qr_solve_matches_dense_numpy).
    import scipy.sparse as sp
    from cvxopt import matrix
    from kkt_programs import qr_endgame, symmetrised

    from drake_sparse.solvers.kkt.factor_solve import QrSolve

    kkt, W, f, bx, bz, ux_ref, wuz_ref = qr_endgame()
    # The endgame itself factors by StackedQr (SparseLmiKkt._factor_qr).
    assert isinstance(f, QrSolve) and isinstance(f.Q, StackedQr)
    di = np.asarray(W["di"]).ravel()
    R = [np.array(r) for r in W["rti"]]
    scaled = [b.scaled(r)[1] for b, r in zip(kkt.blocks, R, strict=True)]
    at = np.cumsum([kkt.ml] + [y.shape[0] for y in scaled])
    Y = np.zeros((at[-1], kkt.n))
    Y[:kkt.ml] = (sp.diags(di) @ kkt.G_l).toarray()
    stack = [(0, kkt.ml, np.flatnonzero(np.any(Y[:kkt.ml], axis=0)))]
    for y, b, lo in zip(scaled, kkt.blocks, at[:-1], strict=True):
        Y[lo:lo + y.shape[0], b.vars] = -y
        stack.append((lo, lo + y.shape[0], b.vars))
    st = StackedQr.factor(Y, stack)
    assert st.local  # some blocks take part in the grouped steps
    L = (np.ascontiguousarray(st.R.T), True)
    g = QrSolve(kkt, di, R, L, None, False, st, f.Qb)
    x, y, z = matrix(bx.copy()), matrix(0.0, (0, 1)), matrix(bz.copy())
    g(x, y, z)
    np.testing.assert_allclose(np.array(x).ravel(), ux_ref, rtol=1e-8,
                               atol=1e-10 * np.linalg.norm(ux_ref))
    got = symmetrised(np.array(z), kkt).ravel()
    np.testing.assert_allclose(got, wuz_ref, rtol=1e-7,
                               atol=1e-9 * np.linalg.norm(wuz_ref))
