"""The study's designs and simulations as executor tasks.

:func:`run_study_tasks` runs every design of a
:class:`~drake_sparse.workflows.study.
StudyConfig` (norm x limit x model) through
:func:`~drake_sparse.sparsity.selection.select_actuators` (reweighted, polished
and
exact minimum; the smallest certified set is used) and every nonlinear run
(the open loop and each design, disturbed and free decay, with its Meshcat
replay), each as one task of an :class:`~drake_sparse.common.executor.Executor`:
a simulation starts as soon as its design is done, an LPV design as soon
as the LTI design of its specification is done (whose exact search bounds
the LPV one's from below). A task gets plain data (the config as YAML
text, a design as its dict) and rebuilds the models, the plant and its own
Meshcat in the worker; a replay comes back as HTML text.
:func:`simulate_runs` is one controller's two nonlinear runs.
"""

import dataclasses
import math
import os
import re
import tempfile
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Meshcat

from drake_sparse.common.executor import Executor
from drake_sparse.common.spec import DesignSpec, FailureSpec
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.systems.disturbance import initial_condition
from drake_sparse.systems.run_metrics import metrics
from drake_sparse.systems.simulation import Trajectory, simulate
from drake_sparse.wing.closed_loop import build_wing_closed_loop
from drake_sparse.wing.lpv import wing_scheduling
from drake_sparse.workflows.study_config import StudyConfig

__all__ = [
    "FRAGILITY_FACTOR",
    "design_order",
    "failure_run_task",
    "run_study_tasks",
    "simulate_runs",
    "smallest_gamma0_failed",
    "study_stage",
    "worker_meshcat",
]

#: The study's failure analysis compares every single failure of a
#: design's actuators with this multiple of its gamma0 (issue 19's
#: "gamma0_failed = 2 gamma0").
FRAGILITY_FACTOR = 2.0

#: A run's ``(norm, model, sqrt_ub)``.
_RunSpec = tuple[str, str, float]

# One Meshcat per worker process, started on first use.
_meshcat: list[Meshcat] = []


def _config(text):
    return yaml_load_typed(schema=StudyConfig, data=text)


def _model(config, name):
    from drake_sparse.wing.lpv import wing_lpv_model, wing_lti_model

    if name == "lti":
        return wing_lti_model(config.wing, weights=config.weights)
    return wing_lpv_model(config.wing, max_angle=config.max_angle,
                          weights=config.weights)


def design_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One study design (an executor task)."""
    from drake_sparse.common.spec import DesignSpec
    from drake_sparse.sparsity.selection import select_actuators
    from drake_sparse.sparsity.subset_search import (
        SubsetTable,
        configured_solver,
    )

    config = _config(task["config"])
    model = task.get("model_data")
    model = (_model(config, task["model"]) if model is None
             else AffineLpvModel.from_dict(model))
    rw = config.reweighting
    t0, c0 = time.perf_counter(), time.process_time()
    spec = DesignSpec(
        norm=task["norm"], gamma0=config.gamma0,
        gamma_ub=task["sqrt_ub"] ** 2, scheduled=config.scheduled,
        solver=configured_solver(config.solver), eps=rw.eps,
        max_iterations=rw.max_iterations, tol=rw.tol,
        prune_threshold=rw.prune_threshold,
        num_samples=config.certificate_samples, seed=config.seed,
        rate_bounds=(dict(config.rate_bounds) or None)
        if model.num_params else None)
    failures = task.get("failures")
    if failures is not None:
        # A fault-tolerant design (the price of resilience): infeasible is
        # a result, with what would be feasible.
        from drake_sparse.common.errors import InfeasibleSpecificationError
        spec = spec.replace(failures=failures["k"],
                            gamma0_failed=failures["gamma0_failed"],
                            failure_mode=failures["mode"])
        try:
            sel = select_actuators(model, spec,
                                   relaxation=task.get("relaxation"))
        except InfeasibleSpecificationError as e:
            return {"infeasible": str(e),
                    "feasible": smallest_gamma0_failed(model, spec,
                                                       reason=str(e)),
                    "time": time.perf_counter() - t0,
                    "cpu": time.process_time() - c0}
    else:
        sel = select_actuators(model, spec,
                               relaxation=task.get("relaxation"))
    table = sel.table
    # (Selection types both as object.)
    assert isinstance(sel.design, SparseDesign)
    assert table is None or isinstance(table, SubsetTable)
    return {"design": sel.design.to_dict(), "report": sel.to_dict(),
            "time": time.perf_counter() - t0,
            # CPU seconds of this task: its wall time on an idle core when
            # single-threaded (as the Clarabel solves are), whatever the
            # machine's load.
            "cpu": time.process_time() - c0,
            "table": None if table is None else table.to_dict()}


def simulate_runs(
    config: StudyConfig,
    design: SparseDesign | None,
    out_dir: str,
    name: str,
    meshcat: Meshcat | None,
) -> tuple[Trajectory, dict[str, Any]]:
    """Two runs of one controller: the paper's disturbance and a free decay.

    The disturbance run gives the trajectories, peak controls and the
    replay; the free decay (same initial condition, no noise, no gust) gives
    overshoot and settling time, which the persistent noise would otherwise
    blur.
    """
    rho_box = None
    if design is None:
        n = config.wing.num_bars
        rho_box = (np.zeros(n), np.full(n, config.max_angle**2))
    x0 = initial_condition(config.disturbance, config.wing.num_bars)
    quiet = dataclasses.replace(
        config.disturbance, noise_amplitude=0.0, gust_amplitude=0.0
    )
    results = []
    for disturbance, record in ((config.disturbance, True), (quiet, False)):
        record = record and config.replays
        loop = build_wing_closed_loop(
            wing_params=config.wing,
            design=design,
            scheduling=wing_scheduling,
            disturbance=disturbance,
            meshcat=meshcat if record else None,
            rho_box=rho_box,
        )
        traj = simulate(
            loop,
            duration=config.duration,
            initial_state=x0,
            seed=config.seed,
            record=record,
            html_path=(
                os.path.join(out_dir, f"replay_{name}.html") if record else None
            ),
        )
        results.append((traj, metrics(traj, design=design)))
    (traj, m), (_, m_free) = results
    m = dict(m)
    m["free_decay"] = m_free
    return traj, m


def worker_meshcat() -> Meshcat:
    """This worker process's one Meshcat (started on first use)."""
    if not _meshcat:
        from pydrake.geometry import StartMeshcat

        _meshcat.append(StartMeshcat())
    return _meshcat[0]


def simulation_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One design's (or the open loop's) two runs (an executor task)."""
    c0 = time.process_time()
    config = _config(task["config"])
    design = task["design"]
    if design is not None:
        design = SparseDesign.from_dict(design)
    meshcat = worker_meshcat() if config.replays else None
    with tempfile.TemporaryDirectory() as tmp:
        traj, m = simulate_runs(config, design, tmp, task["name"],
                                  meshcat)
        path = os.path.join(tmp, f"replay_{task['name']}.html")
        html = None
        if os.path.exists(path):
            with open(path, encoding="utf-8") as f:
                html = f.read()
    if design is not None:
        # How fragile the design is: every single failure at the
        # certificate's points, against FRAGILITY_FACTOR x gamma0.
        from drake_sparse.certify.failures import analyze_failures

        m["single_failures"] = analyze_failures(
            design, k=1,
            gamma0_failed=FRAGILITY_FACTOR * design.gamma0).to_dict()
    return {"trajectory": traj, "metrics": m, "html": html,
            "cpu": time.process_time() - c0}


# The bisection of smallest_gamma0_failed: at most this many doublings of
# gamma0_failed above the requested one, then down to this ratio.
_MAX_DOUBLINGS = 4
_RATIO = 1.05
# The point a passive refusal reports (drake_sparse.lmi.passive).
_REACHED = re.compile(
    r"the best found meets gamma0 = ([0-9.eE+-]+) with gamma0_failed = "
    r"([0-9.eE+-]+)")


def _feasible_margin(g):
    # A set is feasible when its minimum beats the bound by 1e-3
    # (drake_sparse.sparsity.subset_search's rule).
    return g * (1 + 1e-3)


def smallest_gamma0_failed(
    model: AffineLpvModel, spec: DesignSpec, *, reason: str = ""
) -> dict[str, Any]:
    """What would be feasible when a tolerant specification is not: the
    smallest ``gamma0_failed`` with every actuator installed.

    Reconfigure: each scenario has its own controller and every shared
    ``gamma_i`` may sit at ``gamma_UB``, so the scenarios are independent
    and the smallest ``gamma0_failed`` is the largest minimum ``gamma0``
    of the plant without each scenario's failed actuators (one
    minimum-gamma0 solve per scenario, exact up to the solver). Passive:
    the point the passive synthesis reached, when its refusal (``reason``)
    names one (:mod:`drake_sparse.lmi.passive`: both bounds scaled by the
    one factor its descent minimises); else a bisection on
    ``gamma0_failed`` (doubling up to 16 times the requested value, then
    to within 5 %) of the common-X minimum-gamma0 problem against the
    healthy ``gamma0``.

    Parameters
    ----------
    model : AffineLpvModel
    spec : DesignSpec
        The infeasible tolerant specification (``failures >= 1``).
    reason : str
        The refusal's message.

    Returns
    -------
    dict
        ``gamma0_failed`` (float, or None when none was found: ``how``
        says up to where), ``how`` (one line), ``solves``.
    """
    from drake_sparse.common.errors import (
        InfeasibleSpecificationError,
        SolverFailureError,
    )
    from drake_sparse.common.spec import failure_scenarios
    from drake_sparse.lmi.gamma0 import minimum_gamma0

    f = spec.failure_spec()
    assert f is not None  # (a tolerant specification)
    every = list(range(model.nu))
    kw = dict(norm=spec.norm, gamma_ub=spec.gamma_ub,
              scheduled=spec.scheduled, solver=spec.solver or "auto")
    solves = [0]

    def g_min(actuators, failures=None):
        solves[0] += 1
        try:
            return minimum_gamma0(model, actuators=actuators,
                                  failures=failures, **kw)
        except InfeasibleSpecificationError:
            return math.inf

    try:
        if f.mode == "reconfigure":
            worst = max(g_min([i for i in every if i not in s])
                        for s in failure_scenarios(every, f.k))
            value = _feasible_margin(worst)
            return {"gamma0_failed": value if math.isfinite(value) else None,
                    "how": "the largest minimum gamma0 of the plant "
                    "without a scenario's actuators (each scenario its own "
                    "controller, every gamma_i at gamma_UB)",
                    "solves": solves[0]}

        last = [math.inf]

        found = _REACHED.search(reason)
        if found is not None:
            return {"gamma0_failed": float(found.group(2)),
                    "gamma0": float(found.group(1)),
                    "how": "the passive synthesis's best point (a "
                    "Lyapunov matrix per scenario): both bounds scaled",
                    "solves": 0}

        def ok(g1):
            g = g_min(every, FailureSpec(k=f.k, gamma0_failed=g1,
                                         mode=f.mode))
            last[0] = g
            return _feasible_margin(g) < spec.gamma0

        lo, hi = f.gamma0_failed, 2 * f.gamma0_failed
        for _ in range(_MAX_DOUBLINGS):
            if ok(hi):
                break
            lo, hi = hi, 2 * hi
        else:
            healthy = ("no design at all" if not math.isfinite(last[0])
                       else f"the smallest healthy gamma0 is "
                       f"{last[0]:.3g} > {spec.gamma0:g}")
            return {"gamma0_failed": None,
                    "how": f"none with gamma0_failed up to {lo:.3g}, all "
                    f"actuators: there {healthy}",
                    "healthy_gamma0": (last[0] if math.isfinite(last[0])
                                       else None),
                    "solves": solves[0]}
        while hi / lo > _RATIO:
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        return {"gamma0_failed": hi,
                "how": "bisection of the passive minimum-gamma0 problem, "
                f"all actuators, to within {100 * (_RATIO - 1):.0f} %",
                "solves": solves[0]}
    except SolverFailureError as e:
        return {"gamma0_failed": None,
                "how": f"not found: a solve failed ({e})",
                "solves": solves[0]}


def failure_run_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One failure-injected run of the wing (an executor task): the
    paper's disturbance, ``task["actuator"]`` failing at
    ``resilience.failure_time``, detected ``detection_delay`` later by a
    bank, with its replay (HTML text)."""
    from drake_sparse.systems.actuator_failures import FailureSchedule
    from drake_sparse.systems.disturbance import initial_condition
    from drake_sparse.systems.run_metrics import metrics
    from drake_sparse.systems.simulation import simulate
    from drake_sparse.wing.closed_loop import build_wing_closed_loop
    from drake_sparse.wing.lpv import wing_scheduling

    c0 = time.process_time()
    config = yaml_load_typed(schema=StudyConfig, data=task["config"])
    design = SparseDesign.from_dict(task["design"])
    r = config.resilience
    schedule = FailureSchedule(events=[(r.failure_time, task["actuator"])],
                               detection_delay=r.detection_delay)
    meshcat = worker_meshcat() if config.replays else None
    loop = build_wing_closed_loop(
        wing_params=config.wing, design=design, scheduling=wing_scheduling,
        disturbance=config.disturbance, meshcat=meshcat, failures=schedule)
    html = None
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "replay.html")
        traj = simulate(
            loop, duration=config.duration,
            initial_state=initial_condition(config.disturbance,
                                            config.wing.num_bars),
            seed=config.seed, record=meshcat is not None,
            html_path=path if meshcat is not None else None,
            max_angle=r.stop_angle)
        if os.path.exists(path):
            with open(path, encoding="utf-8") as f:
                html = f.read()
    m = dict(metrics(traj, design=design))
    m["stopped"] = traj.stopped
    m["end_time"] = float(traj.t[-1])
    return {"trajectory": traj, "metrics": m, "html": html,
            "cpu": time.process_time() - c0}


def study_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """A design or a simulation (the study's one executor function)."""
    if task["kind"] == "design":
        return design_task(task)
    if task["kind"] == "failure_run":
        return failure_run_task(task)
    return simulation_task(task)


def design_order(names: Mapping[str, _RunSpec]) -> list[str]:
    """The order the designs start in: the LTI designs, whose exact
    searches are the LPV searches' relaxations, first; H-infinity (the
    long LPV designs) before H2; then as listed."""
    rank = {"lti": 0, "lpv": 1}
    norm = {"hinf": 0, "h2": 1}
    keys = list(names)
    return sorted(keys, key=lambda k: (rank.get(names[k][1], 2),
                                       norm.get(names[k][0], 2),
                                       keys.index(k)))


def study_stage(
    designs_done: int, num_designs: int, sims_done: int, num_sims: int
) -> str:
    """What the study is doing, for its progress lines and the heartbeat.

    Designing while any design is unfinished (simulations run in between,
    each as soon as its design is done), then simulating.

    Examples
    --------
    >>> study_stage(1, 4, 1, 5)
    'designing 2 of 4 (1 of 5 simulations done)'
    >>> study_stage(4, 4, 2, 5)
    'simulating 3 of 5'
    """
    if designs_done < num_designs:
        return (f"designing {designs_done + 1} of {num_designs} "
                f"({sims_done} of {num_sims} simulations done)")
    return f"simulating {min(sims_done + 1, num_sims)} of {num_sims}"


def run_study_tasks(
    config: StudyConfig,
    names: Mapping[str, _RunSpec],
    executor: Executor,
    say: Callable[[str], Any],
    *,
    models: Mapping[str, AffineLpvModel] | None = None,
    work: str | None = None,
    simulate: bool = True,
    failures: Mapping[str, Any] | None = None,
    infeasible: dict[str, dict[str, Any]] | None = None,
) -> tuple[
    dict[str, tuple[SparseDesign, dict[str, Any], float]],
    dict[str, tuple[Trajectory, dict[str, Any]]],
    dict[str, dict[str, float | None]],
]:
    """Every design and simulation, each simulation as soon as its design
    is done, each LPV design as soon as its LTI design is done (the LTI
    exact search is the LPV one's relaxation: its infeasible sets are not
    solved again, :func:`~drake_sparse.sparsity.subset_search.is_relaxation`).

    ``names`` maps a run name to ``(norm, model, sqrt_ub)``; ``models``
    (optional) the model names to built models, sent to the tasks (else
    each task builds its own); replays are written into ``work``.
    ``simulate`` False: the designs only (a plant of your own, which the
    study has as a model, not as a plant to run). ``failures``
    (:meth:`~drake_sparse.common.spec.FailureSpec.to_dict`): fault-tolerant
    designs, whose infeasible specifications are results, put into
    ``infeasible`` (``{name: {"reason", "feasible", ...}}``; a
    reconfiguring LPV one without a solve when its LTI relaxation is
    infeasible) and left out of ``designs``.

    Returns
    -------
    designs : dict
        ``{name: (design, report, seconds)}``.
    sims : dict
        ``{name: (trajectory, metrics)}``, the open loop as
        ``"open_loop"``.
    cpu : dict
        ``{name: {"design": s, "simulation": s}}``, each task's CPU time.
    """
    from drake_sparse.model.relaxation import is_relaxation
    from drake_sparse.workflows.study_report import format_set, format_sets

    text = yaml_dump_typed(config)
    models = models or {}
    data = {m: v.to_dict() for m, v in models.items()}
    relaxable = ("lti" in models and "lpv" in models
                 and is_relaxation(models["lti"], models["lpv"]))
    by_spec = {(v[0], v[1], v[2]): k for k, v in names.items()}

    def design(k, relaxation=None):
        norm, model, sqrt_ub = names[k]
        return dict(kind="design", name=k, config=text, norm=norm,
                    model=model, sqrt_ub=sqrt_ub,
                    model_data=data.get(model), relaxation=relaxation,
                    failures=failures)

    def waits(k):
        norm, model, sqrt_ub = names[k]
        return (relaxable and model == "lpv"
                and (norm, "lti", sqrt_ub) in by_spec)

    def now():
        # The stage after each line ("; now ..."): what the CLI's
        # heartbeat says while the next result is awaited.
        if not simulate and len(designs) + len(failed) == len(names):
            return "; now writing the outputs"
        return "; now " + study_stage(len(designs) + len(failed),
                                      len(names), len(sims), num_sims)

    num_sims = len(names) + 1 if simulate else 0
    items = [design(k) for k in design_order(names) if not waits(k)]
    if simulate:
        items.append(dict(kind="simulation", config=text, design=None,
                          name="open_loop"))
    designs: dict[str, tuple[SparseDesign, dict[str, Any], float]] = {}
    sims: dict[str, tuple[Trajectory, dict[str, Any]]] = {}
    cpu: dict[str, dict[str, float | None]] = {}
    failed = {} if infeasible is None else infeasible
    tasks = list(items)  # the executor's list: what got() returns is added
    say(f"[study] {len(names)} designs and {num_sims} simulations"
        f"{now()}")

    def got(k, r):
        task = tasks[k]
        name = task["name"]
        cpu.setdefault(name, {})[task["kind"]] = r.get("cpu")
        if task["kind"] == "simulation":
            if r["html"] is not None and work is not None:
                path = os.path.join(work, f"replay_{name}.html")
                with open(path, "w", encoding="utf-8") as f:
                    f.write(r["html"])
            sims[name] = (r["trajectory"], r["metrics"])
            say(f"[study] {name}: simulated{now()}")
            return ()
        norm, model, sqrt_ub = names[name]
        lpv = by_spec.get((norm, "lpv", sqrt_ub))
        if "infeasible" in r:
            failed[name] = {"reason": r["infeasible"],
                            "feasible": r["feasible"], "time": r["time"]}
            say(f"[study] {name}: infeasible ({r['infeasible']}){now()}")
            if model == "lti" and lpv is not None and waits(lpv) and (
                    failures is not None and failures["mode"] == "passive"):
                # The passive synthesis is a descent (lmi.passive), not a
                # proof: the LPV design is tried on its own.
                more = [design(lpv)]
                tasks.extend(more)
                return more
            if model == "lti" and lpv is not None and waits(lpv):
                # The LTI model's LMIs are among the LPV model's (its
                # vertex rho = 0), a convex problem: infeasible there
                # too, without a solve.
                failed[lpv] = {
                    "reason": "not met on the LTI model, whose LMIs (the "
                    "LPV box's vertex rho = 0) are among these: not met "
                    "here either", "feasible": r["feasible"],
                    "feasible_is_lower_bound": True, "time": 0.0}
                say(f"[study] {lpv}: infeasible, as its LTI relaxation"
                    f"{now()}")
            return ()
        rep = r["report"]
        designs[name] = (SparseDesign.from_dict(r["design"]), rep, r["time"])
        say(f"[study] {name}: reweighted {format_set(rep['reweighted'])} "
            f"({rep['reweight_stop']}), "
            f"polished {format_set(rep['polished'])}, "
            f"exact {format_sets(rep['exact_sets'])}; using {rep['used']} "
            f"({r['time']:.0f} s, {rep['num_solves']} selection solves)"
            f"{now()}")
        more = []
        if model == "lti" and lpv is not None and waits(lpv):
            relaxation = (None if r["table"] is None
                          else (data["lti"], r["table"]))
            more.append(design(lpv, relaxation))
        if simulate:
            more.append(dict(kind="simulation", config=text, name=name,
                             design=r["design"]))
        tasks.extend(more)
        return more

    executor.map(study_task, items, desc="study: designs and simulations",
                 on_result=got)
    return designs, sims, cpu
