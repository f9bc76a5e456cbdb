"""The scheduling box: clipping rho into it and how far rho left it.

The LMIs certify the closed loop only for rho inside the design box
``[rho_lower, rho_upper]``, so the controller
(:mod:`drake_sparse.systems.controller`) evaluates its gain at the clipped rho
and
reports the excess. Both functions work for every Drake scalar type
(float, AutoDiffXd, Expression), as the controller is templated on it.

Examples
--------
>>> import numpy as np
>>> lo, hi = np.zeros(2), np.ones(2)
>>> clip_to_box(np.array([-0.5, 2.0]), lo, hi).tolist()
[0.0, 1.0]
>>> box_excess(np.array([-0.5, 2.0]), lo, hi).tolist()
[0.5, 1.0]
"""

import numpy as np
import pydrake.math as drake_math

__all__ = ["box_excess", "clip_to_box"]


def clip_to_box(rho: np.ndarray, lower: np.ndarray,
                upper: np.ndarray) -> np.ndarray:
    """Clips a parameter to a box, per entry, for any Drake scalar type.

    Parameters
    ----------
    rho : numpy.ndarray, shape (p,)
        Parameter value; dtype float, or object holding AutoDiffXd or
        Expression scalars.
    lower, upper : numpy.ndarray of float, shape (p,)
        The box.

    Returns
    -------
    numpy.ndarray, shape (p,)
        ``min(max(rho, lower), upper)`` entry by entry (same dtype as
        ``rho``). ``pydrake.math.min``/``max`` keep AutoDiffXd derivatives
        (zero outside the box) and build symbolic ``min``/``max`` for
        Expression.
    """
    if rho.dtype != object:
        return np.clip(rho, lower, upper)
    return np.array(
        [
            drake_math.min(drake_math.max(r, lo), hi)
            for r, lo, hi in zip(rho, lower, upper, strict=True)
        ],
        dtype=object,
    )


def box_excess(rho: np.ndarray, lower: np.ndarray,
               upper: np.ndarray) -> np.ndarray:
    """How far a parameter lies outside a box, per entry.

    Parameters
    ----------
    rho : numpy.ndarray, shape (p,)
        Parameter value (float or object dtype, as in :func:`clip_to_box`).
    lower, upper : numpy.ndarray of float, shape (p,)
        The box.

    Returns
    -------
    numpy.ndarray, shape (p,)
        ``max(0, rho - upper, lower - rho)``: 0 inside the box, otherwise
        the distance to the nearest face.
    """
    if rho.dtype != object:
        return np.maximum(0.0, np.maximum(rho - upper, lower - rho))
    return np.array(
        [
            drake_math.max(drake_math.max(r - hi, lo - r), 0.0)
            for r, lo, hi in zip(rho, lower, upper, strict=True)
        ],
        dtype=object,
    )
