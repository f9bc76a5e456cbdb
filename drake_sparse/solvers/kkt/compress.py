"""Parallel columns of a PSD block's coefficients, for the Schur complement.

A block's Schur complement contribution is ``C^T T C``
(:mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt`). When ``C[:, k] = s_k C[:,
b_k]`` for a set of base columns ``b``, ``C = Cb D`` with ``D[b_k, k] = s_k``
and ``C^T T C = D^T (Cb^T T Cb) D``: the product costs as many base columns as
there are. In the vertex form of the scheduled design the controller ``W(rho)
= W_0 + sum_j rho_j W_j`` enters vertex ``v``'s LMI through ``W_0 + sum_j
rho_vj W_j``: the columns of ``W_j`` are ``rho_vj`` times those of ``W_0``
(the detection below is generic: it knows no formulation).

The QR endgame of :mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt` needs the
scaled coefficients themselves: :func:`congruence_rows` maps a block's entries
to those of ``R^T F R`` in the packed storage of :func:`pack_sym`.
"""

import functools
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from drake_sparse.common.errors import InvalidArgumentError

__all__ = [
    "KronGroup",
    "congruence_rows",
    "pack_sym",
    "parallel_columns",
    "sym_packing",
    "unpack_sym",
]

# Two normalised columns are the same when they differ by at most this,
# relative to the larger entry of the base column.
_RTOL = 1e-12
# Blocks with at most this many coefficients are compared densely.
_DENSE_MAX = 4_000_000


def parallel_columns(
    C: np.ndarray | sp.spmatrix, rtol: float = _RTOL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base columns of ``C`` and every column as a multiple of one.

    Parameters
    ----------
    C : scipy.sparse matrix or numpy.ndarray, shape (r, n)
        The columns (every column nonzero).
    rtol : float, optional
        Column ``k`` is ``s C[:, j]`` when, both divided by their first
        nonzero entry, they have the same rows and differ by at most
        ``rtol`` times the largest entry of column ``j``'s.

    Returns
    -------
    keep : numpy.ndarray of int
        The base columns, increasing (the first of every parallel class).
    base : numpy.ndarray of int, shape (n,)
        Column ``k`` is ``scale[k] * C[:, keep[base[k]]]``.
    scale : numpy.ndarray, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> C = np.array([[1.0, 0.0, -2.0], [3.0, 1.0, -6.0]])
    >>> keep, base, scale = parallel_columns(C)
    >>> keep.tolist(), base.tolist(), scale.tolist()
    ([0, 1], [0, 1, 0], [1.0, 1.0, -2.0])
    """
    C = sp.csc_matrix(C)
    C.sort_indices()
    n = C.shape[1]
    if np.any(np.diff(C.indptr) == 0):
        raise InvalidArgumentError("C has a zero column")
    if C.shape[0] * n <= _DENSE_MAX:
        return _parallel_dense(C.toarray(), rtol)
    # row pattern -> [(base index, normalised values, first entry)]
    classes: dict[bytes, list[tuple[int, np.ndarray, float]]] = {}
    keep: list[int] = []
    base, scale = np.empty(n, int), np.empty(n)
    for k in range(n):
        lo, hi = C.indptr[k], C.indptr[k + 1]
        data = C.data[lo:hi]
        v = data / data[0]
        cands = classes.setdefault(C.indices[lo:hi].tobytes(), [])
        for j, vb, first in cands:
            if np.max(np.abs(v - vb)) <= rtol * np.max(np.abs(vb)):
                base[k], scale[k] = j, data[0] / first
                break
        else:
            cands.append((len(keep), v, data[0]))
            base[k], scale[k] = len(keep), 1.0
            keep.append(k)
    return np.asarray(keep, int), base, scale


def _parallel_dense(Cd, rtol):
    """:func:`parallel_columns` vectorised: candidates by equal rounded
    normalised columns (``np.unique``), each checked against its class's
    first column (a failed check only keeps the column as a base)."""
    n = Cd.shape[1]
    nz = Cd != 0
    piv = Cd[nz.argmax(axis=0), np.arange(n)]
    V = Cd / piv
    # Columns as byte strings (+ 0.0 makes -0.0 0.0): a 1-D unique, 3x
    # faster than np.unique(axis=1)'s lexicographic sort.
    Vr = np.ascontiguousarray(np.round(V, 9).T) + 0.0
    keys = Vr.view(np.dtype((np.void, Vr.dtype.itemsize * Vr.shape[1])))
    _, first, inv = np.unique(keys.ravel(), return_index=True,
                              return_inverse=True)
    j = first[inv.ravel()]
    Vj = V[:, j]
    ok = (np.all(nz == nz[:, j], axis=0)
          & (np.max(np.abs(V - Vj), axis=0)
             <= rtol * np.max(np.abs(Vj), axis=0)))
    j = np.where(ok, j, np.arange(n))
    keep = np.unique(j)
    return keep, np.searchsorted(keep, j), np.where(ok, piv / piv[j], 1.0)


class KronGroup:
    """The summed Schur complement of blocks that share their variables and
    base columns and differ in scales only.

    The vertex form's blocks ``v = 1..V`` of one LMI have the same
    variables and, up to scale, the same columns: column ``k`` of block
    ``v`` is ``S[v, k]`` times base column ``base[k]``, so with
    ``Q_v = Cb_v^T T_v Cb_v`` their sum is

        ``H[k, l] = sum_v S[v, k] S[v, l] Q_v[base_k, base_l]``.

    The variables of a base ``i`` (``K_i``, in order) carry a scale
    pattern ``S[:, K_i]`` (``V x |K_i|``); bases with equal patterns form a
    class (the scheduled ``W(rho)``: one class for the columns of ``X``,
    pattern ``1``, and one for ``W``'s, pattern ``(1, rho_v1, ..,
    rho_vp)``). For two classes ``c, d`` the sum is a Kronecker contraction,

        ``H[K_i(a), K_j(b)] = sum_v Q_v[i, j] P_c[v, a] P_d[v, b]``,

    one matrix product of ``(n_c n_d) x V`` by ``V x (a_c a_d)``, instead
    of expanding and adding ``V`` matrices of ``n_v^2`` entries.

    Parameters
    ----------
    base : numpy.ndarray of int, shape (n_v,)
        The base column of every variable (shared by the blocks).
    scales : numpy.ndarray, shape (V, n_v)
        Every block's scales.
    max_classes : int, optional
        More classes than this raise ``ValueError`` (the contraction's
        Python loop is over class pairs).

    Examples
    --------
    >>> import numpy as np
    >>> base = np.array([0, 1, 1])           # x, then w0 and w1 of a base
    >>> S = np.array([[1.0, 1.0, 2.0], [1.0, 1.0, -1.0]])
    >>> Q = [np.array([[2.0, 1.0], [1.0, 3.0]]), np.eye(2)]
    >>> g = KronGroup(base, S)
    >>> H = g.sum(Q)
    >>> ref = sum(np.outer(s, s) * q[np.ix_(base, base)]
    ...           for s, q in zip(S, Q))
    >>> bool(np.allclose(H, ref))
    True
    """

    def __init__(
        self,
        base: ArrayLike,
        scales: ArrayLike,
        max_classes: int = 4,
        rtol: float = _RTOL,
    ) -> None:
        base = np.asarray(base)
        S = np.atleast_2d(np.asarray(scales, dtype=float))
        n_v = base.size
        nb = int(base.max()) + 1
        members = [np.flatnonzero(base == i) for i in range(nb)]
        # (size, rounded pattern) -> [base indices]
        classes: dict[tuple[int, bytes], list[int]] = {}
        for i, K in enumerate(members):
            P = S[:, K]
            key = (K.size, np.round(P, 9).tobytes())
            classes.setdefault(key, []).append(i)
        if len(classes) > max_classes:
            raise InvalidArgumentError(f"{len(classes)} scale classes")
        self.classes = []  # (bases I_c, variable positions (n_c, a_c), P_c)
        for bases in classes.values():
            idx = np.asarray(bases)
            pos = np.stack([members[i] for i in idx])
            P = S[:, pos[0]]
            for row in pos[1:]:
                if np.max(np.abs(S[:, row] - P)) > rtol * max(
                        np.max(np.abs(P)), 1.0):
                    raise InvalidArgumentError(
                        "scale patterns differ in a class"
                    )
            self.classes.append((idx, pos, P))
        self.pairs = []
        for Ic, pc, Pc in self.classes:
            for Id, pd, Pd in self.classes:
                prod = (Pc[:, :, None] * Pd[:, None, :]).reshape(
                    S.shape[0], -1)
                self.pairs.append((np.ix_(Ic, Id), prod,
                                   np.ix_(pc.ravel(), pd.ravel()),
                                   (Ic.size, Id.size, pc.shape[1],
                                    pd.shape[1])))
        self.n_v = n_v

    def sum(self, Q: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
        """``sum_v D_v^T Q_v D_v`` (``n_v x n_v``) of the blocks'
        compressed Schur complements ``Q`` (a sequence of ``nb x nb``)."""
        Qs = np.asarray(Q)
        V = Qs.shape[0]
        H = np.empty((self.n_v, self.n_v))
        for ij, prod, where, (nc, nd, ac, ad) in self.pairs:
            M = Qs[:, ij[0], ij[1]].reshape(V, nc * nd).T @ prod
            H[where] = M.reshape(nc, nd, ac, ad).transpose(
                0, 2, 1, 3).reshape(nc * ac, nd * ad)
        return H


def congruence_rows(
    R: np.ndarray, a: np.ndarray, b: np.ndarray, g: np.ndarray
) -> np.ndarray:
    """The linear map from ``F``'s upper-triangle entries ``(a_p, b_p)``
    to ``pack_sym(R^T F R)``.

    Parameters
    ----------
    R : numpy.ndarray, shape (m, m)
    a, b : numpy.ndarray of int
        The entries ``F[a_p, b_p]``, ``a_p <= b_p``.
    g : numpy.ndarray
        ``1/2`` where ``a_p = b_p``, else 1.

    Returns
    -------
    numpy.ndarray, shape (m (m + 1) / 2, len(a))

    Examples
    --------
    >>> import numpy as np
    >>> R = np.array([[1.0, 2.0], [0.0, 3.0]])
    >>> F = np.array([[4.0, 1.0], [1.0, -2.0]])
    >>> a, b = np.array([0, 0, 1]), np.array([0, 1, 1])
    >>> K = congruence_rows(R, a, b, np.where(a == b, 0.5, 1.0))
    >>> bool(np.allclose(K @ F[a, b], pack_sym(R.T @ F @ R)))
    True
    """
    c, d, _ = sym_packing(R.shape[0])
    # (R^T (E_ab + E_ba) R)[c, d] = R_ac R_bd + R_bc R_ad.
    K = R[np.ix_(a, c)].T * R[np.ix_(b, d)].T
    K += R[np.ix_(b, c)].T * R[np.ix_(a, d)].T
    K *= g[None, :]
    K[c != d] *= np.sqrt(2.0)
    return K


@functools.lru_cache(maxsize=64)
def sym_packing(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c, d, w)``: the upper triangle of an ``m x m`` matrix by rows and
    the weights (1 on the diagonal, ``sqrt 2`` off it), read-only (made
    once a size: the KKT solves pack every block several times an
    iteration)."""
    c, d = np.triu_indices(m)
    w = np.where(c == d, 1.0, np.sqrt(2.0))
    for a in (c, d, w):
        a.flags.writeable = False
    return c, d, w


def pack_sym(Z: np.ndarray) -> np.ndarray:
    """The upper triangle of a symmetric ``Z`` by rows, off-diagonal
    entries times ``sqrt 2`` (so that ``|pack_sym(Z)|^2 = tr(Z^2)``).

    Examples
    --------
    >>> import numpy as np
    >>> Z = np.array([[1.0, 2.0], [2.0, 3.0]])
    >>> bool(np.allclose(unpack_sym(pack_sym(Z), 2), Z))
    True
    """
    c, d, w = sym_packing(Z.shape[0])
    return Z[c, d] * w


def unpack_sym(v: np.ndarray, m: int) -> np.ndarray:
    """The symmetric ``m x m`` matrix of :func:`pack_sym`'s ``v``."""
    c, d, w = sym_packing(m)
    v = v / w
    Z = np.zeros((m, m))
    Z[c, d] = v
    Z[d, c] = v
    return Z
