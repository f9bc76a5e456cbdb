"""LTI against LPV designs, constant and parameter-dependent X (issue 20,
item 5), on the pitch-plunge section and on the paper's wing.

For each plant, one specification (the section: H-infinity, gamma0 = 1,
sqrt(gamma_UB) = 100; the wing: the study's H-infinity gamma0 = 0.15,
sqrt(gamma_UB) = 14, box |q_j| <= 0.5 rad) and these designs:

- ``LTI``: on the model frozen at the nominal point (the section at
  12 m/s, the wing at rest);
- ``LPV, X const``: on the LPV model, scheduled ``W(rho)``, one constant
  ``X`` (the paper's Theorems 1 and 2);
- ``LPV, X(rho), nu``: the same with ``X(rho) = X0 + sum_j rho_j X_j``
  and the rate bounds ``|d rho_j/dt| <= nu_j``
  (``drake_sparse.lmi.pdlf``; only when that module is present). The
  section's bounds come from ``abs(dU/dt) <= nu`` [m/s^2]; the wing's from
  ``|dq_j/dt| <= v`` [rad/s] (``nu_j = 2 q_max v``, docs/lpv.md).

Each row: the minimum gamma0 with every actuator (on the design's own
model), the exact minimum number of actuators at the specification
(``exhaustive_minimum_set``: of the minimum sets, the one with the most
margin), the design's (``design_sparse_actuators`` with its defaults:
reweighted, polished, the exact minimum when smaller)
actuators and sum of sqrt(gamma_i), the worst frozen-point H-infinity norm
of that design's gain over the range (the section: 10 airspeeds from 4 to
22 m/s on the LPV model; the wing: the LPV box's vertices and 16 random
points), and the nonlinear simulation (the section along the airspeed
sweep 12 -> 4 -> 22 m/s at 1 m/s^2 under the turbulent gust; the wing under
the paper's disturbance from rest, 20 s): the run's energy gain
``||z|| / ||w||`` and its worst 4 s window, the peak response, the peak
control, whether both stayed below gamma0, and the fraction of time the
rate bound was exceeded. The wing's X(rho) rows (unless
``--wing-pdlf-designs``) give the minimum gamma0 and one design on the
constant-X design's actuators, both by the vertex generation of
``drake_sparse.lmi.pdlf`` (with its 5 parameters, 2**5 vertices times
2**5 rate vertices, 1,024 LMI blocks per family): more than an hour on a
shared 2-core machine, so the documented run leaves them out
(``--wing-rates`` with no value) and docs/lpv.md bounds them
(``benchmarks/pdlf_wing_bounds.py``).

Writes ``docs/lpv_comparison.md`` (the tables, the command, the CPU time)
and ``docs/lpv_comparison.png`` with ``--docs``; otherwise into
``--output-dir``. Run from the repository root::

    python3 benchmarks/lpv_comparison.py --docs

(``--plants section`` or ``--plants wing`` for one of them: the other's
part of the page is kept; the documented runs are ``--plants section
--docs`` and ``--plants wing --wing-rates --docs``.)
"""

import argparse
import importlib.util
import json
import math
import os
import sys
import time

import numpy as np

from drake_sparse import (
    DisturbanceConfig,
    design_sparse_actuators,
    exhaustive_minimum_set,
    hinf_norm,
    minimum_gamma0,
    simulate,
)
from drake_sparse.aeroelastic import (
    CANDIDATES,
    airspeed_parameters,
    section_lpv_model,
    section_lti_model,
)
from drake_sparse.aeroelastic.closed_loop import (
    build_section_closed_loop,
    section_run_metrics,
    sweep_profile,
)
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.sparsity.polish import certified_design
from drake_sparse.wing import (
    build_wing_closed_loop,
    wing_lpv_model,
    wing_lti_model,
)

HAS_PDLF = importlib.util.find_spec("drake_sparse.lmi.pdlf") is not None
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def frozen_worst(design, points, lpv):
    """The largest frozen H-infinity norm of the design's gain on the LPV
    model at ``points`` (inf when a frozen loop is unstable)."""
    worst = 0.0
    for rho in points:
        f = lpv.evaluate(rho)
        K = design.gain(rho) if design.model.num_params else design.gain()
        Acl = f.A + f.Bu @ K
        if np.max(np.linalg.eigvals(Acl).real) >= 0:
            return math.inf
        worst = max(worst, hinf_norm(Acl, f.Bw, f.Cz + f.Du @ K, f.Dw))
    return float(worst)


def energy_metrics(run, model, gamma0, window=4.0):
    """Energy gain of the run and its worst window (as
    drake_sparse.aeroelastic.closed_loop.section_run_metrics)."""
    z = run.x @ model.Cz[0].T + run.u @ model.Du[0].T
    zz, ww = np.sum(z * z, 1), np.sum(run.w * run.w, 1)
    dt = np.diff(run.t, prepend=run.t[0])
    Ez, Ew = np.cumsum(zz * dt), np.cumsum(ww * dt)
    k = max(1, int(round(window / np.median(np.diff(run.t)))))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(np.where(Ew[k:] - Ew[:-k] > 0,
                             (Ez[k:] - Ez[:-k]) / (Ew[k:] - Ew[:-k]), 0.0))
    gain = math.sqrt(Ez[-1] / Ew[-1])
    worst = float(np.max(r))
    return {"energy_gain": gain, "worst_window_gain": worst,
            "spec_held": bool(gain < gamma0 and worst < gamma0),
            "max_peak_u": float(np.max(np.abs(run.u)))}


def design_row(name, model, spec, log):
    """Minimum gamma0, exact minimum set and the polished design."""
    t0 = time.process_time()
    kw = dict(norm="hinf", gamma_ub=spec["gamma_ub"])
    row = {"name": name}
    row["min_gamma0"] = minimum_gamma0(model, **kw)
    # Reweighted, polished and ended on the exact minimum when that is
    # smaller (DesignSpec's defaults).
    design = design_sparse_actuators(model, gamma0=spec["gamma0"],
                                     max_iterations=20, **kw)
    row["design"] = design
    row["actuators"] = list(design.actuators)
    row["sum_sqrt_gamma"] = float(np.sum(np.sqrt(design.gammas)))
    exact = exhaustive_minimum_set(
        model, gamma0=spec["gamma0"], known_feasible=[
            (design.actuators, spec["gamma0"])], **kw)
    row["exact_min"] = exact.cardinality
    row["exact_set"] = list(exact.actuators or [])
    row["design_cpu"] = time.process_time() - t0
    log(f"[{spec['plant']}] {name}: min gamma0 {row['min_gamma0']:.4g}, "
        f"exact minimum {row['exact_min']} {row['exact_set']}, design "
        f"{row['actuators']} sum sqrt(gamma) {row['sum_sqrt_gamma']:.3g} "
        f"({row['design_cpu']:.1f} s CPU)")
    return row


def pdlf_row(name, model, spec, actuators, log):
    """The wing's X(rho) row without the sparse search: the minimum gamma0
    with every actuator and one design on the constant-X design's
    ``actuators`` at the specification (the per-actuator bounds of its
    first l1 solve), both by the vertex generation (module docstring)."""
    t0 = time.process_time()
    kw = dict(norm="hinf", gamma_ub=spec["gamma_ub"], formulation="auto")
    row = {"name": name}
    row["min_gamma0"] = minimum_gamma0(model, **kw)
    sol = solve_sparse_lmi(model, gamma0=spec["gamma0"],
                           actuators=actuators, **kw)
    design = certified_design(model, sol, num_samples=16)
    row["design"] = design
    row["actuators"] = list(design.actuators)
    row["sum_sqrt_gamma"] = float(np.sum(np.sqrt(design.gammas)))
    row["exact_min"], row["exact_set"] = None, []
    row["design_cpu"] = time.process_time() - t0
    log(f"[{spec['plant']}] {name}: min gamma0 {row['min_gamma0']:.6g}, "
        f"design on {row['actuators']} sum sqrt(gamma) "
        f"{row['sum_sqrt_gamma']:.3g} ({row['design_cpu']:.1f} s CPU)")
    return row


def section_rows(args, log):
    spec = {"plant": "section", "gamma0": 1.0, "gamma_ub": 100.0**2}
    lpv = section_lpv_model()
    models = [("LTI at 12 m/s", section_lti_model(airspeed=12.0)),
              ("LPV, X const", lpv)]
    if HAS_PDLF:
        models += [(f"LPV, X(rho), abs(dU/dt) <= {nu:g} m/s^2",
                    section_lpv_model(airspeed_rate=nu))
                   for nu in args.section_rates]
    airspeeds = np.linspace(4.0, 22.0, 10)
    points = [airspeed_parameters(U) for U in airspeeds]
    profile = sweep_profile([12.0, 4.0, 22.0], rate=1.0)
    rows, runs = [], {}
    for name, model in models:
        row = design_row(name, model, spec, log)
        d = row["design"]
        row["frozen_worst"] = frozen_worst(d, points, lpv)
        row["frozen"] = [frozen_worst(d, [p], lpv) for p in points]
        t0 = time.process_time()
        run = simulate(build_section_closed_loop(profile=profile, design=d),
                       duration=profile.duration, seed=0)
        m = section_run_metrics(run, model=lpv, profile=profile,
                                gamma0=spec["gamma0"])
        row.update(m)
        row["peak_response"] = f"{m['peak_pitch']:.3g} rad"
        row["rate_exceeded"] = float(np.max(run.rate_exceeded)) if \
            run.rate_exceeded.size else 0.0
        row["sim_cpu"] = time.process_time() - t0
        runs[name] = run
        log(f"[section] {name}: frozen worst {row['frozen_worst']:.3g}, "
            f"energy gain {m['energy_gain']:.3g}, window "
            f"{m['worst_window_gain']:.3g}, spec held {m['spec_held']}")
        rows.append(row)
    return spec, rows, runs, airspeeds, profile


def wing_rows(args, log):
    spec = {"plant": "wing", "gamma0": 0.15, "gamma_ub": 14.0**2}
    lpv = wing_lpv_model(max_angle=0.5)
    models = [("LTI at rest", wing_lti_model()), ("LPV, X const", lpv)]
    if HAS_PDLF:
        models += [(f"LPV, X(rho), abs(dq/dt) <= {v:g} rad/s",
                    lpv.with_scheduling(rate_bounds=[2 * 0.5 * v] * lpv.
                                        num_params))
                   for v in args.wing_rates]
    points = list(lpv.vertices()) + list(lpv.sample(16, seed=0))
    rows = []
    const_set = None
    for k, (name, model) in enumerate(models):
        if k >= 2 and not args.wing_pdlf_designs:
            row = pdlf_row(name, model, spec, const_set, log)
        else:
            row = design_row(name, model, spec, log)
        if k == 1:
            const_set = list(row["actuators"])
        d = row["design"]
        row["frozen_worst"] = frozen_worst(d, points, lpv)
        t0 = time.process_time()
        loop = build_wing_closed_loop(
            design=d, disturbance=DisturbanceConfig(initial_angles=[0.0]))
        run = simulate(loop, duration=20.0, seed=0)
        m = energy_metrics(run, lpv, spec["gamma0"])
        row.update(m)
        row["peak_response"] = f"{float(np.max(np.abs(run.q))):.3g} rad"
        row["rate_exceeded"] = float(np.max(run.rate_exceeded)) if \
            run.rate_exceeded.size else 0.0
        row["sim_cpu"] = time.process_time() - t0
        log(f"[wing] {name}: frozen worst {row['frozen_worst']:.3g}, energy "
            f"gain {m['energy_gain']:.3g}, spec held {m['spec_held']}")
        rows.append(row)
    return spec, rows


SECTION_HEADING = "## The pitch-plunge section (docs/aeroelastic.md)"
WING_HEADING = "## The paper's wing"


def _existing_parts(path):
    """``{heading: lines}`` of the plants' parts of an existing page."""
    if not os.path.isfile(path):
        return {}
    parts, current = {}, None
    with open(path, encoding="utf-8") as f:
        for line in f.read().split("\n"):
            if line.startswith("## "):
                current = line
                parts[current] = []
            if current is not None:
                parts[current].append(line)
    return parts


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf (unstable)"
    return f"{v:.{digits}g}"


def table(spec, rows, labels):
    lines = [
        "| design | min gamma0 | exact min. actuators | design's actuators "
        "| sum sqrt(gamma_i) | worst frozen norm | run: energy gain | run: "
        "worst 4 s window | peak response | peak control | spec held | "
        "rate bound exceeded |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("only"):
            lines.append(f"| {r['name']} | {_fmt(r['min_gamma0'], 4)} |"
                         + " - |" * 10)
            continue
        acts = ", ".join(labels[i] for i in r["actuators"])
        names = ", ".join(labels[i] for i in r["exact_set"])
        exact = (f"{r['exact_min']} ({names})" if r["exact_min"] else
                 "not searched" if r["exact_min"] is None else "-")
        lines.append(
            f"| {r['name']} | {_fmt(r['min_gamma0'], 4)} | {exact} | {acts} "
            f"| {_fmt(r['sum_sqrt_gamma'])} | {_fmt(r['frozen_worst'])} | "
            f"{_fmt(r['energy_gain'])} | {_fmt(r['worst_window_gain'])} | "
            f"{r['peak_response']} | {_fmt(r['max_peak_u'])} | "
            f"{'yes' if r['spec_held'] else 'no'} | "
            f"{100 * r['rate_exceeded']:.0f} % |")
    return "\n".join(lines)


def figure(section, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec, rows, runs, airspeeds, profile = section
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for r in rows:
        finite = [v if math.isfinite(v) else np.nan for v in r["frozen"]]
        axes[0].semilogy(airspeeds, finite, marker="o", ms=3,
                         label=r["name"])
    axes[0].axhline(spec["gamma0"], color="k", ls="--", lw=0.8,
                    label="gamma0")
    axes[0].set_xlabel("airspeed U [m/s]")
    axes[0].set_ylabel("frozen H-infinity norm w -> z")
    axes[0].set_title("section: frozen-point norms (gap: unstable)",
                      fontsize=9)
    axes[0].legend(fontsize=7)
    for name, run in runs.items():
        axes[1].plot(profile.airspeed(run.t), run.q[:, 1], lw=0.5,
                     label=name)
    axes[1].set_xlabel("airspeed U(t) along the sweep 12 -> 4 -> 22 m/s")
    axes[1].set_ylabel("pitch theta [rad]")
    axes[1].set_title("section: nonlinear run", fontsize=9)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plants", nargs="+", default=["section", "wing"],
                        choices=["section", "wing"])
    parser.add_argument("--section-rates", type=float, nargs="+",
                        default=[20.0, 5.0, 1.0],
                        help="bounds on |dU/dt| [m/s^2]")
    parser.add_argument("--wing-rates", type=float, nargs="*",
                        default=[2.0, 0.5],
                        help="bounds on |dq_j/dt| [rad/s] (none: no X(rho) "
                        "rows for the wing)")
    parser.add_argument("--wing-pdlf-designs", action="store_true",
                        help="also design and simulate the wing's X(rho) "
                        "rows (hours: each solve has 2048 LMI blocks); "
                        "default their minimum gamma0 only")
    parser.add_argument("--docs", action="store_true",
                        help="write into docs/ (lpv_comparison.md, .png)")
    parser.add_argument("--output-dir", "-o", default="lpv_comparison_out")
    args = parser.parse_args(argv)
    out = os.path.join(ROOT, "docs") if args.docs else args.output_dir
    os.makedirs(out, exist_ok=True)
    command = " ".join(["python3 benchmarks/lpv_comparison.py",
                        *(argv if argv is not None else sys.argv[1:])])
    head = ["# LTI against LPV, constant and parameter-dependent X", "",
            "Generated by `python3 benchmarks/lpv_comparison.py --docs` "
            "(each plant's part by the command under its heading; the "
            "benchmark's docstring defines every column); do not edit.", ""]
    summary = {}
    if not HAS_PDLF:
        head += ["`drake_sparse.lmi.pdlf` is not present in this checkout: "
                 "no X(rho) rows.", ""]
    # Each plant's part, from its heading on; the parts not run this time
    # are kept from the existing file (so one plant can be regenerated).
    kept = _existing_parts(os.path.join(out, "lpv_comparison.md"))

    def timing(c0, wall0):
        return [f"`{command}`: CPU time {time.process_time() - c0:.0f} s "
                f"(wall {time.time() - wall0:.0f} s on a shared machine).",
                ""]

    section = None
    if "section" in args.plants:
        c0, wall0 = time.process_time(), time.time()
        section = section_rows(args, print)
        spec, rows = section[0], section[1]
        kept[SECTION_HEADING] = [
            SECTION_HEADING, "",
            f"H-infinity, gamma0 = {spec['gamma0']:g}, "
            f"sqrt(gamma_UB) = {math.sqrt(spec['gamma_ub']):g}; "
            "actuators " + ", ".join(
                f"{i} {n}" for i, n in enumerate(CANDIDATES)) + ".", "",
            table(spec, rows, list(CANDIDATES)), "",
            "![section](lpv_comparison.png)", "", *timing(c0, wall0)]
        summary["section"] = [{k: v for k, v in r.items() if k != "design"}
                              for r in rows]
    if "wing" in args.plants:
        c0, wall0 = time.process_time(), time.time()
        spec, rows = wing_rows(args, print)
        labels = [f"bar {i + 1}" for i in range(5)]
        kept[WING_HEADING] = [
            WING_HEADING, "",
            f"H-infinity, gamma0 = {spec['gamma0']:g}, "
            f"sqrt(gamma_UB) = {math.sqrt(spec['gamma_ub']):g}, "
            "|q_j| <= 0.5 rad; the X(rho) rows bound every "
            "|d rho_j/dt| = |2 q_j dq_j/dt| <= 2 (0.5 rad) v from "
            "|dq_j/dt| <= v (docs/lpv.md). "
            + ("No X(rho) rows (`--wing-rates` empty): on the wing, with "
               "all five rates bounded, they did not finish in the time "
               "available; docs/lpv.md (\"The wing with every rate "
               "bounded\") bounds them." if not args.wing_rates else
               "" if args.wing_pdlf_designs else
               "Their minimum gamma0 is the vertex generation's (all 2**5 "
               "x 2**5 (rho, d rho/dt) vertices checked); their design is "
               "one l1 solve with X(rho) on the constant-X design's "
               "actuators (no sparse search: not searched)."), "",
            table(spec, rows, labels), "", *timing(c0, wall0)]
        summary["wing"] = [{k: v for k, v in r.items() if k != "design"}
                           for r in rows]
    parts = head + [line for h in (SECTION_HEADING, WING_HEADING)
                    if h in kept for line in kept[h]]
    name = "lpv_comparison.md"
    with open(os.path.join(out, name), "w", encoding="utf-8") as f:
        f.write("\n".join(parts))
    if not args.docs:
        with open(os.path.join(out, "lpv_comparison.json"), "w",
                  encoding="utf-8") as f:
            json.dump(summary, f, indent=1, default=float)
    if section is not None:
        figure(section, os.path.join(out, "lpv_comparison.png"))
    print("\n".join(parts))


if __name__ == "__main__":
    main()
