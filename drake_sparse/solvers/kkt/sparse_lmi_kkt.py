"""A KKT solver for CVXOPT's ``conelp`` that exploits sparse LMI data.

Each interior-point iteration of ``cvxopt.solvers.conelp`` solves KKT
systems (CVXOPT's ``misc.kkt_chol``)

    [ 0   A^T   G^T  ] [ux]   [bx]
    [ A   0     0    ] [uy] = [by]
    [ G   0   -W^T W ] [uz]   [bz]

with the Nesterov-Todd scaling ``W``, returning ``ux``, ``uy`` and
``W uz``. Eliminating ``uz`` leaves the Schur complement
``H = G^T W^{-1} W^{-T} G``. CVXOPT's own solvers form it by scaling every
column of ``G`` as a dense matrix: ``n m^3`` flops per PSD block of size
``m`` (3e10 per iteration on the 16-bar wing's multiplier program). Here a
block's scaling is ``W^{-T} Z = R^T Z R``, ``R = W['rti']``, so with
``S = R R^T``

    H_kl = tr(F_k S F_l S) = sum_{p, q} C[p, k] T[p, q] C[q, l],

``C`` the block's sparse coefficients by upper-triangle entry ``p = (a, b)``
(:class:`drake_sparse.solvers.conic_program.PsdBlock`) and
``T[p, q] = 2 g_p g_q (S_ac S_bd + S_ad S_bc)`` for ``q = (c, d)``
(``g = 1/2`` on the diagonal, else 1), over the entries that occur only:
``C^T (T C)`` costs ``nnz(C) * (n_p + n_v)`` flops (1e8 on that program).
Columns of ``C`` parallel to an earlier one are kept once
(:func:`drake_sparse.solvers.kkt.compress.parallel_columns`; the vertex form's
scheduled ``W(rho)``: 105 base columns of 155-355 in the 5-bar wing's
vertex blocks).
The nonnegative part adds ``G_l^T diag(d)^-2 G_l``. ``H`` is factored by a
dense Cholesky; equality constraints by CVXOPT's ``kkt_chol2`` approach
(``K = A H^-1 A^T``, or ``H + A^T A`` when ``H`` is singular). A singular
``H`` is retried with a small ridge; if that fails too,
:class:`ArithmeticError` (CVXOPT then stops with status ``unknown``).

The normal equations square the condition of ``W^{-T} G``: near the
optimum the direction loses accuracy and CVXOPT's dual residual, after
stalling near 1e-6, grows by orders of magnitude in one step (CVXOPT's own
normal-equation solver ``kktsolver="chol"`` does the same on these
programs; its QR solver does not, at 25x the cost per iteration). The
pivots' loss ``max_i H_ii / L_ii^2`` measures it: the bad step came at
1.1e9 on the 8-bar wing's multiplier program (the last good one at 4e7)
and at 7e10 on the 5-bar wing's vertex program (good at 9e9). Beyond
``switch_pivot_loss`` (1e8) the remaining iterations use CVXOPT's QR
solver when the caller passes it (``accurate``; the adapter does when its
dense ``sum m^2 x n`` array is affordable); otherwise beyond
``max_pivot_loss`` (1e9) the factorisation stops CVXOPT with its last
iterate, which :mod:`drake_sparse.solvers.cvxopt_solver` judges by its residuals
(Clarabel's reduced tolerances). By default (``own_qr``) the QR
endgame is this module's own (:class:`QrSolve`): ``W^-T G = Q R_Y``
with every block's rows first reduced by the block's own QR (at most
``n_v`` rows, from the compressed columns), and ``kkt_qr``'s formulas,
which never form ``H``; ``Q`` stays in LAPACK's Householder form. On
the 5-bar wing's vertex program: the same 34 iterates as ``kkt_qr``, the
solve 0.77x Clarabel's time instead of 1.6x (loaded machine, medians of
3 in one process; ``benchmarks/bench_synthesis.py`` case ``paper``).
"""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from drake_sparse.solvers.conic_program import PsdBlock
from drake_sparse.solvers.kkt.blocks import Block, group_blocks
from drake_sparse.solvers.kkt.factor_solve import QrSolve, Solve
from drake_sparse.solvers.kkt.stacked_qr import StackedQr

__all__ = ["SparseLmiKkt"]

# Ridges tried, relative to the mean diagonal of H, when H is singular.
_RIDGES = (1e-12, 1e-10, 1e-8)
# The QR endgame by blocks (StackedQr) when at least this fraction of the
# columns belongs to one row block only (see SparseLmiKkt.__init__).
_STACKED_OWN = 0.4
class SparseLmiKkt:
    """``kktsolver`` for ``conelp`` on data read by
    :func:`drake_sparse.solvers.conic_program.read_program`.

    Parameters
    ----------
    G_l : scipy.sparse matrix, shape (ml, n)
        The rows of ``G_l x <= h_l`` (CVXOPT's 'l' cone).
    blocks : list of PsdBlock
        The PSD blocks (CVXOPT's 's' cones), in order.
    A : scipy.sparse matrix, shape (p, n)
        The equality constraints ``A x = b``.
    cols : numpy.ndarray of int
        The program's variables that CVXOPT sees (columns of the data).
    max_pivot_loss : float, optional
        Largest ``max_i H_ii / L_ii^2`` (``L`` the Cholesky factor of
        ``H``) accepted; beyond it the factorisation raises
        :class:`ArithmeticError` and CVXOPT returns its current iterate.
    accurate : callable, optional
        A function of no arguments returning a ``kktsolver`` (CVXOPT's
        ``misc.kkt_qr``), used instead from the first factorisation whose
        pivot loss exceeds ``switch_pivot_loss`` on when ``own_qr`` does
        not apply (then ``max_pivot_loss`` does not apply). Called only
        then: ``kkt_qr`` allocates its dense ``sum m^2 x n`` array when
        made, and the own QR usually takes its place.
    compress : bool, optional
        Form each block's part of ``H`` from its distinct columns up to
        scale (:class:`Block`); ``False`` for the plain product.
    own_qr : bool, optional
        From a pivot loss beyond ``switch_pivot_loss`` on, this module's
        QR factorisation of the scaled ``W^-T G`` (:class:`QrSolve`;
        preferred to ``accurate``) when its dense array (rows reduced by
        blocks) has at most ``qr_max_entries`` entries.
    qr_max_entries : float, optional
        See ``own_qr`` (the adapter's ``qr_max_entries`` for ``kkt_qr``).
    diverged : callable, optional
        Of no arguments; when it returns true at a factorisation, that
        raises :class:`ArithmeticError` (CVXOPT stops with its current
        iterate; :class:`drake_sparse.solvers.cvxopt_solver.ProgressWatch`).
    G_S : scipy.sparse matrix, optional
        The blocks' rows of ``G`` (:func:`full_vec` of every block,
        stacked), when the caller has them; else formed here.

    Notes
    -----
    The instance is the ``kktsolver``: ``f = kkt(W)`` factors and returns
    ``f(x, y, z)``, which overwrites ``x, y, z`` (CVXOPT matrices) with
    ``ux, uy, W uz``. ``factorisations`` and ``ridged`` count the calls
    and those that needed a ridge. :meth:`reset` makes it ready for
    another ``conelp`` run on the same data (any cost): the structure
    (blocks, groups, ``G``'s rows) is kept.
    """

    def __init__(
        self,
        G_l: sp.spmatrix | np.ndarray,
        blocks: Sequence[PsdBlock],
        A: sp.spmatrix | np.ndarray,
        cols: np.ndarray,
        max_pivot_loss: float = 1e9,
        accurate: Callable[[], Callable[[Any], Any]] | None = None,
        switch_pivot_loss: float = 1e8,
        compress: bool = True,
        own_qr: bool = True,
        qr_max_entries: float = 2e7,
        diverged: Callable[[], bool] | None = None,
        G_S: sp.spmatrix | None = None,
    ) -> None:
        self.G_l = sp.csr_matrix(G_l)
        self.A = sp.csr_matrix(A)
        self.n = len(cols)
        self.ml = self.G_l.shape[0]
        self.blocks = [Block(b, cols, compress) for b in blocks]
        self.sizes = [b.m for b in blocks]
        self.groups = group_blocks(self.blocks, self.n)
        # -F(x) of every block, vec'd column-major in full (CVXOPT's 's'
        # storage): the blocks' rows of G.
        self.G_S = (sp.vstack([sp.csr_matrix((0, len(cols)))]
                              + [full_vec(b, cols) for b in blocks],
                              format="csr") if G_S is None
                    else sp.csr_matrix(G_S))
        self.G_ST = self.G_S.T.tocsr()
        self.G_lT = self.G_l.T.tocsr()
        # The columns the 'l' rows occupy (StackedQr's first row block),
        # and whether StackedQr pays: when many columns belong to one
        # block only (the 16-bar wing's multiplier program: 1040 of 1616,
        # 0.45x dgeqrf's time), not when most are shared (the 5-bar
        # wing's vertex program: 1.1x).
        self.l_cols = np.flatnonzero(np.diff(self.G_l.tocsc().indptr))
        # Own columns as StackedQr counts them: in one block of the group
        # (every row block but the widest).
        cols_of = [self.l_cols] + [b.vars for b in self.blocks]
        wide = int(np.argmax([c.size for c in cols_of]))
        count = np.zeros(self.n, int)
        for i, c in enumerate(cols_of):
            if i != wide:
                count[c] += 1
        self.stacked_qr = bool(np.sum(count == 1) >= _STACKED_OWN * self.n)
        self.A_T = self.A.T.tocsr()
        self.offsets = np.concatenate([[0], np.cumsum(
            [b.m ** 2 for b in blocks])]).astype(int)
        # The QR endgame's rows: 'l' rows, then at most min(m (m + 1) / 2,
        # base columns) rows per block (Block.scaled).
        self.qr_rows = self.ml + sum(
            min(b.m * (b.m + 1) // 2, b.C.shape[1]) for b in self.blocks)
        self._own_qr = bool(own_qr)
        self.reset(max_pivot_loss=max_pivot_loss, accurate=accurate,
                   switch_pivot_loss=switch_pivot_loss,
                   qr_max_entries=qr_max_entries, diverged=diverged)

    def reset(
        self,
        max_pivot_loss: float = 1e9,
        accurate: Callable[[], Callable[[Any], Any]] | None = None,
        switch_pivot_loss: float = 1e8,
        qr_max_entries: float = 2e7,
        diverged: Callable[[], bool] | None = None,
        own_qr: bool | None = None,
    ) -> None:
        """Ready for a new ``conelp`` run on the same data: the counters
        and the endgame's switch cleared, the options of that run set (as
        the constructor's).

        Parameters
        ----------
        max_pivot_loss, accurate, switch_pivot_loss, qr_max_entries, \
diverged
            As the constructor's.
        own_qr : bool or None, optional
            As the constructor's (None: the constructor's choice).
        """
        if own_qr is not None:
            self._own_qr = bool(own_qr)
        self.factorisations = 0
        self.ridged = 0
        self.refine_norm = 0.0  # the largest relative residual left
        self.max_pivot_loss = max_pivot_loss
        # The factory, then (once switched) the kktsolver it made.
        self.accurate: Any = accurate
        self.switch_pivot_loss = switch_pivot_loss
        self.switched = False
        self.own_qr = self._own_qr and (
            self.qr_rows * self.n <= qr_max_entries)
        self.pivot_loss = 0.0
        self.stopped = False
        self.diverged = diverged

    def __call__(self, W):
        self.factorisations += 1
        if self.diverged is not None and self.diverged():
            # The iterates left a nearly converged point: CVXOPT stops
            # with the current iterate (cvxopt_direct.ProgressWatch).
            self.stopped = True
            raise ArithmeticError("the residuals diverged near the optimum")
        if self.switched and not self.own_qr:
            return self.accurate(W)
        di = np.asarray(W["di"]).ravel()
        R = [np.array(r) for r in W["rti"]]
        if self.switched:
            cls, args = self._factor_qr(di, R)
            return cls(self, di, R, *args)
        H = np.zeros((self.n, self.n))
        if self.ml:
            Gd = sp.diags(di) @ self.G_l
            H += np.asarray((Gd.T @ Gd).todense())
        Hf = H.ravel()
        for members, idx, kron in self.groups:
            if kron is None:
                Hg = self.blocks[members[0]].schur(R[members[0]])
            else:
                Hg = kron.sum([self.blocks[k].base_schur(R[k])
                               for k in members])
            Hf[idx] += Hg.ravel()
        L, K, plus_ata = self._factor(H)
        # The pivots' loss to cancellation: H_ii / L_ii^2 (1 for a diagonal
        # H; 1/eps when a pivot is rounding error).
        d = np.diag(L[0])
        self.pivot_loss = float(np.max(np.diag(H) / d ** 2))
        if (self.own_qr or self.accurate is not None) and (
                self.pivot_loss > self.switch_pivot_loss):
            # From here on H's factor by a QR factorisation of W^-T G
            # (own_qr; its rows by blocks) or CVXOPT's QR solver
            # (n m^3 per block).
            self.switched = True
            if not self.own_qr:
                self.accurate = self.accurate()
                return self.accurate(W)
            cls, args = self._factor_qr(di, R)
            return cls(self, di, R, *args)
        if self.pivot_loss > self.max_pivot_loss:
            # The Newton direction from so ill-conditioned an H is wrong:
            # CVXOPT stops with the current iterate (status "unknown").
            self.stopped = True
            raise ArithmeticError(
                f"Schur complement pivot loss {self.pivot_loss:.1e} > "
                f"{self.max_pivot_loss:.0e}")
        return Solve(self, di, R, L, K, plus_ata)

    def _factor_qr(self, di, R):
        """:class:`QrSolve`'s arguments: ``Y = Q R_Y`` for ``Y`` the
        scaled ``W^-T G`` by rows ('l' rows, then every block's
        :meth:`Block.scaled`); ``H = R_Y^T R_Y`` is never formed, so
        the solution keeps the accuracy of ``Y``'s condition, not of its
        square (as CVXOPT's QR solver). With a rank defect, the plain
        :class:`Solve` of ``H + A^T A`` (or a ridge) by ``R_Y``."""
        n, p = self.n, self.A.shape[0]
        scaled = [blk.scaled(r) for blk, r in zip(self.blocks, R,
                                                   strict=True)]
        Qb = [q for q, _ in scaled]
        rows = np.cumsum([self.ml] + [Yb.shape[0] for _, Yb in scaled])
        Y = np.zeros((rows[-1], n))
        Y[:self.ml] = (sp.diags(di) @ self.G_l).toarray()
        for (_, Yb), blk, lo in zip(scaled, self.blocks, rows[:-1],
                                    strict=True):
            # G's rows are -F_k (full_vec).
            Y[lo:lo + Yb.shape[0], blk.vars] = -Yb
        scale = max(float(np.mean(np.sum(Y * Y, axis=0))), 1e-300)

        def tries():
            yield Y, False
            base, ata = Y, False
            if p:
                base, ata = np.vstack([Y, self.A.toarray()]), True
                yield base, ata
            for r in _RIDGES:
                yield np.vstack([base, np.sqrt(r * scale) * np.eye(n)]), ata

        # Row blocks of Y and the columns they occupy, for StackedQr.
        stack = [(0, self.ml, self.l_cols)] + [
            (int(lo), int(lo + Yb.shape[0]), blk.vars)
            for (_, Yb), blk, lo in zip(scaled, self.blocks, rows[:-1],
                                        strict=True)]
        for k, (M, ata) in enumerate(tries()):
            if k == 0:
                # By blocks (StackedQr: each block's own columns first),
                # Q as Householder reflectors applied by ormqr, never
                # formed (that would double the cost).
                try:
                    Q = StackedQr.factor(M, stack if self.stacked_qr else [
                        (0, M.shape[0], np.arange(n))])
                except ArithmeticError:
                    continue
                Rq = Q.R
            else:
                Q, Rq = None, sla.qr(M, mode="r", check_finite=False)[0][:n]
            d = np.abs(np.diag(Rq))
            if not (np.all(np.isfinite(Rq)) and d.min() > 1e-15 * d.max()):
                continue
            L = (np.ascontiguousarray(Rq.T), True)
            self.pivot_loss = float(np.max(
                np.einsum("ij,ij->j", M, M) / d ** 2))  # no M * M copy
            try:
                K = self._schur_eq(L) if p else None
            except (np.linalg.LinAlgError, ValueError):
                continue
            if k >= (2 if p else 1):
                self.ridged += 1
            if k == 0:
                return QrSolve, (L, K, ata, Q, Qb)
            return Solve, (L, K, ata)
        raise ArithmeticError("singular KKT system")

    def _schur_eq(self, L):
        """The Cholesky factor of ``K = A H^-1 A^T``, ``L`` ``H``'s."""
        At = np.asarray(self.A.T.todense())
        Y = sla.solve_triangular(L[0], At, lower=True, check_finite=False)
        return sla.cho_factor(Y.T @ Y, lower=True, check_finite=False)

    def _factor(self, H):
        """Cholesky factors of ``H`` (or ``H + A^T A``) and of
        ``K = A H^-1 A^T``; ``ArithmeticError`` when singular."""
        p = self.A.shape[0]

        def tries():
            # Made one at a time: the ridged copies (n^2 each) only when
            # the plain H fails.
            yield H, False
            base, ata = H, False
            if p:
                base, ata = H + np.asarray((self.A.T @ self.A).todense()), True
                yield base, ata
            scale = max(float(np.mean(np.diag(H))), 1e-300)
            for r in _RIDGES:
                yield base + r * scale * np.eye(self.n), ata

        for k, (M, ata) in enumerate(tries()):
            try:
                L = sla.cho_factor(M, lower=True, check_finite=False)
                if not np.all(np.isfinite(L[0])):
                    continue
                K = self._schur_eq(L) if p else None
                if k >= (2 if p else 1):
                    self.ridged += 1
                return L, K, ata
            except (np.linalg.LinAlgError, ValueError):
                continue
        raise ArithmeticError("singular KKT system")


def full_vec(blk: PsdBlock, cols: np.ndarray) -> sp.csr_matrix:
    """``G`` rows of a PSD block: ``-vec(F_k)`` for every variable ``k`` in
    ``cols``, both triangles, column-major (CVXOPT's 's' storage)."""
    C = blk.C[:, cols].tocoo()
    m = blk.m
    a, b = blk.i[C.row], blk.j[C.row]
    off = a != b
    rows = np.concatenate([a + b * m, (b + a * m)[off]])
    cc = np.concatenate([C.col, C.col[off]])
    vals = -np.concatenate([C.data, C.data[off]])
    return sp.csr_matrix((vals, (rows, cc)), shape=(m * m, len(cols)))
