"""The sweep's figures (matplotlib, Agg) and CSV table, from its rows.

- ``sweep_min_actuators.png``: number of actuators against gamma0, one
  staircase per model, norm and limit: the reweighted set (dashed) against
  the exact minimum (solid);
- ``sweep_selection.png``: one panel per model, norm and limit, actuator
  by gamma0, filled where the design used there has the actuator;
- ``sweep_sum_sqrt_gamma.png``: ``sum_i sqrt(gamma_i)`` (the sum of the
  per-actuator H2 bounds) of the design used, against gamma0.

Infeasible points are left out of the curves and marked with an x on the
gamma0 axis.
"""

import csv
import io
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from drake_sparse.common.files import atomic_write

__all__ = ["PLOT_NAMES", "csv_text", "write_plots"]

#: The figures :func:`write_plots` writes (known before the work, so that
#: the sweep can check that none of them is a file it did not write).
PLOT_NAMES = ("sweep_min_actuators.png", "sweep_selection.png",
              "sweep_sum_sqrt_gamma.png")

_NORM = {"hinf": "H-inf", "h2": "H2"}


_CSV = ["model", "norm", "sqrt_gamma_ub", "gamma0", "status", "reason",
        "feasible_gamma0", "reweighted", "polished", "exact_cardinality",
        "exact_sets", "exact_conclusive", "used", "actuators", "cardinality",
        "sum_gamma", "sum_sqrt_gamma", "peak_u_max", "design_file",
        "stop_reason", "num_solves", "time"]


def csv_text(rows: Iterable[Mapping[str, Any]]) -> str:
    """The rows as CSV text (lists space-separated, sets by ';')."""

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_CSV, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        out = {}
        for k in _CSV:
            v = r.get(k)
            if isinstance(v, list):
                v = " ".join(str(x) for x in v) if k not in (
                    "exact_sets",) else ";".join(
                        " ".join(str(i) for i in s) for s in v)
            elif isinstance(v, float):
                v = f"{v:.6g}"
            out[k] = "" if v is None else v
        w.writerow(out)
    return buf.getvalue()


def _groups(rows):
    out = {}
    for r in rows:
        key = (r["model"], r["norm"], r["sqrt_gamma_ub"])
        out.setdefault(key, []).append(r)
    for v in out.values():
        v.sort(key=lambda r: r["gamma0"])
    return out


def _save(fig, out_dir, name):
    """Saves ``fig`` as ``out_dir/name`` atomically (a temporary file in
    the same folder, then ``os.replace``): an interrupted run never leaves
    a half-written figure."""
    with atomic_write(os.path.join(out_dir, name), "wb") as f:
        fig.savefig(f, format="png", dpi=110)


def _name(key):
    model, norm, ub = key
    return f"{model.upper()} {_NORM[norm]}, sqrt(gamma_UB)={ub:g}"


def write_plots(
    out_dir: str, rows: Sequence[Mapping[str, Any]], nu: int, *,
    subtitle: str = "",
) -> list[str]:
    """Writes the three figures; returns their file names.

    Parameters
    ----------
    out_dir : str
        Folder to write into.
    rows : list of dict
        The sweep's rows (:func:`drake_sparse.workflows.sweep.run_sweep`).
    nu : int
        Candidate actuators.
    subtitle : str
        Added to each figure's title (e.g. the failures the designs
        tolerate).

    Returns
    -------
    list of str
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = []

    # One panel per norm and limit; the models as colours.
    panels = sorted({(k[1], k[2]) for k in groups},
                    key=lambda p: (p[0] != "hinf", p[1]))
    # (A plant of your own is one model, "model": the first colour.)
    model_color = {"lti": "tab:red", "lpv": "tab:blue"}
    cols = min(len(panels), 2)
    nrows = (len(panels) + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 3.4 * nrows),
                             squeeze=False, sharey=True)
    for ax, (norm, ub) in zip(axes.flat, panels, strict=False):
        for key, rs in groups.items():
            if (key[1], key[2]) != (norm, ub):
                continue
            c = model_color.get(key[0], colors[0])
            ok = [r for r in rs if r["status"] == "done"]
            g = [r["gamma0"] for r in ok]
            # Drawn 0.08 above, so that it shows where it equals the exact.
            ax.plot(g, [len(r["reweighted"]) + 0.08 for r in ok], ls="--",
                    color=c, drawstyle="steps-post", marker="o", ms=3,
                    label=f"{key[0].upper()} reweighted")
            ex = [(r["gamma0"], r["exact_cardinality"]) for r in ok
                  if r.get("exact_cardinality") is not None]
            if ex:
                ax.plot(*zip(*ex, strict=True), color=c, lw=1.8,
                        drawstyle="steps-post", marker="s", ms=3,
                        label=f"{key[0].upper()} exact minimum")
            bad = [r["gamma0"] for r in rs if r["status"] != "done"]
            if bad:
                ax.plot(bad, [0] * len(bad), "x", color=c, ms=7,
                        label=f"{key[0].upper()} infeasible")
        ax.set_xscale("log")
        ax.set_title(f"{_NORM[norm]}, sqrt(gamma_UB) = {ub:g}", fontsize=9)
        ax.set_xlabel("gamma0 (bound on w -> z)", fontsize=8)
        ax.set_ylabel("number of actuators", fontsize=8)
        ax.set_yticks(range(nu + 1))
        ax.set_ylim(-0.3, nu + 0.4)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle("Minimum number of actuators against gamma0"
                 + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    fig.tight_layout()
    names.append(PLOT_NAMES[0])
    _save(fig, out_dir, names[-1])
    plt.close(fig)

    n = len(groups)
    cols = min(n, 2)
    nrows = (n + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols,
                                                   1.0 + 0.45 * nu * nrows),
                             squeeze=False)
    for ax, (key, rs) in zip(axes.flat, groups.items(), strict=False):
        grid = np.full((nu, len(rs)), np.nan)
        for j, r in enumerate(rs):
            if r["status"] == "done":
                grid[:, j] = 0.0
                grid[r["actuators"], j] = 1.0
        # Infeasible points grey (with_extremes: set_bad is deprecated).
        cmap = matplotlib.colormaps["Greens"].with_extremes(bad="0.8")
        ax.imshow(np.ma.masked_invalid(grid), aspect="auto", cmap=cmap,
                  vmin=0, vmax=1.2, origin="lower")
        ax.set_xticks(range(len(rs)),
                      [f"{r['gamma0']:g}" for r in rs], fontsize=7,
                      rotation=45)
        ax.set_yticks(range(nu), [str(i + 1) for i in range(nu)])
        ax.set_title(_name(key), fontsize=8)
        ax.set_xlabel("gamma0", fontsize=8)
        ax.set_ylabel("actuator", fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle("Actuators used (green) by gamma0; grey: infeasible"
                 + (f"\n{subtitle}" if subtitle else ""), fontsize=9)
    fig.tight_layout()
    names.append(PLOT_NAMES[1])
    _save(fig, out_dir, names[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, (key, rs) in enumerate(groups.items()):
        ok = [r for r in rs if r["status"] == "done"]
        ax.plot([r["gamma0"] for r in ok],
                [r["sum_sqrt_gamma"] for r in ok], marker="o", ms=3,
                color=colors[k % len(colors)], label=_name(key))
    ax.set_xscale("log")
    ax.set_xlabel("gamma0 (bound on w -> z)")
    ax.set_ylabel("sum_i sqrt(gamma_i)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Control effort bound of the design used"
                 + (f"\n{subtitle}" if subtitle else ""))
    fig.tight_layout()
    names.append(PLOT_NAMES[2])
    _save(fig, out_dir, names[-1])
    plt.close(fig)
    return names
