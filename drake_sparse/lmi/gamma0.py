"""The smallest achievable ``gamma0`` of a set (Theorem 1 or 2).

:func:`minimum_gamma0` solves the synthesis LMIs with ``gamma0`` as a
decision variable; :func:`minimum_gamma0_design` returns its point as a
design; :func:`compare_with_minimum` is the diagnosis
:func:`drake_sparse.lmi.synthesis.solve_sparse_lmi` runs after a failure, to
tell an infeasible specification from a numerical failure. The subset
searches, the polish and the sweep read a set's feasibility off
:func:`minimum_gamma0`.
"""

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    LooseSpecificationError,
    SolverFailureError,
)
from drake_sparse.common.spec import FailureSpec
from drake_sparse.lmi.arguments import (
    check_common,
    check_failures,
    check_positive,
    check_reductions,
)
from drake_sparse.lmi.cuts import WorkingSet
from drake_sparse.lmi.formulations import (
    LmiBuilder,
    lmi_margin_eps,
    make_builder,
    resolve_solver,
    solve_formulation,
)
from drake_sparse.lmi.solution import LmiSolution, solution_from_attempt
from drake_sparse.lmi.solve import (
    Attempt,
    LmiProblem,
    Reductions,
    solver_failure,
)
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.parameter_factors import ParameterFactor
from drake_sparse.solvers.contract import Outcome
from drake_sparse.solvers.registry import get_solver, merged_options

__all__ = [
    "compare_with_minimum",
    "margin",
    "margin_dominated",
    "minimum_attempt",
    "minimum_gamma0",
    "minimum_gamma0_design",
    "minimum_with_point",
    "refuse_loose",
]


# A solution whose every gamma_i is within _LOOSE times the LMI margin is
# set by the margin, not by gamma0 (measured on the undamped LTI wing: at
# gamma0 = 1e4 (H-infinity) and 1e3 (H2) every gamma_i sits at 1 to 6 times
# delta = 2.5e-5). The largest meaningful gamma0 is the smallest one reached
# with every gamma_i <= _MEANINGFUL delta.
_LOOSE = 100.0
_MEANINGFUL = 1000.0


def margin(problem: LmiProblem) -> float:
    """The largest margin ``delta`` of the problem's imposed LMIs."""
    return max((lmi.delta for lmi in problem.lmis if lmi.imposed),
               default=0.0)


def margin_dominated(att: Attempt) -> bool:
    """Whether the attempt's every gamma_i is within _LOOSE margins."""
    lay = att.problem.layout
    if att.v is None or not lay.ns or not att.ok:
        return False  # (a failed attempt's point is no evidence)
    return bool(np.max(att.v[lay.sgam]) <= _LOOSE * margin(att.problem))


def refuse_loose(model: AffineLpvModel, spec: Mapping[str, Any],
                 alpha: np.ndarray, att: Attempt) -> None:
    """Raises LooseSpecificationError when ``spec["gamma0"]`` is above the
    largest meaningful gamma0 and the attempt shows it (its gamma_i at the
    margin, or a margin inflated by gamma0); returns otherwise (also when
    that value cannot be computed)."""
    if not spec["actuators"]:
        return
    dominated = margin_dominated(att)
    # The margin of the same problem at gamma0 = 1 (gamma0 enters the
    # H-infinity data, and with it the margin).
    unit = make_builder(
        model, formulation=spec["formulation"], factors=spec["factors"],
        norm=spec["norm"], gamma0=1.0, gamma_ub=spec["gamma_ub"],
        alpha=alpha, selected=spec["actuators"],
        pw=check_common(model, spec["norm"], spec["actuators"],
                         spec["scheduled"])[1],
        minimise_gamma0=False, reductions=spec["reductions"])
    delta = margin(unit(1.0, lmi_margin_eps(spec["solver"])))
    if not (dominated or margin(att.problem) > 10.0 * delta):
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


def minimum_gamma0(model: AffineLpvModel, *, norm: str, gamma_ub: float,
                   actuators: Sequence[int] | None = None,
                   scheduled: bool = True, solver: str = "auto",
                   reductions: Reductions | None = None,
                   formulation: str = "vertices",
                   factors: Sequence[ParameterFactor] | None = None,
                   failures: FailureSpec | None = None,
                   working_set: WorkingSet | None = None,
                   ) -> float:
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
    failures : FailureSpec, optional
        The failures to tolerate: the smallest healthy ``gamma0`` while
        every scenario meets ``failures.gamma0_failed``
        (:mod:`drake_sparse.lmi.failures`).
    working_set : WorkingSet, optional
        As in :func:`solve_sparse_lmi` (``formulation="cuts"``).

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
    return minimum_attempt(
        model, norm=norm, gamma_ub=gamma_ub, actuators=actuators,
        scheduled=scheduled, solver=solver, reductions=reductions,
        formulation=formulation, factors=factors, failures=failures,
        working_set=working_set)[1]


def minimum_attempt(
    model: AffineLpvModel, *, norm: str, gamma_ub: float,
    actuators: Sequence[int] | None, scheduled: bool, solver: str,
    reductions: Reductions | None, formulation: str,
    factors: Sequence[ParameterFactor] | None,
    failures: FailureSpec | None = None,
    working_set: WorkingSet | None = None,
) -> tuple[Attempt, float, list[int], LmiBuilder, str]:
    """The minimum-gamma0 solve: (attempt, gamma0, selected, build, name)."""
    selected, pw = check_common(model, norm, actuators, scheduled)
    gamma_ub = check_positive("gamma_ub", gamma_ub, allow_inf=True)
    reductions = check_reductions(reductions)
    failures = check_failures(failures, None)
    name = get_solver(resolve_solver(solver, model, formulation, norm)).name
    build = make_builder(
        model, formulation=formulation, factors=factors, norm=norm,
        gamma0=1.0, gamma_ub=gamma_ub, alpha=np.ones(len(selected)),
        selected=selected, pw=pw, minimise_gamma0=True,
        reductions=reductions, failures=failures, working_set=working_set)
    att = solve_formulation(build, name, merged_options(name, None))
    if att.v is None and att.outcome.infeasible:
        if failures is not None:
            hint = (" (one controller with a common X for the healthy and "
                    "every failed plant, a sufficient condition: try "
                    "failure_mode='reconfigure' or a larger gamma0_failed)"
                    if failures.mode == "passive"
                    and failures.lyapunov is None else
                    " (one controller, each plant's Lyapunov matrix held "
                    "at the passive descent's, drake_sparse.lmi.passive: "
                    "a sufficient condition)"
                    if failures.mode == "passive" else
                    " (try a larger gamma0_failed or gamma_ub)")
            raise InfeasibleSpecificationError(
                f"gamma0_failed = {failures.gamma0_failed:g} is infeasible: "
                f"no {failures.mode} {norm} design on actuators {selected} "
                f"with every gamma_i <= gamma_ub = {gamma_ub:g} meets it "
                f"under every failure of up to {failures.k} of them, for "
                f"any healthy gamma0{hint} (the solver reports "
                f"{att.status!r})",
                bound="gamma0_failed",
                requested=failures.gamma0_failed,
            )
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
        raise solver_failure(name, att, "minimum gamma0")
    # This is a gamma0 of a point that satisfies every LMI with the margin:
    # achievable. When the infimum is approached only as X turns singular
    # (the wing's H2 with z = x), the margin X >= delta I moves it (there
    # 0.0844 against 0.0808 with a 100x smaller margin).
    best = _gamma0_of(att, norm)
    # (CVXOPT's AlmostSolved is its pivot-loss stop, relative gap at most
    # 5e-5: no second opinion, which would be a Clarabel solve, 16x slower
    # on the programs that need CVXOPT.)
    if name == "clarabel" and att.outcome is Outcome.ALMOST_SOLVED:
        # An AlmostSolved minimum is feasible but may be far from optimal
        # (the 5-bar LPV wing, H-infinity: faer stopped at 0.0763 where
        # qdldl reaches 0.0665). Ask qdldl too and keep the smaller
        # achievable value; the subset search reads feasibility off it.
        again = solve_formulation(
            build, name, merged_options(name, {"direct_solve_method": "qdldl"}))
        if again.ok and _gamma0_of(again, norm) < best:
            att, best = again, _gamma0_of(again, norm)
    return att, best, selected, build, name


def minimum_gamma0_design(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    actuators: Sequence[int] | None = None, scheduled: bool = True,
    solver: str = "auto", reductions: Reductions | None = None,
    formulation: str = "vertices",
    factors: Sequence[ParameterFactor] | None = None,
    failures: FailureSpec | None = None,
    working_set: WorkingSet | None = None,
) -> LmiSolution:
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
    (:func:`drake_sparse.certify.certify.certify_design`).

    Parameters are those of :func:`minimum_gamma0`, plus ``gamma0`` (with
    ``failures``, the scenarios meet ``gamma0_failed`` at the point).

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
    gamma0 = check_positive("gamma0", gamma0)
    check_failures(failures, gamma0)
    att, g, selected, build, name = minimum_attempt(
        model, norm=norm, gamma_ub=gamma_ub, actuators=actuators,
        scheduled=scheduled, solver=solver, reductions=reductions,
        formulation=formulation, factors=factors, failures=failures,
        working_set=working_set)
    if not g < gamma0:
        raise InfeasibleSpecificationError(
            f"gamma0 = {gamma0:g} is infeasible for actuators {selected}: "
            f"the smallest achievable is {g:.6g}",
            bound="gamma0", requested=gamma0, feasible_gamma0=g)
    return solution_from_attempt(
        att, build, model=model, alpha=np.ones(len(selected)), norm=norm,
        gamma0=gamma0,
        gamma_ub=float(gamma_ub), selected=selected, scheduled=scheduled,
        name=name, t_start=t_start,
        status=f"{att.status} (minimum-gamma0 point, gamma0 {g:.6g})",
        failures=failures)


def _gamma0_of(att, norm):
    """gamma0 of a minimum-gamma0 solution (the variable, or sqrt tr Z)."""
    lay = att.problem.layout
    if norm == "hinf":
        return float(att.v[lay.ig])
    return float(math.sqrt(max(np.sum(att.v[lay.z_diagonal()]), 0.0)))


def minimum_with_point(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    actuators: Sequence[int] | None, scheduled: bool, solver: str,
    reductions: Reductions | None, formulation: str,
    factors: Sequence[ParameterFactor] | None,
    working_set: WorkingSet | None = None,
) -> tuple[float, LmiSolution | None]:
    """:func:`compare_with_minimum`, and the minimum-gamma0 point as a
    design for ``gamma0`` (the same solve, kept for a caller's fallback).

    Returns
    -------
    (float, LmiSolution or None)
        The smallest gamma0 and the point (None when gamma0 is not above
        the minimum: then InfeasibleSpecificationError is raised anyway).
    """
    t_start = time.perf_counter()
    att, g_min, selected, build, name = minimum_attempt(
        model, norm=norm, gamma_ub=gamma_ub, actuators=actuators,
        scheduled=scheduled, solver=solver, reductions=reductions,
        formulation=formulation, factors=factors, working_set=working_set)
    _refuse_below(norm, gamma0, gamma_ub, actuators, g_min)
    point = solution_from_attempt(
        att, build, model=model, alpha=np.ones(len(selected)), norm=norm,
        gamma0=gamma0,
        gamma_ub=float(gamma_ub), selected=selected, scheduled=scheduled,
        name=name, t_start=t_start,
        status=f"{att.status} (minimum-gamma0 point, gamma0 {g_min:.6g})")
    return g_min, point


def _refuse_below(norm, gamma0, gamma_ub, actuators, g_min, failures=None):
    label = "H-infinity" if norm == "hinf" else "H2"
    if gamma0 <= g_min * (1 + 1e-3):
        raise InfeasibleSpecificationError(
            f"gamma0 = {gamma0:g} cannot be met: with gamma_ub = "
            f"{gamma_ub:g} and actuators {actuators} the smallest feasible "
            f"{label} bound is gamma0 = {g_min:.6g}"
            + ("" if failures is None else
               f" (every failure of up to {failures.k} meeting "
               f"gamma0_failed = {failures.gamma0_failed:g})")
            + " (an infimum: ask for a little more), or increase gamma_ub",
            bound="gamma0",
            requested=gamma0,
            feasible_gamma0=g_min,
        )


def compare_with_minimum(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    actuators: Sequence[int] | None, scheduled: bool, solver: str,
    reductions: Reductions | None, formulation: str,
    factors: Sequence[ParameterFactor] | None,
    failures: FailureSpec | None = None,
) -> float:
    """Raises InfeasibleSpecificationError when ``gamma0`` (or ``gamma_ub``)
    cannot be met; else returns the minimum gamma0."""
    g_min = minimum_gamma0(model, norm=norm, gamma_ub=gamma_ub,
                           actuators=actuators, scheduled=scheduled,
                           solver=solver, reductions=reductions,
                           formulation=formulation, factors=factors,
                           failures=failures)
    # (minimum_gamma0 raises for gamma_ub itself.)
    _refuse_below(norm, gamma0, gamma_ub, actuators, g_min, failures)
    return g_min
