"""Parallel columns of a PSD block's coefficients, for the Schur complement.

A block's Schur complement contribution is ``C^T T C``
(:mod:`drake_sparse.cvxopt_kkt`). When ``C[:, k] = s_k C[:, b_k]`` for a
set of base columns ``b``, ``C = Cb D`` with ``D[b_k, k] = s_k`` and
``C^T T C = D^T (Cb^T T Cb) D``: the product costs as many base columns as
there are. In the vertex form of the scheduled design the controller
``W(rho) = W_0 + sum_j rho_j W_j`` enters vertex ``v``'s LMI through
``W_0 + sum_j rho_vj W_j``: the columns of ``W_j`` are ``rho_vj`` times
those of ``W_0`` (the detection below is generic: it knows no
formulation).
"""

import numpy as np
import scipy.sparse as sp

__all__ = ["parallel_columns"]

# Two normalised columns are the same when they differ by at most this,
# relative to the larger entry of the base column.
_RTOL = 1e-12


def parallel_columns(C, rtol=_RTOL):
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
        raise ValueError("C has a zero column")
    classes = {}  # row pattern -> [(base index, normalised values)]
    keep, base, scale = [], np.empty(n, int), np.empty(n)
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
