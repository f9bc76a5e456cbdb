"""Theorems 1 and 2 as LMIs in Drake's MathematicalProgram.

This is the "LMI synthesis" stage of the pipeline. For an
:class:`~drake_sparse.lpv.AffineLpvModel` over its parameter box it finds a
state feedback ``u = K(rho) x`` with ``K(rho) = W(rho) X^-1`` that meets a
closed-loop H-infinity (Theorem 1) or H2 (Theorem 2) bound ``gamma0`` from
``w`` to ``z`` while minimising the weighted l1 norm ``alpha^T Gamma`` of the
per-actuator bounds ``||G_{w -> u_i}||_H2 < sqrt(gamma_i)``.

The public entry points are here; the work is split by job:
:mod:`drake_sparse.lmi_algebra` (affine matrix functions, block assembly),
:mod:`drake_sparse.vertex_lmis` (the LMIs at the ``2**p`` vertices),
:mod:`drake_sparse.lmi_solve` (to MathematicalProgram, solver options, the
numpy check of every LMI at the returned point, retries) and
:mod:`drake_sparse.lmi_errors`.

Conventions and corrections to the paper:

- ``He(M) = M + M^T``. The paper defines ``sym(M) = (M + M^T) / 2``; with
  that factor the LMIs are not the bounded-real lemma: ``sym`` in place of
  ``He`` is the same as halving ``A`` and ``Bu``. Its LMIs with ``gamma0``
  hold only where the closed loop has norm below ``gamma0 / 2``
  (H-infinity; ``gamma0 / sqrt(2)`` for H2): the stated bound is off by
  that factor and the smallest feasible ``gamma0`` is twice (sqrt(2) times)
  the Riccati optimum, which the He form reaches (checked against Riccati
  in ``tests/test_synthesis.py``).
- Theorem 2's per-actuator block uses ``row_i(W)`` (the paper writes ``W``).
- Theorem 1's Gramian bound is a constraint of its own when ``gamma0 > 1``:
  there Theorem 1's optimum can exceed the plain state-feedback H-infinity
  optimum (the Riccati one), which it equals when that optimum is below 1.

After the first solver failure the minimum-gamma0 problem is solved to tell
an infeasible specification (:class:`InfeasibleSpecificationError`) from a
numerical failure (:class:`SolverFailureError`).
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from drake_sparse.formulations import (
    FORMULATIONS,
    build_lmi_problem,
    lmi_margin_eps,
    make_builder,
    resolve_solver,
)
from drake_sparse.lmi_args import (
    _check_common,
    _check_positive,
    _check_reductions,
    _check_weights,
)
from drake_sparse.lmi_errors import (
    InfeasibleSpecificationError,
    LooseSpecificationError,
    SolverFailureError,
    SolverUnavailableError,
)
from drake_sparse.lmi_solve import (
    _INFEASIBLE,
    LmiProblem,
    Reductions,
    _failure,
    _make_solver,
    _options,
    available_solvers,
    solve_with_retries,
)
from drake_sparse.multiplier_lmis import (
    ParameterFactor,
    multiplier_data,
    parameter_factors,
)

__all__ = [
    "FORMULATIONS",
    "InfeasibleSpecificationError",
    "LooseSpecificationError",
    "LmiProblem",
    "LmiSolution",
    "ParameterFactor",
    "Reductions",
    "SolverFailureError",
    "SolverUnavailableError",
    "available_solvers",
    "build_lmi_problem",
    "lmi_margin_eps",
    "minimum_gamma0",
    "minimum_gamma0_design",
    "parameter_factors",
    "solve_sparse_lmi",
]

@dataclass
class LmiSolution:
    """The solution of one LMI synthesis problem (Theorem 1 or 2).

    Attributes
    ----------
    X : numpy.ndarray, shape (nx, nx)
        The common Lyapunov matrix (symmetric positive definite).
    W : numpy.ndarray, shape (1 + p, nu, nx)
        ``W(rho) = W[0] + sum_j rho_j W[1 + j]``; ``p = 0`` for a robust
        (``scheduled=False``) or LTI design. Rows of unselected actuators are
        exactly zero.
    gammas : numpy.ndarray, shape (nu,)
        Per-actuator bounds: ``||G_{w -> u_i}||_H2 < sqrt(gammas[i])`` over
        the box; 0 for unselected actuators.
    Z : numpy.ndarray or None
        The H2 output matrix ``Z`` (``nz x nz``), or None for H-infinity.
    objective : float
        ``alpha^T Gamma`` with the weights as given.
    norm : str
        ``"hinf"`` or ``"h2"``.
    gamma0 : float
        The performance bound imposed.
    gamma_ub : float
        The upper bound imposed on every ``gamma_i``.
    actuators : list of int
        The selected (0-based) actuators.
    scheduled : bool
        Whether ``W`` depends on ``rho``.
    solver : str
        The solver name.
    status : str
        The solver's status string.
    solver_time : float
        Time inside the solver [s] (as the solver reports it, else the time
        of ``Solve``), summed over the attempts when a retry was needed.
    wall_time : float
        Time of the whole call [s], building the program and checking the
        answer included.
    num_variables : int
        Decision variables in the program.
    num_lmi_constraints : int
        LMI constraints in the program.
    iterations : int or None
        Solver iterations of the successful attempt, when the solver
        reports them.
    scaling : float
        The state scaling ``t`` of the attempt that succeeded (the LMIs were
        solved in the coordinates ``x = t x~``; 1.0 if no retry was
        needed). ``X``, ``W`` and ``Z`` are always in the model's own
        coordinates.
    formulation : str
        ``"vertices"`` or ``"multiplier"`` (the one used).
    multipliers : dict or None
        For the multiplier formulation, what its certificate needs, in the
        model's coordinates: ``center``, ``half_width`` (the box), ``L``,
        ``R`` (the parameter factors), ``V`` (``W_j = V_j R_xj^T``), ``W_c``,
        ``eliminated`` (the bounded-real LMI's ``w`` block eliminated) and
        ``lmis`` (per LMI: ``name``, ``rows``, ``actuator``, ``implied``,
        ``terms`` and ``S``, the multipliers by parameter); see
        :mod:`drake_sparse.multiplier_lmis`. None for the vertex form.
    """

    X: np.ndarray
    W: np.ndarray
    gammas: np.ndarray
    Z: np.ndarray | None
    objective: float
    norm: str
    gamma0: float
    gamma_ub: float
    actuators: list
    scheduled: bool
    solver: str
    status: str
    solver_time: float
    wall_time: float
    num_variables: int
    num_lmi_constraints: int
    iterations: int | None
    scaling: float
    formulation: str = "vertices"
    multipliers: dict | None = None

    def gain(self, rho=()):
        """The gain ``K(rho) = W(rho) X^-1``, shape ``(nu, nx)``.

        Parameters
        ----------
        rho : array_like, shape (p,)
            Parameter value, ``p = W.shape[0] - 1`` (empty for a robust or
            LTI design). It is used as given, not clipped to the box.

        Returns
        -------
        numpy.ndarray, shape (nu, nx)
        """
        r = np.asarray(rho, dtype=float).reshape(-1)
        if r.size != self.W.shape[0] - 1:
            raise ValueError(
                f"rho must have {self.W.shape[0] - 1} entries, got {r.size}"
            )
        Wr = self.W[0] + np.tensordot(r, self.W[1:], axes=1)
        return np.linalg.solve(self.X, Wr.T).T


def minimum_gamma0(model, *, norm, gamma_ub, actuators=None, scheduled=True,
                   solver="auto", reductions=None, formulation="vertices",
                   factors=None):
    """The smallest ``gamma0`` achievable with every ``gamma_i <= gamma_ub``.

    Solves Theorem 1 with ``gamma0`` as a decision variable in the
    un-eliminated bounded-real LMI (which is affine in ``gamma0``), or
    Theorem 2 minimising ``tr(Z)``, keeping the Gramian bound and the
    per-actuator blocks.

    Parameters
    ----------
    model : AffineLpvModel
        The plant.
    norm : {"hinf", "h2"}
        The performance norm.
    gamma_ub : float
        Upper bound on every ``gamma_i`` (``inf`` allowed: no bound).
    actuators : sequence of int, optional
        The 0-based actuators allowed (default: all).
    scheduled : bool, optional
        Scheduled ``W(rho)`` (default) or constant ``W``.
    solver : str, optional
        A Drake SDP solver name (see :func:`available_solvers`).
    reductions : Reductions, optional
        The exact reductions to apply (default: all).
    formulation : {"vertices", "multiplier", "auto"}, optional
        As in :func:`solve_sparse_lmi`.
    factors : list of ParameterFactor, optional
        As in :func:`solve_sparse_lmi`.

    Returns
    -------
    float
        The infimum of ``gamma0`` up to the solver's accuracy and the LMI
        margin: the value is that of a point meeting every LMI with the
        margin, so designs exist for every larger ``gamma0``. Where the
        infimum is approached only as ``X`` turns singular, the margin
        (``X >= delta I``) raises it by up to a few percent.

    Raises
    ------
    InfeasibleSpecificationError
        With ``bound="gamma_ub"`` when no design meets the constraints.
    SolverFailureError
        When the solver fails numerically.
    ValueError
        For invalid arguments.
    """
    return _minimum_attempt(
        model, norm=norm, gamma_ub=gamma_ub, actuators=actuators,
        scheduled=scheduled, solver=solver, reductions=reductions,
        formulation=formulation, factors=factors)[1]


def _minimum_attempt(model, *, norm, gamma_ub, actuators, scheduled, solver,
                     reductions, formulation, factors):
    """The minimum-gamma0 solve: (attempt, gamma0, selected, build, name)."""
    selected, pw = _check_common(model, norm, actuators, scheduled)
    gamma_ub = _check_positive("gamma_ub", gamma_ub, allow_inf=True)
    reductions = _check_reductions(reductions)
    name, _ = _make_solver(resolve_solver(solver, model, formulation))
    build = make_builder(
        model, formulation=formulation, factors=factors, norm=norm,
        gamma0=1.0, gamma_ub=gamma_ub, alpha=np.ones(len(selected)),
        selected=selected, pw=pw, minimise_gamma0=True,
        reductions=reductions)
    att = solve_with_retries(build, name, _options(name, None))
    if att.v is None and att.result in _INFEASIBLE:
        raise InfeasibleSpecificationError(
            f"gamma_ub = {gamma_ub:g} is infeasible: no {norm} design with "
            f"every gamma_i <= gamma_ub (actuators {selected}) meets the "
            f"Gramian bound and per-actuator LMIs for any gamma0 (the "
            f"solver reports {att.status!r}); increase gamma_ub or add "
            f"actuators",
            bound="gamma_ub",
            requested=gamma_ub,
        )
    if not att.ok:
        raise _failure(name, att, "minimum gamma0")
    # This is a gamma0 of a point that satisfies every LMI with the margin:
    # achievable. When the infimum is approached only as X turns singular
    # (the wing's H2 with z = x), the margin X >= delta I moves it (there
    # 0.0844 against 0.0808 with a 100x smaller margin).
    best = _gamma0_of(att, norm)
    # (CVXOPT's AlmostSolved is its pivot-loss stop, relative gap at most
    # 5e-5: no second opinion, which would be a Clarabel solve, 16x slower
    # on the programs that need CVXOPT.)
    if name == "clarabel" and att.status.startswith("AlmostSolved"):
        # An AlmostSolved minimum is feasible but may be far from optimal
        # (the 5-bar LPV wing, H-infinity: faer stopped at 0.0763 where
        # qdldl reaches 0.0665). Ask qdldl too and keep the smaller
        # achievable value; the subset search reads feasibility off it.
        again = solve_with_retries(
            build, name, _options(name, {"direct_solve_method": "qdldl"}))
        if again.ok and _gamma0_of(again, norm) < best:
            att, best = again, _gamma0_of(again, norm)
    return att, best, selected, build, name


def minimum_gamma0_design(model, *, norm, gamma0, gamma_ub, actuators=None,
                          scheduled=True, solver="auto", reductions=None,
                          formulation="vertices", factors=None):
    """A point of the minimum-``gamma0`` problem, as a design for ``gamma0``.

    The l1 problem of :func:`solve_sparse_lmi` can fail numerically close
    to a set's smallest ``gamma0`` (the 5-bar LPV wing, H-infinity,
    actuators {1, 3, 4}: minimum 0.1469, and every Clarabel solve at 0.15
    ends in NumericalError) while the minimum-``gamma0`` problem solves.
    Its point meets every LMI with ``gamma0_min < gamma0`` in place of
    ``gamma0``, so the same ``X``, ``W``, ``Gamma`` (and ``Z``) meet them
    with ``gamma0`` (the bounded-real LMI's ``-gamma I`` blocks and the H2
    bound ``tr Z < gamma0**2`` only get looser): a design for the
    specification, not l1-optimal in ``Gamma`` (each ``gamma_i <=
    gamma_ub`` only). Certify it as any other
    (:func:`drake_sparse.certify.certify_design`).

    Parameters are those of :func:`minimum_gamma0`, plus ``gamma0``.

    Returns
    -------
    LmiSolution
        With ``gamma0`` the requested bound and ``status`` saying it is a
        minimum-gamma0 point.

    Raises
    ------
    InfeasibleSpecificationError
        When the set's smallest ``gamma0`` is not below ``gamma0``.
    SolverFailureError
        When the minimum-gamma0 solve fails too.
    """
    t_start = time.perf_counter()
    gamma0 = _check_positive("gamma0", gamma0)
    att, g, selected, build, name = _minimum_attempt(
        model, norm=norm, gamma_ub=gamma_ub, actuators=actuators,
        scheduled=scheduled, solver=solver, reductions=reductions,
        formulation=formulation, factors=factors)
    if not g < gamma0:
        raise InfeasibleSpecificationError(
            f"gamma0 = {gamma0:g} is infeasible for actuators {selected}: "
            f"the smallest achievable is {g:.6g}",
            bound="gamma0", requested=gamma0, feasible_gamma0=g)
    return _solution(
        att, build, alpha=np.ones(len(selected)), norm=norm, gamma0=gamma0,
        gamma_ub=float(gamma_ub), selected=selected, scheduled=scheduled,
        name=name, t_start=t_start,
        status=f"{att.status} (minimum-gamma0 point, gamma0 {g:.6g})")


def _solution(att, build, *, alpha, norm, gamma0, gamma_ub, selected,
              scheduled, name, t_start, status):
    """The LmiSolution of a successful attempt."""
    X, W, gammas, Z = att.unpack()
    return LmiSolution(
        X=X, W=W, gammas=gammas, Z=Z,
        objective=float(alpha @ gammas[selected]), norm=norm,
        gamma0=gamma0, gamma_ub=gamma_ub, actuators=selected,
        scheduled=bool(scheduled), solver=name, status=status,
        solver_time=att.solver_time,
        wall_time=time.perf_counter() - t_start,
        num_variables=att.num_variables, num_lmi_constraints=att.num_lmis,
        iterations=att.iterations, scaling=att.scaling,
        formulation=att.problem.formulation,
        multipliers=(None if att.problem.formulation != "multiplier" else
                     multiplier_data(att.problem, att.v, att.scaling,
                                     build.factors)),
    )


def _gamma0_of(att, norm):
    """gamma0 of a minimum-gamma0 solution (the variable, or sqrt tr Z)."""
    lay = att.problem.layout
    if norm == "hinf":
        return float(att.v[lay.ig])
    return float(math.sqrt(max(np.sum(att.v[lay.z_diagonal()]), 0.0)))


def solve_sparse_lmi(model, *, norm, gamma0, gamma_ub, weights=None,
                     actuators=None, scheduled=True, solver="auto",
                     solver_options=None, reductions=None,
                     formulation="vertices", factors=None, retries=True):
    """Solves Theorem 1 (H-infinity) or Theorem 2 (H2) for one weight vector.

    Minimises ``alpha^T Gamma`` subject to the LMIs of the theorem at every
    vertex of the model's box, ``0 <= gamma_i <= gamma_ub`` and
    ``||G_{w -> z}|| < gamma0``.

    Parameters
    ----------
    model : AffineLpvModel
        The plant, affine in ``rho`` over its box.
    norm : {"hinf", "h2"}
        The performance norm (Theorem 1 or 2). H2 needs ``Dw = 0``.
    gamma0 : float
        The performance bound (positive, finite).
    gamma_ub : float
        Upper bound on every ``gamma_i`` (positive; ``inf`` for no bound).
    weights : array_like, optional
        ``alpha``, positive and finite, one per actuator (length ``nu``) or
        one per selected actuator; default ones.
    actuators : sequence of int, optional
        The 0-based actuators that get variables (default: all). The others'
        rows of ``W`` are exactly zero.
    scheduled : bool, optional
        ``W(rho) = W0 + sum_j rho_j W_j`` (default) or a constant ``W``.
    solver : str, optional
        ``"auto"`` (default: ``"cvxopt"`` for the multiplier formulation,
        ``"clarabel"`` for the vertex form; see
        :data:`drake_sparse.formulations.AUTO_SOLVERS`), ``"cvxopt"``,
        ``"clarabel"``, ``"clarabel-drake"``, ``"mosek"`` (when licensed),
        ``"scs"`` or ``"csdp"``.
    solver_options : dict or pydrake.solvers.SolverOptions, optional
        Options for the solver (dict keys: the solver's option names, or
        ``CommonSolverOption`` values), applied over the defaults here.
    reductions : Reductions, optional
        The exact reductions to apply (default: all; switching one off
        gives the same optimum with a larger program).
    formulation : {"vertices", "multiplier", "auto"}, optional
        ``"vertices"`` (default): the LMIs at the ``2**p`` vertices, exact
        for a full ``W_j`` per parameter. ``"multiplier"``: one LMI per
        condition over the box with multipliers, size linear in ``p``,
        ``W_j = V_j R_xj^T`` of the parameter's rank; sufficient only (its
        optimum is never below the vertex form's). ``"auto"``: vertices up
        to ``AUTO_MAX_VERTEX_PARAMS`` parameters, multipliers beyond (see
        :mod:`drake_sparse.formulations`).
    factors : list of ParameterFactor, optional
        The multiplier form's factors ``[[A_j, Bw_j], [Cz_j, Dw_j]] =
        L_j R_j^T`` (default: :func:`parameter_factors`).
    retries : bool, optional
        After a numerical failure, try again in other state coordinates
        and with a larger margin (default). ``False``: one attempt, for a
        caller with a cheaper fallback (the polish and the reweighting's
        removals fall back to :func:`minimum_gamma0_design`; near the
        smallest gamma0 the l1 problem is thin and its retries fail too,
        at 4 solves each: the study's H-infinity LPV design at
        sqrt(gamma_UB) = 14). Infeasibility is still diagnosed.

    Returns
    -------
    LmiSolution

    Raises
    ------
    InfeasibleSpecificationError
        When ``gamma0`` is below the smallest achievable value for this
        ``gamma_ub`` (the message and ``feasible_gamma0`` give it), or
        ``gamma_ub`` admits no design at all.
    SolverFailureError
        When the solver fails numerically or returns a point that violates
        the LMIs, after retries with problem scaling.
    SolverUnavailableError
        When ``solver`` is unknown, not installed or not licensed.
    ValueError
        For invalid arguments (naming the argument).

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
    ...     Bw=np.ones((1, 1)), Cz=np.array([[1.0], [0.0]]),
    ...     Du=np.array([[0.0], [1.0]]), Dw=np.zeros((2, 1)))
    >>> sol = solve_sparse_lmi(m, norm="h2", gamma0=2.0, gamma_ub=10.0)
    >>> bool(sol.gain()[0, 0] < 0)
    True
    """
    t_start = time.perf_counter()
    selected, pw = _check_common(model, norm, actuators, scheduled)
    gamma0 = _check_positive("gamma0", gamma0)
    gamma_ub = _check_positive("gamma_ub", gamma_ub, allow_inf=True)
    alpha = _check_weights(weights, model.nu, selected, actuators)
    reductions = _check_reductions(reductions)
    name, _ = _make_solver(resolve_solver(solver, model, formulation))
    opts = _options(name, solver_options)
    build = make_builder(
        model, formulation=formulation, factors=factors, norm=norm,
        gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha, selected=selected,
        pw=pw, minimise_gamma0=False, reductions=reductions)
    spec = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
                actuators=selected, scheduled=scheduled, solver=name,
                reductions=reductions, formulation=formulation,
                factors=build.factors)

    diagnosed = []

    def diagnose():
        # Only an infeasible specification is reported from here; when the
        # minimum-gamma0 solve itself fails, the retries go on.
        diagnosed.append(True)
        try:
            _compare_with_minimum(model, **spec)
        except SolverFailureError:
            pass

    att = solve_with_retries(build, name, opts,
                             on_failure=diagnose, retries=bool(retries))
    if att.v is None and att.result in _INFEASIBLE:
        g_min = _compare_with_minimum(model, **spec)
        _refuse_loose(model, spec, alpha, att)
        raise SolverFailureError(
            f"solver {name!r} reported {att.status!r} for gamma0 = "
            f"{gamma0:g}, gamma_ub = {gamma_ub:g}, although the "
            f"minimum-gamma0 problem gives gamma0 = {g_min:.6g} as "
            "achievable: a numerical failure",
            status=att.status,
        )
    if not att.ok:
        if not diagnosed:
            diagnose()
        _refuse_loose(model, spec, alpha, att)
        raise _failure(name, att, f"{norm} synthesis with gamma0 = "
                                  f"{gamma0:g}, gamma_ub = {gamma_ub:g}")
    if _margin_dominated(att):
        _refuse_loose(model, spec, alpha, att)
    return _solution(
        att, build, alpha=alpha, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
        selected=selected, scheduled=scheduled, name=name, t_start=t_start,
        status=att.status)


# A solution whose every gamma_i is within _LOOSE times the LMI margin is
# set by the margin, not by gamma0 (measured on the undamped LTI wing: at
# gamma0 = 1e4 (H-infinity) and 1e3 (H2) every gamma_i sits at 1 to 6 times
# delta = 2.5e-5). The largest meaningful gamma0 is the smallest one reached
# with every gamma_i <= _MEANINGFUL delta.
_LOOSE = 100.0
_MEANINGFUL = 1000.0


def _margin(problem):
    return max((lmi.delta for lmi in problem.lmis if lmi.imposed),
               default=0.0)


def _margin_dominated(att):
    """Whether the attempt's every gamma_i is within _LOOSE margins."""
    lay = att.problem.layout
    if att.v is None or not lay.ns or not att.ok:
        return False  # (a failed attempt's point is no evidence)
    return bool(np.max(att.v[lay.sgam]) <= _LOOSE * _margin(att.problem))


def _refuse_loose(model, spec, alpha, att):
    """Raises LooseSpecificationError when ``spec["gamma0"]`` is above the
    largest meaningful gamma0 and the attempt shows it (its gamma_i at the
    margin, or a margin inflated by gamma0); returns otherwise (also when
    that value cannot be computed)."""
    if not spec["actuators"]:
        return
    dominated = _margin_dominated(att)
    # The margin of the same problem at gamma0 = 1 (gamma0 enters the
    # H-infinity data, and with it the margin).
    unit = make_builder(
        model, formulation=spec["formulation"], factors=spec["factors"],
        norm=spec["norm"], gamma0=1.0, gamma_ub=spec["gamma_ub"],
        alpha=alpha, selected=spec["actuators"],
        pw=_check_common(model, spec["norm"], spec["actuators"],
                         spec["scheduled"])[1],
        minimise_gamma0=False, reductions=spec["reductions"])
    delta = _margin(unit(1.0, lmi_margin_eps(spec["solver"])))
    if not (dominated or _margin(att.problem) > 10.0 * delta):
        return
    g_max = None
    for k in range(3):
        # The minimum-gamma0 solve with a tiny gamma_ub can itself fail
        # numerically (H-infinity at 1000 delta on the wing): then a 10x
        # larger cap, which gives a smaller, still meaningful, suggestion.
        cap = _MEANINGFUL * 10.0**k * delta
        if not cap < spec["gamma_ub"]:
            return
        try:
            g_max = minimum_gamma0(
                model, norm=spec["norm"], gamma_ub=cap,
                actuators=spec["actuators"], scheduled=spec["scheduled"],
                solver=spec["solver"], reductions=spec["reductions"],
                formulation=spec["formulation"], factors=spec["factors"])
            break
        except (InfeasibleSpecificationError, SolverFailureError):
            continue
    gamma0 = spec["gamma0"]
    if g_max is None or gamma0 <= g_max:
        return
    label = "H-infinity" if spec["norm"] == "hinf" else "H2"
    raise LooseSpecificationError(
        f"gamma0 = {gamma0:g} is too loose to bind: the optimal gamma_i "
        f"fall to the LMI margin (relative to the LMI data, gamma0 "
        f"included), which then decides the design or makes it fail "
        f"(without damping the infimum, no actuation, is not attained); "
        f"designs with every gamma_i <= {cap:.3g} already reach an {label} "
        f"bound of {g_max:.4g}, so gamma0 up to about that value (or a few "
        f"times it) is meaningful",
        requested=gamma0, largest_gamma0=g_max)


def _compare_with_minimum(model, *, norm, gamma0, gamma_ub, actuators,
                          scheduled, solver, reductions, formulation,
                          factors):
    """Raises InfeasibleSpecificationError when ``gamma0`` (or ``gamma_ub``)
    cannot be met; else returns the minimum gamma0."""
    g_min = minimum_gamma0(model, norm=norm, gamma_ub=gamma_ub,
                           actuators=actuators, scheduled=scheduled,
                           solver=solver, reductions=reductions,
                           formulation=formulation, factors=factors)
    # (minimum_gamma0 raises for gamma_ub itself.)
    label = "H-infinity" if norm == "hinf" else "H2"
    if gamma0 <= g_min * (1 + 1e-3):
        raise InfeasibleSpecificationError(
            f"gamma0 = {gamma0:g} cannot be met: with gamma_ub = "
            f"{gamma_ub:g} and actuators {actuators} the smallest feasible "
            f"{label} bound is gamma0 = {g_min:.6g} (an infimum: ask for a "
            f"little more), or increase gamma_ub",
            bound="gamma0",
            requested=gamma0,
            feasible_gamma0=g_min,
        )
    return g_min
