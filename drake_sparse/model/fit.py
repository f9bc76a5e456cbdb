"""An affine LPV model fitted to LTI models at sampled parameters.

:func:`lpv_from_samples` fits ``M(rho) = M0 + sum_j rho_j M_j`` to every
matrix by least squares and refuses the fit, giving the residual, when the
dependence is not affine. :func:`drake_sparse.systems.from_drake.
lpv_from_drake_system` uses it on linearisations of a Drake System; any
other source of LTI models (python-control, a finite-element code) can
too. numpy only.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.model.lpv import MATRIX_NAMES, AffineLpvModel
from drake_sparse.model.model_dict import MAX_ENTRY_MAGNITUDE

__all__ = ["lpv_from_samples"]


def lpv_from_samples(
    rhos: Any,
    models: Sequence[Any],
    *,
    rho_lower: ArrayLike,
    rho_upper: ArrayLike,
    parameter_names: Sequence[str] | None = None,
    tol: float = 1e-8,
    name: str = "",
) -> AffineLpvModel:
    """An affine LPV model fitted to LTI models at sampled parameters.

    Every entry of every matrix is fitted as ``M0 + sum_j rho_j M_j`` by
    least squares over the samples.

    Parameters
    ----------
    rhos : array_like, shape (N, p)
        The parameter values; at least ``p + 2`` that are not all on one
        affine hyperplane (so that a non-affine dependence can show; the
        vertices of the box and its centre will do).
    models : sequence of AffineLpvModel or LtiMatrices
        LTI models (``num_params = 0``) at those values, of one shape.
    rho_lower, rho_upper : array_like, shape (p,)
        The box of the LPV model.
    tol : float, optional
        Largest accepted residual of the fit, relative to the largest entry
        of that matrix over the samples (or absolute when that is below 1).

    Returns
    -------
    AffineLpvModel

    Raises
    ------
    ValueError
        When the dependence is not affine beyond ``tol``: the message gives
        the matrix, the entry, the sample and the residual.

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import LtiMatrices
    >>> def at(r):  # A = -1 - 2 r, affine
    ...     return LtiMatrices(A=np.array([[-1.0 - 2 * r]]), Bu=np.eye(1),
    ...         Bw=np.eye(1), Cz=np.eye(1), Du=np.zeros((1, 1)),
    ...         Dw=np.zeros((1, 1)))
    >>> m = lpv_from_samples([[0.0], [0.5], [1.0]], [at(0), at(.5), at(1)],
    ...                      rho_lower=[0.0], rho_upper=[1.0])
    >>> np.round(m.A[:, 0, 0], 12)
    array([-1., -2.])
    """
    R = np.asarray(rhos, dtype=float)
    if R.ndim != 2 or len(R) != len(models):
        raise InvalidArgumentError(
            f"rhos must have shape (N, p) with N = len(models) = "
            f"{len(models)}, got {R.shape}"
        )
    p = R.shape[1]
    X = np.hstack([np.ones((len(R), 1)), R])
    if len(R) < p + 2 or np.linalg.matrix_rank(X) < p + 1:
        raise InvalidArgumentError(
            f"need at least p + 2 = {p + 2} samples spanning the box to fit "
            f"and check an affine model, got {len(R)}"
        )
    mats = []
    for m in models:
        if isinstance(m, AffineLpvModel):
            if m.num_params:
                raise InvalidArgumentError(
                    "models must be LTI (num_params = 0)"
                )
            m = m.evaluate()
        mats.append(m)
    coeffs = {}
    for key in MATRIX_NAMES:
        Y = np.stack([np.asarray(getattr(m, key), dtype=float)
                      for m in mats])
        if any(np.shape(getattr(m, key)) != Y.shape[1:] for m in mats):
            raise InvalidArgumentError(
                f"{key} has different shapes across samples"
            )
        _check_samples(key, Y, R)
        flat = Y.reshape(len(R), -1)
        theta = np.linalg.lstsq(X, flat, rcond=None)[0]
        res = np.abs(X @ theta - flat)
        scale = max(1.0, float(np.max(np.abs(flat))) if flat.size else 1.0)
        if res.size and res.max() > tol * scale:
            s, e = np.unravel_index(int(np.argmax(res)), res.shape)
            entry = np.unravel_index(e, Y.shape[1:])
            raise InvalidArgumentError(
                f"{key}{list(map(int, entry))} is not affine in rho: the "
                f"least-squares fit misses sample {int(s)} (rho = "
                f"{R[s].tolist()}) by {res.max():.3g} (tol {tol:g} x "
                f"scale {scale:.3g})"
            )
        # Exact zeros stay zeros (depends_on_parameter stays meaningful).
        theta[np.abs(theta) <= tol * scale * 1e-3] = 0.0
        coeffs[key] = theta.reshape(p + 1, *Y.shape[1:])
    return AffineLpvModel(
        **coeffs, rho_lower=rho_lower, rho_upper=rho_upper,
        parameter_names=parameter_names, name=name,
    )


def _check_samples(key, Y, R):
    """Refuses a sample of matrix ``key`` with a non-finite entry or one
    above :data:`~drake_sparse.model.model_dict.MAX_ENTRY_MAGNITUDE`, before the
    least
    squares (which would overflow with a RuntimeWarning and blame the fit).
    """
    for s, M in enumerate(Y):
        if not np.all(np.isfinite(M)):
            raise InvalidArgumentError(
                f"{key} of sample {s} (rho = {R[s].tolist()}) has non-finite "
                "entries (nan or inf)"
            )
        if M.size and np.max(np.abs(M)) > MAX_ENTRY_MAGNITUDE:
            raise InvalidArgumentError(
                f"{key} of sample {s} (rho = {R[s].tolist()}) has an entry "
                f"of magnitude {np.max(np.abs(M)):.3g}, above "
                f"{MAX_ENTRY_MAGNITUDE:.0e} (its products in the LMIs would "
                "overflow float64)"
            )
