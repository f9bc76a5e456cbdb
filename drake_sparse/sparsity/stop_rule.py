"""The reweighting's "settled" test: which ``gamma_i`` are still falling.

Split out of :mod:`drake_sparse.sparsity.reweighting` (whose module docstring
states the stop rule). Reweighting is a majorise-minimise scheme for the
log penalty ``sum_i log(eps + gamma_i)`` (Candes, Wakin and Boyd, 2008,
Sec. 2.3): as an entry falls its weight ``1 / (eps + gamma_i)`` grows, so
an entry being driven to zero falls faster and faster, while one
converging to a positive value falls ever slower.
"""

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["still_falling"]


def still_falling(trail: Sequence[np.ndarray], candidates: Sequence[int], *,
                  prune_threshold: float, horizon: int,
                  tol: float) -> list[int]:
    """The candidates whose ``gamma_i`` is still on its way out.

    Parameters
    ----------
    trail : list of numpy.ndarray
        Gamma of the last two or three solves, oldest first.
    candidates : list of int
        The active actuators that may still be removed.
    prune_threshold : float
        The removal threshold on ``gamma_i``.
    horizon : int
        Solves ahead of the constant-rate projection.
    tol : float
        A relative fall below ``tol`` per solve is not a fall.

    Returns
    -------
    list of int
        Those falling fast enough to reach ``prune_threshold`` within
        ``horizon`` solves at their current rate, or falling at an
        accelerating rate (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> kw = dict(prune_threshold=1e-3, horizon=20, tol=1e-3)
    >>> # Actuator 1 of the 5-bar LPV wing (multiplier form), solves 1-3:
    >>> # 34.4, 30.24, 24.73 (ratios 0.88, 0.82): accelerating.
    >>> still_falling([np.array([34.4]), np.array([30.24]), np.array([24.73])],
    ...          [0], **kw)
    [0]
    >>> # The LTI wing's actuator 4 at sqrt(gamma_UB) = 8, solves 4-6:
    >>> # 0.8879, 0.7031, 0.5843 (ratios 0.79, 0.83): converging to 0.21.
    >>> still_falling([np.array([0.8879]), np.array([0.7031]),
    ...           np.array([0.5843])], [0], **kw)
    []
    """
    g, prev = trail[-1], trail[-2]
    older = trail[-3] if len(trail) >= 3 else None
    slow = math.log1p(-tol)
    out = []
    for i in candidates:
        if not (0 < g[i] < prev[i]):
            continue
        step = math.log(g[i] / prev[i])  # < 0
        if math.log(prune_threshold / g[i]) / step <= horizon:
            out.append(i)  # reaches the threshold at its current rate
        elif older is not None and older[i] > 0 and step < math.log(
                prev[i] / older[i]) < slow:
            out.append(i)  # fell in both solves, faster in the last
    return out
