"""The trade-off curve: how many actuators, and which, against gamma0.

``drake-sparse sweep`` runs, for every point of a grid ``model x norm x
sqrt(gamma_UB) x gamma0`` on the wing (or on a plant of your own: a model
file, ``--model-file``, or in the API a model or a Drake System,
:mod:`drake_sparse.workflows.plant`), the reweighted design
(:func:`~drake_sparse.sparsity.reweighting.design_sparse_actuators`), its polish
(:func:`~drake_sparse.sparsity.reweighting.polish_design`) and, where ``nu <=
10``,
the exact minimum (:mod:`drake_sparse.sparsity.subset_search`: one pruned search
per
``model x norm x sqrt(gamma_UB)`` answers every ``gamma0`` of the grid;
with both models, an LPV search starts from the LTI one of its norm and
limit, its relaxation, as the study's do), uses the smallest certified
set, and simulates it briefly on the nonlinear wing for its peak control
(not for a plant of your own: the sweep has its model, not a plant to
run).
It writes into one folder:

- ``design_<model>_<norm>_ub<..>_g<gamma0>.json``: the certified design
  used at each feasible point;
- ``sweep.json`` (everything, rewritten after every finished point) and
  ``sweep.csv`` (one row per point);
- ``sweep_min_actuators.png`` (the staircase, reweighted against exact),
  ``sweep_selection.png`` (actuator by gamma0, chosen or not) and
  ``sweep_sum_sqrt_gamma.png``.

An infeasible point is a row with the reason and the smallest feasible
``gamma0``. An interrupted sweep run again with the same arguments and
output folder resumes: the finished points (and exact searches) in
``sweep.json`` are not redone. The output folder must be new, empty or an
earlier sweep output (recognised by its marker file); nothing the sweep
did not write is ever removed or overwritten.

The grid and its keys are in :mod:`drake_sparse.workflows.sweep_config`. Points
and searches are independent tasks for an
:class:`~drake_sparse.common.executor.Executor` (serial, local processes or a
Dask
cluster); the tasks carry plain data and rebuild the models in the worker.
"""

import dataclasses
import fcntl
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from drake_sparse.common.codec import decode, encode
from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.executor import Executor
from drake_sparse.common.files import atomic_write
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.wing.scenario import wing_disturbance
from drake_sparse.workflows.plant import (
    check_plant_scheduling,
    configured_plant,
    model_fingerprint,
    plant_model,
)
from drake_sparse.workflows.sweep_config import (
    PLANT_MODEL,
    SweepConfig,
    group_key,
    point_key,
    settings_fingerprint,
)

__all__ = ["MARKER", "check_sweep_folder", "run_sweep"]

MARKER = ".drake_sparse_sweep.json"

_log = logging.getLogger(__name__)


def _model(config, name):
    from drake_sparse.model.lpv import AffineLpvModel
    from drake_sparse.wing.lpv import wing_lpv_model, wing_lti_model
    from drake_sparse.wing.plant import WingParams

    if name == PLANT_MODEL:
        # A plant of your own: its model travels with the task.
        return AffineLpvModel.from_dict(config["plant_model"])
    params = WingParams(num_bars=config["num_bars"])
    if name == "lti":
        return wing_lti_model(params)
    return wing_lpv_model(params, max_angle=config["max_angle"])


def _search_task(task):
    """The exact search of one model x norm x limit (an executor task).

    ``task["relaxation"]``, when given, is ``(model, table)`` of the same
    norm and limit on the LTI model, a relaxation of this LPV one
    (:func:`~drake_sparse.sparsity.subset_search.search_subsets`).
    """
    from drake_sparse.sparsity.subset_search import search_subsets

    c = task["config"]
    model = _model(c, task["model"])
    table = search_subsets(
        model, norm=task["norm"], gamma_ub=task["sqrt_ub"] ** 2,
        threshold=task["threshold"], scheduled=c["scheduled"],
        solver=c["solver"], relaxation=task.get("relaxation"),
        failures=_failure_spec(c))
    # The whole table (its relaxed one included: the sets it decided have
    # no value of their own).
    return {"table": table.to_dict(), "num_solves": table.num_solves,
            "num_skipped": table.num_skipped,
            "threshold": table.threshold, "wall_time": table.wall_time}


def _failure_spec(c):
    """The FailureSpec of a task's config dict, or None (nominal)."""
    from drake_sparse.common.spec import FailureSpec

    if not c.get("failures"):
        return None
    return FailureSpec(k=c["failures"], gamma0_failed=c["gamma0_failed"],
                       mode=c["failure_mode"])


def _table(nu, data):
    from drake_sparse.sparsity.subset_search import SubsetTable

    if "table" in data:
        return SubsetTable.from_dict(data["table"])
    # (sweep.json of an earlier version: the values only.)
    return SubsetTable(
        nu=nu, threshold=data["threshold"],
        values={tuple(s): float(v) for s, v in data["values"]},
        num_solves=data["num_solves"], num_skipped=data["num_skipped"])


def _relaxed_models(config):
    """``(lti, lpv)`` when the sweep has both models and the LTI one is a
    relaxation of the LPV one (the LPV searches then start from the LTI
    ones, as the study's do), else None."""
    from drake_sparse.model.relaxation import is_relaxation

    if config.get("plant_model") is not None or not {"lti", "lpv"} <= set(
            config["models"]):
        return None
    lti, lpv = _model(config, "lti"), _model(config, "lpv")
    return (lti, lpv) if is_relaxation(lti, lpv) else None


def _peak_control(config, design):
    """The peak control of a short nonlinear run of the wing; None for a
    plant of your own (the sweep has its model, not a plant to run)."""
    if config.get("plant_model") is not None:
        return None
    from drake_sparse.systems.run_metrics import metrics
    from drake_sparse.systems.simulation import simulate
    from drake_sparse.wing.closed_loop import build_wing_closed_loop
    from drake_sparse.wing.plant import WingParams

    loop = build_wing_closed_loop(
        wing_params=WingParams(num_bars=config["num_bars"]), design=design,
        disturbance=wing_disturbance())
    traj = simulate(loop, duration=config["duration"], seed=config["seed"])
    return [float(u) for u in metrics(traj, design=design)["peak_u"]]


def point_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One sweep point (an executor task on plain data)."""
    from drake_sparse.common.errors import (
        CertificationError,
        InfeasibleSpecificationError,
        SolverFailureError,
    )
    from drake_sparse.common.spec import DesignSpec
    from drake_sparse.design.sparse_design import SparseDesign
    from drake_sparse.sparsity.selection import select_actuators
    from drake_sparse.sparsity.subset_search import configured_solver

    c = task["config"]
    model = _model(c, task["model"])
    row = dict(model=task["model"], norm=task["norm"],
               sqrt_gamma_ub=task["sqrt_ub"], gamma0=task["gamma0"],
               status="done", reason="", feasible_gamma0=None)
    t0 = time.perf_counter()
    try:
        spec = DesignSpec(
            norm=task["norm"], gamma0=task["gamma0"],
            gamma_ub=task["sqrt_ub"] ** 2, scheduled=c["scheduled"],
            solver=configured_solver(c["solver"]),
            num_samples=c["certificate_samples"], seed=c["seed"],
            rate_bounds=(dict(c.get("rate_bounds") or {}) or None)
            if model.num_params else None)
        f = _failure_spec(c)
        if f is not None:
            spec = spec.replace(failures=f.k, gamma0_failed=f.gamma0_failed,
                                failure_mode=f.mode)
        sel = select_actuators(
            model, spec, exact=task.get("exact") or False,
            # With the exact minimum known, the polish adds nothing.
            polish=not task.get("exact"))
    except InfeasibleSpecificationError as e:
        row.update(status="infeasible", reason=str(e),
                   feasible_gamma0=e.feasible_gamma0,
                   time=time.perf_counter() - t0)
        return {"row": row, "design": None}
    except (SolverFailureError, CertificationError) as e:
        row.update(status="failed", reason=f"{type(e).__name__}: {e}",
                   time=time.perf_counter() - t0)
        return {"row": row, "design": None}
    used = sel.design
    assert isinstance(used, SparseDesign)  # (Selection types it as object)
    peak = _peak_control(c, used)
    g = np.asarray(used.gammas)
    row.update(
        reweighted=sel.reweighted, polished=sel.polished,
        stop_reason=sel.reweight_stop, used=sel.used, reason=sel.note,
        actuators=list(used.actuators), cardinality=len(used.actuators),
        gammas=g.tolist(), sum_gamma=float(g.sum()),
        sum_sqrt_gamma=float(np.sqrt(np.maximum(g, 0)).sum()),
        peak_u=peak, peak_u_max=None if peak is None else max(peak),
        num_solves=sel.num_solves + used.solver_stats.get(
            "num_solves", 0),
        time=time.perf_counter() - t0)
    if task.get("exact"):
        row.update(exact_cardinality=sel.exact_cardinality,
                   exact_sets=sel.exact_sets,
                   exact_conclusive=sel.exact_conclusive)
    return {"row": row, "design": used.to_dict()}


def _run_searches(cfg, groups, threshold, state, ex, save, say, bar):
    """The exact searches still to do (saved as each finishes); returns
    how many ran. An LPV search waits for the LTI search of its norm and
    limit when that one is a relaxation (:func:`_relaxed_models`): the
    sets the LTI search finds infeasible are not solved again."""
    todo = [g for g in groups if group_key(*g) not in state["searches"]
            or state["searches"][group_key(*g)]["threshold"] < threshold]
    relaxed = _relaxed_models(cfg)
    lti_data = None if relaxed is None else relaxed[0].to_dict()

    def task(m, n, u):
        t = dict(config=cfg, model=m, norm=n, sqrt_ub=u, threshold=threshold)
        lti = state["searches"].get(group_key("lti", n, u))
        if m == "lpv" and lti_data is not None and lti is not None and (
                "table" in lti):
            t["relaxation"] = (lti_data, lti["table"])
        return t

    def waits(m, n, u):
        return (m == "lpv" and relaxed is not None
                and ("lti", n, u) in todo)

    started = [g for g in todo if not waits(*g)]
    tasks = [task(*g) for g in started]

    def got_search(k, r):
        m, n, u = started[k]
        state["searches"][group_key(m, n, u)] = r
        save()
        say(f"[sweep] exact search {group_key(m, n, u)}: "
            f"{r['num_solves']} solves, {r['num_skipped']} sets "
            f"skipped, {r['wall_time']:.1f} s")
        if m == "lti" and ("lpv", n, u) in todo and waits("lpv", n, u):
            started.append(("lpv", n, u))
            return [task("lpv", n, u)]
        return ()

    ex.map(_search_task, tasks, desc="sweep: exact searches",
           on_result=got_search, progress=bar)
    return len(started)


#: The lock file of a sweep output in use (:class:`_FolderLock`).
LOCK = ".drake_sparse_sweep.lock"

# The sweep's own bookkeeping files; never in the way of the sweep.
_OWN = (MARKER, LOCK)


def _lock_holder(fd):
    """The pid written in an open lock file ("unknown" while unwritten)."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        text = ""
    return text if text.isdigit() else "unknown"


def _in_use(raw, pid):
    return ValueError(
        f"--output {raw!r} is in use by another drake-sparse run (pid "
        f"{pid}); wait for it to end, or give another folder")


def _probe_lock(folder, raw):
    """Refuses ``folder`` if another run holds its lock (not taking it)."""
    try:
        fd = os.open(os.path.join(folder, LOCK), os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return  # no lock file (or not ours to read): nobody holds it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _in_use(raw, _lock_holder(fd)) from None
    finally:
        os.close(fd)


class _FolderLock:
    """An exclusive, non-blocking OS lock on a sweep output folder.

    ``fcntl.flock`` on :data:`LOCK` inside the folder, held from before the
    folder's state is read until the run ends, so that two runs can never
    write the same folder. The lock file holds the holder's pid (for the
    other run's message) and is removed on release; one left by a killed
    run is not locked and is simply taken over.
    """

    def __init__(self, folder, raw):
        self.path = os.path.join(folder, LOCK)
        self.raw = raw
        self.fd = None

    def acquire(self):
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC,
                         0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _lock_holder(fd)
                os.close(fd)
                raise _in_use(self.raw, pid) from None
            # The holder removes the file on release: a lock on a file
            # that is no longer the one at the path locks nothing.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def release(self):
        if self.fd is None:
            return
        # Removed while still held (see acquire), then unlocked.
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


def check_sweep_folder(path: str | os.PathLike[str]) -> str:
    """The output folder: new, empty, or an earlier sweep (resumed).

    Checked before any work: not in use by another run, writable, and,
    when not empty, holding a sweep marker.
    """
    # The study's rules (drake_sparse.workflows.output), except that an earlier
    # sweep output is resumed in place rather than replaced.
    from drake_sparse.workflows.output import (
        check_output_dir,
        check_parent_writable,
        protected,
    )

    raw = os.fspath(path)
    real = os.path.realpath(os.path.abspath(raw)) if raw else ""
    if real and not protected(real) and os.path.isdir(real):
        entries = set(os.listdir(real))
        if LOCK in entries:
            _probe_lock(real, raw)
        if entries - {LOCK}:
            if MARKER not in entries:
                raise InvalidArgumentError(
                    f"--output {raw!r} is a non-empty folder that is not a "
                    f"sweep output (no {MARKER}); not touching it (give a "
                    "new or empty folder)")
            check_parent_writable("--output", raw, real)
            return real
        if entries:
            # Only a lock file a killed run left: an empty output.
            check_parent_writable("--output", raw, real)
            return real
    return check_output_dir(raw, "--output", work_dir=False)


def _write(path, text):
    """Atomic write of a file the sweep owns (:func:`atomic_write`: a
    unique temporary name, so two processes never share it)."""
    with atomic_write(path) as f:
        f.write(text)


def _read_marker(out):
    """The file names the folder's marker lists as the sweep's (plain
    names in the folder only: a listed ``../x`` is ignored, never used)."""
    from drake_sparse.common.untrusted import parse_json, read_input_text

    path = os.path.join(out, MARKER)
    if not os.path.lexists(path):
        return []
    data = parse_json(read_input_text(path, what="sweep marker"),
                      source=f"sweep marker {path}")
    if not isinstance(data, dict) or not isinstance(data.get("files"), list):
        raise InvalidArgumentError(
            f"sweep marker {path}: not a sweep marker (no list 'files')")
    return sorted({n for n in data["files"] if isinstance(n, str)
                   and n and os.path.basename(n) == n
                   and n not in (".", "..")})


_STATUSES = ("done", "infeasible", "failed")


def _bad(path, where, why):
    return ValueError(f"sweep results {path}: {where}: {why}")


def _check_row(path, key, row, nu):
    """Refuses a point of ``sweep.json`` that the sweep could not use."""
    where = f"points[{key!r}]"
    if not isinstance(row, dict):
        raise _bad(path, where, "not an object")
    for k, kind in (("model", str), ("norm", str), ("status", str),
                    ("sqrt_gamma_ub", (int, float)),
                    ("gamma0", (int, float))):
        if k not in row:
            raise _bad(path, where, f"no key {k!r}")
        if isinstance(row[k], bool) or not isinstance(row[k], kind):
            raise _bad(path, f"{where}[{k!r}]", f"not a {kind}")
    if row["status"] not in _STATUSES:
        raise _bad(path, f"{where}['status']",
                   f"{row['status']!r} is not one of {list(_STATUSES)}")
    if point_key(row["model"], row["norm"], row["sqrt_gamma_ub"],
                  row["gamma0"]) != key:
        raise _bad(path, where, "its model, norm, sqrt_gamma_ub and gamma0 "
                   "do not match its key")
    if row["status"] != "done":
        return
    for k in ("actuators", "reweighted"):
        v = row.get(k)
        if not isinstance(v, list) or not all(
                isinstance(i, int) and not isinstance(i, bool)
                and 0 <= i < nu for i in v):
            raise _bad(path, f"{where}[{k!r}]",
                       f"not a list of actuator indices 0..{nu - 1}")
    v = row.get("sum_sqrt_gamma")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _bad(path, f"{where}['sum_sqrt_gamma']", "not a number")
    name = row.get("design_file")
    if name is not None and name != f"design_{key}.json":
        raise _bad(path, f"{where}['design_file']",
                   f"not design_{key}.json")


def _read_state(out, raw, fp, nu):
    """The state of an earlier run in ``out`` (its ``sweep.json``), checked
    before any work, or None when there is none."""
    from drake_sparse.common.untrusted import parse_json, read_input_text

    path = os.path.join(out, "sweep.json")
    if not os.path.lexists(path):
        return None
    old = parse_json(read_input_text(path, what="sweep results"),
                     source=f"sweep results {path}")
    if not isinstance(old, dict):
        raise _bad(path, "top level", f"a JSON {type(old).__name__}, not "
                   "an object")
    for k in ("settings", "points", "searches"):
        if not isinstance(old.get(k), dict):
            raise _bad(path, repr(k), "missing or not an object")
    try:
        old = decode(old)
    except (KeyError, TypeError, ValueError) as e:
        raise _bad(path, "encoded values", f"{type(e).__name__}: {e}"
                   ) from None
    if old["settings"] != fp:
        raise InvalidArgumentError(
            f"--output {raw!r} holds a sweep with other settings "
            f"({old['settings']}); use a new folder")
    for key, row in old["points"].items():
        _check_row(path, key, row, nu)
    for key, search in old["searches"].items():
        try:
            _table(nu, search)
            float(search["threshold"])
        except (KeyError, TypeError, ValueError, IndexError,
                AttributeError) as e:
            raise _bad(path, f"searches[{key!r}]",
                       f"{type(e).__name__}: {e}") from None
    return old


def _check_in_the_way(out, raw, names, own):
    """Refuses, before any work, a file the run would write that the
    sweep did not write (not listed in its marker)."""
    for name in sorted(names):
        p = os.path.join(out, name)
        if not os.path.lexists(p):
            continue
        if name not in own:
            raise InvalidArgumentError(
                f"--output {raw!r}: {p} is in the way: the sweep would "
                f"write it, but did not write it (not in {MARKER}); move "
                "it away first, it is never overwritten")
        if os.path.islink(p) or not os.path.isfile(p):
            raise InvalidArgumentError(
                f"--output {raw!r}: {p} is not a regular file; move it "
                "away first")


def run_sweep(
    config: SweepConfig | None = None,
    *,
    output_dir: str | os.PathLike[str] = "sweep_out",
    executor: Executor | None = None,
    progress: Callable[[str], Any] | None = None,
    plant: AffineLpvModel | Any = None,
    linearization: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Runs (or resumes) a sweep and writes its outputs.

    Parameters
    ----------
    config : SweepConfig, optional
        The grid and settings (default :class:`SweepConfig`). Its
        ``plant`` section names the plant (default the wing; a model
        file), unless ``plant`` is given.
    plant : AffineLpvModel or pydrake.systems.framework.System, optional
        A plant of your own (:func:`drake_sparse.workflows.plant.
        plant_model`): its one model is swept (point keys
        ``model_<norm>_ub<..>_g<..>``) with the same outputs as the wing's,
        but no simulated peak control (the sweep has the model, not a
        plant to run).
    linearization : dict, optional
        For a Drake System ``plant``: the ports and weights of
        :func:`~drake_sparse.systems.from_drake.lti_from_drake_system`
        (``actuation``, ``disturbance``, ...).
    output_dir : str or os.PathLike
        New, empty, or an earlier output of the same sweep settings (then
        its finished points are kept and not redone).
    executor : Executor, optional
        Default: serial.
    progress : callable or None
        One line per finished point; None (default) logs it at INFO on
        this module's logger (and shows no progress bar).

    Returns
    -------
    dict
        ``points`` (the rows, in grid order), ``computed`` and ``reused``
        (points this run did and took from the file), ``searches``
        (exact searches run here), ``wall_time``.
    """
    config = config or SweepConfig()
    config.validate()
    # The plant, read and checked before any work.
    model = (configured_plant(config.plant) if plant is None
             else plant_model(plant, **(linearization or {})))
    if model is not None:
        check_plant_scheduling(model, config.scheduled,
                               config.plant.model_file or "plant")
        config.validate_failures(model.nu)
    say = progress or _log.info
    raw = os.fspath(output_dir)
    out = check_sweep_folder(raw)
    os.makedirs(out, exist_ok=True)
    lock = _FolderLock(out, raw).acquire()
    try:
        return _run_locked(config, out, raw, executor, say, progress, model)
    finally:
        lock.release()


def _run_locked(config, out, raw, executor, say, progress, model):
    """:func:`run_sweep` in its folder ``out``, holding its lock."""
    from drake_sparse.common.executor import make_executor
    from drake_sparse.design.sparse_design import SparseDesign
    from drake_sparse.sparsity.subset_search import MAX_EXHAUSTIVE_ACTUATORS
    from drake_sparse.workflows.sweep_plots import (
        PLOT_NAMES,
        csv_text,
        write_plots,
    )

    fp = settings_fingerprint(
        config, None if model is None else model_fingerprint(model))
    nu = config.num_bars if model is None else model.nu
    models = config.models if model is None else [PLANT_MODEL]
    results_path = os.path.join(out, "sweep.json")
    state = {"format": "drake_sparse.sweep", "settings": fp,
             "points": {},
             "searches": {}}
    # Everything read and checked under the lock, before any work.
    old = _read_state(out, raw, fp, nu)
    if old is not None:
        state["points"] = old["points"]
        state["searches"] = old["searches"]
    groups = [(m, n, u) for m in models for n in config.norms
              for u in config.sqrt_gamma_ub]
    points = [(m, n, u, g) for m, n, u in groups for g in config.gamma0]
    todo = [p for p in points if point_key(*p) not in state["points"]]
    listed = _read_marker(out)
    _check_in_the_way(
        out, raw,
        {"sweep.json", "sweep.csv", *PLOT_NAMES,
         *(f"design_{point_key(*p)}.json" for p in todo)},
        {*listed, *_OWN})
    # A file is listed in the marker before it is first written, so that
    # a run killed in between leaves nothing the marker does not claim.
    marker = {"format": "drake_sparse.sweep-output",
              "files": sorted({*listed, "sweep.json"})}

    def add_files(*names):
        if not set(names) <= set(marker["files"]):
            marker["files"] = sorted({*marker["files"], *names})
            _write(os.path.join(out, MARKER), json.dumps(marker, indent=1))

    def save():
        _write(results_path, json.dumps(encode(state), indent=1))

    _write(os.path.join(out, MARKER), json.dumps(marker, indent=1))
    save()
    t0 = time.time()
    own = executor is None
    ex = make_executor(workers=1) if own else executor
    cfg = dataclasses.asdict(config)
    cfg["plant_model"] = None if model is None else model.to_dict()
    threshold = max(config.gamma0)
    ran_searches = 0
    try:
        if config.exact and nu <= MAX_EXHAUSTIVE_ACTUATORS:
            ran_searches = _run_searches(cfg, groups, threshold, state, ex,
                                         save, say, progress is not None)
        tasks = []
        for m, n, u, g in todo:
            exact = None
            search = state["searches"].get(group_key(m, n, u))
            if search is not None:
                res = _table(nu, search).minimum(g)
                exact = dict(cardinality=res.cardinality, sets=res.sets,
                             conclusive=res.conclusive)
            tasks.append(dict(config=cfg, model=m, norm=n, sqrt_ub=u,
                              gamma0=g, exact=exact))
        done = [0]

        def got_point(k, r):
            key = point_key(*todo[k])
            row = r["row"]
            if r["design"] is not None:
                name = f"design_{key}.json"
                add_files(name)
                SparseDesign.from_dict(r["design"]).save(
                    os.path.join(out, name))
                row["design_file"] = name
            state["points"][key] = row
            save()
            done[0] += 1
            say(f"[sweep] {done[0]}/{len(todo)} {key}: {row['status']}"
                + (f", {row['cardinality']} actuators "
                   f"{[i + 1 for i in row['actuators']]} ({row['used']})"
                   if row["status"] == "done" else ""))

        ex.map(point_task, tasks, desc="sweep: points",
               on_result=got_point, progress=progress is not None)
    finally:
        if own:
            ex.close()
    rows = [state["points"][point_key(*p)] for p in points]
    for r in rows:
        if r["status"] != "done" and r.get("feasible_gamma0") is None:
            search = state["searches"].get(
                group_key(r["model"], r["norm"], r["sqrt_gamma_ub"]))
            if search is not None:
                full = _table(nu, search).values.get(tuple(range(nu)))
                r["feasible_gamma0"] = full
    add_files("sweep.csv", *PLOT_NAMES)
    _write(os.path.join(out, "sweep.csv"), csv_text(rows))
    f = config.failure_spec()
    write_plots(out, rows, nu, subtitle="" if f is None else (
        f"tolerating {f.k} failure{'s' if f.k > 1 else ''} "
        f"({f.mode}, gamma0_failed = {f.gamma0_failed:g})"))
    wall = time.time() - t0
    say(f"[sweep] {len(todo)} points computed, {len(points) - len(todo)} "
        f"reused, {ran_searches} exact searches; {wall:.0f} s; outputs in "
        f"{out}")
    return {"points": rows, "computed": len(todo),
            "reused": len(points) - len(todo), "searches": ran_searches,
            "wall_time": wall}
