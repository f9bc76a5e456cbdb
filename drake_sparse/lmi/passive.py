"""Passive fault tolerance with a Lyapunov matrix per failure scenario.

The common-X passive problem (:func:`drake_sparse.lmi.failures.
build_failure_problem`) asks one ``X`` to certify the healthy loop and
every failed one; :func:`passive_descent` looks for one controller
``K(rho)`` whose every loop has its own ``X_F`` (the bilinear problem of
:mod:`drake_sparse.lmi.failures`, "scenario-dependent Lyapunov"), by
alternating two convex steps from the common-X solution:

1. the common-X problem with the smallest scale ``s`` (healthy bound
   ``s gamma0``, every scenario ``s gamma0_failed``; H2: squared bounds
   scaled) -- the start, as conservative as today's form;
2. ``K`` fixed: each ``X_F`` free (an analysis of ``K``), smallest ``s``;
3. the ``X_F`` fixed: ``W`` free, ``K = W X_0^-1``, smallest ``s``;

then 2, 3, ... while ``s`` decreases by more than ``tol`` (relative).
Every iterate's previous point is feasible in the next step, so ``s`` does
not increase (up to the LMI margin), and every iterate is a design: a
gain and, per scenario, its ``(X_F, W_F = K X_F)`` satisfying Theorem 1 or
2 of the failed plant. This is the analysis/synthesis alternation of
iterative-LMI methods (El Ghaoui & Balakrishnan, CDC 1994; for fixed
Lyapunov matrices per objective, Scherer, Gahinet & Chilali, IEEE TAC 42,
1997): a local method, never more conservative than the common X it
starts from.

The result's Lyapunov matrices (:attr:`PassiveDescent.lyapunov`) are then
held fixed by the sparsity search (``FailureSpec.lyapunov``): with them the
passive problem is an LMI in ``(W, gamma_i)`` whose row sparsity is the
controller's, so the reweighting, the polish and the exact minimum run on
it unchanged.
"""

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from drake_sparse.common.errors import InfeasibleSpecificationError
from drake_sparse.common.spec import FailureSpec
from drake_sparse.lmi.arguments import check_common
from drake_sparse.lmi.failures import (
    ScenarioLayout,
    build_scenario_problem,
    check_failure_formulation,
)
from drake_sparse.lmi.formulations import resolve_formulation, resolve_solver
from drake_sparse.lmi.solve import (
    Reductions,
    in_coordinates,
    solve_with_retries,
)
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.solvers.registry import get_solver, merged_options

__all__ = ["PassiveDescent", "passive_descent", "passive_failures"]

_log = logging.getLogger(__name__)


@dataclass
class PassiveDescent:
    """What :func:`passive_descent` reached.

    Attributes
    ----------
    scale : float
        The smallest ``s`` found: the healthy loop meets ``s gamma0`` and
        every scenario ``s gamma0_failed`` (H2: ``sqrt`` of the squared
        scale, so this is also a factor on the norms). ``<= 1``: the
        specification is met.
    common_scale : float
        The common-X form's smallest ``s`` (inf: infeasible for any).
    lyapunov : dict
        ``{(): X_0, F: X_F}`` of the best iterate (model coordinates).
    gain : numpy.ndarray
        Its ``K`` coefficients ``(1 + pw, nu, nx)``.
    history : list of float
        ``s`` after each step (the first the common X's).
    solver_time : float
        Seconds in the solver, all steps.
    """

    scale: float
    common_scale: float
    lyapunov: dict[tuple[int, ...], np.ndarray]
    gain: np.ndarray
    history: list[float] = field(default_factory=list)
    solver_time: float = 0.0


def _scale(att: object, norm: str) -> float:
    lay = att.problem.layout  # type: ignore[attr-defined]
    assert isinstance(lay, ScenarioLayout) and lay.i_scale is not None
    s = float(att.v[lay.i_scale])  # type: ignore[attr-defined]
    return float(np.sqrt(max(s, 0.0))) if norm == "h2" else s


def _gain_of(att: object) -> tuple[np.ndarray, dict[tuple[int, ...],
                                                    np.ndarray]]:
    """``(K coefficients, {F: X_F})`` of a solved step."""
    X, W, _, _ = att.unpack()  # type: ignore[attr-defined]
    lay = att.problem.layout  # type: ignore[attr-defined]
    K = np.stack([np.linalg.solve(X, Wj.T).T for Wj in W])
    lyap: dict[tuple[int, ...], np.ndarray] = {(): X}
    for d in lay.unpack_scenarios(att.v, att.scaling):  # type: ignore
        lyap[tuple(d["failed"])] = d["X"]
    return K, lyap


def passive_descent(
    model: AffineLpvModel, *, failures: FailureSpec, norm: str,
    gamma0: float, gamma_ub: float, selected: Sequence[int], pw: int,
    solver: str, reductions: Reductions | None = None,
    max_steps: int = 8, tol: float = 0.01, stop_below: float | None = None,
    start_gain: np.ndarray | Callable[[], np.ndarray | None] | None = None,
    progress: Callable[[str], object] | None = None,
) -> PassiveDescent:
    """The alternating descent of the module docstring on ``selected``.

    Parameters
    ----------
    model : AffineLpvModel
    failures : FailureSpec
        ``mode`` ``"passive"``.
    norm, gamma0, gamma_ub, selected, pw
        As :func:`~drake_sparse.lmi.failures.build_failure_problem`.
    solver : str
        A resolved solver name.
    max_steps : int, optional
        Alternating steps after the common-X start.
    tol : float, optional
        Stop when a step lowers ``s`` by less than this (relative) and
        ``s <= 1`` already, or by less than a tenth of it otherwise.
    stop_below : float, optional
        Return the common-X start when its ``s`` is at most this (None:
        always descend).
    start_gain : numpy.ndarray, optional
        A second start, ``K`` coefficients ``(1 + pw, nu, nx)`` (e.g. the
        descent's gain on the model frozen at one point): analysed after
        the common-X start, the better of the two is descended from; a
        callable is called only when the common-X start falls short.
    progress : callable, optional
        Called with one line per solve (default: logged at INFO).

    Returns
    -------
    PassiveDescent

    Raises
    ------
    InfeasibleSpecificationError
        When not even the common-X start exists (no controller with one
        quadratic Lyapunov function for every plant meets the per-actuator
        bounds ``gamma_i <= gamma_ub`` at any scale).
    """
    reductions = Reductions() if reductions is None else reductions
    say = progress if progress is not None else _log.info
    name = get_solver(solver).name
    options = merged_options(name, None)
    alpha = np.ones(len(selected))
    t0 = time.process_time()
    spent = 0.0

    def run(fixed: str, **kw: object) -> object:
        nonlocal spent

        def build(t: float, eps: float):  # type: ignore[no-untyped-def]
            return build_scenario_problem(
                in_coordinates(model, t), failures=failures, norm=norm,
                gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
                selected=selected, pw=pw, eps=eps, fixed=fixed,
                objective="descent", t=t, reductions=reductions,
                **kw)  # type: ignore[arg-type]
        att = solve_with_retries(build, name, options)
        spent += att.solver_time
        return att

    att = run("common")
    if not att.ok:  # type: ignore[attr-defined]
        raise InfeasibleSpecificationError(
            f"no passive {norm} design on actuators {list(selected)} with "
            f"every gamma_i <= gamma_ub = {gamma_ub:g}: not even one "
            "controller with a common X for the healthy and every failed "
            "plant exists at any scale of (gamma0, gamma0_failed) (the "
            f"solver reports {att.status!r}); try "  # type: ignore
            "failure_mode='reconfigure' or a larger gamma_ub",
            bound="gamma0_failed", requested=failures.gamma0_failed)
    s = _scale(att, norm)
    common = s
    K, lyap = _gain_of(att)
    best = (s, K, lyap)
    history = [s]
    if stop_below is not None and s <= stop_below:
        return PassiveDescent(scale=s, common_scale=s, lyapunov=lyap,
                              gain=K, history=history, solver_time=spent)
    say(f"passive descent: common X, scale {s:.4g} (healthy "
        f"{s * gamma0:.4g}, failed {s * failures.gamma0_failed:.4g}; "
        f"{time.process_time() - t0:.0f} s CPU)")
    if callable(start_gain):
        start_gain = start_gain()
    # Whether the next X_F-step would analyse the gain of best again, and
    # whether best's X_F are an analysis of its gain.
    analysed = best_analysed = False
    if start_gain is not None:
        att = run("gain", gain=np.asarray(start_gain, dtype=float))
        if att.ok:  # type: ignore[attr-defined]
            s_w = _scale(att, norm)
            history.append(s_w)
            say(f"passive descent: the start gain, scale {s_w:.4g} "
                f"({time.process_time() - t0:.0f} s CPU)")
            if s_w < best[0]:
                K_w, lyap_w = _gain_of(att)
                best = (s_w, K_w, lyap_w)
                analysed = best_analysed = True
    for step in range(max_steps):
        for fixed in ("gain", "lyapunov"):
            if analysed:
                analysed = False
                continue
            kw = ({"gain": best[1]} if fixed == "gain" else
                  {"lyapunov": best[2]})
            att = run(fixed, **kw)
            if not att.ok:  # type: ignore[attr-defined]
                say(f"passive descent: step {step + 1} ({fixed} fixed) "
                    f"failed: {att.status}")  # type: ignore[attr-defined]
                continue
            s_new = _scale(att, norm)
            K_new, lyap_new = _gain_of(att)
            if fixed == "lyapunov":
                # The X_F of this step are the ones held: keep them with
                # the new gain (its own analysis follows next step).
                lyap_new = best[2]
            history.append(s_new)
            say(f"passive descent: step {step + 1} ({fixed} fixed), scale "
                f"{s_new:.4g} ({time.process_time() - t0:.0f} s CPU)")
            if s_new < best[0]:
                best = (s_new, K_new, lyap_new)
                best_analysed = fixed == "gain"
        gain_ = history[-3] - history[-1] if len(history) >= 3 else 1.0
        if gain_ < (tol if best[0] <= 1.0 else 0.1 * tol) * best[0]:
            break
    # The Lyapunov matrices to hold are an analysis of the best gain.
    att = None if best_analysed else run("gain", gain=best[1])
    if att is not None and att.ok:  # type: ignore[attr-defined]
        s_fin = _scale(att, norm)
        _, lyap = _gain_of(att)
        history.append(s_fin)
        if s_fin <= best[0] * (1 + 1e-6):
            best = (min(s_fin, best[0]), best[1], lyap)
    say(f"passive descent: scale {best[0]:.4g} after {len(history)} solves "
        f"({time.process_time() - t0:.0f} s CPU)")
    return PassiveDescent(scale=best[0], common_scale=common,
                          lyapunov=best[2], gain=best[1], history=history,
                          solver_time=spent)


def _frozen(model: AffineLpvModel, rho: np.ndarray) -> AffineLpvModel:
    """``model`` at the point ``rho``, as an LTI model."""
    m = model.evaluate(rho)
    return AffineLpvModel(A=m.A, Bu=m.Bu, Bw=m.Bw, Cz=m.Cz, Du=m.Du,
                          Dw=m.Dw)


def passive_failures(
    model: AffineLpvModel, *, failures: FailureSpec | None, norm: str,
    gamma0: float, gamma_ub: float, actuators: Sequence[int] | None,
    scheduled: bool, solver: str | None, formulation: str = "auto",
    max_steps: int | None = None, start_steps: int = 12,
    progress: Callable[[str], object] | None = None,
) -> FailureSpec | None:
    """The failure specification a passive design's solves take.

    ``failures`` itself (no failures, a bank, or a passive problem the
    common ``X`` already meets: today's problem), else a copy whose
    ``lyapunov`` holds :func:`passive_descent`'s matrices on
    ``actuators`` (every candidate), so that every later solve (the
    reweighting, the polish, the exact search) poses the passive problem
    with those Lyapunov matrices held fixed.

    Parameters
    ----------
    max_steps : int, optional
        Alternations of the descent on ``model`` itself. Default: one
        after the start from the LPV model frozen at its box centre, and
        ``start_steps`` on an LTI model (its own centre, no cheaper start).
    start_steps : int, optional
        Alternations of the descent at the box centre.

    Raises
    ------
    InfeasibleSpecificationError
        When the descent stops above the specification: the message gives
        the pair ``(gamma0, gamma0_failed)`` it reached (both scaled by
        the same factor).
    """
    if failures is None or failures.mode != "passive" or (
            failures.lyapunov is not None):
        return failures
    say = progress if progress is not None else _log.info
    selected, _ = check_common(model, norm, actuators, scheduled)
    check_failure_formulation(resolve_formulation(model, formulation))
    name = resolve_solver(solver or "auto", model, "vertices", norm)
    t0 = time.process_time()
    # The descent with a constant gain (pw = 0): its programs are several
    # times smaller than the scheduled ones, and the X_F it finds hold a
    # scheduled W(rho) too (a constant W is one), so the scheduled problem
    # with them fixed is feasible wherever the constant one is.
    def start() -> np.ndarray | None:
        # Called only when the common X falls short: a start from the
        # model frozen at the box centre, whose descent is 2**p times
        # cheaper per step; on the wing its gain is well within the
        # specification on the whole box, where the common X is several
        # times off (docs/failures.md).
        if model.is_lti:
            return None
        centre = _frozen(model, 0.5 * (model.rho_lower + model.rho_upper))
        try:
            return passive_descent(
                centre, failures=failures, norm=norm, gamma0=gamma0,
                gamma_ub=gamma_ub, selected=selected, pw=0, solver=name,
                max_steps=start_steps,
                progress=lambda line: say("[centre] " + line)).gain
        except InfeasibleSpecificationError:
            return None

    # An LTI model is its own centre: no cheaper start exists, so by
    # default its descent gets the start's steps (one alternation stopped
    # the LTI wing at scale 1.41 where the descent goes on below 1); an
    # LPV model's one alternation refines the centre's gain on the box.
    if max_steps is None:
        max_steps = start_steps if model.is_lti else 1
    res = passive_descent(
        model, failures=failures, norm=norm, gamma0=gamma0,
        gamma_ub=gamma_ub, selected=selected, pw=0, solver=name,
        max_steps=max_steps,
        stop_below=1.0, start_gain=start, progress=say)
    cpu = time.process_time() - t0
    if res.common_scale <= 1.0:
        return failures  # the common X meets it: today's problem
    if res.scale >= 1.0:
        s = res.scale
        raise InfeasibleSpecificationError(
            f"gamma0_failed = {failures.gamma0_failed:g} with gamma0 = "
            f"{gamma0:g} was not reached by a passive {norm} design on "
            f"actuators {selected} (gamma_i <= gamma_ub = {gamma_ub:g}, "
            f"every failure of up to {failures.k}): the best found meets "
            f"gamma0 = {s * gamma0:.4g} with gamma0_failed = "
            f"{s * failures.gamma0_failed:.4g} (one controller, a Lyapunov "
            f"matrix per scenario, {len(res.history)} alternating solves in "
            f"{cpu:.0f} s CPU; the common X reached only "
            f"{res.common_scale * gamma0:.4g} / "
            f"{res.common_scale * failures.gamma0_failed:.4g}); try those "
            "bounds or failure_mode='reconfigure'",
            bound="gamma0_failed", requested=failures.gamma0_failed)
    say(f"passive: a Lyapunov matrix per scenario (scale {res.scale:.4g}, "
        f"common X {res.common_scale:.4g}, {cpu:.0f} s CPU)")
    return replace(failures, lyapunov=res.lyapunov)
