"""Low-rank factors of an LPV model's parameter dependence.

The multiplier formulation (:mod:`drake_sparse.lmi.multiplier`) needs
each parameter's coefficient factored as ``[[A_j, Bw_j], [Cz_j, Dw_j]] =
L_j R_j^T`` (rank ``r_j``; 1 per bar on the wing). :func:`parameter_factors`
computes the factors by SVD; :func:`check_factors` validates factors given
by the user; :func:`scaled_factors` moves them to the coordinates the
synthesis solves in.
"""

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "ParameterFactor",
    "check_factors",
    "parameter_factors",
    "scaled_factors",
]


@dataclass(frozen=True)
class ParameterFactor:
    """One parameter's coefficient ``[[A_j, Bw_j], [Cz_j, Dw_j]] = L R^T``.

    Attributes
    ----------
    L : numpy.ndarray, shape (nx + nz, r)
        Left factor (rows: ``x`` then ``z``).
    R : numpy.ndarray, shape (nx + nw, r)
        Right factor (rows: ``x`` then ``w``).
    """

    L: np.ndarray
    R: np.ndarray

    @property
    def rank(self) -> int:
        """The number of columns ``r``."""
        return self.L.shape[1]


def parameter_factors(
    model: AffineLpvModel, tol: float = 1e-10
) -> list[ParameterFactor]:
    """Low-rank factors of each parameter's coefficient matrices (by SVD).

    Parameters
    ----------
    model : AffineLpvModel
        The plant; ``Bu`` and ``Du`` must not depend on ``rho``.
    tol : float, optional
        Singular values below ``tol`` times the largest one of the same
        coefficient are dropped.

    Returns
    -------
    list of ParameterFactor
        One per parameter, ``L R^T = [[A_j, Bw_j], [Cz_j, Dw_j]]`` with the
        singular values split evenly between ``L`` and ``R``.

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=[np.zeros((2, 2)), np.diag([1.0, 0.0])],
    ...     Bu=np.ones((2, 1)), Bw=np.ones((2, 1)), Cz=np.eye(2),
    ...     Du=np.zeros((2, 1)), Dw=np.zeros((2, 1)),
    ...     rho_lower=[0.0], rho_upper=[1.0])
    >>> [f.rank for f in parameter_factors(m)]
    [1]
    """
    out = []
    for j in range(model.num_params):
        M = np.block([[model.A[1 + j], model.Bw[1 + j]],
                      [model.Cz[1 + j], model.Dw[1 + j]]])
        # The SVD of the nonzero rows and columns only (on the wing one
        # column of A_j): the same factors, at a fraction of the cost.
        rows = np.flatnonzero(np.any(M != 0, axis=1))
        cols = np.flatnonzero(np.any(M != 0, axis=0))
        L = np.zeros((M.shape[0], 0))
        R = np.zeros((M.shape[1], 0))
        if rows.size:
            U, s, Vt = np.linalg.svd(M[np.ix_(rows, cols)],
                                     full_matrices=False)
            keep = s > tol * s[0]
            sq = np.sqrt(s[keep])
            L = np.zeros((M.shape[0], int(keep.sum())))
            R = np.zeros((M.shape[1], int(keep.sum())))
            L[rows] = U[:, keep] * sq
            R[cols] = Vt[keep].T * sq
        out.append(ParameterFactor(L=L, R=R))
    return out


def check_factors(
    model: AffineLpvModel,
    factors: Iterable[ParameterFactor] | None,
    *,
    rtol: float = 1e-9,
) -> list[ParameterFactor]:
    """Validated factors (computed when None); a one-line error naming
    ``factors`` when they do not reproduce the model's coefficients."""
    if factors is None:
        return parameter_factors(model)
    nx, nz, nw = model.nx, model.nz, model.nw
    try:
        factors = [ParameterFactor(np.asarray(f.L, float).reshape(nx + nz, -1),
                                   np.asarray(f.R, float).reshape(nx + nw, -1))
                   for f in factors]
    except (AttributeError, TypeError, ValueError):
        raise InvalidArgumentError(
            f"factors must be a list of num_params = {model.num_params} "
            f"ParameterFactor(L, R) with L of nx + nz = {nx + nz} and R of "
            f"nx + nw = {nx + nw} rows"
        ) from None
    if len(factors) != model.num_params:
        raise InvalidArgumentError(
            f"factors must have num_params = {model.num_params}"
                         f" entries, got {len(factors)}")
    for j, f in enumerate(factors):
        M = np.block([[model.A[1 + j], model.Bw[1 + j]],
                      [model.Cz[1 + j], model.Dw[1 + j]]])
        if f.L.shape[1] != f.R.shape[1] or not np.allclose(
                f.L @ f.R.T, M, rtol=0, atol=rtol * max(1.0, np.abs(M).max())):
            raise InvalidArgumentError(
                f"factors[{j}]: L R^T does not reproduce [[A_j, Bw_j], "
                f"[Cz_j, Dw_j]] of parameter {j}"
            )
    return factors


def scaled_factors(
    factors: list[ParameterFactor], nx: int, t: float
) -> list[ParameterFactor]:
    """The factors in the coordinates ``x = t x~``: ``Bw/t`` and ``t Cz``
    give ``L_z -> t L_z`` and ``R_w -> R_w / t`` (``A_j`` unchanged)."""
    if t == 1.0:
        return factors
    out = []
    for f in factors:
        L, R = f.L.copy(), f.R.copy()
        L[nx:] *= t
        R[nx:] /= t
        out.append(ParameterFactor(L, R))
    return out
