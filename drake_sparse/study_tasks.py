"""The study's designs and simulations as executor tasks.

:func:`run_designs` runs every design of a :class:`~drake_sparse.study.
StudyConfig` (norm x limit x model) through
:func:`~drake_sparse.selection.select_actuators` (reweighted, polished and
exact minimum; the smallest certified set is used), and
:func:`run_simulations` every nonlinear run (the open loop and each
design, disturbed and free decay, with its Meshcat replay), each as one
task of an :class:`~drake_sparse.executor.Executor`. A task gets plain
data (the config as YAML text, a design as its dict) and rebuilds the
models, the plant and its own Meshcat in the worker; a replay comes back
as HTML text. :func:`sets_markdown` is the summary's table of the sets.
"""

import os
import tempfile
import time

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

__all__ = ["run_designs", "run_simulations", "sets_markdown"]

_meshcat = []  # one Meshcat per worker process, started on first use


def _config(text):
    from drake_sparse.study import StudyConfig

    return yaml_load_typed(schema=StudyConfig, data=text)


def _model(config, name):
    from drake_sparse.wing import wing_lpv_model, wing_lti_model

    if name == "lti":
        return wing_lti_model(config.wing, weights=config.weights)
    return wing_lpv_model(config.wing, max_angle=config.max_angle,
                          weights=config.weights)


def design_task(task):
    """One study design (an executor task)."""
    from drake_sparse.lpv import AffineLpvModel
    from drake_sparse.selection import select_actuators

    config = _config(task["config"])
    model = task.get("model_data")
    model = (_model(config, task["model"]) if model is None
             else AffineLpvModel.from_dict(model))
    rw = config.reweighting
    t0 = time.perf_counter()
    sel = select_actuators(
        model, norm=task["norm"],
        gamma0=config.gamma0, gamma_ub=task["sqrt_ub"] ** 2,
        scheduled=config.scheduled, solver=config.solver,
        reweighting=dict(eps=rw.eps, max_iterations=rw.max_iterations,
                         tol=rw.tol, prune_threshold=rw.prune_threshold),
        num_samples=config.certificate_samples, seed=config.seed)
    return {"design": sel.design.to_dict(), "report": sel.to_dict(),
            "time": time.perf_counter() - t0}


def simulation_task(task):
    """One design's (or the open loop's) two runs (an executor task)."""
    from drake_sparse.design import SparseDesign
    from drake_sparse.study import _simulate

    config = _config(task["config"])
    design = task["design"]
    if design is not None:
        design = SparseDesign.from_dict(design)
    meshcat = None
    if config.replays:
        if not _meshcat:
            from pydrake.geometry import StartMeshcat

            _meshcat.append(StartMeshcat())
        meshcat = _meshcat[0]
    with tempfile.TemporaryDirectory() as tmp:
        traj, m = _simulate(config, design, tmp, task["name"], meshcat)
        path = os.path.join(tmp, f"replay_{task['name']}.html")
        html = None
        if os.path.exists(path):
            with open(path, encoding="utf-8") as f:
                html = f.read()
    return {"trajectory": traj, "metrics": m, "html": html}


def run_designs(config, names, executor, say, models=None):
    """Every design; returns ``{name: (design, report, seconds)}``.

    ``names`` maps a run name to ``(norm, model, sqrt_ub)``; ``models``
    (optional) the model names to built models, sent to the tasks (else
    each task builds its own).
    """
    from drake_sparse.design import SparseDesign

    text = yaml_dump_typed(config)
    # The LPV designs are the long tasks: start them first.
    keys = sorted(names, key=lambda k: names[k][1] != "lpv")
    data = {m: v.to_dict() for m, v in (models or {}).items()}
    tasks = [dict(config=text, norm=names[k][0], model=names[k][1],
                  sqrt_ub=names[k][2], model_data=data.get(names[k][1]))
             for k in keys]
    out = {}

    def got(k, r):
        rep = r["report"]
        say(f"[study] {keys[k]}: reweighted {_one(rep['reweighted'])} "
            f"({rep['reweight_stop']}), polished {_one(rep['polished'])}, "
            f"exact {_sets(rep['exact_sets'])}; using {rep['used']} "
            f"({r['time']:.0f} s)")
        out[keys[k]] = (SparseDesign.from_dict(r["design"]), rep, r["time"])

    executor.map(design_task, tasks, desc="study: designs", on_result=got)
    return out


def run_simulations(config, designs, work, executor, say):
    """The open loop and every design; returns ``{name: (traj, metrics)}``
    (the open loop under ``"open_loop"``), replays written into ``work``.
    """
    text = yaml_dump_typed(config)
    keys = ["open_loop", *designs]
    tasks = [dict(config=text, design=None, name="open_loop")] + [
        dict(config=text, design=d.to_dict(), name=name)
        for name, (d, _, _) in designs.items()]
    out = {}

    def got(k, r):
        if r["html"] is not None:
            path = os.path.join(work, f"replay_{keys[k]}.html")
            with open(path, "w", encoding="utf-8") as f:
                f.write(r["html"])
        out[keys[k]] = (r["trajectory"], r["metrics"])
        say(f"[study] {keys[k]}: simulated")

    executor.map(simulation_task, tasks, desc="study: simulations",
                 on_result=got)
    return out


def _one(s):
    return "{" + ", ".join(str(i + 1) for i in s) + "}"


def _sets(sets):
    return " or ".join(_one(s) for s in sets) if sets else "-"


def sets_markdown(rows):
    """The summary's table: reweighted, polished, exact, used (1-based)."""
    lines = [
        "## Actuator sets",
        "",
        "| run | reweighted | reweighting stop | polished | exact minimum "
        "| used | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s = r["selection"]
        exact = _sets(s["exact_sets"])
        if s["exact_conclusive"] is False:
            exact += " (inconclusive)"
        lines.append(
            f"| {r['name']} | {_one(s['reweighted'])} | "
            f"{s['reweight_stop']} | {_one(s['polished'])} | {exact} | "
            f"{s['used']} {_one(r['active'])} | {s['note'] or '-'} |")
    lines += [
        "",
        "Exact minimum: every minimum-cardinality feasible set (pruned "
        "search over all subsets, drake_sparse.subset_search); when it is "
        "smaller than the polished set, the study designs and certifies it "
        "and uses it.",
        "",
    ]
    return "\n".join(lines)
