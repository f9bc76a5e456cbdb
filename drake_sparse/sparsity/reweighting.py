"""Iterative reweighted l1 actuator selection, early removal and polish.

This is the "reweighting" stage of the pipeline (the paper's Section
"Iterative Reweighted l1 Minimization", after Candes, Wakin and Boyd, 2008).
:func:`design_sparse_actuators` repeatedly solves Theorem 1 or 2
(:func:`drake_sparse.lmi.synthesis.solve_sparse_lmi`) minimising
``alpha^T Gamma`` over the actuators still in play:

1. ``alpha = 1``; solve; ``alpha_i <- 1 / (eps_k + gamma_i)``; repeat, with
   ``eps_k`` decreasing from ``eps_start`` to ``eps`` by ``eps_decay`` per
   solve (Candes, Wakin and Boyd, Sec. 2.2, and Chartrand and Yin, 2008: a
   large eps first avoids locking in the first solve's small entries).
2. Early removal: an actuator whose ``gamma_i <= prune_threshold`` leaves
   the problem at once (its variables are dropped, so the later solves are
   smaller). The next solve checks the removal: if it is infeasible, the
   removed actuators come back and are kept to the end. If it fails
   numerically, the minimum gamma0 of the smaller set decides (the
   polish's rule, ``g (1 + 1e-3) < gamma0``; the failed solve's own
   diagnosis computed it, so it is not solved again): feasible, the
   removal stands and the loop goes on on the smaller set (issue 18: at
   N = 20 a confirmed removal used to end the loop at 19 of 20 actuators,
   leaving the pruning to the polish); else as infeasible. (A numerical
   failure close to a set's smallest gamma0 is no sign of infeasibility:
   the 5-bar LPV wing's {1, 3, 4}, 0-based [0, 2, 3], has g = 0.1469 <
   0.15, and its l1 solve fails.)
3. Stop when (a) the active set is unchanged and the relative change of
   Gamma, ``max_i |gamma_i - gamma_i^prev| / max_i gamma_i^prev``, is
   below ``tol`` ("converged"); or (b) the active set has been unchanged
   for ``patience`` solves and no active ``gamma_i`` is still on its way
   out ("settled": more solves would move Gamma but not the set); or
   after ``max_iterations`` solves ("iteration cap"). A ``gamma_i`` is on
   its way out (:func:`drake_sparse.sparsity.stop_rule.still_falling`) if at
   its current geometric rate ``r = gamma_i / gamma_i^prev`` it reaches
   ``prune_threshold`` within ``horizon`` more solves, or if its decay is
   accelerating: it fell by
   more than ``tol`` in each of the last two solves, and by more in the
   last. Reweighting is a majorise-minimise scheme for the log penalty
   ``sum_i log(eps + gamma_i)`` (Candes, Wakin and Boyd, 2008, Sec. 2.3):
   as an entry falls its weight ``1 / (eps + gamma_i)`` grows, so an entry
   being driven to zero falls faster and faster (ratios 0.92, 0.88, 0.82,
   0.74, ..., 0.09 on the 5-bar LPV wing's actuator 1, multiplier form),
   while one converging to a positive value falls ever slower (0.79,
   0.83, 0.85, ... to 0.2118 on the LTI wing's actuator 4 at
   sqrt(gamma_UB) = 8). The constant-rate projection alone misses the
   first kind early on, when its rate is still slow.
   (c) When the set has been unchanged for ``patience`` solves and only
   falling ``gamma_i``, each at most ``confirm_falling * prune_threshold``
   (0.1 by default), keep it from "settled", one minimum-gamma0 solve on
   the set without them decides (the polish's rule): feasible, they are
   removed and the loop stops ("settled but for ..."); else the loop goes
   on (that falling set is not tried again). A ``gamma_i`` converging to a
   positive value above that bound is never tried (the LTI wing's
   actuator 4 above, 0.2118). The 16-bar wing
   (multiplier form, gamma0 = 1): actuator 8 fell 0.118, 0.095, 0.071,
   0.049, 0.029, 0.013, 0.003, 0 in solves 13-20 on [0, 5, 8, 12, 14],
   and three more solves on [0, 5, 12, 14] confirmed "settled"; the same
   set comes from solve 17 and one minimum-gamma0 solve.
4. Re-solve on the remaining actuators with equal weights (the paper's
   final refinement); if it fails numerically, the minimum-gamma0 point of
   the set is the design, as in the polish (with CVXOPT this re-solve
   stops after :data:`~drake_sparse.sparsity.polish.FALLBACK_MAXITERS`
   iterations
   unless ``solver_options`` sets ``maxiters``: the 16-bar wing's final
   re-solve stalled and ran to CVXOPT's 100 before the fallback). If that
   fails too, the actuators removed in the last step come back one at a
   time, largest ``gamma_i`` first (stage ``"restore"``). The design is
   never returned with a bound that does not hold.
5. Certify with :func:`drake_sparse.certify.certify.certify_design` (independent
   of the LMI solver). A design whose certificate fails is not returned:
   :class:`CertificationError` is raised, carrying the certificate.

The loop is a small state machine: :func:`design_spec` checks and
normalises the :class:`~drake_sparse.common.spec.DesignSpec` (keyword
arguments override its fields), :class:`ReweightRun` holds what every
step shares (model, spec, progress, the history of solves),
:class:`ReweightState` the loop's state (weights, eps, the active set, the
pending removals, the last Gamma, counters, the stop reason), and
:func:`reweight_step` does one iteration (steps 1-3) and says whether the
loop stops; :func:`finish_design` then does steps 4 and 5.

:func:`polish_design` (:mod:`drake_sparse.sparsity.polish`, re-exported here)
then
tries to drop each remaining actuator, smallest ``gamma_i`` first, and
returns a re-solved, certified design on the smaller set when one is
feasible.

The threshold is on ``gamma_i`` (the bound on ``||G_{w->u_i}||_H2^2``), as
the project's interface fixes; the paper words its example threshold 1e-3
on the norm itself, which is ``gamma_i = 1e-6``. Pass
``prune_threshold=1e-6`` for that reading.

The baselines (exact minimum, greedy elimination, comparison) live in
:mod:`drake_sparse.sparsity.baselines` and are re-exported here.
"""

import itertools
import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    InvalidArgumentError,
    SolverFailureError,
)
from drake_sparse.common.spec import DesignSpec, FailureSpec, validate_norm
from drake_sparse.design.history import ReweightIteration
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.gamma0 import minimum_gamma0, minimum_gamma0_design
from drake_sparse.lmi.passive import passive_failures
from drake_sparse.lmi.solution import LmiSolution
from drake_sparse.lmi.solve import ProgramCache
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.sparsity.minimum import smallest_design
from drake_sparse.sparsity.polish import (
    certified_design,
    fallback_options,
)
from drake_sparse.sparsity.stop_rule import still_falling
from drake_sparse.sparsity.subset_search import (
    FEASIBILITY_MARGIN,
)

__all__ = [
    "ReweightRun",
    "ReweightState",
    "design_sparse_actuators",
    "design_spec",
    "finish_design",
    "reweight_step",
]

_log = logging.getLogger(__name__)


def check_common(model: object, norm: str, gamma0: float, gamma_ub: float,
                 scheduled: bool | np.bool_) -> tuple[float, float, bool]:
    if not isinstance(model, AffineLpvModel):
        raise InvalidArgumentError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    validate_norm(norm)
    try:
        gamma0 = float(gamma0)
        gamma_ub = float(gamma_ub)
    except (TypeError, ValueError):
        raise InvalidArgumentError(
            f"gamma0 and gamma_ub must be numbers, got {gamma0!r}, "
            f"{gamma_ub!r}"
        ) from None
    if not (math.isfinite(gamma0) and gamma0 > 0):
        raise InvalidArgumentError(
            f"gamma0 must be positive and finite, got {gamma0}"
        )
    if not gamma_ub > 0:
        raise InvalidArgumentError(f"gamma_ub must be positive, got {gamma_ub}")
    if not isinstance(scheduled, bool | np.bool_):
        raise InvalidArgumentError(
            f"scheduled must be True or False, got {scheduled!r}"
        )
    return gamma0, gamma_ub, bool(scheduled)


def check_number(name: str, value: object, *, minimum: float = 0.0,
                 strict: bool = True) -> None:
    ok = isinstance(value, int | float | np.floating | np.integer) and (
        not isinstance(value, bool)) and math.isfinite(value) and (
        value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise InvalidArgumentError(
            f"{name} must be finite and {rel} {minimum:g}, got {value!r}"
        )


def check_int(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(
        value, int | np.integer
    ) or value < minimum:
        raise InvalidArgumentError(
            f"{name} must be an integer >= {minimum}, got {value!r}"
        )


def fmt_vec(v: Iterable[float]) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"


_FAILURES = (InfeasibleSpecificationError, SolverFailureError)


def design_sparse_actuators(
    model: AffineLpvModel,
    spec: DesignSpec | None = None,
    *,
    progress: Callable[[str], Any] | None = None,
    **fields: Any,
) -> SparseDesign:
    """Sparse actuator selection by reweighted l1 minimisation of Gamma.

    Parameters
    ----------
    model : AffineLpvModel
        The plant with all candidate actuators.
    spec : DesignSpec, optional
        The specification (default ``DesignSpec()``); every field below
        but ``progress`` is a field of it, and a keyword argument overrides
        that field (``design_sparse_actuators(model, norm="h2", ...)``, as
        before the spec existed, builds one from the defaults). Its
        ``actuators`` must be None (select candidates with
        ``model.select_actuators(...)``).
    norm : {"hinf", "h2"}
        Theorem 1 (H-infinity) or Theorem 2 (H2).
    gamma0 : float, optional
        The performance bound ``||G_{w->z}|| < gamma0``.
    gamma_ub : float, optional
        Upper bound on every ``gamma_i`` (``inf`` for none).
    scheduled : bool, optional
        Scheduled ``K(rho)`` (default) or a constant gain.
    eps : float, optional
        The final ``eps`` in ``alpha_i = 1 / (eps + gamma_i)``.
    eps_start : float, optional
        The first reweighting's ``eps`` (default ``eps``: no schedule).
    eps_decay : float, optional
        ``eps_{k+1} = max(eps, eps_decay * eps_k)``, in (0, 1].
    max_iterations : int, optional
        Cap on the reweighting solves (the first, unweighted, included).
    tol : float, optional
        Convergence tolerance on the relative change of Gamma.
    prune_threshold : float, optional
        Actuators with ``gamma_i <= prune_threshold`` are removed.
    patience, horizon : int, optional
        The "settled" stop (see the module docstring and
        :func:`~drake_sparse.sparsity.stop_rule.still_falling`).
    confirm_falling : float, optional
        Step 3c of the module docstring: when only falling ``gamma_i``, all
        at most ``confirm_falling * prune_threshold``, keep the set from
        "settled", one minimum-gamma0 solve decides whether they can go at
        once (0: never).
    solver : str, optional
        SDP solver name (one of
        :func:`drake_sparse.solvers.registry.available_solvers`), or ``"auto"``
        (default: by formulation, :func:`drake_sparse.lmi.formulations.
        resolve_solver`).
    solver_options : dict or SolverOptions, optional
        Passed to :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`.
    progress : callable or None, optional
        Called with one line of text per solve. None (default): each line
        is logged at INFO on this module's logger (silent unless logging
        is configured); pass ``print`` to see them.
    num_samples : int, optional
        Random frozen rho checked by the certificate besides the vertices.
    seed : int, optional
        Seed of those samples.
    formulation : {"vertices", "multiplier", "auto"}, optional
        Passed to :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`; the
        design records the one used (and its multipliers, which the
        certificate re-evaluates on the whole box).
    polish : bool, optional
        After the reweighting, drop every actuator the set can do without
        (default True).
    exact : bool, optional
        Then end on the exact minimum set where it is affordable (default
        True; the rule: ``exact_max_candidates``, ``exact_time_budget``
        and :func:`~drake_sparse.sparsity.minimum.exact_rule`), else keep
        the polished set with a logged warning that a smaller set may
        exist. With ``polish`` and ``exact`` both False the result is the
        reweighting's own design.
    exact_max_candidates : int, optional
        The exact search runs only up to this many candidates (at most
        10).
    exact_time_budget : float, optional
        [s] The exact search runs only when its predicted time is within
        it, and stops once it has run this long.
    rate_bounds : dict, optional
        ``{parameter name: nu}``: ``|d rho/dt| <= nu`` for those
        parameters, applied to ``model`` (a parameter-dependent ``X(rho)``,
        :mod:`drake_sparse.lmi.pdlf`); default the model's own bounds.

    Returns
    -------
    SparseDesign
        Certified (``design.certificate.passed`` is True), with the history
        of every solve; ``solver_stats`` has ``converged``,
        ``stop_reason`` and ``num_solves``, and (after the polish or the
        exact search) ``selection``: which stage gave the set and how the
        set changed (:func:`~drake_sparse.sparsity.minimum.smallest_design`).

    Raises
    ------
    ValueError
        For invalid arguments (naming them; an unknown keyword is a
        TypeError), and
        :class:`~drake_sparse.common.errors.InfeasibleSpecificationError` (a
        ValueError) when the specification is infeasible even with all
        actuators.
    SolverFailureError
        When the first solve fails numerically.
    CertificationError
        When the final design fails its certificate.
    """
    spec = design_spec(model, spec, progress, **fields)
    # DesignSpec.rate_bounds (by parameter name) on the model: a
    # parameter-dependent X(rho) where a rate is bounded.
    model = spec.model_with_rate_bounds(model)
    run = ReweightRun(model, spec, progress)
    state = ReweightState.initial(spec, model.nu)
    while not reweight_step(run, state):
        pass
    design = finish_design(run, state)
    if spec.polish or spec.exact:
        # The user's entry point ends on the smallest set it can certify
        # (drake_sparse.sparsity.minimum).
        design = smallest_design(design, spec, progress=progress)
    return design


def design_spec(
    model: AffineLpvModel,
    spec: DesignSpec | None,
    progress: Callable[[str], Any] | None = None,
    **fields: Any,
) -> DesignSpec:
    """The validated, normalised spec of one ``design_sparse_actuators``.

    Parameters
    ----------
    model : AffineLpvModel
    spec : DesignSpec or None
        None: ``DesignSpec()``.
    progress : callable or None, optional
        Checked only (callable or None).
    **fields
        Overrides of ``spec``'s fields.

    Returns
    -------
    DesignSpec
        A copy with ``gamma0`` and ``gamma_ub`` floats, ``scheduled`` a bool
        and ``eps_start`` resolved (``eps`` when None).

    Raises
    ------
    ValueError
        Naming the invalid argument (in the wording of the keyword
        arguments, then of :meth:`DesignSpec.validate`).
    TypeError
        For a keyword that is no field of :class:`DesignSpec`.
    """
    if spec is None:
        spec = DesignSpec()
    elif not isinstance(spec, DesignSpec):
        raise InvalidArgumentError(
            f"spec must be a DesignSpec, got {type(spec).__name__}"
        )
    spec = spec.replace(**fields)
    gamma0, gamma_ub, scheduled = check_common(
        model, spec.norm, spec.gamma0, spec.gamma_ub, spec.scheduled
    )
    check_number("eps", spec.eps)
    eps_start = spec.eps if spec.eps_start is None else spec.eps_start
    check_number("eps_start", eps_start)
    check_number("eps_decay", spec.eps_decay)
    if spec.eps_decay > 1:
        raise InvalidArgumentError(
            f"eps_decay must be in (0, 1], got {spec.eps_decay}")
    check_int("max_iterations", spec.max_iterations, 1)
    check_number("tol", spec.tol)
    check_number("prune_threshold", spec.prune_threshold, strict=False)
    check_int("patience", spec.patience, 1)
    check_int("horizon", spec.horizon, 1)
    check_number("confirm_falling", spec.confirm_falling, strict=False)
    if progress is not None and not callable(progress):
        raise InvalidArgumentError(
            f"progress must be callable or None, got {type(progress).__name__}"
        )
    check_int("num_samples", spec.num_samples, 0)
    if spec.actuators is not None:
        raise InvalidArgumentError(
            "DesignSpec.actuators: design_sparse_actuators starts from "
            "every actuator of the model; select candidates with "
            "model.select_actuators(...)"
        )
    spec = spec.replace(gamma0=gamma0, gamma_ub=gamma_ub,
                        scheduled=scheduled, eps_start=eps_start)
    spec.validate(model.nu)
    return spec


class ReweightRun:
    """What one reweighting run shares across its steps: the model, the
    spec, the progress callback and the history of every solve.

    Parameters
    ----------
    model : AffineLpvModel
        The plant with all candidate actuators.
    spec : DesignSpec
        Validated and normalised (:func:`design_spec`).
    progress : callable or None, optional
        One line per solve; None logs it at INFO (this module's logger).

    Attributes
    ----------
    history : list of ReweightIteration
        Every solve so far, failures included, in order.
    """

    def __init__(
        self,
        model: AffineLpvModel,
        spec: DesignSpec,
        progress: Callable[[str], Any] | None = None,
    ) -> None:
        self.model = model
        self.spec = spec
        self.say = progress if progress is not None else _log.info
        self.nu = model.nu
        self.kw: dict[str, Any] = dict(norm=spec.norm, gamma0=spec.gamma0,
                       gamma_ub=spec.gamma_ub, scheduled=spec.scheduled,
                       solver=spec.solver,
                       solver_options=spec.solver_options,
                       formulation=spec.formulation,
                       failures=self._failures(model, spec))
        # A design tolerating k failures keeps at least k + 1 actuators.
        self.min_keep = spec.failures + 1 if spec.failures else 0
        self.t_start = time.perf_counter()
        self.history: list[ReweightIteration] = []
        self.counter = itertools.count()
        # The program of the current actuator set, kept across the solves
        # that only reweight it (and the final equal-weight re-solve).
        self.programs = ProgramCache()

    def _failures(self, model: AffineLpvModel,
                  spec: DesignSpec) -> FailureSpec | None:
        """The spec's failures; passive ones with the Lyapunov matrices
        per scenario when the common X does not meet them
        (:func:`~drake_sparse.lmi.passive.passive_failures`)."""
        failures = spec.failure_spec()
        if failures is not None and failures.mode == "passive":
            self.say("[passive] one controller for every failure: the "
                     "common-X form, then a Lyapunov matrix per scenario "
                     "if it falls short")
            failures = passive_failures(
                model, failures=failures, norm=spec.norm,
                gamma0=spec.gamma0, gamma_ub=spec.gamma_ub, actuators=None,
                scheduled=spec.scheduled, solver=spec.solver,
                formulation=spec.formulation,
                progress=lambda line: self.say("[passive] " + line))
            if failures is not None and failures.lyapunov is not None:
                self.say("[passive] a Lyapunov matrix per scenario, held "
                         "fixed by the search (the common X falls short)")
        return failures

    def solve(
        self,
        actuators: list[int],
        alpha: np.ndarray | None,
        stage: str,
        retries: bool = True,
    ) -> tuple[LmiSolution, float]:
        """One solve on ``actuators``, recorded in the history (failures
        too).

        Parameters
        ----------
        actuators : list of int
        alpha : numpy.ndarray or None
            Weights of all ``nu`` actuators (None: equal weights).
        stage : str
            ``"reweight"``, ``"final"`` or ``"restore"``.
        retries : bool, optional
            False where a minimum-gamma0 solve is the cheaper fallback (a
            removal's check, the final re-solve).

        Returns
        -------
        (LmiSolution, float)
            The solution and the solve time.
        """
        spec, nu = self.spec, self.nu
        k = next(self.counter)
        weights = np.zeros(nu)
        weights[actuators] = 1.0 if alpha is None else alpha[actuators]
        t0 = time.perf_counter()
        args = dict(self.kw)
        if stage in ("final", "restore"):
            # The minimum-gamma0 point is the fallback: no long stall.
            args["solver_options"] = fallback_options(
                spec.solver_options, spec.solver, self.model,
                spec.formulation, spec.norm)
        try:
            sol = solve_sparse_lmi(
                self.model, actuators=actuators,
                weights=None if alpha is None else alpha[actuators],
                retries=retries, programs=self.programs, **args)
        except _FAILURES as e:
            self.history.append(ReweightIteration(
                iteration=k, weights=weights.tolist(),
                gammas=[math.nan] * nu, objective=math.nan, active_set=[],
                solve_time=time.perf_counter() - t0,
                status=f"failed: {type(e).__name__}", stage=stage,
            ))
            raise
        dt = time.perf_counter() - t0
        active = list(sol.actuators)
        if stage == "reweight":
            active = [i for i in active
                      if sol.gammas[i] > spec.prune_threshold]
        self.history.append(ReweightIteration(
            iteration=k, weights=weights.tolist(),
            gammas=sol.gammas.tolist(), objective=float(sol.objective),
            active_set=active, solve_time=dt, status=str(sol.status),
            stage=stage,
        ))
        return sol, dt

    def feasible_without(
        self, actuators: list[int], it: int, why: str | None = None,
        known: float | None = None,
    ) -> bool:
        """Whether ``actuators`` alone meet gamma0, by one minimum-gamma0
        solve (the polish's rule), recorded in the history.

        Parameters
        ----------
        actuators : list of int
        it : int
            The reweighting iteration (for the progress line).
        why : str or None, optional
            The progress line's reason (default: the l1 solve failed).

        Returns
        -------
        bool
        """
        nu, say = self.nu, self.say
        t0 = time.perf_counter()
        spec = {k: v for k, v in self.kw.items()
                if k not in ("gamma0", "solver_options")}
        if known is not None:
            # The failed l1 solve's diagnosis solved it already.
            g0 = float(known)
        else:
            try:
                g0 = float(minimum_gamma0(self.model, actuators=actuators,
                                          **spec))
            except InfeasibleSpecificationError:
                g0 = math.inf
            except SolverFailureError:
                g0 = math.nan
        ok = g0 * (1 + FEASIBILITY_MARGIN) < self.spec.gamma0
        self.history.append(ReweightIteration(
            iteration=next(self.counter), weights=[0.0] * nu,
            gammas=[math.nan] * nu, objective=math.nan,
            active_set=list(actuators) if ok else [],
            solve_time=time.perf_counter() - t0,
            status=f"minimum gamma0 {g0:.6g} on {list(actuators)}",
            stage="reweight"))
        if why is None:
            say(f"[reweight {it:2d}] the l1 solve on {list(actuators)} "
                f"failed numerically; its minimum gamma0 is {g0:.6g} "
                + ("< gamma0: the removal stands" if ok
                   else ">= gamma0 (or failed): undoing the removal"))
        else:
            say(f"[reweight {it:2d}] {why}: the minimum gamma0 on "
                f"{list(actuators)} is {g0:.6g} "
                + ("< gamma0: removing them" if ok
                   else ">= gamma0 (or failed): reweighting on"))
        return ok

    def minimum_point(
        self, actuators: list[int], stage: str, known: Any = None,
    ) -> tuple[LmiSolution, float]:
        """The minimum-gamma0 point on ``actuators`` as the design,
        recorded in the history like a solve (``known``: that point from
        a failed solve's diagnosis, not solved again).

        Returns
        -------
        (LmiSolution, float)
            The solution and the solve time.
        """
        nu = self.nu
        t0 = time.perf_counter()
        spec = {k: v for k, v in self.kw.items() if k != "solver_options"}
        try:
            sol = (known if isinstance(known, LmiSolution)
                   and list(known.actuators) == list(actuators) else
                   minimum_gamma0_design(self.model, actuators=actuators,
                                         **spec))
        except _FAILURES as e:
            self.history.append(ReweightIteration(
                iteration=next(self.counter), weights=[0.0] * nu,
                gammas=[math.nan] * nu, objective=math.nan, active_set=[],
                solve_time=time.perf_counter() - t0,
                status=f"failed: {type(e).__name__}", stage=stage))
            raise
        dt = time.perf_counter() - t0
        self.history.append(ReweightIteration(
            iteration=next(self.counter),
            weights=[1.0 if j in actuators else 0.0 for j in range(nu)],
            gammas=sol.gammas.tolist(), objective=float(sol.objective),
            active_set=list(sol.actuators), solve_time=dt,
            status=f"{sol.status} (minimum-gamma0 point)", stage=stage))
        return sol, dt


@dataclass
class ReweightState:
    """The reweighting loop's state between two steps.

    Attributes
    ----------
    alpha : numpy.ndarray
        The weights of the coming solve (all ``nu`` actuators).
    current : list of int
        The actuators with variables in the coming solve.
    eps_k : float
        The eps of the next reweighting, ``alpha_i = 1 / (eps_k + gamma_i)``.
    eps_solve : float
        The eps of the coming solve's weights (inf: the unweighted first).
    iteration : int
        Steps taken (the coming step's number).
    max_iterations : int
        The step cap.
    kept : set of int
        Put back after a failed early removal (kept to the end).
    removed : list of int
        Removed before the coming solve (its check pending).
    sol : LmiSolution or None
        The last successful reweighting solve.
    gam_prev : numpy.ndarray or None
        Gamma of the solve before ``sol`` (None before the second).
    trail : list of numpy.ndarray
        Gamma of the last three solves, oldest first.
    unchanged : int
        Solves with the active set unchanged.
    tested : set of tuple
        Falling sets whose removal was tried (step 3c).
    converged : bool
    stop_reason : str
        Why the loop stopped (the iteration cap until another stop).
    done : bool
        The loop has stopped.
    """

    alpha: np.ndarray
    current: list[int]
    eps_k: float
    max_iterations: int
    eps_solve: float = math.inf
    iteration: int = 0
    kept: set[int] = field(default_factory=set)
    removed: list[int] = field(default_factory=list)
    sol: LmiSolution | None = None
    gam_prev: np.ndarray | None = None
    trail: list[np.ndarray] = field(default_factory=list)
    unchanged: int = 0
    tested: set[tuple[int, ...]] = field(default_factory=set)
    converged: bool = False
    stop_reason: str = ""
    done: bool = False
    # A fault-tolerant run whose first l1 solve failed numerically: the
    # minimum-gamma0 point on every actuator, taken as the design (the
    # polish then decides the set by minimum-gamma0 solves).
    fallback: LmiSolution | None = None

    @classmethod
    def initial(cls, spec: DesignSpec, nu: int) -> "ReweightState":
        """The state before the first (unweighted) solve.

        Parameters
        ----------
        spec : DesignSpec
            Normalised (:func:`design_spec`: ``eps_start`` set).
        nu : int
            Number of actuators (all active).

        Returns
        -------
        ReweightState
        """
        eps_start = spec.eps if spec.eps_start is None else spec.eps_start
        return cls(
            alpha=np.ones(nu), current=list(range(nu)), eps_k=eps_start,
            max_iterations=int(spec.max_iterations),
            stop_reason=f"iteration cap ({spec.max_iterations})")


def reweight_step(run: ReweightRun, state: ReweightState) -> bool:
    """One reweighting iteration: solve, prune or confirm removals, test
    the stop rules, reweight (steps 1-3 of the module docstring).

    Parameters
    ----------
    run : ReweightRun
        The model, spec, progress and history (the solve is recorded).
    state : ReweightState
        Updated in place.

    Returns
    -------
    bool
        True when the loop stops (``state.done``; ``state.stop_reason``
        says why, the iteration cap included).

    Raises
    ------
    InfeasibleSpecificationError, SolverFailureError
        When the first solve fails.
    """
    stop = _step(run, state)
    state.iteration += 1
    state.done = stop or state.iteration >= state.max_iterations
    return state.done


def _step(run: ReweightRun, state: ReweightState) -> bool:
    spec, say, nu, it = run.spec, run.say, run.nu, state.iteration
    eps, tol = spec.eps, spec.tol
    prune_threshold = spec.prune_threshold
    try:
        # (A fault-tolerant first solve gets one attempt: its fallback,
        # below, is cheaper than the retries.)
        new, dt = run.solve(state.current, state.alpha, "reweight",
                            retries=not state.removed and not (
                                run.min_keep and state.sol is None))
    except _FAILURES as e:
        if state.sol is None and run.min_keep and isinstance(
                e, SolverFailureError):
            # The l1 programs of the bank (one controller per failure
            # scenario, sharing only the gamma_i) can stall in CVXOPT where
            # the minimum-gamma0 program solves (the 5-bar LPV wing,
            # docs/failures.md): its point is a design for the spec.
            say(f"[reweight {it:2d}] the fault-tolerant l1 solve failed "
                f"numerically ({e.status}); using the minimum-gamma0 point "
                "on every actuator (the polish removes what it can)")
            state.fallback, _ = run.minimum_point(state.current, "final")
            state.sol = state.fallback
            state.stop_reason = ("the fault-tolerant l1 solve failed "
                                 "numerically: minimum-gamma0 point")
            return True
        if state.sol is None:
            raise
        sol = state.sol
        removed = state.removed
        if removed and isinstance(e, SolverFailureError) and (
                run.feasible_without(state.current, it,
                                     known=e.minimum_gamma0)):
            # A numerical failure is no sign of infeasibility: the
            # minimum-gamma0 problem says the smaller set is feasible, so
            # the removal stands and the reweighting goes on on it (the
            # next solve with the retries the removal check left out).
            say(f"[reweight {it:2d}] removal of {removed} confirmed by the "
                "minimum gamma0; reweighting on "
                f"{state.current}")
            state.removed = []
            state.unchanged = 0
            return False
        if removed:
            # The early removal was not negligible after all: put back
            # the largest of the removed (kept to the end), retry.
            i = max(removed, key=lambda j: (sol.gammas[j], j))
            say(f"[reweight {it:2d}] without {removed} the solve fails "
                f"({type(e).__name__}); keeping actuator {i}")
            state.kept.add(i)
            removed.remove(i)
            state.current = sorted(state.current + [i])
            state.unchanged = 0
            return False
        # Reweighting only changes the objective, not the feasible set:
        # a failure here is numerical. Keep the last good iterate.
        say(f"[reweight {it:2d}] solve failed ({e}); stopping with the "
            "previous iterate")
        state.stop_reason = "solver failure"
        return True
    state.sol, state.removed = new, []
    sol, current, kept = new, state.current, state.kept
    g = sol.gammas
    state.trail = (state.trail + [g.copy()])[-3:]
    small = [i for i in current
             if g[i] <= prune_threshold and i not in kept]
    if run.min_keep and len(current) - len(small) < run.min_keep:
        # Failure tolerance: at least k + 1 actuators stay (the smallest
        # gamma_i go first).
        small = sorted(small, key=lambda i: (g[i], i))[
            :max(0, len(current) - run.min_keep)]
    if state.gam_prev is None:
        change = math.inf
    else:
        gam_prev = state.gam_prev
        change = float(np.max(np.abs(g - gam_prev))) / max(
            float(np.max(np.abs(gam_prev))), np.finfo(float).tiny)
    eps_solve = state.eps_solve
    eps_text = "-" if math.isinf(eps_solve) else f"{eps_solve:.3g}"
    say(
        f"[reweight {it:2d}] actuators {current} ({len(current)}/{nu})  "
        f"Gamma {fmt_vec(g)}  eps {eps_text}  objective "
        f"{sol.objective:.6g}  change {change:.2e}  {dt:.2f} s  "
        f"{sol.status}" + (f"  removing {small}" if small else "")
    )
    if small:
        state.removed = small
        state.current = [i for i in current if i not in small]
        state.unchanged = 0
    else:
        state.unchanged += 1
        unchanged = state.unchanged
        if change < tol and eps_solve <= eps:
            state.converged = True
            state.stop_reason = (
                f"converged (change {change:.2e} < tol {tol:g})")
            return True
        if unchanged >= spec.patience and eps_solve <= eps:
            horizon = spec.horizon
            falling = still_falling(
                state.trail, [i for i in current if i not in kept],
                prune_threshold=prune_threshold, horizon=horizon,
                tol=tol)
            if not falling:
                state.converged = True
                state.stop_reason = (
                    f"settled (set unchanged for {unchanged} solves, no "
                    f"gamma_i reaching {prune_threshold:g} within "
                    f"{horizon} more or falling ever faster)")
                return True
            rest = [i for i in current if i not in falling]
            small_fall = all(
                g[i] <= spec.confirm_falling * prune_threshold
                for i in falling)
            if small_fall and rest and len(rest) >= run.min_keep and (
                    tuple(falling) not in state.tested):
                state.tested.add(tuple(falling))
                if run.feasible_without(rest, it, why=(
                        f"only {falling} still falling")):
                    state.removed, state.current = list(falling), rest
                    state.converged = True
                    state.stop_reason = (
                        f"settled but for {falling}, still falling, "
                        "whose removal the minimum gamma0 confirms (set "
                        f"unchanged for {unchanged} solves)")
                    return True
    state.gam_prev = g.copy()
    state.alpha = 1.0 / (state.eps_k + g)
    state.eps_solve, state.eps_k = (
        state.eps_k, max(eps, spec.eps_decay * state.eps_k))
    return False


def finish_design(run: ReweightRun, state: ReweightState) -> SparseDesign:
    """After the loop: the equal-weight re-solve (restoring removals if it
    fails) and the certificate (steps 4-5 of the module docstring).

    Parameters
    ----------
    run : ReweightRun
    state : ReweightState
        A stopped loop's (``state.sol`` set).

    Returns
    -------
    SparseDesign
        Certified, with the run's history and ``solver_stats``.

    Raises
    ------
    InfeasibleSpecificationError, SolverFailureError
        When no re-solve succeeds.
    CertificationError
        When the design fails its certificate.
    """
    spec, say, sol = run.spec, run.say, state.sol
    assert sol is not None, "a stopped loop has a solve (state.sol)"
    removed, current, kept = state.removed, state.current, state.kept
    stop_reason = state.stop_reason
    why = ("still falling" if stop_reason.startswith("settled but")
           else f"gamma_i <= {spec.prune_threshold:g}")
    say(f"[prune] {stop_reason}; keeping {current}" + (
        f", pruning {removed} ({why})" if removed else ""))
    # Equal-weight re-solve; put back the last removals (largest gamma_i
    # first) if it fails.
    queue = sorted(removed, key=lambda i: -sol.gammas[i])
    restored: list[int] = []
    final: LmiSolution | None = state.fallback
    keep = list(current)
    while final is None:
        stage = "final" if not restored else "restore"
        try:
            try:
                final, dt = run.solve(keep, None, stage, retries=False)
            except SolverFailureError as e:
                # As the polish does: close to the set's smallest gamma0 the
                # l1 problem can fail where the minimum-gamma0 one solves,
                # and that point is a design for gamma0 too (certified
                # below like any other); the failed solve's diagnosis
                # found it already when it could.
                say(f"[{stage}] equal-weight re-solve on {keep} failed "
                    f"({e.status}); using the minimum-gamma0 point")
                final, dt = run.minimum_point(keep, stage,
                                              known=e.minimum_point)
        except _FAILURES as e:
            if not queue:
                raise
            i = queue.pop(0)
            say(f"[{stage}] equal-weight re-solve on {keep} failed ({e}); "
                f"restoring actuator {i} (gamma_{i} = {sol.gammas[i]:.3g})")
            restored.append(i)
            keep = sorted(keep + [i])
            continue
        say(f"[{stage}] actuators {keep}  Gamma {fmt_vec(final.gammas)}  "
            f"objective {final.objective:.6g}  {dt:.2f} s  {final.status}")

    history = run.history
    # design_spec resolved it (eps when None).
    assert spec.eps_start is not None
    stats = {
        "num_solves": len(history),
        "total_solve_time": float(sum(h.solve_time for h in history)),
        "converged": bool(state.converged),
        "stop_reason": stop_reason,
        "restored_actuators": restored + sorted(kept),
        "eps": float(spec.eps),
        "eps_start": float(spec.eps_start),
        "eps_decay": float(spec.eps_decay),
        "tol": float(spec.tol),
        "prune_threshold": float(spec.prune_threshold),
        "max_iterations": int(spec.max_iterations),
    }
    design = certified_design(run.model, final, history=history,
                              stats=stats, num_samples=spec.num_samples,
                              seed=spec.seed)
    design.solver_stats["wall_time"] = float(
        time.perf_counter() - run.t_start)
    cert = design.certificate
    assert cert is not None  # certified_design certified it
    say(f"[certify] passed at {cert.margins['num_points']} frozen rho: "
        f"performance {cert.margins['performance_norm']:.6g} <= gamma0 "
        f"{spec.gamma0:.6g}")
    return design
