"""The choice of formulation, and building one LMI program.

``formulation="vertices"`` (:mod:`drake_sparse.lmi.vertex`): the LMIs at
the ``2**p`` vertices of the box, exact for the chosen controller class
(full ``W_j``). ``"multiplier"`` (:mod:`drake_sparse.lmi.multiplier`): one
LMI per condition over the whole box, size linear in ``p``, for a
controller with a rank-``r_j`` term per parameter and with the Young /
D-scaling bound: sufficient only, so its optimum is never below the vertex
form's. ``"auto"`` picks the vertex form up to
``AUTO_MAX_VERTEX_PARAMS`` = 6 parameters and the multiplier form beyond.
Why 6: on the wing one vertex-form solve grows about 4x in time per
parameter, while the multiplier form stays cheap for a smallest gamma0 1
to 6 % higher; up to 64 vertices the exact form is still affordable,
beyond it is not (the figures: docs/performance.md, "Formulations").
"""

from drake_sparse.lmi.arguments import (
    check_common,
    check_positive,
    check_reductions,
    check_weights,
)
from drake_sparse.lmi.multiplier import build_multiplier_problem
from drake_sparse.lmi.solve import in_coordinates
from drake_sparse.lmi.vertex import build_vertex_problem
from drake_sparse.model.parameter_factors import check_factors, scaled_factors
from drake_sparse.solvers.registry import (
    AUTO_SOLVERS,
    SOLVERS,
    get_solver,
    is_auto,
    resolve_auto,
)

FORMULATIONS = ("vertices", "multiplier", "auto")

# "auto" uses the vertex form up to this many parameters (2**6 = 64 vertex
# LMIs), the multiplier form beyond.
AUTO_MAX_VERTEX_PARAMS = 6


def resolve_formulation(model, formulation):
    """``"vertices"`` or ``"multiplier"`` for ``formulation`` (validated).

    Parameters
    ----------
    model : AffineLpvModel
        The plant.
    formulation : {"vertices", "multiplier", "auto"}
        The requested formulation.

    Returns
    -------
    str

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
    ...     Bw=np.ones((1, 1)), Cz=np.ones((1, 1)), Du=np.zeros((1, 1)),
    ...     Dw=np.zeros((1, 1)))
    >>> resolve_formulation(m, "auto")
    'vertices'
    """
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got "
                         f"{formulation!r}")
    if formulation == "auto":
        return ("vertices" if model.num_params <= AUTO_MAX_VERTEX_PARAMS
                else "multiplier")
    if formulation == "multiplier" and (model.depends_on_parameter("Bu")
                                        or model.depends_on_parameter("Du")):
        raise ValueError(
            "formulation='multiplier' needs Bu and Du independent of rho "
            "(the model's vary); use formulation='vertices'"
        )
    return formulation


def make_builder(model, *, formulation, factors, norm, gamma0, gamma_ub,
                 alpha, selected, pw, minimise_gamma0, reductions):
    """``build(t, eps)``: the LmiProblem in the coordinates ``x = t x~``
    with the margin ``eps``, in the resolved formulation."""
    kind = resolve_formulation(model, formulation)
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
              selected=selected, minimise_gamma0=minimise_gamma0,
              reductions=reductions)
    if kind == "vertices":
        def build(t, eps):
            return build_vertex_problem(in_coordinates(model, t), eps=eps,
                                        pw=pw, **kw)
        build.factors = None
        return build
    factors = check_factors(model, factors)

    def build(t, eps):
        return build_multiplier_problem(
            in_coordinates(model, t), eps=eps, scheduled=pw > 0,
            factors=scaled_factors(factors, model.nx, t), **kw)
    build.factors = factors
    return build


def resolve_solver(solver, model, formulation, norm="hinf"):
    """The solver name for ``solver`` (``"auto"`` resolved by formulation
    and norm: :func:`drake_sparse.solvers.registry.resolve_auto`).

    Parameters
    ----------
    solver : str
        A solver name or ``"auto"``.
    model : AffineLpvModel
    formulation : {"vertices", "multiplier", "auto"}
    norm : {"hinf", "h2"}, optional

    Returns
    -------
    str

    See Also
    --------
    drake_sparse.sparsity.subset_search.configured_solver : a configuration's
        ``"default"`` (the study's, the sweep's), resolved before this.

    Examples
    --------
    >>> resolve_solver("auto", None, "vertices", "h2"), resolve_solver(
    ...     "scs", None, "vertices")
    ('cvxopt', 'scs')
    """
    if is_auto(solver):
        formulation = resolve_formulation(model, formulation)
    return resolve_auto(solver, formulation, norm)


def lmi_margin_eps(solver="clarabel"):
    """The relative LMI margin ``eps`` used with ``solver``.

    Every LMI ``M < 0`` is posed as ``M <= -delta I`` with ``delta = eps *
    max(1, largest |entry| of the problem's LMI data)``.

    Parameters
    ----------
    solver : str, optional
        A solver name (see :func:`available_solvers`).

    Returns
    -------
    float

    Examples
    --------
    >>> lmi_margin_eps("clarabel")
    1e-07
    """
    if solver == "auto":
        # Every solver "auto" picks has the same margin (1e-7).
        solver = AUTO_SOLVERS["vertices", "h2"]
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)} or 'auto', "
                         f"got {solver!r}")
    return SOLVERS[solver].lmi_margin


def build_lmi_problem(model, *, norm, gamma0, gamma_ub, weights=None,
                      actuators=None, scheduled=True, solver="clarabel",
                      reductions=None, minimise_gamma0=False,
                      formulation="vertices", factors=None):
    """The LMI program that :func:`solve_sparse_lmi` solves first.

    The same arguments as :func:`solve_sparse_lmi` (``solver`` only sets
    the margin); with ``minimise_gamma0=True`` the program of
    :func:`minimum_gamma0` (``gamma0`` is then ignored).

    Returns
    -------
    LmiProblem
        Its ``lmis`` (names, margins ``delta``), ``to_program()`` and
        ``violations(v)`` (the numpy check).

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
    ...     Bw=np.ones((1, 1)), Cz=np.ones((1, 1)), Du=np.zeros((1, 1)),
    ...     Dw=np.zeros((1, 1)))
    >>> p = build_lmi_problem(m, norm="hinf", gamma0=2.0, gamma_ub=10.0)
    >>> [lmi.name for lmi in p.lmis][0]
    'bounded-real LMI at vertex 0'
    """
    selected, pw = check_common(model, norm, actuators, scheduled)
    gamma0 = 1.0 if minimise_gamma0 else check_positive("gamma0", gamma0)
    gamma_ub = check_positive("gamma_ub", gamma_ub, allow_inf=True)
    alpha = check_weights(weights, model.nu, selected, actuators)
    backend = get_solver(solver)
    build = make_builder(
        model, formulation=formulation, factors=factors, norm=norm,
        gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha, selected=selected,
        pw=pw, minimise_gamma0=bool(minimise_gamma0),
        reductions=check_reductions(reductions))
    return build(1.0, backend.lmi_margin)
