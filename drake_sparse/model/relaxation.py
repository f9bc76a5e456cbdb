"""Relaxations of an actuator-set problem: a model frozen in its box.

:func:`is_relaxation` tells whether one model is another frozen at a
vertex of its parameter box (the LTI wing, ``k2 = 0``, is the LPV wing at
``rho = 0``). Then its LMIs are a subset of the other's, so its smallest
``gamma0`` with any actuator set is a lower bound for the other's:
:func:`drake_sparse.sparsity.subset_search.search_subsets` (``relaxation=``)
skips
the sets the relaxed search found infeasible.
"""

import numpy as np

from drake_sparse.model.lpv import AffineLpvModel

__all__ = ["is_relaxation"]


#: Above this many parameters only two corners of the box are tried (the
#: vertex form's own limit, drake_sparse.lmi.formulations.MAX_VERTEX_PARAMETERS:
#: listing 2**p vertices beyond it takes longer than the solves it saves).
MAX_SEARCHED_PARAMETERS = 16


def is_relaxation(
    relaxed: AffineLpvModel, model: AffineLpvModel, *, rtol: float = 1e-12
) -> bool:
    """Whether ``relaxed`` is ``model`` frozen at a vertex of its box.

    Then every LMI of ``relaxed`` (its one vertex) is one of ``model``'s
    (scheduled ``W(rho)`` or constant ``W`` alike: at one vertex both are
    one matrix), so with the same norm (and a ``gamma_ub`` at least as
    large) its smallest ``gamma0`` is at most ``model``'s for every
    actuator set.
    Checked on the matrices (to ``rtol`` of their largest entry), not
    assumed.

    Parameters
    ----------
    relaxed, model : AffineLpvModel

    Returns
    -------
    bool

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import AffineLpvModel
    >>> one = dict(Bu=np.ones((1, 1)), Bw=np.ones((1, 1)),
    ...            Cz=np.ones((1, 1)), Du=np.zeros((1, 1)),
    ...            Dw=np.zeros((1, 1)))
    >>> lpv = AffineLpvModel(A=[-np.ones((1, 1)), np.ones((1, 1))],
    ...                      rho_lower=[0.0], rho_upper=[0.5], **one)
    >>> is_relaxation(AffineLpvModel(A=-np.ones((1, 1)), **one), lpv)
    True
    >>> is_relaxation(AffineLpvModel(A=np.zeros((1, 1)), **one), lpv)
    False
    """
    if not (isinstance(relaxed, AffineLpvModel)
            and isinstance(model, AffineLpvModel)):
        return False
    if relaxed.num_params or (relaxed.nx, relaxed.nu, relaxed.nw,
                              relaxed.nz) != (model.nx, model.nu, model.nw,
                                              model.nz):
        return False
    frozen = relaxed.evaluate()
    names = ("A", "Bu", "Bw", "Cz", "Du", "Dw")
    if model.num_params <= MAX_SEARCHED_PARAMETERS:
        candidates = model.vertices()
    else:
        # Too many vertices to list (2**p): only the two corners where
        # every parameter is at one end (the wing's LTI model is its LPV
        # model at the lower corner, rho = 0). Not finding a relaxation
        # only costs solves: the caller then does not use the bound.
        candidates = np.array([model.rho_lower, model.rho_upper])
    for rho in candidates:
        at = model.evaluate(rho)
        if all(np.allclose(getattr(frozen, n), getattr(at, n), rtol=0.0,
                           atol=rtol * max(1.0, float(np.max(np.abs(
                               getattr(at, n)), initial=0.0))))
               for n in names):
            return True
    return False
