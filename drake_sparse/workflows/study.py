"""The paper's study: designs, nonlinear simulations, figures and replays.

This is the last stage of the pipeline. For each norm (H-infinity, H2) and
each actuator limit sqrt(gamma_UB) it designs a sparse controller on the LTI
model (k2 = 0) and on the quasi-LPV model, simulates both and the open loop
on the nonlinear Drake plant under the same disturbance and seed, and writes
into one folder:

- ``design_<norm>_<model>_ub<sqrt(gamma_ub)>.json``: the certified designs;
- ``theta_<norm>_ub<..>.png``, ``theta_dot_<norm>_ub<..>.png``: angle and
  angle-rate trajectories, open loop vs LTI-model vs LPV-model controller
  (the paper's Figs. 2, 3, 6, 7);
- ``peak_u_<norm>_ub<..>.png``: peak ``|u_i|`` per actuator, LTI vs LPV (the
  paper's Figs. 4, 5, 8, 9);
- ``summary.md`` and ``summary.json``: every metric of every run;
- ``replay_<run>.html``: self-contained Meshcat replays (with
  ``replays: true``), active actuators green, pruned ones grey.

Every field of :class:`StudyConfig` can be set in the YAML scenario
(``models/study.yaml``) and overridden on the command line. The designs
and simulations run as executor tasks
(:mod:`drake_sparse.workflows.study_tasks`);
the figures and the summary's tables are drawn by
:mod:`drake_sparse.workflows.study_report`.
"""

import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

from pydrake.common.yaml import yaml_dump_typed

# One JSON encoding for the whole package (non-finite floats as strings).
from drake_sparse.common.codec import encode
from drake_sparse.common.executor import Executor
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.wing.lpv import wing_lpv_model, wing_lti_model
from drake_sparse.workflows.output import (
    check_output_dir,
    discard_work_dir,
    make_work_dir,
    publish_dir,
    write_marker,
)
from drake_sparse.workflows.plant import (
    check_plant_scheduling,
    configured_plant,
    plant_model,
)
from drake_sparse.workflows.study_config import StudyConfig, ub_label
from drake_sparse.workflows.sweep_config import PLANT_MODEL

__all__ = [
    "run_study",
]

_log = logging.getLogger(__name__)

def _run_name(norm, model, sqrt_ub):
    return f"{norm}_{model}_ub{ub_label(sqrt_ub)}"


def _write_text(path, text):
    # Plain writes: the whole study folder is private until it is moved
    # into place at the end, which is what makes the output atomic.
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def build_model(
    config: StudyConfig, model_name: str, say: Callable[[str], Any]
) -> AffineLpvModel:
    """The study's LTI or LPV wing model (``model_name``), built from the
    scenario and announced through ``say``."""
    say(f"[study] building the {model_name.upper()} wing model")
    t0 = time.time()
    if model_name == "lti":
        model = wing_lti_model(config.wing, weights=config.weights)
    else:
        model = wing_lpv_model(
            config.wing, max_angle=config.max_angle, weights=config.weights
        )
    say(
        f"[study] {model_name.upper()} model built in {time.time() - t0:.1f} "
        f"s: nx={model.nx}, nu={model.nu}, {2**model.num_params} "
        "vertices"
    )
    return model


def run_study(
    config: StudyConfig | None = None,
    *,
    output_dir: str | os.PathLike[str] = "study_out",
    progress: Callable[[str], Any] | None = None,
    overwrite: bool = False,
    executor: Executor | None = None,
    plant: AffineLpvModel | Any = None,
    linearization: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Runs the paper's study and writes every output into ``output_dir``.

    Parameters
    ----------
    config : StudyConfig, optional
        Default :class:`StudyConfig` (the paper's settings). Its ``plant``
        section names the plant (default the wing; a model file), unless
        ``plant`` is given.
    plant : AffineLpvModel or pydrake.systems.framework.System, optional
        A plant of your own (:func:`drake_sparse.workflows.plant.
        plant_model`): the study designs its one model for every norm and
        limit (run names ``<norm>_model_ub<..>``) and writes the designs
        and the summary (``summary.md``, ``summary.json``: the sets, how
        each was found, the certificates); no simulations, figures or
        replays (the study has the model, not a plant to run).
    linearization : dict, optional
        For a Drake System ``plant``: the ports and weights of
        :func:`~drake_sparse.systems.from_drake.lti_from_drake_system`.
    output_dir : str or os.PathLike
        A new or empty folder (its parent must exist), or with
        ``overwrite`` an earlier study output. Checked before any work
        (:func:`drake_sparse.workflows.output.check_output_dir`: never the
        current
        folder, one of its parents or the home folder; a symbolic link is
        followed). The study is built in a hidden sibling folder, which
        gets the marker file ``.drake_sparse_study.json`` listing every
        file, and is renamed into place only once everything succeeded; on
        any error or interrupt it is removed and ``output_dir`` is
        unchanged.
    progress : callable or None
        Receives one line per step; None (default) logs it at INFO on this
        module's logger.
    overwrite : bool
        Replace an earlier study output (a folder with the marker and
        only the files the marker lists); anything else is refused.
    executor : Executor, optional
        Runs the designs and the simulations
        (:mod:`drake_sparse.workflows.study_tasks`); default serial.

    Returns
    -------
    dict
        The summary (also written as ``summary.json``).
    """
    config = config or StudyConfig()
    config.validate()
    # The plant, read and checked before any work.
    model = (configured_plant(config.plant) if plant is None
             else plant_model(plant, **(linearization or {})))
    if model is not None:
        check_plant_scheduling(model, config.scheduled,
                               config.plant.model_file or "plant")
    say = progress or _log.info
    out_dir = check_output_dir(output_dir, overwrite=overwrite)
    t_start = time.time()
    work = make_work_dir(out_dir)
    from drake_sparse.common.executor import make_executor
    from drake_sparse.workflows.study_report import (
        MODEL_LABEL,
        fragility_markdown,
        sets_markdown,
        summary_markdown,
        write_figures,
    )
    from drake_sparse.workflows.study_tasks import run_study_tasks

    ex = make_executor(workers=1) if executor is None else executor
    try:
        if model is not None:
            summary = _plant_study(config, model, work, ex, say, t_start)
            return _publish(work, out_dir, overwrite, summary, say, t_start)
        names = {
            _run_name(n, m, u): (n, m, u)
            for n in config.norms
            for u in config.sqrt_gamma_ub
            for m in config.models
        }
        # Each model built once here (with progress), sent to the tasks.
        models = {m: build_model(config, m, say) for m in config.models}
        # Designs and simulations as executor tasks, each simulation as
        # soon as its design is done.
        designs, sims, cpu = run_study_tasks(config, names, ex, say,
                                        models=models, work=work)
        for name, (design, _, _) in designs.items():
            design.save(os.path.join(work, f"design_{name}.json"))
        ol_traj, ol_metrics = sims["open_loop"]
        rows = []
        for norm in config.norms:
            for sqrt_ub in config.sqrt_gamma_ub:
                trajs = {"open loop": ol_traj}
                peaks = {}
                for model_name in config.models:
                    name = _run_name(norm, model_name, sqrt_ub)
                    design, selection, t_design = designs[name]
                    traj, m = sims[name]
                    # The study's designs are certified (select_actuators).
                    assert design.certificate is not None
                    label = MODEL_LABEL[model_name]
                    trajs[label] = traj
                    peaks[label] = m["peak_u"]
                    rows.append(dict(
                        name=name, norm=norm, model=model_name,
                        sqrt_gamma_ub=sqrt_ub, active=list(design.actuators),
                        gammas=list(design.gammas),
                        certified=bool(design.certificate.passed),
                        design_time=t_design, selection=selection,
                        metrics=m))
                write_figures(work, config, norm, sqrt_ub, trajs, peaks)
        resilience = _resilience(config, names, models, rows, designs, ex,
                                 say, work)
        summary = dict(
            config=yaml_dump_typed(config),
            open_loop=ol_metrics,
            runs=rows,
            wall_time=time.time() - t_start,
            # Per task: CPU seconds (the task's time on an idle core).
            cpu_time=cpu,
        )
        if resilience is not None:
            summary["resilience"] = resilience
        _write_text(
            os.path.join(work, "summary.json"),
            json.dumps(encode(summary), indent=1),
        )
        _write_text(
            os.path.join(work, "summary.md"),
            summary_markdown(config, rows, ol_metrics)
            + "\n"
            + sets_markdown(rows)
            + "\n"
            + fragility_markdown(rows)
            + _resilience_markdown(resilience),
        )
        return _publish(work, out_dir, overwrite, summary, say, t_start)
    except BaseException:
        discard_work_dir(work)
        raise
    finally:
        if executor is None:
            ex.close()


def _resilience(config, names, models, rows, designs, ex, say, work):
    """The price of resilience (``resilience.modes``) and the
    failure-injected runs (:mod:`drake_sparse.workflows.study_resilience`);
    their part of the summary, or None when the study has neither."""
    from drake_sparse.workflows.study_resilience import (
        FAILURE_FIGURE,
        PRICE_FIGURE,
        failure_choice,
        plot_failure_runs,
        plot_price,
        price_rows,
        tolerant_designs,
    )
    from drake_sparse.workflows.study_tasks import study_task

    res = config.resilience
    out: dict[str, Any] = {}
    tolerant = (tolerant_designs(config, names, models, ex, say)
                if res.modes else {})
    if tolerant:
        for mode, t in tolerant.items():
            for name, (design, _, _) in t["designs"].items():
                design.save(os.path.join(work, f"design_{name}_{mode}.json"))
        price = price_rows(rows, tolerant, config)
        plot_price(os.path.join(work, PRICE_FIGURE), price, res.modes)
        out["modes"] = list(res.modes)
        out["price"] = price
        out["cpu_time"] = {m: t["cpu"] for m, t in tolerant.items()}
    choice = (failure_choice(rows)
              if 0 < res.failure_time < config.duration else None)
    if choice is not None:
        run, actuator = choice
        runs = {"nominal": designs[run][0]}
        for mode, t in tolerant.items():
            if run in t["designs"]:
                runs[mode] = t["designs"][run][0]
        text = yaml_dump_typed(config)
        labels = list(runs)
        tasks = [dict(kind="failure_run", config=text, name=run,
                      label=label, design=d.to_dict(), actuator=actuator)
                 for label, d in runs.items()]
        say(f"[study] {len(tasks)} failure-injected runs of {run}: "
            f"actuator {actuator + 1} failing at {res.failure_time:g} s")
        results: dict[str, Any] = {}

        def got(k, r):
            label = labels[k]
            if r["html"] is not None:
                _write_text(os.path.join(
                    work, f"replay_{run}_failure_{label}.html"), r["html"])
            results[label] = r
            say(f"[study] {run} ({label}), actuator {actuator + 1} "
                "failed: simulated")
            return ()

        ex.map(study_task, tasks, desc="study: failure-injected runs",
               on_result=got)
        plot_failure_runs(
            os.path.join(work, FAILURE_FIGURE),
            {label: results[label]["trajectory"] for label in labels},
            res.failure_time,
            f"{run}, actuator {actuator + 1} failing at "
            f"{res.failure_time:g} s")
        out["failure_run"] = dict(
            run=run, actuator=actuator, time=res.failure_time,
            detection_delay=res.detection_delay,
            runs={label: dict(active=list(runs[label].actuators),
                              metrics=results[label]["metrics"],
                              cpu=results[label]["cpu"])
                  for label in labels})
    return out or None


def _resilience_markdown(resilience):
    from drake_sparse.workflows.study_resilience import (
        failure_markdown,
        price_markdown,
    )

    if resilience is None:
        return ""
    text = ""
    if "price" in resilience:
        text += "\n" + price_markdown(resilience["price"],
                                      resilience["modes"])
    f = resilience.get("failure_run")
    if f is not None:
        text += "\n" + failure_markdown(f["runs"], f)
    return text


def _publish(work, out_dir, overwrite, summary, say, t_start):
    """Marks the finished work folder and moves it into place."""
    write_marker(work, config=summary["config"])
    left = publish_dir(work, out_dir, overwrite=overwrite)
    if left:
        say(
            f"[study] note: {left} keeps files that appeared in the "
            "earlier output during the run; look at them and remove it"
        )
    say(
        f"[study] done in {time.time() - t_start:.0f} s; outputs in "
        f"{out_dir}"
    )
    return summary


def _plant_study(config, model, work, ex, say, t_start):
    """The study of a plant of your own: designs and summary (no
    simulation); returns the summary."""
    from drake_sparse.workflows.study_report import (
        plant_summary_markdown,
        sets_markdown,
    )
    from drake_sparse.workflows.study_tasks import run_study_tasks

    say(f"[study] the plant {model.name or '(unnamed)'}: nx={model.nx}, "
        f"nu={model.nu}, {2**model.num_params} vertices")
    names = {
        _run_name(n, PLANT_MODEL, u): (n, PLANT_MODEL, u)
        for n in config.norms
        for u in config.sqrt_gamma_ub
    }
    designs, _, cpu = run_study_tasks(
        config, names, ex, say, models={PLANT_MODEL: model}, work=work,
        simulate=False)
    rows = []
    for name, (norm, _, sqrt_ub) in names.items():
        design, selection, t_design = designs[name]
        design.save(os.path.join(work, f"design_{name}.json"))
        assert design.certificate is not None  # (select_actuators)
        rows.append(dict(
            name=name, norm=norm, model=PLANT_MODEL, sqrt_gamma_ub=sqrt_ub,
            active=list(design.actuators), gammas=list(design.gammas),
            certified=bool(design.certificate.passed),
            performance=design.certificate.margins.get("performance_norm"),
            design_time=t_design, selection=selection))
    summary = dict(
        config=yaml_dump_typed(config), plant=model.name, runs=rows,
        wall_time=time.time() - t_start, cpu_time=cpu)
    _write_text(os.path.join(work, "summary.json"),
                json.dumps(encode(summary), indent=1))
    _write_text(os.path.join(work, "summary.md"),
                plant_summary_markdown(config, model, rows) + "\n"
                + sets_markdown(rows))
    return summary
