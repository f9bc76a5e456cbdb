"""Certified designs from LMI solutions, and the polish of a design.

:func:`certified_design` wraps an LMI solution into a
:class:`~drake_sparse.design.sparse_design.SparseDesign` and certifies it
(:func:`drake_sparse.certify.certify.certify_design`, independent of the LMI
solver); a design whose certificate fails is never returned
(:class:`CertificationError`). :func:`polish_design` tries to drop each
actuator of a design, smallest ``gamma_i`` first, with one
minimum-``gamma0`` solve per try (the rule of
:mod:`drake_sparse.sparsity.subset_search`), and returns a re-solved, certified
design on the smaller set when one is feasible. One pass suffices: an
actuator that cannot be dropped from a set cannot be dropped from any of
its subsets either. The tries and the re-solve use the design's own
formulation (a multiplier design is polished with multipliers: its
vertex LMIs would be ``2**p``, and its set is the multiplier form's).
"""

import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NoReturn

from pydrake.solvers import SolverOptions

from drake_sparse.certify.certify import certify_design
from drake_sparse.certify.failures import certify_failure_scenarios
from drake_sparse.common.errors import (
    CertificationError,
    InfeasibleSpecificationError,
    InvalidArgumentError,
    SolverFailureError,
)
from drake_sparse.design.bank import ScenarioController
from drake_sparse.design.history import ReweightIteration
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.formulations import resolve_solver
from drake_sparse.lmi.gamma0 import minimum_gamma0, minimum_gamma0_design
from drake_sparse.lmi.solution import LmiSolution
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.sparsity.subset_search import FEASIBILITY_MARGIN

__all__ = [
    "certified_design",
    "scenario_records",
    "solution_bank",
    "solution_lyapunov",
    "polish_design",
]

_log = logging.getLogger(__name__)

_FAILURES = (InfeasibleSpecificationError, SolverFailureError)

# CVXOPT's iteration cap for the equal-weight re-solves that have the
# minimum-gamma0 point as their fallback (the reweighting's final and
# restore solves, the polish's re-solve), when the caller sets none:
# converged solves of the wing took 24-36 iterations (N = 8-16), while the
# 16-bar wing's final re-solve on [0, 5, 12, 14] stalled from iteration 36
# on (dual residual 3e-7, then 1e2 and rising) and ran to CVXOPT's 100
# before the fallback (docs/performance.md, "Scaling").
FALLBACK_MAXITERS = 50


def fallback_options(
    solver_options: Mapping[str, Any] | SolverOptions | None,
    solver: str,
    model: AffineLpvModel | None,
    formulation: str,
    norm: str,
) -> Mapping[str, Any] | SolverOptions | None:
    """``solver_options`` with :data:`FALLBACK_MAXITERS` as CVXOPT's
    ``maxiters`` when the solve is CVXOPT's and the caller gave a dict
    without one (or None); otherwise ``solver_options`` unchanged.

    Examples
    --------
    >>> fallback_options(None, "cvxopt", None, "multiplier", "hinf")
    {'maxiters': 50}
    >>> fallback_options({"maxiters": 80}, "cvxopt", None, "vertices", "h2")
    {'maxiters': 80}
    >>> fallback_options(None, "clarabel", None, "vertices", "hinf") is None
    True
    """
    if resolve_solver(solver, model, formulation, norm) != "cvxopt":
        return solver_options
    if solver_options is None:
        return {"maxiters": FALLBACK_MAXITERS}
    if isinstance(solver_options, dict) and "maxiters" not in (
            solver_options):
        return {**solver_options, "maxiters": FALLBACK_MAXITERS}
    return solver_options




def certified_design(model: AffineLpvModel, sol: LmiSolution, *,
                     history: Iterable[ReweightIteration] = (),
                     stats: Mapping[str, Any] | None = None,
                     num_samples: int = 64, seed: int = 0) -> SparseDesign:
    """A certified :class:`SparseDesign` from an LMI solution.

    Parameters
    ----------
    model : AffineLpvModel
        The plant the solution is for.
    sol : LmiSolution
        From :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`.
    history : sequence of ReweightIteration, optional
        The solves that led to it.
    stats : dict, optional
        Extra ``solver_stats`` entries.
    num_samples, seed : int, optional
        Random frozen rho checked by the certificate, and their seed.

    Returns
    -------
    SparseDesign
        With ``certificate.passed`` True.

    Raises
    ------
    CertificationError
        When the certificate fails.
    """
    t0 = time.perf_counter()
    base = {
        "solver": sol.solver,
        "status": sol.status,
        "solver_time": float(sol.solver_time),
        "num_variables": int(sol.num_variables),
        "num_lmi_constraints": int(sol.num_lmi_constraints),
        "iterations": sol.iterations,
        "scaling": float(sol.scaling),
    }
    design = SparseDesign(
        norm=sol.norm, gamma0=sol.gamma0, gamma_ub=sol.gamma_ub,
        actuators=list(sol.actuators), gammas=sol.gammas, X=sol.X, W=sol.W,
        Z=sol.Z, model=model, scheduled=sol.scheduled, history=list(history),
        solver_stats={**base, **(stats or {})},
        formulation=sol.formulation, multipliers=sol.multipliers,
        failures=sol.failures, bank=solution_bank(sol),
        scenario_lyapunov=solution_lyapunov(sol),
        passive_Z=(None if sol.failures is None or sol.norm != "h2"
                   or sol.failures.mode != "passive" else
                   [s["Z"] for s in (sol.scenarios or [])]),
        X_coeffs=sol.X_coeffs, rate_bounds=sol.rate_bounds, pdlf=sol.pdlf,
    )
    if sol.failures is not None:
        # This solve's scenarios (not those of a design it came from).
        design.solver_stats["failure_scenarios"] = scenario_records(sol)
    gamma_ub = sol.gamma_ub
    cert = certify_design(
        model, norm=sol.norm, gamma0=sol.gamma0, X=design.X, W=design.W,
        gammas=design.gammas, Z=design.Z, actuators=design.actuators,
        num_samples=num_samples, seed=seed,
        gamma_ub=gamma_ub if math.isfinite(gamma_ub) else None,
        solver_status=sol.status, multipliers=sol.multipliers,
        X_coeffs=sol.X_coeffs, rate_bounds=sol.rate_bounds, pdlf=sol.pdlf,
    )
    design.certificate = cert

    def refuse(which: str, failures: list[str]) -> NoReturn:
        design.solver_stats["certify_time"] = float(
            time.perf_counter() - t0)
        raise CertificationError(
            f"the design failed its {which} certificate: "
            + "; ".join(failures),
            certificate=cert,
            design=design,
        )

    if not cert.passed:
        refuse("independent", cert.failures)
    f = design.failures
    if f is not None:
        # Every failure scenario, by the same independent means
        # (drake_sparse.certify.failures).
        fc = certify_failure_scenarios(
            design, k=f.k, gamma0_failed=f.gamma0_failed, mode=f.mode,
            num_samples=num_samples, seed=seed)
        design.failure_certificate = fc.to_dict()
        if not fc.passed:
            refuse("per-scenario", fc.failures)
    design.solver_stats["certify_time"] = float(time.perf_counter() - t0)
    return design


def solution_bank(sol: LmiSolution) -> list[ScenarioController] | None:
    """The bank of a reconfiguring solution (None otherwise).

    Parameters
    ----------
    sol : LmiSolution

    Returns
    -------
    list of ScenarioController or None
        One per scenario, in the order of
        :func:`~drake_sparse.common.spec.failure_scenarios`.
    """
    if sol.failures is None or sol.failures.mode != "reconfigure":
        return None
    assert sol.scenarios is not None
    return _controllers(sol.scenarios)


def solution_lyapunov(sol: LmiSolution,
                      ) -> list[ScenarioController] | None:
    """A passive solution's Lyapunov matrix per scenario, with its
    ``W_F = K X_F`` (:mod:`drake_sparse.lmi.passive`); None for the common
    ``X`` (and for a bank).

    Parameters
    ----------
    sol : LmiSolution

    Returns
    -------
    list of ScenarioController or None
        In the order of :func:`~drake_sparse.common.spec.failure_scenarios`.
    """
    if sol.failures is None or sol.failures.mode != "passive" or not (
            sol.scenarios and "X" in sol.scenarios[0]):
        return None
    return _controllers(sol.scenarios)


def _controllers(scenarios: list[dict[str, Any]]) -> list[ScenarioController]:
    """A solution's scenario records as controllers (X_F, W_F, Z_F)."""
    return [ScenarioController(tuple(s["failed"]), s["X"], s["W"], s["Z"])
            for s in scenarios]


def scenario_records(sol: LmiSolution) -> list[dict[str, Any]]:
    """What was solved per failure scenario: JSON-ready records.

    Parameters
    ----------
    sol : LmiSolution
        A solution with ``failures``.

    Returns
    -------
    list of dict
        Per scenario ``failed``, ``gamma0_failed`` (the bound imposed),
        ``mode`` and ``controller`` (``"shared"``: the healthy ``X``,
        ``W``; ``"own"``: its bank entry), ``lmis`` (the theorem's LMIs of
        the plant without the failed columns of ``Bu``, ``Du``; for H2
        with its own ``Z``).
    """
    f = sol.failures
    assert f is not None and sol.scenarios is not None
    theorem = "Theorem 1" if sol.norm == "hinf" else "Theorem 2"
    return [{
        "failed": list(s["failed"]),
        "gamma0_failed": float(f.gamma0_failed),
        "mode": f.mode,
        "controller": "shared" if f.mode == "passive" else "own",
        "lyapunov": ("own X_F, W_F = K X_F" if "X" in s and f.mode ==
                     "passive" else "common X" if f.mode == "passive"
                     else "own"),
        "lmis": f"{theorem} at every vertex, Bu and Du without columns "
                f"{list(s['failed'])}" + (
                    ", per-actuator blocks against the shared gamma_i"
                    if f.mode == "reconfigure" else ""),
    } for s in sol.scenarios]


def _set_min_gamma0(model, actuators, **spec):
    """``g(S)``: the smallest gamma0 with only ``actuators`` (inf: none;
    NaN: a numerical failure), as :func:`subset_search.subset_min_gamma0`
    but in any formulation."""
    try:
        return float(minimum_gamma0(model, actuators=actuators, **spec))
    except InfeasibleSpecificationError:
        return math.inf
    except SolverFailureError:
        return math.nan


def polish_design(
    design: SparseDesign,
    *,
    solver: str | None = None,
    solver_options: Mapping[str, Any] | SolverOptions | None = None,
    progress: Callable[[str], Any] | None = None,
    num_samples: int = 64,
    seed: int = 0,
) -> tuple[SparseDesign, dict[str, Any]]:
    """Tries to drop each actuator of a design, smallest gamma_i first.

    Each try is one minimum-``gamma0`` solve on the set without that
    actuator, in the design's formulation; the actuator goes when the set
    stays feasible at the design's ``gamma0`` (with the margin
    :data:`~drake_sparse.sparsity.subset_search.FEASIBILITY_MARGIN`). A smaller
    set
    is re-solved with equal weights and certified.

    Parameters
    ----------
    design : SparseDesign
        A certified design (e.g. from :func:`design_sparse_actuators`).
    solver : str, optional
        Default: the design's solver.
    solver_options : dict or SolverOptions, optional
        For the re-solve.
    progress : callable or None, optional
        One line per try; None (default) logs it at INFO on this module's
        logger.
    num_samples, seed : int, optional
        For the certificate of the re-solved design.

    Returns
    -------
    design : SparseDesign
        The polished design (``design`` itself when nothing could be
        dropped or the re-solve failed), certified.
    report : dict
        ``tried`` (``[set, g(set)]`` per try, g NaN for a numerical
        failure, inf for no design at any gamma0), ``reweighted`` (the
        given design's set), ``actuators`` (the polished set),
        ``changed``, ``num_solves`` and ``error`` (why a smaller feasible
        set was not used, or None; then ``failed_set`` is that set). The
        report without ``tried`` is also stored in the returned design's
        ``solver_stats["polish"]`` (so in its design file).
    """
    if not isinstance(design, SparseDesign):
        raise InvalidArgumentError(
            f"design must be a SparseDesign, got {type(design).__name__}"
        )
    say = progress if progress is not None else _log.info
    solver = solver or design.solver_stats.get("solver", "clarabel")
    model = design.model
    t0 = time.perf_counter()
    form = design.formulation
    failures = design.failures
    base: dict[str, Any] = dict(norm=design.norm, gamma_ub=design.gamma_ub,
                scheduled=design.scheduled, solver=solver, formulation=form,
                failures=failures)
    # A design tolerating k failures keeps at least k + 1 actuators.
    min_keep = 0 if failures is None else failures.k + 1
    current = list(design.actuators)
    tried = []
    for i in sorted(current, key=lambda j: (design.gammas[j], j)):
        trial = [j for j in current if j != i]
        if len(trial) < min_keep:
            break
        value = _set_min_gamma0(model, trial, **base)
        tried.append([trial, value])
        ok = value * (1 + FEASIBILITY_MARGIN) < design.gamma0
        say(f"[polish] without actuator {i}: minimum gamma0 "
            f"{value:.6g} ({'feasible: dropped' if ok else 'needed'})")
        if ok:
            current = trial
    report: dict[str, Any] = {
        "tried": tried, "reweighted": list(design.actuators),
        "actuators": list(design.actuators), "changed": False,
        "num_solves": len(tried), "error": None}
    if current != list(design.actuators):
        try:
            spec: dict[str, Any] = dict(norm=design.norm,
                                        gamma0=design.gamma0,
                        gamma_ub=design.gamma_ub, actuators=current,
                        scheduled=design.scheduled, solver=solver,
                        formulation=form, failures=failures)
            try:
                sol = solve_sparse_lmi(
                    model, retries=False, **spec,
                    solver_options=fallback_options(
                        solver_options, solver, model, form, design.norm))
            except SolverFailureError as e:
                # Close to the set's smallest gamma0 the l1 problem can
                # fail where the minimum-gamma0 one solves: its point is a
                # design for gamma0 too (certified below like any other).
                say(f"[polish] the l1 re-solve on {current} failed "
                    f"({e.status}); using the minimum-gamma0 point")
                sol = minimum_gamma0_design(model, **spec)
            entry = ReweightIteration(
                iteration=len(design.history),
                weights=[1.0 if j in current else 0.0
                         for j in range(model.nu)],
                gammas=sol.gammas.tolist(), objective=float(sol.objective),
                active_set=list(current), solve_time=float(sol.wall_time),
                status=str(sol.status), stage="final")
            stats = {k: v for k, v in design.solver_stats.items()
                     if k not in ("certify_time", "wall_time")}
            new = certified_design(
                model, sol, history=list(design.history) + [entry],
                stats=stats, num_samples=num_samples, seed=seed)
            report.update(actuators=list(current), changed=True)
            say(f"[polish] {list(design.actuators)} -> {current}, certified")
            design = new
        except (*_FAILURES, CertificationError) as e:
            report["error"] = f"{type(e).__name__}: {e}"
            report["failed_set"] = list(current)
            say(f"[polish] the re-solve on {current} failed ({e}); keeping "
                f"{list(design.actuators)}")
    report["num_solves"] += int(report["changed"] or bool(report["error"]))
    report["wall_time"] = time.perf_counter() - t0
    design.solver_stats["polish"] = {
        k: v for k, v in report.items() if k != "tried"}
    return design, report
