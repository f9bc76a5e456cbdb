"""The study's price of resilience and its failure-injected runs (issue 19).

With ``resilience.modes`` (:class:`~drake_sparse.workflows.study_config.
ResilienceConfig`) the study designs, for every run, a design that
tolerates the failure of up to ``k`` actuators (``passive``: one
controller; ``reconfigure``: a bank) with ``gamma0_failed = factor x
gamma0`` (:func:`tolerant_designs`, the same selection as the nominal
designs: reweighted, polished, exact minimum, certified per scenario), and
the summary compares the minimum number of actuators and the installed
capacity ``sum sqrt(gamma_i)`` with the nominal design
(:func:`price_rows`, :func:`price_markdown`, :func:`plot_price`). An
infeasible tolerant specification is a row that says so and what would be
feasible (:func:`~drake_sparse.workflows.study_tasks.
smallest_gamma0_failed`).

With ``resilience.failure_time`` inside the runs, the study's minimal
design (and its tolerant versions) is simulated on the nonlinear wing with
the actuator whose failure is worst for it failing at that time
(:func:`failure_choice`, :func:`~drake_sparse.workflows.study_tasks.
failure_run_task`); the summary has the
metrics before and after the failure (:func:`failure_markdown`) and the
replay draws the failed actuator in red from the moment it fails.
"""

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from drake_sparse.common.executor import Executor
from drake_sparse.common.spec import FailureSpec
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.systems.simulation import Trajectory
from drake_sparse.workflows.study_config import StudyConfig

__all__ = [
    "FAILURE_FIGURE",
    "PRICE_FIGURE",
    "failure_choice",
    "failure_markdown",
    "plot_failure_runs",
    "plot_price",
    "price_markdown",
    "price_rows",
    "tolerant_designs",
]

#: The figure of the price of resilience in the study's folder.
PRICE_FIGURE = "price_of_resilience.png"
#: The figure of the failure-injected runs.
FAILURE_FIGURE = "failure_runs.png"

def tolerant_designs(
    config: StudyConfig,
    names: Mapping[str, tuple[str, str, float]],
    models: Mapping[str, AffineLpvModel],
    executor: Executor,
    say: Callable[[str], Any],
) -> dict[str, dict[str, Any]]:
    """Every run's fault-tolerant design, one per ``resilience.modes``.

    Returns
    -------
    dict
        ``{mode: {"designs": {name: (design, report, s)}, "infeasible":
        {name: {...}}, "cpu": {name: {...}}}}``.
    """
    from drake_sparse.workflows.study_tasks import run_study_tasks

    r = config.resilience
    out = {}
    for mode in r.modes:
        spec = FailureSpec(k=r.failures,
                           gamma0_failed=r.gamma0_failed_factor
                           * config.gamma0, mode=mode)
        say(f"[study] designs tolerating {spec.k} failure(s), {mode}, "
            f"gamma0_failed = {spec.gamma0_failed:g}")
        infeasible: dict[str, dict[str, Any]] = {}
        def tagged(line: str, m: str = mode) -> Any:
            return say(line.replace("[study]", f"[study {m}]"))

        designs, _, cpu = run_study_tasks(
            config, names, executor, tagged,
            models=models, simulate=False, failures=spec.to_dict(),
            infeasible=infeasible)
        out[mode] = {"designs": designs, "infeasible": infeasible,
                     "cpu": cpu, "spec": spec.to_dict()}
    return out


def _sum_sqrt(gammas):
    return float(sum(math.sqrt(max(float(g), 0.0)) for g in gammas))


def _analysis_summary(a: Mapping[str, Any]) -> dict[str, Any]:
    """Healthy and worst failure of a FailureAnalysis dict."""
    def value(s):
        v = s["worst_norm"]
        return math.inf if isinstance(v, str) else float(v)

    worst = max(a["scenarios"], key=value)
    return {"healthy_norm": value(a["nominal"]),
            "worst_failure": list(worst["failed"]),
            "worst_failure_norm": value(worst),
            "worst_failure_stable": bool(worst["stable"]),
            "meet_gamma0_failed": sum(bool(s["meets"])
                                      for s in a["scenarios"]),
            "num_scenarios": len(a["scenarios"])}


def price_rows(
    rows: Sequence[Mapping[str, Any]],
    tolerant: Mapping[str, Mapping[str, Any]],
    config: StudyConfig,
) -> list[dict[str, Any]]:
    """The price of resilience, one row per run: nominal against each
    mode (JSON-ready; actuators 0-based).

    Each entry: ``status`` ("done" or "infeasible"), ``active``,
    ``num_active``, ``sum_sqrt_gamma``, the failure analysis at
    ``gamma0_failed`` (healthy and worst failure norm, how many scenarios
    meet it), ``certified``; an infeasible one ``reason`` and
    ``feasible`` (:func:`~drake_sparse.workflows.study_tasks.
    smallest_gamma0_failed`).
    """
    from drake_sparse.certify.failures import analyze_failures

    r = config.resilience
    g1 = r.gamma0_failed_factor * config.gamma0
    out = []
    for row in rows:
        name = row["name"]
        entry: dict[str, Any] = dict(
            name=name, norm=row["norm"], model=row["model"],
            sqrt_gamma_ub=row["sqrt_gamma_ub"], gamma0=config.gamma0,
            gamma0_failed=g1, k=r.failures)
        nominal = dict(status="done", active=list(row["active"]),
                       num_active=len(row["active"]),
                       sum_sqrt_gamma=_sum_sqrt(row["gammas"]),
                       certified=bool(row["certified"]))
        a = row.get("metrics", {}).get("single_failures")
        if a is not None and r.failures == 1 and math.isclose(
                a["gamma0_failed"], g1):
            nominal.update(_analysis_summary(a))
        entry["nominal"] = nominal
        for mode, t in tolerant.items():
            if name in t["infeasible"]:
                entry[mode] = dict(status="infeasible", **t["infeasible"][name])
                continue
            design = t["designs"][name][0]
            fc = design.failure_certificate or {}
            e = dict(status="done", active=list(design.actuators),
                     num_active=len(design.actuators),
                     sum_sqrt_gamma=_sum_sqrt(design.gammas),
                     certified=bool(design.certificate is not None
                                    and design.certificate.passed
                                    and fc.get("passed", True)),
                     time=t["designs"][name][2])
            e.update(_analysis_summary(analyze_failures(
                design, k=r.failures, gamma0_failed=g1).to_dict()))
            entry[mode] = e
        out.append(entry)
    return out


def _set(s):
    return "{" + ", ".join(str(i + 1) for i in s) + "}"


def _cell(e: Mapping[str, Any], nominal: Mapping[str, Any] | None) -> str:
    if e["status"] != "done":
        f = e.get("feasible") or {}
        v = f.get("gamma0_failed")
        bound = ">= " if e.get("feasible_is_lower_bound") else ""
        if v is not None and f.get("gamma0") is not None:
            where = ("on the LTI model" if e.get("feasible_is_lower_bound")
                     else "with all actuators")
            hint = (f"reached {where}: gamma0 {f['gamma0']:.3g} with "
                    f"gamma0_failed {v:.3g}")
        elif v is not None:
            hint = (f"feasible from gamma0_failed {bound}{v:.3g} with all "
                    "actuators")
        else:
            hint = f.get("how", "")
        return f"infeasible ({hint})"
    text = f"{_set(e['active'])}, {e['sum_sqrt_gamma']:.1f}"
    if nominal is not None and nominal["status"] == "done":
        more = 100 * (e["sum_sqrt_gamma"] / nominal["sum_sqrt_gamma"] - 1)
        more = 0.0 if abs(more) < 0.5 else more
        text += (f" (+{e['num_active'] - nominal['num_active']}, "
                 f"{more:+.0f} %)")
    if "worst_failure_norm" in e:
        w = e["worst_failure_norm"]
        text += ("; worst failure unstable" if not e["worst_failure_stable"]
                 else f"; worst failure {w:.3g}")
    if not e.get("certified", True):
        text += "; NOT certified"
    return text


def price_markdown(
    price: Sequence[Mapping[str, Any]], modes: Sequence[str]
) -> str:
    """The summary's "price of resilience" section (1-based actuators)."""
    if not price:
        return ""
    p0 = price[0]
    lines = [
        "## The price of resilience",
        "",
        f"Designs tolerating the failure of up to {p0['k']} actuator(s) "
        f"with gamma0_failed = {p0['gamma0_failed']:g} "
        f"({p0['gamma0_failed'] / p0['gamma0']:g} gamma0), against the "
        "nominal ones: the set used (minimum number of actuators), sum "
        "sqrt(gamma_i) (the installed capacity) and, in brackets, what "
        "tolerance adds; the worst failure is the closed-loop norm under "
        "the worst failure scenario (drake_sparse.certify.failures, at the "
        f"certificate's frozen rho). {PRICE_FIGURE} draws it.",
        "",
        "| run | nominal | " + " | ".join(modes) + " |",
        "|---|---|" + "---|" * len(modes),
    ]
    for p in price:
        cells = [_cell(p["nominal"], None)] + [
            _cell(p[m], p["nominal"]) for m in modes]
        lines.append(f"| {p['name']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Infeasible: no design on the wing's actuators meets gamma0 "
        "healthy and gamma0_failed under every failure; what would be "
        "feasible (drake_sparse.workflows.study_tasks."
        "smallest_gamma0_failed): reconfigure, the smallest gamma0_failed "
        "with every actuator (>=: a bound from the LTI model, whose LMIs "
        "are among the LPV model's); passive, the bounds its synthesis "
        "reached. Files: design_<run>_<mode>.json.",
        "",
    ]
    return "\n".join(lines)


def plot_price(
    path: str, price: Sequence[Mapping[str, Any]], modes: Sequence[str]
) -> None:
    """The price of resilience as a figure: per run, the number of
    actuators and sum sqrt(gamma_i), nominal against each mode (an x on
    the axis where infeasible)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = ["nominal", *modes]
    colors = {"nominal": "0.45", "passive": "tab:orange",
              "reconfigure": "tab:blue"}
    x = np.arange(len(price))
    width = 0.8 / len(kinds)
    fig, axes = plt.subplots(2, 1, figsize=(max(7.0, 1.1 * len(price) + 2),
                                            6.0), sharex=True)
    for j, kind in enumerate(kinds):
        xs = x + (j - (len(kinds) - 1) / 2) * width
        for ax, key in zip(axes, ("num_active", "sum_sqrt_gamma"),
                           strict=True):
            vals = [p[kind].get(key) if p[kind]["status"] == "done"
                    else np.nan for p in price]
            ax.bar(xs, vals, width, color=colors.get(kind), label=kind)
            bad = [xi for xi, v in zip(xs, vals, strict=True)
                   if not np.isfinite(v)]
            if bad:
                ax.plot(bad, [0] * len(bad), "x", color=colors.get(kind),
                        ms=9, mew=2)
    for ax in axes:
        # Headroom above the tallest bar, so the legend covers no bar.
        top = ax.get_ylim()[1]
        ax.set_ylim(0.0, 1.3 * top)
    axes[0].set_ylabel("actuators")
    axes[0].legend(fontsize=8, ncol=len(kinds), loc="upper left")
    axes[1].set_ylabel("sum sqrt(gamma_i)")
    axes[1].set_xticks(x, [p["name"] for p in price], rotation=30,
                       ha="right", fontsize=8)
    for ax in axes:
        ax.grid(axis="y", alpha=0.3)
    p0 = price[0]
    fig.suptitle(
        f"The price of resilience: tolerating {p0['k']} failure(s) at "
        f"gamma0_failed = {p0['gamma0_failed']:g} (x: infeasible)",
        fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def failure_choice(
    rows: Sequence[Mapping[str, Any]],
) -> tuple[str, int] | None:
    """The failure-injected run's design and failed actuator.

    The design: the study's minimal one (fewest active actuators; the LPV
    model's first, its model being the nonlinear plant's quasi-LPV form,
    then in the study's order). The actuator: the one whose single
    failure is worst for it (unstable first, then the largest norm; the
    fragility analysis, ``metrics["single_failures"]``). None when no
    design has that analysis.
    """
    cands = [r for r in rows if "single_failures" in r.get("metrics", {})
             and r["active"]]
    if not cands:
        return None
    order = {id(r): k for k, r in enumerate(cands)}
    best = min(cands, key=lambda r: (len(r["active"]), r["model"] != "lpv",
                                     order[id(r)]))
    scen = best["metrics"]["single_failures"]["scenarios"]

    def badness(s):
        v = s["worst_norm"]
        v = math.inf if isinstance(v, str) else float(v)
        return (bool(s["stable"]), -v)

    worst = min(scen, key=badness)
    return best["name"], int(worst["failed"][0])


def failure_markdown(
    runs: Mapping[str, Mapping[str, Any]], info: Mapping[str, Any]
) -> str:
    """The summary's section of the failure-injected runs."""
    if not runs:
        return ""
    lines = [
        "## A failure injected",
        "",
        f"The nonlinear wing under the paper's disturbance, design "
        f"{info['run']} (the study's minimal design) and its tolerant "
        f"versions, actuator {info['actuator'] + 1} failing at t = "
        f"{info['time']:g} s (its force zero from then on; a bank learns "
        f"it {info['detection_delay']:g} s later): the actuator whose "
        "single failure is worst for the minimal design (the fragility "
        f"table). {FAILURE_FIGURE} draws the angles; the replays "
        "(replay_<run>_failure_<design>.html) draw the failed actuator in "
        "red from the moment it fails.",
        "",
        "| design | active | RMS q before [rad] | RMS q after [rad] "
        "| peak abs q after [rad] | peak abs u after [N] "
        "| failed actuator's force after [N] | run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in runs.items():
        f = r["metrics"]["failures"]
        b, a = f["before"] or {}, f["after"] or {}

        def g(d, k):
            v = d.get(k)
            return "-" if v is None else f"{v:.3g}"

        peak_u = max(a.get("peak_u") or [0.0])
        lines.append(
            f"| {label} | {_set(r['active'])} | {g(b, 'rms_q')} | "
            f"{g(a, 'rms_q')} | {g(a, 'peak_q_max')} | {peak_u:.3g} | "
            f"{f['failed_peak_u_after']:.3g} | "
            + (r["metrics"].get("stopped") or "to the end") + " |")
    lines += [
        "",
        "Before: t < the failure; after: from the failure to the end of "
        "the run (a run stops when an angle exceeds resilience.stop_angle: "
        "a loop the failure destabilised).",
        "",
    ]
    return "\n".join(lines)


def plot_failure_runs(
    path: str, trajs: Mapping[str, Trajectory], t_fail: float,
    title: str,
) -> None:
    """The angles of the failure-injected runs (the largest ``abs(q_j)``
    over the bars), one line per design, the failure time marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    colors = {"nominal": "tab:red", "passive": "tab:orange",
              "reconfigure": "tab:blue"}
    for label, tr in trajs.items():
        ax.plot(tr.t, np.abs(tr.q).max(axis=1), label=label, lw=1.1,
                color=colors.get(label))
    ax.axvline(t_fail, color="k", ls=":", lw=1, label="failure")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("max_j |q_j| [rad]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
