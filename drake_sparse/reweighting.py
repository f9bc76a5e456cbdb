"""Iterative reweighted l1 actuator selection, pruning and baselines.

This is the "reweighting" stage of the pipeline (the paper's Section
"Iterative Reweighted l1 Minimization", after Candes, Wakin and Boyd, 2008).
:func:`design_sparse_actuators` repeatedly solves Theorem 1 or 2
(:func:`drake_sparse.synthesis.solve_sparse_lmi`) minimising
``alpha^T Gamma``:

1. ``alpha = 1``; solve; ``alpha_i <- 1 / (eps + gamma_i)``; repeat.
2. Stop when the active set ``{i : gamma_i > prune_threshold}`` is the same
   as in the previous solve AND the relative change of Gamma,
   ``max_i |gamma_i - gamma_i^prev| / max_i gamma_i^prev``, is below
   ``tol``; or after ``max_iterations`` solves.
3. Prune the actuators with ``gamma_i <= prune_threshold`` and re-solve on
   the others with equal weights (the paper's final refinement).
4. If that final re-solve is infeasible (the pruned actuators were small but
   not negligible for this ``gamma0``) or fails numerically, the pruned
   actuators are put back one at a time, largest ``gamma_i`` first, until
   the re-solve succeeds; each attempt (the failed ones too) is an entry of
   the history (stage ``"final"``, then ``"restore"``) and a progress line.
   The design is never returned with a bound that does not hold.
5. Certify with :func:`drake_sparse.certify.certify_design` (independent
   of the LMI solver). A design whose certificate fails is not returned:
   :class:`CertificationError` is raised, carrying the certificate.

The threshold is on ``gamma_i`` (the bound on ``||G_{w->u_i}||_H2^2``), as
the project's interface fixes; the paper words its example threshold 1e-3
on the norm itself, which is ``gamma_i = 1e-6``. Pass
``prune_threshold=1e-6`` for that reading.

Baselines (in this module, since they share its solve-and-classify code):
:func:`exhaustive_minimum_set` (every subset, by increasing cardinality; up
to 10 actuators), :func:`greedy_elimination` (drop the actuator with the
smallest ``gamma_i`` whose removal keeps the problem feasible, repeat), and
:func:`compare_with_baselines`. Feasibility of a set means that
``solve_sparse_lmi`` returns a solution for it at the same ``gamma0`` and
``gamma_ub``.
"""

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_sparse.certify import certify_design
from drake_sparse.design import ReweightIteration, SparseDesign
from drake_sparse.lpv import AffineLpvModel
from drake_sparse.synthesis import (
    InfeasibleSpecificationError,
    SolverFailureError,
    solve_sparse_lmi,
)

__all__ = [
    "BaselineResult",
    "CertificationError",
    "MAX_EXHAUSTIVE_ACTUATORS",
    "compare_with_baselines",
    "design_sparse_actuators",
    "exhaustive_minimum_set",
    "greedy_elimination",
]

_NORMS = ("hinf", "h2")

#: Largest number of candidate actuators :func:`exhaustive_minimum_set`
#: accepts (2**10 = 1024 subsets at most).
MAX_EXHAUSTIVE_ACTUATORS = 10


class CertificationError(RuntimeError):
    """The final design failed its independent certificate.

    Attributes
    ----------
    certificate : Certificate
        The failed certificate (``failures`` says what failed).
    design : SparseDesign
        The uncertified design, for inspection only.
    """

    def __init__(self, message, *, certificate, design):
        super().__init__(message)
        self.certificate = certificate
        self.design = design


def _check_common(model, norm, gamma0, gamma_ub, scheduled):
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    if norm not in _NORMS:
        raise ValueError(f"norm must be one of {_NORMS}, got {norm!r}")
    try:
        gamma0 = float(gamma0)
        gamma_ub = float(gamma_ub)
    except (TypeError, ValueError):
        raise ValueError(
            f"gamma0 and gamma_ub must be numbers, got {gamma0!r}, "
            f"{gamma_ub!r}"
        ) from None
    if not (math.isfinite(gamma0) and gamma0 > 0):
        raise ValueError(f"gamma0 must be positive and finite, got {gamma0}")
    if not gamma_ub > 0:
        raise ValueError(f"gamma_ub must be positive, got {gamma_ub}")
    if not isinstance(scheduled, bool | np.bool_):
        raise ValueError(f"scheduled must be True or False, got {scheduled!r}")
    return gamma0, gamma_ub, bool(scheduled)


def _fmt_vec(v):
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"


def design_sparse_actuators(
    model,
    *,
    norm,
    gamma0,
    gamma_ub,
    scheduled=True,
    eps=1e-3,
    max_iterations=10,
    tol=1e-3,
    prune_threshold=1e-3,
    solver="clarabel",
    solver_options=None,
    progress=print,
    num_samples=64,
    seed=0,
    formulation="vertices",
):
    """Sparse actuator selection by reweighted l1 minimisation of Gamma.

    Parameters
    ----------
    model : AffineLpvModel
        The plant with all candidate actuators.
    norm : {"hinf", "h2"}
        Theorem 1 (H-infinity) or Theorem 2 (H2).
    gamma0 : float
        The performance bound ``||G_{w->z}|| < gamma0``.
    gamma_ub : float
        Upper bound on every ``gamma_i`` (``inf`` for none).
    scheduled : bool, optional
        Scheduled ``K(rho)`` (default) or a constant gain.
    eps : float, optional
        ``alpha_i = 1 / (eps + gamma_i)`` (Candes, Wakin, Boyd 2008).
    max_iterations : int, optional
        Cap on the reweighting solves (the first, unweighted, included).
    tol : float, optional
        Convergence tolerance on the relative change of Gamma (see the
        module docstring).
    prune_threshold : float, optional
        Actuators with ``gamma_i <= prune_threshold`` are removed.
    solver : str, optional
        Drake SDP solver name (``"clarabel"``, ``"mosek"``, ``"scs"``,
        ``"csdp"``).
    solver_options : dict or SolverOptions, optional
        Passed to :func:`~drake_sparse.synthesis.solve_sparse_lmi`.
    progress : callable or None, optional
        Called with one line of text per solve (default ``print``); None for
        silence.
    num_samples : int, optional
        Random frozen rho checked by the certificate besides the vertices.
    seed : int, optional
        Seed of those samples.
    formulation : {"vertices", "multiplier", "auto"}, optional
        Passed to :func:`~drake_sparse.synthesis.solve_sparse_lmi`; the
        design records the one used (and its multipliers, which the
        certificate re-evaluates on the whole box).

    Returns
    -------
    SparseDesign
        Certified (``design.certificate.passed`` is True), with the history
        of every solve.

    Raises
    ------
    ValueError
        For invalid arguments (naming them), and
        :class:`~drake_sparse.synthesis.InfeasibleSpecificationError` (a
        ValueError) when the specification is infeasible even with all
        actuators.
    SolverFailureError
        When the first solve fails numerically.
    CertificationError
        When the final design fails its certificate.
    """
    gamma0, gamma_ub, scheduled = _check_common(
        model, norm, gamma0, gamma_ub, scheduled
    )
    if not (math.isfinite(eps) and eps > 0):
        raise ValueError(f"eps must be positive and finite, got {eps}")
    if isinstance(max_iterations, bool) or not isinstance(
        max_iterations, int | np.integer
    ) or max_iterations < 1:
        raise ValueError(
            f"max_iterations must be an integer >= 1, got {max_iterations!r}"
        )
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be positive and finite, got {tol}")
    if not (math.isfinite(prune_threshold) and prune_threshold >= 0):
        raise ValueError(
            f"prune_threshold must be >= 0 and finite, got {prune_threshold}"
        )
    if progress is not None and not callable(progress):
        raise ValueError(
            f"progress must be callable or None, got {type(progress).__name__}"
        )
    if isinstance(num_samples, bool) or not isinstance(
        num_samples, int | np.integer
    ) or num_samples < 0:
        raise ValueError(
            f"num_samples must be an integer >= 0, got {num_samples!r}"
        )
    say = progress if progress is not None else (lambda _line: None)
    nu = model.nu
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
              scheduled=scheduled, solver=solver,
              solver_options=solver_options, formulation=formulation)
    t_start = time.perf_counter()
    history = []
    counter = itertools.count()

    def run(actuators, alpha, stage):
        """One solve, recorded in the history (failures too).

        Returns the LmiSolution, the active set and the solve time. In the
        "final" and "restore" stages the active set is the re-solve's
        actuator set (every actuator in it stays in the design).
        """
        k = next(counter)
        sel = list(range(nu)) if actuators is None else list(actuators)
        weights = np.zeros(nu)
        weights[sel] = 1.0 if alpha is None else np.asarray(alpha)[sel]
        t0 = time.perf_counter()
        try:
            sol = solve_sparse_lmi(model, actuators=actuators, weights=alpha,
                                   **kw)
        except (InfeasibleSpecificationError, SolverFailureError) as e:
            history.append(ReweightIteration(
                iteration=k, weights=weights.tolist(),
                gammas=[math.nan] * nu, objective=math.nan, active_set=[],
                solve_time=time.perf_counter() - t0,
                status=f"failed: {type(e).__name__}", stage=stage,
            ))
            raise
        dt = time.perf_counter() - t0
        if stage == "reweight":
            active = [i for i in range(nu) if sol.gammas[i] > prune_threshold]
        else:
            active = list(sol.actuators)
        history.append(ReweightIteration(
            iteration=k, weights=weights.tolist(),
            gammas=sol.gammas.tolist(), objective=float(sol.objective),
            active_set=active, solve_time=dt, status=str(sol.status),
            stage=stage,
        ))
        return sol, active, dt

    # Reweighting loop (alpha^0 = 1).
    alpha = np.ones(nu)
    sol = prev = None
    prev_active = None
    converged = False
    stop_reason = f"iteration cap ({max_iterations})"
    for it in range(max_iterations):
        try:
            new, active, dt = run(None, alpha, "reweight")
        except (SolverFailureError, InfeasibleSpecificationError) as e:
            if sol is None:
                raise
            # Reweighting only changes the objective, not the feasible set:
            # a failure here is numerical. Keep the last good iterate.
            say(f"[reweight {it:2d}] solve failed ({e}); stopping with the "
                "previous iterate")
            stop_reason = "solver failure"
            break
        sol = new
        g = sol.gammas
        if prev is None:
            change = math.inf
        else:
            change = float(np.max(np.abs(g - prev))) / max(
                float(np.max(np.abs(prev))), np.finfo(float).tiny
            )
        say(
            f"[reweight {it:2d}] active {active} ({len(active)}/{nu})  "
            f"Gamma {_fmt_vec(g)}  objective {sol.objective:.6g}  "
            f"change {change:.2e}  {dt:.2f} s  {sol.status}"
        )
        if prev is not None and active == prev_active and change < tol:
            converged = True
            stop_reason = f"converged (change {change:.2e} < tol {tol:g})"
            break
        prev, prev_active = g.copy(), active
        alpha = 1.0 / (eps + g)

    # Prune and re-solve with equal weights on the remaining actuators.
    gam_last = sol.gammas
    keep = [i for i in range(nu) if gam_last[i] > prune_threshold]
    pruned = [i for i in range(nu) if i not in keep]
    say(f"[prune] {stop_reason}; keeping {keep}, pruning {pruned} "
        f"(gamma_i <= {prune_threshold:g})")
    restored = []
    # Put back pruned actuators, largest gamma first, if the re-solve fails.
    queue = sorted(pruned, key=lambda i: -gam_last[i])
    final = None
    while final is None:
        stage = "final" if not restored else "restore"
        try:
            final, active, dt = run(keep, None, stage)
        except (InfeasibleSpecificationError, SolverFailureError) as e:
            if not queue:
                raise
            i = queue.pop(0)
            say(f"[{stage}] equal-weight re-solve on {keep} failed ({e}); "
                f"restoring actuator {i} (gamma_{i} = {gam_last[i]:.3g})")
            restored.append(i)
            keep = sorted(keep + [i])
            continue
        say(f"[{stage}] actuators {keep}  Gamma {_fmt_vec(final.gammas)}  "
            f"objective {final.objective:.6g}  {dt:.2f} s  {final.status}")

    total_solve = sum(h.solve_time for h in history)
    stats = {
        "solver": final.solver,
        "status": final.status,
        "solver_time": float(final.solver_time),
        "num_variables": int(final.num_variables),
        "num_lmi_constraints": int(final.num_lmi_constraints),
        "iterations": final.iterations,
        "scaling": float(final.scaling),
        "num_solves": len(history),
        "total_solve_time": float(total_solve),
        "wall_time": float(time.perf_counter() - t_start),
        "converged": bool(converged),
        "stop_reason": stop_reason,
        "restored_actuators": restored,
        "eps": float(eps),
        "tol": float(tol),
        "prune_threshold": float(prune_threshold),
        "max_iterations": int(max_iterations),
    }
    design = SparseDesign(
        norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
        actuators=list(final.actuators), gammas=final.gammas, X=final.X,
        W=final.W, Z=final.Z, model=model, scheduled=scheduled,
        history=history, solver_stats=stats,
        formulation=final.formulation, multipliers=final.multipliers,
    )
    t0 = time.perf_counter()
    cert = certify_design(
        model, norm=norm, gamma0=gamma0, X=design.X, W=design.W,
        gammas=design.gammas, Z=design.Z, actuators=design.actuators,
        num_samples=num_samples, seed=seed,
        gamma_ub=gamma_ub if math.isfinite(gamma_ub) else None,
        solver_status=final.status, multipliers=final.multipliers,
    )
    design.certificate = cert
    design.solver_stats["certify_time"] = float(time.perf_counter() - t0)
    design.solver_stats["wall_time"] = float(time.perf_counter() - t_start)
    if not cert.passed:
        raise CertificationError(
            "the design failed its independent certificate: "
            + "; ".join(cert.failures),
            certificate=cert,
            design=design,
        )
    say(f"[certify] passed at {cert.margins['num_points']} frozen rho: "
        f"performance {cert.margins['performance_norm']:.6g} <= gamma0 "
        f"{gamma0:.6g}")
    return design


# ------------------------------------------------------------ baselines --


@dataclass
class BaselineResult:
    """The actuator set found by a baseline search.

    Attributes
    ----------
    method : str
        ``"exhaustive"`` or ``"greedy"``.
    actuators : list of int
        The set found (0-based, sorted): for ``"exhaustive"`` the first
        feasible set of minimum cardinality in lexicographic order.
    cardinality : int
        ``len(actuators)``.
    minimum_sets : list of list of int
        Exhaustive: every feasible set of that cardinality (when
        ``find_all``); greedy: ``[actuators]``.
    gammas : list of float
        The equal-weight solution's gamma_i (length nu) on ``actuators``.
    num_solves : int
        LMI solves made.
    wall_time : float
        Seconds.
    solver_failures : list of list of int
        Sets for which the solver failed numerically (counted infeasible).
    removal_order : list of int
        Greedy: the actuators in the order they were dropped.
    """

    method: str
    actuators: list[int]
    cardinality: int
    minimum_sets: list[list[int]]
    gammas: list[float]
    num_solves: int
    wall_time: float
    solver_failures: list[list[int]] = field(default_factory=list)
    removal_order: list[int] = field(default_factory=list)


def _feasible(model, subset, kw, failures):
    """The LmiSolution for `subset`, or None when it is infeasible."""
    try:
        return solve_sparse_lmi(model, actuators=list(subset), **kw)
    except InfeasibleSpecificationError:
        return None
    except SolverFailureError:
        failures.append(list(subset))
        return None


def exhaustive_minimum_set(
    model,
    *,
    norm,
    gamma0,
    gamma_ub,
    scheduled=True,
    solver="clarabel",
    solver_options=None,
    find_all=True,
    progress=None,
):
    """The minimum-cardinality feasible actuator set, by brute force.

    Tries every subset by increasing cardinality (the empty set first) at
    the same ``gamma0`` and ``gamma_ub``; the first cardinality with a
    feasible subset is the minimum.

    Parameters
    ----------
    model, norm, gamma0, gamma_ub, scheduled, solver, solver_options
        As :func:`design_sparse_actuators`.
    find_all : bool, optional
        Also test the remaining subsets of the minimum cardinality, so that
        ``minimum_sets`` lists all of them (default True).
    progress : callable or None, optional
        Called with one line per subset tried (default silent).

    Returns
    -------
    BaselineResult

    Raises
    ------
    ValueError
        When ``model.nu > 10`` (up to 1024 subsets are tried; the count
        doubles per actuator), for invalid arguments, or when no subset
        (not even all actuators) is feasible.
    """
    gamma0, gamma_ub, scheduled = _check_common(
        model, norm, gamma0, gamma_ub, scheduled
    )
    if model.nu > MAX_EXHAUSTIVE_ACTUATORS:
        raise ValueError(
            f"exhaustive_minimum_set refuses nu = {model.nu} > "
            f"{MAX_EXHAUSTIVE_ACTUATORS} candidate actuators (2**nu = "
            f"{2**model.nu} subsets); use greedy_elimination or "
            "design_sparse_actuators"
        )
    say = progress if progress is not None else (lambda _line: None)
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
              scheduled=scheduled, solver=solver,
              solver_options=solver_options)
    t0 = time.perf_counter()
    failures, found, best = [], [], None
    num = 0
    for k in range(model.nu + 1):
        for subset in itertools.combinations(range(model.nu), k):
            sol = _feasible(model, subset, kw, failures)
            num += 1
            say(f"[exhaustive] {list(subset)}: "
                f"{'feasible' if sol is not None else 'infeasible'}")
            if sol is not None:
                found.append(list(subset))
                if best is None:
                    best = sol
                if not find_all:
                    break
        if found:
            break
    if best is None:
        raise ValueError(
            f"no actuator set is feasible for {norm} with gamma0 = "
            f"{gamma0:g}, gamma_ub = {gamma_ub:g} (not even all actuators)"
        )
    return BaselineResult(
        method="exhaustive", actuators=list(found[0]),
        cardinality=len(found[0]), minimum_sets=found,
        gammas=best.gammas.tolist(), num_solves=num,
        wall_time=time.perf_counter() - t0, solver_failures=failures,
    )


def greedy_elimination(
    model,
    *,
    norm,
    gamma0,
    gamma_ub,
    scheduled=True,
    solver="clarabel",
    solver_options=None,
    progress=None,
):
    """Backward greedy actuator elimination.

    Starting from all actuators, solve with equal weights; try removing the
    active actuators in increasing order of ``gamma_i`` and drop the first
    whose removal keeps the problem feasible; repeat until no single removal
    is feasible.

    Parameters
    ----------
    model, norm, gamma0, gamma_ub, scheduled, solver, solver_options
        As :func:`design_sparse_actuators`.
    progress : callable or None, optional
        Called with one line per removal (default silent).

    Returns
    -------
    BaselineResult

    Raises
    ------
    InfeasibleSpecificationError
        When the specification is infeasible with all actuators.
    ValueError
        For invalid arguments.
    """
    gamma0, gamma_ub, scheduled = _check_common(
        model, norm, gamma0, gamma_ub, scheduled
    )
    say = progress if progress is not None else (lambda _line: None)
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
              scheduled=scheduled, solver=solver,
              solver_options=solver_options)
    t0 = time.perf_counter()
    failures = []
    current = list(range(model.nu))
    sol = solve_sparse_lmi(model, actuators=current, **kw)
    num = 1
    order = []
    while current:
        candidates = sorted(current, key=lambda i: sol.gammas[i])
        for i in candidates:
            trial = [j for j in current if j != i]
            new = _feasible(model, trial, kw, failures)
            num += 1
            if new is not None:
                say(f"[greedy] dropped {i} (gamma_{i} = "
                    f"{sol.gammas[i]:.3g}); now {trial}")
                current, sol = trial, new
                order.append(i)
                break
        else:
            break
    return BaselineResult(
        method="greedy", actuators=current, cardinality=len(current),
        minimum_sets=[current], gammas=sol.gammas.tolist(), num_solves=num,
        wall_time=time.perf_counter() - t0, solver_failures=failures,
        removal_order=order,
    )


def _verdict(actuators, result):
    if result.method == "exhaustive" and actuators in result.minimum_sets:
        return "same set"
    if actuators == result.actuators:
        return "same set"
    if len(actuators) == result.cardinality:
        return "same cardinality"
    return "worse" if len(actuators) > result.cardinality else "better"


def compare_with_baselines(
    design,
    *,
    baselines=None,
    solver=None,
    solver_options=None,
    progress=None,
):
    """Compares a reweighted design's actuator set with the baselines.

    Parameters
    ----------
    design : SparseDesign
        The result of :func:`design_sparse_actuators`; the baselines use its
        model, norm, gamma0, gamma_ub and scheduling.
    baselines : sequence of {"exhaustive", "greedy"}, optional
        Default: both when ``nu <= 10``, else greedy only.
    solver : str, optional
        Default: the design's solver (``solver_stats["solver"]``), else
        ``"clarabel"``.
    solver_options : dict or SolverOptions, optional
        Passed to the solver.
    progress : callable or None, optional
        Passed to the baselines.

    Returns
    -------
    dict
        ``{"reweighted": [...], name: {"actuators", "minimum_sets",
        "cardinality", "num_solves", "wall_time", "verdict"}}`` where the
        verdict is ``"same set"`` (the reweighted set is the baseline's, or
        one of the exhaustive minimum sets), ``"same cardinality"``,
        ``"worse"`` (more actuators) or ``"better"`` (fewer: possible
        against greedy; against the exhaustive search it means a numerical
        disagreement on feasibility).
    """
    if not isinstance(design, SparseDesign):
        raise ValueError(
            f"design must be a SparseDesign, got {type(design).__name__}"
        )
    nu = design.model.nu
    if baselines is None:
        baselines = ("exhaustive", "greedy") if (
            nu <= MAX_EXHAUSTIVE_ACTUATORS) else ("greedy",)
    funcs = {"exhaustive": exhaustive_minimum_set,
             "greedy": greedy_elimination}
    bad = [b for b in baselines if b not in funcs]
    if bad:
        raise ValueError(
            f"baselines must be among {sorted(funcs)}, got {list(baselines)}"
        )
    if solver is None:
        solver = design.solver_stats.get("solver", "clarabel")
    out = {"reweighted": list(design.actuators)}
    for name in baselines:
        res = funcs[name](
            design.model, norm=design.norm, gamma0=design.gamma0,
            gamma_ub=design.gamma_ub, scheduled=design.scheduled,
            solver=solver, solver_options=solver_options, progress=progress,
        )
        out[name] = {
            "actuators": res.actuators,
            "minimum_sets": res.minimum_sets,
            "cardinality": res.cardinality,
            "num_solves": res.num_solves,
            "wall_time": res.wall_time,
            "solver_failures": res.solver_failures,
            "verdict": _verdict(list(design.actuators), res),
        }
    return out
