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
   numerically, one minimum-gamma0 solve on the smaller set decides (the
   polish's rule, ``g (1 + 1e-3) < gamma0``): feasible, the removal stands
   and the loop stops there (stop "removal confirmed"); else as
   infeasible. (A numerical failure close to a set's smallest gamma0 is
   no sign of infeasibility: the 5-bar LPV wing's {1, 3, 4}, 0-based
   [0, 2, 3], has g = 0.1469 < 0.15, and its l1 solve fails.)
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
import math
import time

import numpy as np

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    SolverFailureError,
)
from drake_sparse.common.spec import validate_norm
from drake_sparse.design.history import ReweightIteration
from drake_sparse.lmi.gamma0 import minimum_gamma0, minimum_gamma0_design
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.sparsity.polish import (
    certified_design,
    fallback_options,
)
from drake_sparse.sparsity.stop_rule import still_falling
from drake_sparse.sparsity.subset_search import (
    FEASIBILITY_MARGIN,
)

__all__ = [
    "design_sparse_actuators",
]


def check_common(model, norm, gamma0, gamma_ub, scheduled):
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    validate_norm(norm)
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


def check_number(name, value, *, minimum=0.0, strict=True):
    ok = isinstance(value, int | float | np.floating | np.integer) and (
        not isinstance(value, bool)) and math.isfinite(value) and (
        value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise ValueError(
            f"{name} must be finite and {rel} {minimum:g}, got {value!r}"
        )


def check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(
        value, int | np.integer
    ) or value < minimum:
        raise ValueError(
            f"{name} must be an integer >= {minimum}, got {value!r}"
        )


def fmt_vec(v):
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"


_FAILURES = (InfeasibleSpecificationError, SolverFailureError)


def design_sparse_actuators(
    model,
    *,
    norm,
    gamma0,
    gamma_ub,
    scheduled=True,
    eps=1e-3,
    eps_start=None,
    eps_decay=0.1,
    max_iterations=30,
    tol=1e-3,
    prune_threshold=1e-3,
    patience=3,
    horizon=20,
    confirm_falling=100.0,
    solver="auto",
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
        Called with one line of text per solve (default ``print``); None for
        silence.
    num_samples : int, optional
        Random frozen rho checked by the certificate besides the vertices.
    seed : int, optional
        Seed of those samples.
    formulation : {"vertices", "multiplier", "auto"}, optional
        Passed to :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`; the
        design records the one used (and its multipliers, which the
        certificate re-evaluates on the whole box).

    Returns
    -------
    SparseDesign
        Certified (``design.certificate.passed`` is True), with the history
        of every solve; ``solver_stats`` has ``converged``,
        ``stop_reason`` and ``num_solves``.

    Raises
    ------
    ValueError
        For invalid arguments (naming them), and
        :class:`~drake_sparse.lmi.synthesis.InfeasibleSpecificationError` (a
        ValueError) when the specification is infeasible even with all
        actuators.
    SolverFailureError
        When the first solve fails numerically.
    CertificationError
        When the final design fails its certificate.
    """
    gamma0, gamma_ub, scheduled = check_common(
        model, norm, gamma0, gamma_ub, scheduled
    )
    check_number("eps", eps)
    eps_start = eps if eps_start is None else eps_start
    check_number("eps_start", eps_start)
    check_number("eps_decay", eps_decay)
    if eps_decay > 1:
        raise ValueError(f"eps_decay must be in (0, 1], got {eps_decay}")
    check_int("max_iterations", max_iterations, 1)
    check_number("tol", tol)
    check_number("prune_threshold", prune_threshold, strict=False)
    check_int("patience", patience, 1)
    check_int("horizon", horizon, 1)
    check_number("confirm_falling", confirm_falling, strict=False)
    if progress is not None and not callable(progress):
        raise ValueError(
            f"progress must be callable or None, got {type(progress).__name__}"
        )
    check_int("num_samples", num_samples, 0)
    say = progress if progress is not None else (lambda _line: None)
    nu = model.nu
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
              scheduled=scheduled, solver=solver,
              solver_options=solver_options, formulation=formulation)
    t_start = time.perf_counter()
    history = []
    counter = itertools.count()

    def run(actuators, alpha, stage, retries=True):
        """One solve on `actuators`, recorded in the history (failures
        too). Returns the LmiSolution and the solve time. ``retries=False``
        where a minimum-gamma0 solve is the cheaper fallback (a removal's
        check, the final re-solve)."""
        k = next(counter)
        weights = np.zeros(nu)
        weights[actuators] = 1.0 if alpha is None else alpha[actuators]
        t0 = time.perf_counter()
        args = dict(kw)
        if stage in ("final", "restore"):
            # The minimum-gamma0 point is the fallback: no long stall.
            args["solver_options"] = fallback_options(
                solver_options, solver, model, formulation, norm)
        try:
            sol = solve_sparse_lmi(
                model, actuators=actuators,
                weights=None if alpha is None else alpha[actuators],
                retries=retries, **args)
        except _FAILURES as e:
            history.append(ReweightIteration(
                iteration=k, weights=weights.tolist(),
                gammas=[math.nan] * nu, objective=math.nan, active_set=[],
                solve_time=time.perf_counter() - t0,
                status=f"failed: {type(e).__name__}", stage=stage,
            ))
            raise
        dt = time.perf_counter() - t0
        active = list(sol.actuators)
        if stage == "reweight":
            active = [i for i in active if sol.gammas[i] > prune_threshold]
        history.append(ReweightIteration(
            iteration=k, weights=weights.tolist(),
            gammas=sol.gammas.tolist(), objective=float(sol.objective),
            active_set=active, solve_time=dt, status=str(sol.status),
            stage=stage,
        ))
        return sol, dt

    def feasible_without(actuators, it, why=None):
        """Whether ``actuators`` alone meet gamma0, by one minimum-gamma0
        solve (the polish's rule), recorded in the history; ``why`` the
        progress line's reason (default: the l1 solve failed)."""
        t0 = time.perf_counter()
        spec = {k: v for k, v in kw.items()
                if k not in ("gamma0", "solver_options")}
        try:
            g0 = float(minimum_gamma0(model, actuators=actuators, **spec))
        except InfeasibleSpecificationError:
            g0 = math.inf
        except SolverFailureError:
            g0 = math.nan
        ok = g0 * (1 + FEASIBILITY_MARGIN) < gamma0
        history.append(ReweightIteration(
            iteration=next(counter), weights=[0.0] * nu,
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

    def minimum_point(actuators, stage):
        """The minimum-gamma0 point on ``actuators`` as the design,
        recorded in the history like a solve."""
        t0 = time.perf_counter()
        spec = {k: v for k, v in kw.items() if k != "solver_options"}
        try:
            sol = minimum_gamma0_design(model, actuators=actuators, **spec)
        except _FAILURES as e:
            history.append(ReweightIteration(
                iteration=next(counter), weights=[0.0] * nu,
                gammas=[math.nan] * nu, objective=math.nan, active_set=[],
                solve_time=time.perf_counter() - t0,
                status=f"failed: {type(e).__name__}", stage=stage))
            raise
        dt = time.perf_counter() - t0
        history.append(ReweightIteration(
            iteration=next(counter),
            weights=[1.0 if j in actuators else 0.0 for j in range(nu)],
            gammas=sol.gammas.tolist(), objective=float(sol.objective),
            active_set=list(sol.actuators), solve_time=dt,
            status=f"{sol.status} (minimum-gamma0 point)", stage=stage))
        return sol, dt

    alpha = np.ones(nu)
    current = list(range(nu))   # the actuators with variables
    kept = set()                # put back after a failed early removal
    removed = []                # removed before the coming solve
    sol = None
    gam_prev = None
    trail = []                  # Gamma of the last three solves
    unchanged = 0
    eps_k = eps_start
    eps_solve = math.inf  # eps of the weights of the coming solve
    converged = False
    stop_reason = f"iteration cap ({max_iterations})"
    tested = set()  # falling sets whose removal was tried (step 3c)
    for it in range(max_iterations):
        try:
            new, dt = run(current, alpha, "reweight", retries=not removed)
        except _FAILURES as e:
            if sol is None:
                raise
            if removed and isinstance(e, SolverFailureError) and (
                    feasible_without(current, it)):
                # A numerical failure is no sign of infeasibility: the
                # minimum-gamma0 problem says the smaller set is feasible,
                # so the removal stands and the set is decided.
                stop_reason = (f"removal of {removed} confirmed by the "
                               "minimum gamma0 (the l1 solve failed "
                               "numerically)")
                converged = True
                break
            if removed:
                # The early removal was not negligible after all: put back
                # the largest of the removed (kept to the end), retry.
                i = max(removed, key=lambda j: (sol.gammas[j], j))
                say(f"[reweight {it:2d}] without {removed} the solve fails "
                    f"({type(e).__name__}); keeping actuator {i}")
                kept.add(i)
                removed.remove(i)
                current = sorted(current + [i])
                unchanged = 0
                continue
            # Reweighting only changes the objective, not the feasible set:
            # a failure here is numerical. Keep the last good iterate.
            say(f"[reweight {it:2d}] solve failed ({e}); stopping with the "
                "previous iterate")
            stop_reason = "solver failure"
            break
        sol, removed = new, []
        g = sol.gammas
        trail = (trail + [g.copy()])[-3:]
        small = [i for i in current
                 if g[i] <= prune_threshold and i not in kept]
        if gam_prev is None:
            change = math.inf
        else:
            change = float(np.max(np.abs(g - gam_prev))) / max(
                float(np.max(np.abs(gam_prev))), np.finfo(float).tiny)
        eps_text = "-" if math.isinf(eps_solve) else f"{eps_solve:.3g}"
        say(
            f"[reweight {it:2d}] actuators {current} ({len(current)}/{nu})  "
            f"Gamma {fmt_vec(g)}  eps {eps_text}  objective "
            f"{sol.objective:.6g}  change {change:.2e}  {dt:.2f} s  "
            f"{sol.status}" + (f"  removing {small}" if small else "")
        )
        if small:
            removed = small
            current = [i for i in current if i not in small]
            unchanged = 0
        else:
            unchanged += 1
            if change < tol and eps_solve <= eps:
                converged = True
                stop_reason = f"converged (change {change:.2e} < tol {tol:g})"
                break
            if unchanged >= patience and eps_solve <= eps:
                falling = still_falling(
                    trail, [i for i in current if i not in kept],
                    prune_threshold=prune_threshold, horizon=horizon,
                    tol=tol)
                if not falling:
                    converged = True
                    stop_reason = (
                        f"settled (set unchanged for {unchanged} solves, no "
                        f"gamma_i reaching {prune_threshold:g} within "
                        f"{horizon} more or falling ever faster)")
                    break
                rest = [i for i in current if i not in falling]
                small_fall = all(
                    g[i] <= confirm_falling * prune_threshold
                    for i in falling)
                if small_fall and rest and tuple(falling) not in tested:
                    tested.add(tuple(falling))
                    if feasible_without(rest, it, why=(
                            f"only {falling} still falling")):
                        removed, current = list(falling), rest
                        converged = True
                        stop_reason = (
                            f"settled but for {falling}, still falling, "
                            "whose removal the minimum gamma0 confirms (set "
                            f"unchanged for {unchanged} solves)")
                        break
        gam_prev = g.copy()
        alpha = 1.0 / (eps_k + g)
        eps_solve, eps_k = eps_k, max(eps, eps_decay * eps_k)

    why = ("still falling" if stop_reason.startswith("settled but")
           else f"gamma_i <= {prune_threshold:g}")
    say(f"[prune] {stop_reason}; keeping {current}" + (
        f", pruning {removed} ({why})" if removed else ""))
    # Equal-weight re-solve; put back the last removals (largest gamma_i
    # first) if it fails.
    queue = sorted(removed, key=lambda i: -sol.gammas[i])
    restored, final, keep = [], None, list(current)
    while final is None:
        stage = "final" if not restored else "restore"
        try:
            try:
                final, dt = run(keep, None, stage, retries=False)
            except SolverFailureError as e:
                # As the polish does: close to the set's smallest gamma0 the
                # l1 problem can fail where the minimum-gamma0 one solves,
                # and that point is a design for gamma0 too (certified
                # below like any other).
                say(f"[{stage}] equal-weight re-solve on {keep} failed "
                    f"({e.status}); using the minimum-gamma0 point")
                final, dt = minimum_point(keep, stage)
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

    stats = {
        "num_solves": len(history),
        "total_solve_time": float(sum(h.solve_time for h in history)),
        "converged": bool(converged),
        "stop_reason": stop_reason,
        "restored_actuators": restored + sorted(kept),
        "eps": float(eps),
        "eps_start": float(eps_start),
        "eps_decay": float(eps_decay),
        "tol": float(tol),
        "prune_threshold": float(prune_threshold),
        "max_iterations": int(max_iterations),
    }
    design = certified_design(model, final, history=history, stats=stats,
                              num_samples=num_samples, seed=seed)
    design.solver_stats["wall_time"] = float(time.perf_counter() - t_start)
    cert = design.certificate
    say(f"[certify] passed at {cert.margins['num_points']} frozen rho: "
        f"performance {cert.margins['performance_norm']:.6g} <= gamma0 "
        f"{gamma0:.6g}")
    return design
