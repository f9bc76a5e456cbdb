"""The choice of formulation, and building one LMI program.

``formulation="vertices"`` (:mod:`drake_sparse.lmi.vertex`): the LMIs at
the ``2**p`` vertices of the box, exact for the chosen controller class
(full ``W_j``). ``"cuts"`` (:mod:`drake_sparse.lmi.cuts`): the same LMIs at
a working set of vertices grown by an oracle over all of them, the vertex
form's optimum (full ``W_j`` up to ``FULL_W_MAX_VARIABLES``, structured
beyond). ``"multiplier"`` (:mod:`drake_sparse.lmi.multiplier`): one
LMI per condition over the whole box, size linear in ``p``, for a
controller with a rank-``r_j`` term per parameter and with the Young /
D-scaling bound: sufficient only, so its optimum is never below the vertex
form's. ``"auto"`` picks the vertex form up to
``AUTO_MAX_VERTEX_PARAMS`` = 6 parameters, the cuts form up to
``AUTO_MAX_CUTS_PARAMS`` = 8 and the multiplier form beyond (and logs its
pick).
Why 6: on the wing one vertex-form solve grows about 4x in time per
parameter, while the multiplier form stays cheap for a smallest gamma0 1
to 6 % higher; up to 64 vertices the exact form is still affordable,
beyond it is not (the figures: docs/performance.md, "Formulations").
The vertex form refuses more than ``MAX_VERTEX_PARAMETERS`` = 16
parameters outright.

Before a program is built its memory is estimated from its size (the
decision variables and the dense coefficient stack of every LMI,
:func:`estimate_program_bytes`) and a program above
:func:`program_memory_limit` is refused (:class:`ProgramTooLargeError`).
"""

import logging
import os
from collections.abc import Callable, Sequence
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike
from pydrake.solvers import SolverOptions

from drake_sparse.common.errors import (
    InvalidArgumentError,
    ProgramTooLargeError,
)
from drake_sparse.common.spec import FailureSpec
from drake_sparse.lmi.arguments import (
    check_common,
    check_positive,
    check_reductions,
    check_weights,
)
from drake_sparse.lmi.cuts import (
    EXHAUSTIVE_MAX_PARAMS,
    CutsBuilder,
    WorkingSet,
    shared_working_set,
    solve_cuts,
)
from drake_sparse.lmi.failures import (
    check_failure_formulation,
    failure_program_size,
    make_failure_builder,
)
from drake_sparse.lmi.multiplier import (
    build_multiplier_problem,
    multiplier_program_size,
)
from drake_sparse.lmi.pdlf import (
    AUTO_MAX_PDLF_PAIRS,
    PdlfCutsBuilder,
    build_pdlf_problem,
    check_pdlf_formulation,
    pdlf_active,
    pdlf_pairs,
    pdlf_program_size,
    solve_pdlf_cuts,
)
from drake_sparse.lmi.solve import (
    Attempt,
    CostOnly,
    LmiProblem,
    ProgramCache,
    Reductions,
    in_coordinates,
    solve_with_retries,
)
from drake_sparse.lmi.vertex import build_vertex_problem, vertex_program_size
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.parameter_factors import (
    ParameterFactor,
    check_factors,
    scaled_factors,
)
from drake_sparse.solvers.registry import (
    AUTO_SOLVERS,
    SOLVERS,
    get_solver,
    is_auto,
    resolve_auto,
)

_log = logging.getLogger(__name__)

FORMULATIONS = ("vertices", "multiplier", "cuts", "auto")

# "auto" uses the vertex form up to this many parameters (2**6 = 64 vertex
# LMIs), the vertex generation ("cuts", exact, with the full W_j) up to
# AUTO_MAX_CUTS_PARAMS, the multiplier form beyond (docs/performance.md,
# "Scaling": at p = 5 a cuts solve costs more than the vertex form's, whose
# solver sums the vertex blocks in compressed form; at p = 7 one vertex-form
# solve takes minutes; past p = 8 the cuts form uses the structured W_j and
# its rounds of solves cost more than the multiplier form's design).
AUTO_MAX_VERTEX_PARAMS = 6
AUTO_MAX_CUTS_PARAMS = 8

#: The most parameters the vertex form accepts (2**16 = 65,536 vertices).
#: Why 16: building the vertex LMIs costs about 2 ms per vertex on the
#: smallest plant (nx = 2, nu = 1: 0.5, 2.8 and 8.9 s at p = 8, 10, 12), so
#: at p = 16 the build alone takes minutes before a solver sees 2**16
#: bounded-real LMIs (one wing solve already took 157 s at p = 7, growing
#: about 4x per parameter); beyond it only the multiplier form is sensible,
#: and listing 2**40 vertices would never end.
MAX_VERTEX_PARAMETERS = 16

#: Environment variable: the largest estimated memory (bytes) of one LMI
#: program; default half the physical memory (:func:`program_memory_limit`).
MEMORY_LIMIT_ENV = "DRAKE_SPARSE_MAX_PROGRAM_BYTES"

# The estimate's allowance for the temporaries of the block assembly, in
# units of n * m_max**2 doubles (m_max the largest LMI). Calibrated with
# tracemalloc's peak over build_lmi_problem against the stored stacks (8 n
# sum m**2 bytes): vertex and multiplier forms, H-infinity and H2, nx = 20,
# 30, 40, 60, p = 0, 2, 4, and nz >> nx (nx = 10, nz = 150); the peak
# exceeded the stored stacks by 2.0 to 3.7 n m_max**2 doubles, so with 4
# the estimate is 1.0 to 1.4 times the measured peak.
_TEMPORARIES = 4




class LmiBuilder(Protocol):
    """What :func:`make_builder` returns: ``build(t, eps)``, the LmiProblem
    in the coordinates ``x = t x~`` with the margin ``eps``; ``factors``
    the multiplier form's parameter factors (None for the vertex form);
    ``reuse`` (where set) how its problems share a program with those of
    other weights (:class:`~drake_sparse.lmi.solve.CostOnly`)."""

    factors: Sequence[ParameterFactor] | None
    reuse: CostOnly | None

    def __call__(self, t: float, eps: float) -> LmiProblem: ...


def program_memory_limit() -> int:
    """The largest estimated memory of one LMI program, in bytes.

    Returns
    -------
    int
        ``$DRAKE_SPARSE_MAX_PROGRAM_BYTES`` when set (a positive integer),
        else half the physical memory (all of it is never available: the
        solver and the other processes need theirs).

    Raises
    ------
    ValueError
        When the environment variable is not a positive integer.
    """
    text = os.environ.get(MEMORY_LIMIT_ENV)
    if text is not None:
        try:
            value = int(text.strip())
        except ValueError:
            value = 0
        if value <= 0 or len(text.strip()) > 19:
            raise InvalidArgumentError(
                f"{MEMORY_LIMIT_ENV} must be a positive number of bytes, "
                f"got {text[:40]!r}")
        return value
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2


def estimate_program_bytes(n: int, blocks: list[tuple[int, int]]) -> int:
    """The estimated peak memory of building one LMI program.

    Parameters
    ----------
    n : int
        The length of the decision vector.
    blocks : list of tuple
        ``(size, count)``: ``count`` LMIs of ``size`` rows.

    Returns
    -------
    int
        Bytes: every LMI is a dense ``n x m x m`` stack of doubles
        (:class:`~drake_sparse.lmi.algebra.Affine`), all kept, plus the
        assembly's temporaries (see ``_TEMPORARIES``).

    Examples
    --------
    10 variables, two LMIs of 3 rows: 8 bytes x 10 x (2 x 3**2 stored +
    4 x 3**2 temporaries).

    >>> estimate_program_bytes(10, [(3, 2)])
    4320
    """
    stored = sum(int(count) * int(size) ** 2 for size, count in blocks)
    largest = max((int(size) for size, _ in blocks), default=0)
    return 8 * int(n) * (stored + _TEMPORARIES * largest**2)


def _gib(b):
    for unit, scale in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b / 2**20:.3g} MiB"


def check_program_size(model: AffineLpvModel, kind: str, n: int,
                       blocks: list[tuple[int, int]]) -> int:
    """Refuses a program too large to build (before building it).

    Parameters
    ----------
    model : AffineLpvModel
    kind : {"vertices", "multiplier"}
    n : int
        The length of its decision vector.
    blocks : list of tuple
        Its LMIs, ``(size, count)``.

    Returns
    -------
    int
        The estimate in bytes, when within :func:`program_memory_limit`.

    Raises
    ------
    ProgramTooLargeError
        With the estimate and the limit, in one line.
    """
    need = estimate_program_bytes(n, blocks)
    limit = program_memory_limit()
    _log.debug("%s LMI program: n = %d, estimated %d bytes (limit %d)",
               kind, n, need, limit)
    if need > limit:
        lmis = sum(c for _, c in blocks)
        largest = max(s for s, _ in blocks)
        raise ProgramTooLargeError(
            f"the {kind} LMI program of this model (nx = {model.nx}, nu = "
            f"{model.nu}, nz = {model.nz}, p = {model.num_params}: {n:,} "
            f"decision variables, {lmis:,} LMIs of up to {largest} rows) "
            f"needs an estimated {_gib(need)} to build, above the limit of "
            f"{_gib(limit)} ({MEMORY_LIMIT_ENV}, default half the physical "
            "memory); use a smaller model"
            + (" or formulation='cuts' (--formulation cuts: the vertex "
               "generation of the rate-bounded X(rho))"
               if kind == "vertices" and pdlf_active(model) else
               " or formulation='multiplier'" if kind == "vertices"
               and model.num_params else ""))
    return need


def resolve_formulation(model: AffineLpvModel | None,
                        formulation: str) -> str:
    """``"vertices"``, ``"multiplier"`` or ``"cuts"`` for ``formulation``
    (validated).

    Parameters
    ----------
    model : AffineLpvModel
        The plant.
    formulation : {"vertices", "multiplier", "cuts", "auto"}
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
        raise InvalidArgumentError(
            f"formulation must be one of {FORMULATIONS}, got "
                         f"{formulation!r}")
    if formulation == "auto":
        assert model is not None, "formulation='auto' needs the model"
        if model.num_params <= AUTO_MAX_VERTEX_PARAMS:
            picked = "vertices"
        elif model.num_params <= AUTO_MAX_CUTS_PARAMS:
            picked = "cuts"
        else:
            picked = "multiplier"
        _log.info("formulation='auto' picked %r for p = %d parameters",
                  picked, model.num_params)
        return picked
    if (formulation == "cuts" and model is not None
            and model.num_params > EXHAUSTIVE_MAX_PARAMS):
        _log.info("formulation='cuts' with p = %d > %d: the oracle proves "
                  "the box by branch and bound, which may not finish (the "
                  "point is then refused)", model.num_params,
                  EXHAUSTIVE_MAX_PARAMS)
    if (formulation == "vertices" and model is not None
            and model.num_params > MAX_VERTEX_PARAMETERS):
        raise InvalidArgumentError(
            f"formulation='vertices' (--formulation vertices) imposes the "
            f"LMIs at the 2**{model.num_params} = {2**model.num_params:,} "
            f"vertices of the box, above the {MAX_VERTEX_PARAMETERS} "
            "parameters it accepts; use formulation='multiplier' "
            "(--formulation multiplier), whose size is linear in p"
        )
    if formulation == "multiplier":
        assert model is not None, "formulation='multiplier' needs the model"
        if (model.depends_on_parameter("Bu")
                or model.depends_on_parameter("Du")):
            raise InvalidArgumentError(
                "formulation='multiplier' needs Bu and Du independent of "
                "rho (the model's vary); use formulation='vertices'"
            )
    return formulation


def make_builder(model: AffineLpvModel, *, formulation: str,
                 factors: Sequence[ParameterFactor] | None, norm: str,
                 gamma0: float, gamma_ub: float, alpha: np.ndarray,
                 selected: Sequence[int], pw: int, minimise_gamma0: bool,
                 reductions: Reductions,
                 failures: FailureSpec | None = None,
                 working_set: WorkingSet | None = None) -> LmiBuilder:
    """``build(t, eps)``: the LmiProblem in the coordinates ``x = t x~``
    with the margin ``eps``, in the resolved formulation (for ``"cuts"`` a
    :class:`~drake_sparse.lmi.cuts.CutsBuilder` on ``working_set``, by
    default the one shared by the model's solves; with ``failures``, the
    fault-tolerant problem of :mod:`drake_sparse.lmi.failures`)."""
    kind = resolve_formulation(model, formulation)
    if (formulation == "auto" and kind == "vertices" and pdlf_active(model)
            and pdlf_pairs(model) > AUTO_MAX_PDLF_PAIRS):
        # The parameter-dependent vertex form has 2**p * 2**k LMI blocks
        # (k bounded rates): the vertex generation beyond a few dozen.
        kind = "cuts"
        _log.info("formulation='auto' with rate bounds: the vertex "
                  "generation (%d (rho, d rho/dt) vertices)",
                  pdlf_pairs(model))
    # Rate bounds on the model: a parameter-dependent X (lmi.pdlf), in
    # the vertex form or the vertex generation.
    check_pdlf_formulation(model, kind)
    if failures is not None:
        # (Before any other form: the scenarios are posed in the vertex
        # form only, drake_sparse.lmi.failures.)
        check_failure_formulation(kind)
    if kind == "cuts" and pdlf_active(model) and failures is None:
        return cast(LmiBuilder, PdlfCutsBuilder(
            model, working_set=working_set, pw=pw, **dict(
                norm=norm, gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
                selected=selected, minimise_gamma0=minimise_gamma0)))
    if kind == "cuts":
        ws = working_set if working_set is not None else shared_working_set(
            model, norm, pw > 0)
        return cast(LmiBuilder, CutsBuilder(
            model, working_set=ws, norm=norm, gamma0=gamma0,
            gamma_ub=gamma_ub, alpha=alpha, selected=selected, pw=pw,
            minimise_gamma0=minimise_gamma0, reductions=reductions))
    kw: dict[str, Any] = dict(
        norm=norm, gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
        selected=selected, minimise_gamma0=minimise_gamma0,
        reductions=reductions)
    size: dict[str, Any] = dict(
        norm=norm, gamma0=gamma0, selected=selected,
        minimise_gamma0=minimise_gamma0, reductions=reductions)
    if failures is not None:
        check_failure_formulation(kind)
        if pdlf_active(model):
            raise InvalidArgumentError(
                "failures are posed with a constant X; the model's rate "
                "bounds ask for a parameter-dependent X(rho): give one or "
                "the other")
        check_program_size(model, kind, *failure_program_size(
            model, failures=failures, pw=pw, **size))
        tolerant = cast(LmiBuilder, make_failure_builder(
            model, failures=failures, formulation=kind, pw=pw, **kw))
        tolerant.factors = None
        return tolerant
    if kind == "vertices" and pdlf_active(model):
        check_program_size(model, kind, *pdlf_program_size(
            model, norm=norm, selected=selected, pw=pw,
            minimise_gamma0=minimise_gamma0))

        def build_pdlf(t: float, eps: float) -> LmiProblem:
            return build_pdlf_problem(in_coordinates(model, t), eps=eps,
                                      pw=pw, **kw)
        pd_builder = cast(LmiBuilder, build_pdlf)
        pd_builder.factors = None
        return pd_builder
    # The vertex and multiplier problems of other weights differ in their
    # cost only (LayoutOps.objective; tests/lmi/test_program_reuse.py).
    def cost(problem: LmiProblem) -> np.ndarray:
        return problem.layout.objective(
            norm=norm, gamma0=gamma0, alpha=alpha, selected=selected,
            minimise_gamma0=minimise_gamma0)[0]

    key = (kind, id(model), norm, gamma0, gamma_ub, tuple(selected), pw,
           minimise_gamma0, reductions)
    if kind == "vertices":
        # Before any LMI is built (issue 15, defect 19): nx = 300 once
        # asked for 30 GiB in the first dense stack.
        check_program_size(model, kind, *vertex_program_size(
            model, pw=pw, **size))
        def build(t: float, eps: float) -> LmiProblem:
            return build_vertex_problem(in_coordinates(model, t), eps=eps,
                                        pw=pw, **kw)
        builder = cast(LmiBuilder, build)
        builder.factors = None
        builder.reuse = CostOnly(key, cost, model)
        return builder
    # Without the factors (no multipliers) first: a lower bound that needs
    # no SVD of a huge model; then the exact count.
    check_program_size(model, kind, *multiplier_program_size(
        model, scheduled=pw > 0, factors=None, **size))
    given = factors
    factors = check_factors(model, factors)
    check_program_size(model, kind, *multiplier_program_size(
        model, scheduled=pw > 0, factors=factors, **size))

    def build_box(t: float, eps: float) -> LmiProblem:
        return build_multiplier_problem(
            in_coordinates(model, t), eps=eps, scheduled=pw > 0,
            factors=scaled_factors(factors, model.nx, t), **kw)
    builder = cast(LmiBuilder, build_box)
    builder.factors = factors
    # (Factors given by the caller: not part of the key, so no reuse.)
    builder.reuse = CostOnly(key, cost, model) if given is None else None
    return builder


def solve_formulation(build: LmiBuilder, name: str, options: SolverOptions,
                      on_failure: Callable[[], object] | None = None,
                      retries: bool = True,
                      programs: ProgramCache | None = None) -> Attempt:
    """Solves what :func:`make_builder` built: the vertex generation's cut
    loop (:func:`drake_sparse.lmi.cuts.solve_cuts`) for ``"cuts"``, else
    :func:`drake_sparse.lmi.solve.solve_with_retries`.

    Parameters
    ----------
    build : LmiBuilder
    name : str
        The solver.
    options : pydrake.solvers.SolverOptions
    on_failure : callable, optional
    retries : bool, optional
        As :func:`~drake_sparse.lmi.solve.solve_with_retries`'s.
    programs : ProgramCache, optional
        Programs kept across solves that differ in their weights only
        (used where the builder has a ``reuse``; the vertex and the
        multiplier forms).

    Returns
    -------
    Attempt
    """
    if isinstance(build, PdlfCutsBuilder):
        return solve_pdlf_cuts(build, name, options, on_failure=on_failure,
                               retries=retries)
    if isinstance(build, CutsBuilder):
        return solve_cuts(build, name, options, on_failure=on_failure,
                          retries=retries)
    return solve_with_retries(build, name, options, on_failure=on_failure,
                              retries=retries, programs=programs,
                              reuse=getattr(build, "reuse", None))


def resolve_solver(solver: str, model: AffineLpvModel | None,
                   formulation: str, norm: str = "hinf") -> str:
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


def lmi_margin_eps(solver: str = "clarabel") -> float:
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
        raise InvalidArgumentError(
            f"solver must be one of {list(SOLVERS)} or 'auto', "
                         f"got {solver!r}")
    return SOLVERS[solver].lmi_margin


def build_lmi_problem(model: AffineLpvModel, *, norm: str, gamma0: float,
                      gamma_ub: float, weights: ArrayLike | None = None,
                      actuators: Sequence[int] | None = None,
                      scheduled: bool = True, solver: str = "clarabel",
                      reductions: Reductions | None = None,
                      minimise_gamma0: bool = False,
                      formulation: str = "vertices",
                      factors: Sequence[ParameterFactor] | None = None,
                      ) -> LmiProblem:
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
