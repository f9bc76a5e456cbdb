"""Times the per-block kernels of the CVXOPT KKT solver, before and after.

On the N-bar LPV wing's multiplier program (H-infinity, gamma0 = 1,
sqrt(gamma_UB) = 14, all actuators; the issue's done-when specification)
at a real scaling ``W`` (CVXOPT's iterate after ``--iteration``
iterations), side by side in one process with one BLAS thread (as
``cvxopt_direct`` runs them), medians of ``--repeats``:

- ``schur``: every block's ``C^T T C``
(:meth:`drake_sparse.solvers.kkt.sparse_lmi_kkt.
  Block.schur`, ``T'`` by row gathers of ``S``) against the previous
  formula (``T`` by four ``n_p^2`` flat-index takes of ``S``);
- ``scaled``: every block's reduced rows of the QR endgame
  (:meth:`~drake_sparse.solvers.kkt.sparse_lmi_kkt.Block.scaled`: ``R^T (U_k
  R)`` by
  GEMMs, block reflectors in Householder form) against the previous
  (:func:`drake_sparse.solvers.kkt.compress.congruence_rows` times ``C``, then
  scipy's economic QR, which forms ``Q``).

- ``stacked QR``: the endgame's QR of all blocks' reduced rows (as
  ``SparseLmiKkt._factor_qr`` stacks them), LAPACK's ``dgeqrf`` on the
  dense stack against :class:`drake_sparse.solvers.kkt.stacked_qr.StackedQr`
  (the group blocks' own and shared columns first; the endgame's
  choice when it pays).

Both are checked to agree (relative 1e-12 of the largest entry; the
reduced ``Y`` through ``Y^T Y``) before timing. Usage::

    python3 benchmarks/bench_kkt_block.py --num-bars 16
"""

import argparse
import copy
import time

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

from drake_sparse.solvers.kkt import sparse_lmi_kkt as cvxopt_kkt
from drake_sparse.solvers.kkt.compress import congruence_rows
from drake_sparse.solvers.kkt.stacked_qr import StackedQr


def _captured(num_bars, iteration):
    """The KKT solver of the program and a copy of its W at
    ``iteration``."""
    from drake_sparse.common.errors import SolverFailureError
    from drake_sparse.lmi.synthesis import solve_sparse_lmi
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    model = wing_lpv_model(WingParams(num_bars=num_bars), max_angle=0.5)
    seen = []
    orig = cvxopt_kkt.SparseLmiKkt.__call__

    def spy(self, W):
        if self.factorisations + 1 == iteration:
            seen.append((self, copy.deepcopy(W)))
        return orig(self, W)

    cvxopt_kkt.SparseLmiKkt.__call__ = spy
    try:
        # Stopped at the iteration cap on purpose (SolverFailureError).
        solve_sparse_lmi(model, norm="hinf", gamma0=1.0, gamma_ub=196.0,
                         formulation="multiplier", retries=False,
                         solver_options={"maxiters": iteration})
    except SolverFailureError:
        pass
    finally:
        cvxopt_kkt.SparseLmiKkt.__call__ = orig
    return seen[0]


def _flat_schur(blk, R, idx):
    """The previous ``Block.schur``: T by flat-index takes, C^T (T C)."""
    Sf = (R @ R.T).ravel()
    iaa, ibb, iab, iba, gg = idx
    T = Sf.take(iaa) * Sf.take(ibb)
    T += Sf.take(iab) * Sf.take(iba)
    T *= gg
    T = T.reshape(blk.a.size, blk.a.size)
    C = blk.C
    if isinstance(C, np.ndarray):
        Q = C.T @ T @ C
    else:
        Q = np.asarray(blk.CT @ (blk.CT @ T).T)
    if blk.base is None:
        return Q
    n_v = blk.base.size
    return (Q.ravel().take(blk.bidx) * blk.outer).reshape(n_v, n_v)


def _old_scaled(blk, R):
    """The previous ``Block.scaled``: congruence_rows, scipy's QR."""
    K = congruence_rows(R, blk.a, blk.b, blk.g)
    Y = np.asarray(K @ blk.C) if isinstance(blk.C, np.ndarray) \
        else np.asarray((blk.CT @ K.T).T)
    if Y.shape[0] > Y.shape[1]:
        _, Y = sla.qr(Y, mode="economic", check_finite=False)
    return Y


def _median_time(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-bars", type=int, default=16)
    ap.add_argument("--iteration", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    kkt, W = _captured(args.num_bars, args.iteration)
    R = [np.array(r) for r in W["rti"]]
    blocks = kkt.blocks
    idx = []
    for b in blocks:
        a, bb, m = b.a, b.b, b.m
        idx.append([(x[:, None] * m + y[None, :]).ravel()
                    for x, y in ((a, a), (bb, bb), (a, bb), (bb, a))]
                   + [(2.0 * b.g[:, None] * b.g[None, :]).ravel()])
    with threadpool_limits(limits=1, user_api="blas"):
        for b, r, ix in zip(blocks, R, idx, strict=True):
            new, old = b.schur(r), _flat_schur(b, r, ix)
            assert np.abs(new - old).max() <= 1e-12 * np.abs(old).max()
            _, Yn = b.scaled(r)
            Yo = _old_scaled(b, r)
            if b.base is not None:
                Yo = Yo[:, b.base] * b.scale[None, :]
            Hn, Ho = Yn.T @ Yn, Yo.T @ Yo
            assert np.abs(Hn - Ho).max() <= 1e-10 * np.abs(Ho).max()
        rows = {
            "schur, flat-index T (before)": lambda: [
                _flat_schur(b, r, ix)
                for b, r, ix in zip(blocks, R, idx, strict=True)],
            "schur, row gathers (after)": lambda: [
                b.schur(r) for b, r in zip(blocks, R, strict=True)],
            "scaled, congruence_rows + QR (before)": lambda: [
                _old_scaled(b, r) for b, r in zip(blocks, R, strict=True)],
            "scaled, GEMM + reflectors (after)": lambda: [
                b.scaled(r) for b, r in zip(blocks, R, strict=True)],
        }
        # The endgame's stack, as SparseLmiKkt._factor_qr builds it.
        di = np.asarray(W["di"]).ravel()
        scaled = [b.scaled(r)[1] for b, r in zip(blocks, R, strict=True)]
        at = np.cumsum([kkt.ml] + [y.shape[0] for y in scaled])
        Y = np.zeros((at[-1], kkt.n))
        Y[:kkt.ml] = (kkt.G_l.multiply(di[:, None])).toarray()
        stack = [(0, kkt.ml, np.flatnonzero(np.any(Y[:kkt.ml], axis=0)))]
        for y, b, lo in zip(scaled, blocks, at[:-1], strict=True):
            Y[lo:lo + y.shape[0], b.vars] = -y
            stack.append((lo, lo + y.shape[0], b.vars))
        Rd = np.triu(sla.lapack.dgeqrf(Y, lwork=64 * kkt.n)[0][:kkt.n])
        Rs = StackedQr.factor(Y, stack).R
        sign = np.sign(np.diag(Rd)) * np.sign(np.diag(Rs))
        err = np.abs(sign[:, None] * Rs - Rd).max() / np.abs(Rd).max()
        rows["stacked QR, dgeqrf (before)"] = lambda: sla.lapack.dgeqrf(
            Y, lwork=64 * kkt.n)
        rows["stacked QR, StackedQr (after)"] = lambda: StackedQr.factor(
            Y, stack)
        times = {k: _median_time(f, args.repeats) for k, f in rows.items()}
    n_p = [b.a.size for b in blocks]
    print(f"{args.num_bars}-bar wing, multiplier program: n = {kkt.n}, "
          f"{len(blocks)} PSD blocks (sizes up to {max(kkt.sizes)}, "
          f"entries up to {max(n_p)}), W at iteration {args.iteration}; "
          f"medians of {args.repeats}, 1 BLAS thread")
    for k, t in times.items():
        print(f"  {k:40s} {t:8.3f} s")
    keys = list(times)
    print(f"  schur after / before:  {times[keys[1]] / times[keys[0]]:.2f}")
    print(f"  scaled after / before: {times[keys[3]] / times[keys[2]]:.2f}")
    print(f"  stacked QR ({Y.shape[0]} x {Y.shape[1]}) StackedQr / "
          f"dgeqrf: {times[keys[5]] / times[keys[4]]:.2f} (R agrees to "
          f"{err:.1e} relative, up to row signs)")
    idx_bytes = sum(sum(a.nbytes for a in ix) for ix in idx)
    print(f"  flat indices and 2 g g^T of the previous schur: "
          f"{idx_bytes / 1e9:.2f} GB")


if __name__ == "__main__":
    main()
