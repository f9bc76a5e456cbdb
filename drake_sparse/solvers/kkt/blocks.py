"""One PSD block's part of the Schur complement, for
:class:`drake_sparse.solvers.kkt.sparse_lmi_kkt.SparseLmiKkt`.

A block ``F_0 + sum_k x_k F_k >= 0`` contributes
``H_kl = tr(F_k S F_l S) = (C^T T C)_kl`` to the Schur complement of an
interior-point iteration with scaling ``S = R R^T`` (``C`` its
coefficients by upper-triangle entry, see
:mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt`):
:class:`Block` holds a block's data (its variables, its columns up to
scale, ``T``'s gather pattern) and forms its part of ``H`` and, for the QR
endgame, the rows ``pack_sym(R^T F_k R)``; :func:`group_blocks` sums the vertex
blocks of one LMI in compressed form
(:class:`drake_sparse.solvers.kkt.compress.KronGroup`).
"""

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from drake_sparse.solvers.conic_program import PsdBlock
from drake_sparse.solvers.kkt.compress import (
    KronGroup,
    parallel_columns,
    sym_packing,
)
from drake_sparse.solvers.kkt.factor_solve import Reflectors

# A block's coefficients are kept dense above this density.
_DENSE = 0.05
# Rows of T' gathered at a time (Block._t_columns): two temporaries of
# _T_ROWS x n_p (4.8 MB each for the 16-bar wing's 96-block).
_T_ROWS = 256
# Entries of the products M_k = R^T U_k R formed at a time (Block.
# scaled_rows): 16 MB.
_GEMM_ENTRIES = 2_000_000


def _may_have_parallel(C):
    """Whether two columns of the CSC ``C`` have the same row pattern
    (parallel columns must): when none do,
    :func:`~drake_sparse.solvers.kkt.compress.parallel_columns` would keep every
    column, and its dense comparison is a noticeable part of a solve on
    the 16-bar wing's multiplier program (17 blocks, none compressible;
    docs/performance.md)."""
    C.sort_indices()
    seen = set()
    for k in range(C.shape[1]):
        key = C.indices[C.indptr[k]:C.indptr[k + 1]].tobytes()
        if key in seen:
            return True
        seen.add(key)
    return False


class Block:
    """One PSD block's data for the Schur complement.

    Columns of ``C`` parallel to an earlier one (``C[:, k] = s_k
    C[:, base_k]``: in the vertex form the scheduled controller
    ``W(rho) = W_0 + sum_j rho_j W_j`` gives vertex ``v``'s block the
    columns of ``W_0`` times ``rho_vj``) are kept once:
    ``H_kl = s_k s_l Q[base_k, base_l]`` with ``Q = Cb^T T Cb``
    (:func:`drake_sparse.solvers.kkt.compress.parallel_columns`).
    """

    def __init__(
        self, blk: PsdBlock, cols: np.ndarray, compress: bool = True
    ) -> None:
        C = blk.C[:, cols].tocsr()
        rows = np.flatnonzero(np.diff(C.indptr))
        Cr = C[rows].tocsc()
        self.vars = np.flatnonzero(np.diff(Cr.indptr))
        C = Cr[:, self.vars].tocsc()  # (n_p, n_v)
        self.base: np.ndarray | None = None
        self.scale: np.ndarray | None = None
        if compress and _may_have_parallel(C):
            keep, base, scale = parallel_columns(C)
            if keep.size < C.shape[1]:
                C = C[:, keep]
                self.base, self.scale = base, scale
        C = C.tocsr()
        self.a, self.b = blk.i[rows], blk.j[rows]
        self.g = np.where(self.a == self.b, 0.5, 1.0)
        self.g2 = 2.0 * self.g
        self.m = blk.m
        # Dense when that is cheaper (the vertex form's small blocks).
        # ``Cg = diag(g) C``: T's row factor g_p (see schur).
        if C.nnz > _DENSE * C.shape[0] * C.shape[1]:
            # (numpy.ndarray, or a scipy.sparse CSR matrix)
            self.C: Any = C.toarray()
            self.CgT, self.CT = (self.g[:, None] * self.C).T.copy(), None
        else:
            self.C = C
            self.CT = C.T.tocsr()
            self.CgT = (sp.diags(self.g) @ C).T.tocsr()
        # T' (see schur), kept between calls: a fresh n_p^2 array every
        # iteration is page faults (the 16-bar wing's 96-block: 2368^2).
        self._T: np.ndarray | None = None
        # scaled_rows' chunks, made at first use
        self._parts: Any = None
        # schur()'s expansion indices, n_v^2 each: made on first use (a
        # block summed in a KronGroup never needs them).
        self._expand: tuple[np.ndarray, np.ndarray] | None = None

    def _t_columns(self, S):
        """``T'[p, q] = 2 g_q (S_ac S_bd + S_ad S_bc)`` (``p = (a, b)``,
        ``q = (c, d)``), so that ``T = diag(g) T'``: gathered by rows of
        ``S[:, a]`` and ``S[:, b]`` (contiguous copies), in chunks of
        ``_T_ROWS`` rows."""
        a, b, n_p = self.a, self.b, self.a.size
        if self._T is None:
            self._T = np.empty((n_p, n_p))
        T = self._T
        Sa, Sb = S[:, a], S[:, b]  # (m, n_p): S[i, a_q], S[i, b_q]
        Sa2, Sb2 = Sa * self.g2, Sb * self.g2
        for lo in range(0, n_p, _T_ROWS):
            hi = min(lo + _T_ROWS, n_p)
            ac, bc = a[lo:hi], b[lo:hi]
            t = T[lo:hi]
            np.take(Sa2, ac, axis=0, out=t)   # 2 g_q S[a_p, a_q]
            t *= Sb.take(bc, axis=0)          # S[b_p, b_q]
            u = Sb2.take(ac, axis=0)          # 2 g_q S[a_p, b_q]
            u *= Sa.take(bc, axis=0)          # S[b_p, a_q]
            t += u
        return T

    def schur(self, R: np.ndarray) -> np.ndarray:
        """``C^T T C`` for the scaling ``R`` (see the module docstring)."""
        Q = self.base_schur(R)
        if self.base is None:
            return Q
        base, scale, n_v = self.base, self.scale, self.base.size
        assert scale is not None  # set with base
        if self._expand is None:
            self._expand = ((base[:, None] * Q.shape[0]
                             + base[None, :]).ravel(),
                            (scale[:, None] * scale[None, :]).ravel())
        bidx, outer = self._expand
        return (Q.ravel().take(bidx) * outer).reshape(n_v, n_v)

    def base_schur(self, R: np.ndarray) -> np.ndarray:
        """``Cb^T T Cb`` over the base columns (all columns when not
        compressed): ``(diag(g) Cb)^T T' Cb`` with ``T'`` of
        :meth:`_t_columns`."""
        Tp = self._t_columns(R @ R.T)
        C = self.C
        if isinstance(C, np.ndarray):
            return self.CgT @ Tp @ C
        Wt = self.CgT @ Tp            # (n_v, n_p): C^T T
        return np.asarray(self.CT @ Wt.T)  # C^T (C^T T)^T = C^T T C

    def _congruence_parts(self):
        """For :meth:`scaled`: the base columns in chunks of ``nk``
        variables with ``m^2 nk <= _GEMM_ENTRIES``; per chunk the sparse
        ``P`` of shape ``(m nk, m)`` with ``P[a_p nk + k, b_p] = g_p
        C[p, k]`` (so ``P R`` stacks ``U_k R``, ``U_k`` the upper triangle
        of ``F_k``, diagonal halved)."""
        m = self.m
        C = sp.coo_matrix(self.C)
        n_v = C.shape[1]
        nk = max(1, min(n_v, _GEMM_ENTRIES // (m * m)))
        vals = C.data * self.g[C.row]
        parts = []
        for k0 in range(0, n_v, nk):
            k1 = min(n_v, k0 + nk)
            sel = (C.col >= k0) & (C.col < k1)
            rows = self.a[C.row[sel]] * (k1 - k0) + (C.col[sel] - k0)
            parts.append((k0, k1, sp.csr_matrix(
                (vals[sel], (rows, self.b[C.row[sel]])),
                shape=(m * (k1 - k0), m))))
        c, d, w = sym_packing(m)
        return parts, c, d, w

    def scaled_rows(self, R: np.ndarray) -> np.ndarray:
        """``Y``, shape ``(m (m + 1) / 2, n_b)`` (``n_b`` base columns,
        Fortran order): column ``k`` is
        :func:`~drake_sparse.solvers.kkt.compress.pack_sym` of ``R^T F_k R``.
        By ``R^T F_k R = M_k + M_k^T`` with ``M_k = R^T (U_k R)``: one sparse
        product and one GEMM per chunk of variables (``2 m^3`` flops a
        variable, at BLAS speed) instead of the ``m (m + 1) / 2 x n_p``
        congruence matrix
        (:func:`~drake_sparse.solvers.kkt.compress.congruence_rows`) and a
        sparse product with it (the 16-bar wing's 96-block, 4656 x 2368,
        made that product the endgame's largest cost; docs/performance.md)."""
        if self._parts is None:
            self._parts = self._congruence_parts()
        parts, c, d, w = self._parts
        m = self.m
        Yt = np.empty((self.C.shape[1], c.size))
        for k0, k1, P in parts:
            nk = k1 - k0
            X = np.asarray(P @ R)                 # (m nk, m): U_k R
            M = (R.T @ X.reshape(m, nk * m)).reshape(m, nk, m)
            Mt = M.transpose(1, 0, 2)             # (nk, m, m): M_k
            Yk = Mt[:, c, d]
            Yk += Mt[:, d, c]
            Yk *= w
            Yt[k0:k1] = Yk
        return Yt.T

    def scaled(
        self, R: np.ndarray
    ) -> tuple[Reflectors | None, np.ndarray]:
        """``(Q, Y)``: ``Q Y`` the upper-triangle entries of ``R^T F_k R``
        (off-diagonal ones times ``sqrt 2``; ``Y^T Y`` the block's ``H``,
        without forming it), reduced by a QR factorisation to at most
        ``n_v`` rows (``Q`` None when not reduced; else a
        :class:`~drake_sparse.solvers.kkt.factor_solve.Reflectors`, ``Q`` in
        LAPACK's Householder form: forming it would double the cost)."""
        Y = self.scaled_rows(R)
        Q = None
        if Y.shape[0] > Y.shape[1]:
            Q = Reflectors.factor(Y)
            Y = np.triu(Q.qr[:Y.shape[1]])
        if self.base is not None:
            assert self.scale is not None  # set with base
            Y = Y[:, self.base] * self.scale[None, :]
        return Q, Y


def group_blocks(
    blocks: Sequence[Block], n: int
) -> list[tuple[list[int], np.ndarray, KronGroup | None]]:
    """Blocks summed before the scatter into ``H`` (one scatter a group,
    not a block): ``(members, flat indices into H, KronGroup or None)``.

    Blocks with the same base variables whose other variables map to the
    same bases (the vertex form's blocks of one LMI: a vertex with
    ``rho_j = 0`` lacks ``W_j``'s variables, scale 0 here) are summed in
    compressed form over the union of their variables
    (:class:`drake_sparse.solvers.kkt.compress.KronGroup`); blocks that are not
    are their own group.
    """
    def bases(b):
        if b.base is None:
            return b.vars, np.arange(b.vars.size), np.ones(b.vars.size)
        first = np.unique(b.base, return_index=True)[1]
        return b.vars[first], b.base, b.scale

    made = [bases(b) for b in blocks]
    by_keep: dict[bytes, list[int]] = {}
    for k, mk in enumerate(made):
        by_keep.setdefault(mk[0].tobytes(), []).append(k)
    groups = []

    def single(k):
        v = blocks[k].vars
        groups.append(([k], (v[:, None] * n + v[None, :]).ravel(), None))

    for ks in by_keep.values():
        if len(ks) == 1:
            single(ks[0])
            continue
        union = np.unique(np.concatenate([blocks[k].vars for k in ks]))
        base_u = np.full(union.size, -1)
        S = np.zeros((len(ks), union.size))
        ok = True
        for r, k in enumerate(ks):
            _, base, scale = made[k]
            pos = np.searchsorted(union, blocks[k].vars)
            ok &= bool(np.all((base_u[pos] == -1) | (base_u[pos] == base)))
            base_u[pos] = base
            S[r, pos] = scale
        kron = None
        if ok:
            try:
                kron = KronGroup(base_u, S)
            except ValueError:
                pass
        if kron is None:
            for k in ks:
                single(k)
        else:
            groups.append((ks, (union[:, None] * n
                                + union[None, :]).ravel(), kron))
    return groups
