"""How the wing design scales with the number of bars N (issue 8, items 3-4).

Every N-bar wing has p = N scheduling parameters rho_j = q_j^2, so the
vertex formulation has 2**N vertices; the multiplier formulation grows
polynomially in N. Three parts, each printing its table as it goes:

- ``build``: seconds to generate the SDF, build the Drake plant
  (``MakeWingPlant``) and derive the quasi-LPV model (``wing_lpv_model``).
- ``conservatism`` (N = 2..7 by default), both formulations: the smallest
  feasible gamma0 (``drake_sparse.lmi.synthesis.minimum_gamma0``) and the time
  of that one solve, and a certified reweighted design
  (``drake_sparse.sparsity.reweighting.design_sparse_actuators``) at the paper's
  specifications -- H-infinity, gamma0 = 0.15, sqrt(gamma_UB) = 14, LPV
  with |q| <= 0.5 rad, scheduled W(rho) -- with its reweighted sparse set,
  the median time of its solves and the whole design time (certificate
  included), then its polish (``polish_design``, in the same formulation:
  one minimum-gamma0 solve per actuator of the set) and the polished set.
  The vertex form is skipped above ``--max-vertex-bars`` (N = 7 is
  minutes a solve), and the table says so.
- ``scale`` (N = 8, 10, 12, 16, 20 by default), the formulations of
  ``--scale-forms`` (default the vertex generation, ``cuts``):
  a certified reweighted design at ``--scale-gamma0`` (default 1.0, the
  issue's done-when specification), and its nonlinear closed-loop
  simulation under the default disturbance (``build_wing_closed_loop``,
  ``simulate``, ``metrics``).

- ``controller`` (N = 2..5 by default): the cuts form's smallest gamma0
  with the full ``W_j`` and with the structured ``W_j = V_j R_xj^T`` (the
  class it uses past ``FULL_W_MAX_VARIABLES``), the restriction's
  conservatism alone.

Every row has its peak memory (``--isolate``: each row in a forked child,
so the peak is the row's own) and, for ``cuts``, the vertices its working
set used against ``2**N``. ``--max-bars`` limits N, ``--forms`` and
``--scale-forms`` the formulations, ``--repeat`` gives the median of that
many minimum-gamma0 solves.

With ``--plot`` the design time against N of the formulations goes to a
log-scale figure (docs/scaling.png, in docs/performance.md). Public API
only.

Run from the repository root, e.g.::

    python3 benchmarks/bench_scaling.py --parts build conservatism \\
        --conservatism-bars 2 3 4 5 --max-vertex-bars 5

The machine's load changes the absolute times (it is shared); compare the
ratios within one run.
"""

import argparse
import dataclasses
import inspect
import json
import math
import multiprocessing
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scaling_report import (
    SIM_CELLS,
    cell,
    conservatism_table,
    design_summary,
    plot,
    rank,
    scale_table,
)

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    SolverFailureError,
)
from drake_sparse.lmi import cuts
from drake_sparse.lmi.cuts import shared_working_set
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.sparsity.polish import polish_design
from drake_sparse.sparsity.reweighting import design_sparse_actuators
from drake_sparse.systems.run_metrics import metrics
from drake_sparse.systems.simulation import simulate
from drake_sparse.wing.closed_loop import build_wing_closed_loop
from drake_sparse.wing.lpv import wing_lpv_model
from drake_sparse.wing.plant import MakeWingPlant, WingParams, wing_sdf

_FORMS = ("vertices", "multiplier", "cuts")
_PARTS = ("build", "conservatism", "scale", "controller")


def _has_formulation():
    """Whether this checkout's design API takes ``formulation=`` (as a
    keyword, or as a field of the DesignSpec it takes)."""
    if "formulation" in inspect.signature(design_sparse_actuators).parameters:
        return True
    try:
        from drake_sparse.common.spec import DesignSpec
    except ImportError:  # an older checkout
        return False
    return "formulation" in {f.name for f in dataclasses.fields(DesignSpec)}


def _peak_mb():
    """This process's peak resident memory so far [MB] (Linux: KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _child(conn, fn, kwargs):
    row = fn(**kwargs)
    row["peak_rss_mb"] = _peak_mb()
    conn.send(row)
    conn.close()


#: Seconds a row may take (``--row-timeout``; rows then run in a child
#: process, which is ended past it: the row says "not finished in T s").
ROW_TIMEOUT = None


def _call(isolate, fn, **kwargs):
    """``fn(**kwargs)``, in a forked child process when ``isolate`` or a
    :data:`ROW_TIMEOUT` is set (so the row's peak memory is its own:
    ``ru_maxrss`` only grows); a child past the time limit is ended and
    its row says so."""
    if not isolate and ROW_TIMEOUT is None:
        row = fn(**kwargs)
        row["peak_rss_mb"] = _peak_mb()
        return row
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, fn, kwargs))
    proc.start()
    send.close()
    try:
        if recv.poll(ROW_TIMEOUT):
            return recv.recv()
        if ROW_TIMEOUT is None or proc.is_alive():
            print(f"  N={kwargs.get('n')} {kwargs.get('form')}: not "
                  f"finished in {ROW_TIMEOUT:g} s (ended)", flush=True)
            return dict(N=kwargs.get("n"), form=kwargs.get("form"),
                        error=f"not finished in {ROW_TIMEOUT:g} s",
                        design_time=float(ROW_TIMEOUT), timed_out=True)
        return dict(N=kwargs.get("n"), form=kwargs.get("form"),
                    error=f"child ended with code {proc.exitcode}",
                    design_time=float("nan"))
    except EOFError:
        return dict(N=kwargs.get("n"), form=kwargs.get("form"),
                    error=f"child ended with code {proc.exitcode}",
                    design_time=float("nan"))
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join()
        recv.close()


def _working_set(model, form, row):
    """The cuts form's working set after the row (vertices used of 2**p)."""
    if form == "cuts" and model.num_params:
        ws = shared_working_set(model, "hinf", True).summary()
        row.update(ws_vertices=ws["vertices"], ws_rounds=ws["rounds"],
                   ws_scans=ws["scans"], ws_oracle_time=ws["oracle_time"])


def _timed(f, *args, **kwargs):
    t0 = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t0


def _cpu():
    """CPU seconds of this process and its finished children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _say(prefix):
    def say(line):
        print(f"  [{prefix}] {line}", flush=True)

    return say


def _done(on_row, rows):
    if on_row is not None:
        on_row(rows)


def _form_kw(form):
    return {} if form == "vertices" and not _has_formulation() else {
        "formulation": form
    }


# --- build ----------------------------------------------------------------


def run_build(bars, on_row=None):
    """Seconds of wing_sdf, MakeWingPlant and wing_lpv_model per N."""
    print("\n## Model building [s]", flush=True)
    print(f"{'N':>4s} {'sdf':>8s} {'plant':>8s} {'lpv model':>10s}")
    rows = []
    for n in bars:
        params = WingParams(num_bars=n)
        _, t_sdf = _timed(wing_sdf, params)
        _, t_plant = _timed(MakeWingPlant, params)
        _, t_lpv = _timed(wing_lpv_model, params)
        rows.append(dict(N=n, sdf=t_sdf, plant=t_plant, lpv=t_lpv))
        _done(on_row, rows)
        print(f"{n:4d} {t_sdf:8.3f} {t_plant:8.3f} {t_lpv:10.3f}",
              flush=True)
    return rows


# --- one design ------------------------------------------------------------


def _design(model, *, form, gamma0, gamma_ub, label, polish=False,
            solver=None):
    """A certified reweighted design, or the reason there is none."""
    extra = {} if solver is None else {"solver": solver}
    t0, cpu0 = time.perf_counter(), _cpu()
    try:
        design = design_sparse_actuators(
            model, norm="hinf", gamma0=gamma0, gamma_ub=gamma_ub,
            scheduled=True, progress=_say(label), **_form_kw(form),
            polish=False, exact=False, **extra)
    except (InfeasibleSpecificationError, SolverFailureError,
            RuntimeError) as e:
        return dict(error=f"{type(e).__name__}: {e}".splitlines()[0],
                    design_time=time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    solves = [h.solve_time for h in design.history]
    cert = design.certificate
    row = {}
    if polish:
        t1 = time.perf_counter()
        try:
            polished, rep = polish_design(design, progress=_say(label))
            row.update(polished=[int(i) for i in polished.actuators],
                       polish_solves=rep["num_solves"],
                       polish_time=time.perf_counter() - t1,
                       polish_error=rep["error"])
        except (InfeasibleSpecificationError, SolverFailureError,
                RuntimeError) as e:
            row.update(polish_error=f"{type(e).__name__}: {e}".splitlines()[0],
                       polish_time=time.perf_counter() - t1)
    return dict(
        row,
        design=design,
        stop_reason=design.solver_stats.get("stop_reason"),
        design_time=wall,
        # CPU time (all threads, finished child processes): on a shared
        # machine closer to what the design costs than the wall time.
        design_cpu=_cpu() - cpu0,
        num_solves=len(solves),
        median_solve=statistics.median(solves) if solves else math.nan,
        active=[int(i) for i in design.actuators],
        certified=bool(cert is not None and cert.passed),
        num_points=(cert.margins.get("num_points") if cert else None),
        formulation=getattr(design, "formulation", "vertices"),
    )


# --- conservatism ----------------------------------------------------------


def exact_minimum(model, *, form, gamma0, gamma_ub, solver=None):
    """The smallest actuator sets feasible at gamma0 in one formulation.

    Downwards from the full set: a set is solved (``minimum_gamma0``) only
    if every set one actuator larger is feasible (``g`` grows as actuators
    are removed, so a set with an infeasible superset is infeasible). The
    feasibility rule is the polish's: ``g(S) (1 + 1e-3) < gamma0``. Returns
    ``(cardinality, sets, num_solves)``; a numerical failure counts as
    infeasible and is reported in the sets' place as ``"failed: S"``.
    """
    import itertools

    nu = model.nu
    kw = dict(norm="hinf", gamma_ub=gamma_ub, **_form_kw(form),
              **({} if solver is None else {"solver": solver}))
    feasible = {tuple(range(nu))}
    solves, failed = 0, []
    for k in range(nu - 1, 0, -1):
        level = set()
        for S in itertools.combinations(range(nu), k):
            ups = [tuple(sorted((*S, j))) for j in range(nu) if j not in S]
            if not all(u in feasible for u in ups):
                continue
            solves += 1
            try:
                g = minimum_gamma0(model, actuators=list(S), **kw)
            except InfeasibleSpecificationError:
                continue
            except SolverFailureError:
                failed.append(list(S))
                continue
            if g * (1 + 1e-3) < gamma0:
                level.add(S)
        if not level:
            sets = [list(S) for S in sorted(feasible)]
            return k + 1, sets + [f"failed: {f}" for f in failed], solves
        feasible = level
    return 1, [list(S) for S in sorted(feasible)], solves


def _conservatism_row(*, n, form, gamma0, gamma_ub, max_angle, polish,
                      solver, exact, repeat):
    """One (N, formulation) row of the conservatism part."""
    model = wing_lpv_model(WingParams(num_bars=n), max_angle=max_angle)
    row = dict(N=n, form=form)
    label = f"N={n} {form}"
    print(f"  {label}: minimum gamma0 ...", flush=True)
    try:
        times, cpus = [], []
        for _ in range(max(1, repeat)):
            c0 = _cpu()
            g, t = _timed(minimum_gamma0, model, norm="hinf",
                          gamma_ub=gamma_ub, **_form_kw(form),
                          **({} if solver is None else {"solver": solver}))
            times.append(t)
            cpus.append(_cpu() - c0)
        row.update(min_gamma0=g, min_gamma0_time=statistics.median(times),
                   min_gamma0_cpu=statistics.median(cpus))
        print(f"  {label}: minimum gamma0 {g:.6f} (median of {len(times)}:"
              f" {row['min_gamma0_time']:.2f} s, CPU "
              f"{row['min_gamma0_cpu']:.2f} s)", flush=True)
    except (InfeasibleSpecificationError, SolverFailureError) as e:
        row["min_gamma0_error"] = type(e).__name__
        print(f"  {label}: minimum gamma0 failed: {e}", flush=True)
    d = _design(model, form=form, gamma0=gamma0, gamma_ub=gamma_ub,
                label=label, polish=polish, solver=solver)
    d.pop("design", None)
    row.update(d)
    print(f"  {label}: {design_summary(row)}", flush=True)
    if exact:
        (card, sets, k), t = _timed(
            exact_minimum, model, form=form, gamma0=gamma0,
            gamma_ub=gamma_ub, solver=solver)
        row.update(exact_cardinality=card, exact_sets=sets,
                   exact_solves=k, exact_time=t)
        print(f"  {label}: exact minimum {card}: {sets} ({k} "
              f"solves, {t:.1f} s)", flush=True)
    _working_set(model, form, row)
    return row


def run_conservatism(bars, *, max_vertex_bars, gamma0, gamma_ub, max_angle,
                     on_row=None, polish=True, solver=None, exact_forms=(),
                     forms=_FORMS, isolate=False, repeat=1):
    """The formulations at the paper's specifications, small N."""
    forms = forms if _has_formulation() else ("vertices",)
    print(f"\n## Conservatism: H-infinity, gamma0 = {gamma0:g}, sqrt(gamma_UB)"
          f" = {math.sqrt(gamma_ub):g}, |q| <= {max_angle:g} rad, scheduled W",
          flush=True)
    if not _has_formulation():
        print("  (this checkout has no formulation= argument: vertex form "
              "only)", flush=True)
    rows = []
    for n in bars:
        for form in forms:
            if form == "vertices" and n > max_vertex_bars:
                row = dict(N=n, form=form,
                           skipped=f"N > --max-vertex-bars {max_vertex_bars}")
                print(f"  N={n} {form}: skipped ({row['skipped']})",
                      flush=True)
            else:
                row = _call(isolate, _conservatism_row, n=n, form=form,
                            gamma0=gamma0, gamma_ub=gamma_ub,
                            max_angle=max_angle, polish=polish,
                            solver=solver, exact=form in exact_forms,
                            repeat=repeat)
            rows.append(row)
            _done(on_row, rows)
    print(conservatism_table(rows), flush=True)
    return rows


# --- controller class --------------------------------------------------------


def run_controller(bars, *, gamma_ub, max_angle, on_row=None, solver=None):
    """The cuts form's structured W_j = V_j R_xj^T against the full W_j:
    the smallest gamma0 of each (the restriction's conservatism alone: the
    box is exact in both). Sets ``cuts.FULL_W_MAX_VARIABLES`` for the
    structured runs (no public switch: the class follows the size)."""
    print("\n## Controller class: cuts form, full W_j against V_j R_xj^T, "
          f"H-infinity, sqrt(gamma_UB) = {math.sqrt(gamma_ub):g}", flush=True)
    rows = []
    full_limit = cuts.FULL_W_MAX_VARIABLES
    for n in bars:
        model = wing_lpv_model(WingParams(num_bars=n), max_angle=max_angle)
        row = dict(N=n, form="cuts")
        for cls, limit in (("full", 10**9), ("structured", 0)):
            cuts.FULL_W_MAX_VARIABLES = limit
            try:
                c0 = _cpu()
                g, t = _timed(minimum_gamma0, model, norm="hinf",
                              gamma_ub=gamma_ub, formulation="cuts",
                              **({} if solver is None else {"solver": solver}))
                row.update({f"{cls}_gamma0": g, f"{cls}_time": t,
                            f"{cls}_cpu": _cpu() - c0})
            except (InfeasibleSpecificationError, SolverFailureError) as e:
                row[f"{cls}_error"] = type(e).__name__
            finally:
                cuts.FULL_W_MAX_VARIABLES = full_limit
        if "full_gamma0" in row and "structured_gamma0" in row:
            row["ratio"] = row["structured_gamma0"] / row["full_gamma0"]
        print(f"  N={n}: " + ", ".join(
            f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}"
            for k, v in row.items() if k not in ("N", "form")), flush=True)
        rows.append(row)
        _done(on_row, rows)
    print("\n| N | full W_j: min gamma0 (CPU [s]) | V_j R_xj^T: min gamma0 "
          "(CPU [s]) | ratio |\n|---|---|---|---|")
    def one(r, cls):
        if f"{cls}_gamma0" not in r:
            return r.get(f"{cls}_error", "-")
        return f"{r[cls + '_gamma0']:.6f} ({r[cls + '_cpu']:.1f})"

    for r in rows:
        print(f"| {r['N']} | {one(r, 'full')} | {one(r, 'structured')} | "
              f"{cell(r, 'ratio', '{:.4f}')} |", flush=True)
    return rows


# --- scale -----------------------------------------------------------------


def _simulation(design, params, duration):
    loop, t_build = _timed(build_wing_closed_loop, wing_params=params,
                           design=design)
    traj, t_sim = _timed(simulate, loop, duration=duration)
    m = metrics(traj, design=design)
    active = design.actuators
    peak_u = np.asarray(m["peak_u"])
    return dict(
        sim_build_time=t_build,
        sim_time=t_sim,
        peak_q_max=float(m["peak_q_max"]),
        rms_q=float(m["rms_q"]),
        envelope_settling_time=float(m["envelope_settling_time"]),
        rho_outside_fraction=float(m["rho_outside_fraction"]),
        max_peak_u=float(peak_u[active].max()) if len(active) else 0.0,
        pruned_peak_u=float(m["pruned_peak_u"]),
    )


def _scale_row(*, n, form, gamma0, gamma_ub, max_angle, duration, solver):
    """One N of the scale part: design, certificate, simulation."""
    params = WingParams(num_bars=n)
    label = f"N={n} {form}"
    model, t_model = _timed(wing_lpv_model, params, max_angle=max_angle)
    print(f"  {label}: model in {t_model:.2f} s; designing ...", flush=True)
    row = dict(N=n, form=form, model_time=t_model)
    d = _design(model, form=form, gamma0=gamma0, gamma_ub=gamma_ub,
                label=label, solver=solver)
    design = d.pop("design", None)
    row.update(d)
    _working_set(model, form, row)
    print(f"  {label}: {design_summary(row)}", flush=True)
    if design is not None and duration > 0:
        print(f"  {label}: simulating {duration:g} s ...", flush=True)
        row.update(_simulation(design, params, duration))
        print(f"  {label}: simulated: " + ", ".join(
            f"{key} {cell(row, key, fmt)}" for key, fmt in SIM_CELLS),
            flush=True)
    return row


def run_scale(bars, *, gamma0, gamma_ub, max_angle, duration, form,
              on_row=None, solver=None, isolate=False):
    """Certified designs and simulations for larger N."""
    print(f"\n## Scale: {form} formulation, H-infinity, gamma0 = {gamma0:g}, "
          f"sqrt(gamma_UB) = {math.sqrt(gamma_ub):g}, |q| <= {max_angle:g} "
          f"rad; {duration:g} s simulations", flush=True)
    rows = []
    for n in bars:
        rows.append(_call(isolate, _scale_row, n=n, form=form,
                          gamma0=gamma0, gamma_ub=gamma_ub,
                          max_angle=max_angle, duration=duration,
                          solver=solver))
        _done(on_row, rows)
    print(scale_table(rows), flush=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", nargs="+", choices=_PARTS,
                        default=list(_PARTS))
    parser.add_argument("--build-bars", type=int, nargs="+",
                        default=[5, 10, 20, 32])
    parser.add_argument("--conservatism-bars", type=int, nargs="+",
                        default=[2, 3, 4, 5, 6, 7])
    parser.add_argument("--max-vertex-bars", type=int, default=6,
                        help="skip the vertex form above this N")
    parser.add_argument("--controller-bars", type=int, nargs="+",
                        default=[2, 3, 4, 5],
                        help="N of the controller part")
    parser.add_argument("--scale-bars", type=int, nargs="+",
                        default=[8, 10, 12, 16, 20])
    parser.add_argument("--gamma0", type=float, default=0.15,
                        help="gamma0 of the conservatism designs (paper)")
    parser.add_argument("--scale-gamma0", type=float, default=1.0,
                        help="gamma0 of the scale designs")
    parser.add_argument("--sqrt-gamma-ub", type=float, default=14.0)
    parser.add_argument("--max-angle", type=float, default=0.5)
    parser.add_argument("--duration", type=float, default=20.0,
                        help="simulated time of each scale design [s]")
    parser.add_argument("--solver", default=None,
                        help="SDP solver (default: the library's)")
    parser.add_argument("--forms", nargs="+", choices=_FORMS,
                        default=list(_FORMS),
                        help="formulations of the conservatism part")
    parser.add_argument("--scale-forms", nargs="+", choices=_FORMS,
                        default=["cuts"],
                        help="formulations of the scale part")
    parser.add_argument("--row-timeout", type=float, default=None,
                        help="seconds per row (each row in a child "
                        "process, ended past it; the table says so)")
    parser.add_argument("--isolate", action="store_true",
                        help="each row in a forked child process (its own "
                        "peak memory)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="minimum-gamma0 solves per row (the median "
                        "time is reported)")
    parser.add_argument("--max-bars", type=int, default=None,
                        help="leave out every N above this")
    parser.add_argument("--exact", nargs="*", choices=_FORMS,
                        default=["multiplier"],
                        help="formulations whose exact minimum sets the "
                             "conservatism part searches (default "
                             "multiplier; the vertex form's costs minutes "
                             "at N = 5)")
    parser.add_argument("--no-polish", action="store_true",
                        help="skip the polish of the conservatism designs")
    parser.add_argument("--plot", default=None,
                        help="write the design-time figure here")
    parser.add_argument("--json", default=None,
                        help="write every row here (to redraw the plot)")
    parser.add_argument("--from-json", nargs="+", default=[],
                        help="also plot and tabulate the rows of these "
                             "--json files (runs made separately)")
    args = parser.parse_args(argv)
    if args.max_bars is not None:
        for name in ("build_bars", "conservatism_bars", "scale_bars",
                     "controller_bars"):
            setattr(args, name, [n for n in getattr(args, name)
                                 if n <= args.max_bars])
    for name in ("build_bars", "conservatism_bars", "scale_bars"):
        if any(n < 1 for n in getattr(args, name)):
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    gamma_ub = args.sqrt_gamma_ub**2
    global ROW_TIMEOUT
    ROW_TIMEOUT = args.row_timeout
    print(f"python {sys.version.split()[0]}; formulation= available: "
          f"{_has_formulation()}", flush=True)
    out = {}

    def saver(part):
        # Every finished row is saved at once: a long run cut short keeps
        # what it measured.
        def save(rows):
            out[part] = rows
            if args.json:
                Path(args.json).write_text(
                    json.dumps(out, indent=1, default=str))

        return save

    if "build" in args.parts:
        run_build(args.build_bars, on_row=saver("build"))
    if "conservatism" in args.parts:
        run_conservatism(
            args.conservatism_bars, max_vertex_bars=args.max_vertex_bars,
            gamma0=args.gamma0, gamma_ub=gamma_ub, max_angle=args.max_angle,
            on_row=saver("conservatism"), polish=not args.no_polish,
            solver=args.solver, exact_forms=tuple(args.exact),
            forms=tuple(args.forms), isolate=args.isolate,
            repeat=args.repeat)
    if "controller" in args.parts:
        run_controller(args.controller_bars, gamma_ub=gamma_ub,
                       max_angle=args.max_angle,
                       on_row=saver("controller"), solver=args.solver)
    if "scale" in args.parts:
        if not _has_formulation():
            print("\n## Scale: skipped (no multiplier formulation in this "
                  "checkout)", flush=True)
        else:
            save = saver("scale")
            for form in args.scale_forms:
                done = list(out.get("scale", []))
                run_scale(
                    args.scale_bars, gamma0=args.scale_gamma0,
                    gamma_ub=gamma_ub, max_angle=args.max_angle,
                    duration=args.duration, form=form,
                    on_row=lambda rows, done=done: save(done + rows),
                    solver=args.solver, isolate=args.isolate)
    if args.json:
        print(f"wrote {args.json}", flush=True)
    if args.from_json:
        # One table per part over this run's rows and those of the files
        # (of two rows of the same N and formulation the more complete is
        # kept, the later of two alike).
        merged = {}
        for part_rows in [out] + [json.loads(Path(path).read_text())
                                  for path in args.from_json]:
            for part in ("conservatism", "scale"):
                for r in part_rows.get(part, []):
                    key = (part, r["N"], r["form"])
                    if key not in merged or rank(r) >= rank(merged[key]):
                        merged[key] = r
        for part, table in (("conservatism", conservatism_table),
                            ("scale", scale_table)):
            rows = sorted((r for (p, _, _), r in merged.items() if p == part),
                          key=lambda r: (r["N"], _FORMS.index(r["form"])))
            out[part] = rows
            if rows:
                print(f"\n## {part}, with {', '.join(args.from_json)}:")
                print(table(rows), flush=True)
    if args.plot:
        series = [
            (f"{form}, gamma0 = {args.gamma0:g}",
             [r for r in out.get("conservatism", []) if r["form"] == form])
            for form in _FORMS
        ] + [(f"{form}, gamma0 = {args.scale_gamma0:g}",
              [r for r in out.get("scale", []) if r.get("form") == form])
             for form in _FORMS]
        plot(series, args.plot)

if __name__ == "__main__":
    main()
