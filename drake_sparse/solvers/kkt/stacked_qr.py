"""A QR factorisation of stacked row blocks that share few columns.

The QR endgame of :mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt` factors ``Y =
Q R``, ``Y`` the rows of the scaled ``W^-T G`` stacked by PSD block, each
block's rows on its own variables only. LAPACK's ``dgeqrf`` on the dense stack
ignores that: on the 16-bar wing's multiplier program ``Y`` is 10864 x 1616
(5.4e10 flops) although the sixteen 49-blocks (593 rows each) share 528
variables and have about 65 of their own. :class:`StackedQr` gets the same
``R`` (up to the signs of its rows) in three orthogonal steps:

1. every block of the *group* (all blocks but the one with the most
   columns) eliminates its *own* columns (in no other group block) by a
   QR of its rows on them: ``k_b`` rows on the block's columns remain,
   the others lie on its shared columns only;
2. those shared-column rows of all group blocks, stacked on the union of
   the shared columns, are reduced by one QR;
3. the rest (the other blocks' rows, step 1's ``k_b`` rows, step 2's
   triangle) by ``dgeqrf``, in the original column order (``R`` upper
   triangular there, as :class:`~drake_sparse.solvers.kkt.factor_solve.QrSolve`
   needs).

``Q`` is kept as its three layers of Householder reflectors and applied
by ``dormqr`` (:meth:`StackedQr.t_apply`, :meth:`StackedQr.apply`; the
thin ``Q`` of ``Y``'s rows in their original order).
"""

from collections.abc import Sequence
from typing import Self

import numpy as np
import scipy.linalg.lapack as lapack
from numpy.typing import ArrayLike

from drake_sparse.common.errors import InvalidArgumentError

__all__ = ["StackedQr"]


def _geqrf(A):
    """LAPACK's Householder QR of ``A`` (``(qr, tau)``)."""
    qr, tau, _, info = lapack.dgeqrf(np.asfortranarray(A),
                                     lwork=max(1, 64 * A.shape[1]))
    if info != 0:
        raise ArithmeticError(f"LAPACK dgeqrf failed ({info})")
    return qr, tau


def _ormqr(qr, tau, C, trans):
    """``Q^T C`` (``trans``) or ``Q C``, full ``Q`` of ``(qr, tau)``."""
    C = np.asfortranarray(C.reshape(C.shape[0], -1))
    if C.shape[1] == 0 or tau.size == 0:
        return C
    cq, _, info = lapack.dormqr("L", "T" if trans else "N", qr, tau, C,
                                lwork=max(1, 64 * C.shape[1]))
    if info != 0:
        raise ArithmeticError(f"LAPACK dormqr failed ({info})")
    return cq


class StackedQr:
    """``Y = Q R`` for ``Y`` stacked from row blocks (see the module
    docstring). Build it with :meth:`factor`; ``R`` is ``n x n`` upper
    triangular with ``R^T R = Y^T Y``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> Y = np.zeros((9, 4))
    >>> Y[0:4, [0, 2, 3]] = rng.normal(size=(4, 3))  # own column 0
    >>> Y[4:9, [1, 2, 3]] = rng.normal(size=(5, 3))  # own column 1
    >>> blocks = [(0, 4, np.array([0, 2, 3])), (4, 9, np.array([1, 2, 3]))]
    >>> f = StackedQr.factor(Y, blocks)
    >>> bool(np.allclose(f.R.T @ f.R, Y.T @ Y))
    True
    >>> v = rng.normal(size=4)
    >>> bool(np.allclose(f.apply(f.R @ v), Y @ v))
    True
    """

    # Set by factor (see its steps).
    n: int
    rows: int
    blocks: list[tuple[int, int, np.ndarray]]
    local: dict[int, tuple[np.ndarray | None, np.ndarray | None, int]]
    rest_rows: list[tuple[int, int]]
    shared: np.ndarray
    r2: int
    q2: tuple[np.ndarray, np.ndarray] | None
    others: list[int]
    top_rows: list[tuple[int, int]]
    qf: tuple[np.ndarray, np.ndarray]
    f_rows: int
    R: np.ndarray

    @classmethod
    def factor(
        cls, Y: np.ndarray, blocks: Sequence[tuple[int, int, ArrayLike]]
    ) -> Self:
        """Factors ``Y``; ``blocks`` lists ``(lo, hi, cols)`` per row block
        (rows ``lo:hi`` of ``Y``, in order, covering every row; ``cols``
        the increasing columns outside which the rows are zero)."""
        self = cls()
        n = Y.shape[1]
        self.n, self.rows = n, Y.shape[0]
        self.blocks = [(int(lo), int(hi), np.asarray(c, int))
                       for lo, hi, c in blocks]
        if sum(hi - lo for lo, hi, _ in self.blocks) != self.rows:
            raise InvalidArgumentError("the blocks must cover the rows of Y")
        widths = [c.size for _, _, c in self.blocks]
        wide = int(np.argmax(widths)) if widths else -1
        group = [i for i, (lo, hi, _) in enumerate(self.blocks)
                 if i != wide and hi > lo]
        count = np.zeros(n, int)
        for i in group:
            count[self.blocks[i][2]] += 1
        # Step 1: each group block's own columns.
        self.local = {}   # i -> (qr, tau, k): the first k rows are tops
        tops, rests = [], []  # (i, rows on n columns), (i, rows, cols)
        for i in group:
            lo, hi, cols = self.blocks[i]
            Yb = Y[lo:hi][:, cols]
            own = count[cols] == 1
            k = int(min(own.sum(), hi - lo))
            if k == 0 or k == hi - lo:
                self.local[i] = (None, None, hi - lo if k else 0)
                if k:
                    tops.append((i, Y[lo:hi]))
                else:
                    rests.append((i, Yb, cols))
                continue
            qr, tau = _geqrf(Yb[:, own])
            W = _ormqr(qr, tau, Yb[:, ~own], True)
            top = np.zeros((k, n))
            top[:, cols[own]] = np.triu(qr[:k])
            top[:, cols[~own]] = W[:k]
            tops.append((i, top))
            rests.append((i, W[k:], cols[~own]))
            self.local[i] = (qr, tau, k)
        # Step 2: the group's rows on shared columns, on their union.
        self.rest_rows = [(i, r.shape[0]) for i, r, _ in rests]
        shared = np.unique(np.concatenate(
            [c for _, _, c in rests] + [np.zeros(0, int)]))
        Z = np.zeros((sum(r.shape[0] for _, r, _ in rests), shared.size))
        at = 0
        for _, r, c in rests:
            Z[at:at + r.shape[0], np.searchsorted(shared, c)] = r
            at += r.shape[0]
        self.shared = shared
        self.r2 = min(Z.shape[0], shared.size)
        if Z.shape[0] > 0 and shared.size > 0:
            self.q2 = _geqrf(Z)
            two = np.zeros((self.r2, n))
            two[:, shared] = np.triu(self.q2[0][:self.r2])
        else:
            self.q2, two = None, np.zeros((0, n))
            self.r2 = 0
        # Step 3: everything else, in the original column order.
        self.others = [i for i in range(len(self.blocks))
                       if i not in self.local]
        self.top_rows = [(i, t.shape[0]) for i, t in tops]
        F = np.vstack([Y[self.blocks[i][0]:self.blocks[i][1]]
                       for i in self.others] + [t for _, t in tops]
                      + [two])
        self.qf = _geqrf(F)
        self.f_rows = F.shape[0]
        self.R = np.triu(self.qf[0][:n])
        if self.f_rows < n:
            self.R = np.vstack([self.R, np.zeros((n - self.f_rows, n))])
        return self

    def t_apply(self, u: ArrayLike) -> np.ndarray:
        """``Q^T u`` for ``u`` of length ``Y.shape[0]`` (length ``n``)."""
        u = np.asarray(u, dtype=float)
        parts = [u[self.blocks[i][0]:self.blocks[i][1]]
                 for i in self.others]
        tops, rests = {}, {}
        for i, (qr, tau, k) in self.local.items():
            lo, hi, _ = self.blocks[i]
            w = u[lo:hi] if qr is None else _ormqr(qr, tau, u[lo:hi],
                                                   True).ravel()
            tops[i], rests[i] = w[:k], w[k:]
        parts += [tops[i] for i, _ in self.top_rows]
        if self.q2 is not None:
            s = np.concatenate([rests[i] for i, _ in self.rest_rows])
            parts.append(_ormqr(*self.q2, s, True).ravel()[:self.r2])
        f = np.concatenate(parts + [np.zeros(0)])
        out = np.zeros(self.n)
        m = min(self.n, self.f_rows)
        out[:m] = _ormqr(*self.qf, f, True).ravel()[:m]
        return out

    def apply(self, v: ArrayLike) -> np.ndarray:
        """``Q v`` (thin ``Q``: ``v`` of length ``n``; length
        ``Y.shape[0]``, rows in ``Y``'s order)."""
        c = np.zeros(self.f_rows)
        m = min(self.n, self.f_rows)
        c[:m] = np.asarray(v, dtype=float)[:m]
        f = _ormqr(*self.qf, c, False).ravel()
        out = np.zeros(self.rows)
        at = 0
        for i in self.others:
            lo, hi, _ = self.blocks[i]
            out[lo:hi] = f[at:at + hi - lo]
            at += hi - lo
        tops = {}
        for i, k in self.top_rows:
            tops[i] = f[at:at + k]
            at += k
        s = np.zeros(sum(r for _, r in self.rest_rows))
        if self.q2 is not None:
            s[:self.r2] = f[at:at + self.r2]
            s = _ormqr(*self.q2, s, False).ravel()
        at = 0
        rest = {}
        for i, r in self.rest_rows:
            rest[i] = s[at:at + r]
            at += r
        for i, (qr, tau, _k) in self.local.items():
            lo, hi, _ = self.blocks[i]
            w = np.concatenate([tops.get(i, np.zeros(0)),
                                rest.get(i, np.zeros(0))])
            out[lo:hi] = w if qr is None else _ormqr(qr, tau, w,
                                                     False).ravel()
        return out
