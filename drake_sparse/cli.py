"""drake-sparse: sparse actuator co-design for the flexible wing.

Sub-commands:

- ``design``: one certified sparse design (reweighted l1 on Theorem 1 or 2)
  for the wing, written as a JSON design file;
- ``study``: the paper's whole study (designs, nonlinear simulations,
  figures, summary tables, Meshcat replays) into one folder;
- ``sweep``: the trade-off curve, actuators against gamma0
  (:mod:`drake_sparse.sweep`).
"""

import argparse
import logging
import sys
import time


def _design(args):
    from drake_sparse.reweighting import design_sparse_actuators
    from drake_sparse.wing import (
        OutputWeights,
        WingParams,
        wing_lpv_model,
        wing_lti_model,
    )

    if args.model_file is not None:
        model = _model_from_file(args)
        label = f"model file {args.model_file} ({model.name or 'unnamed'})"
    else:
        params = WingParams(num_bars=args.num_bars)
        weights = OutputWeights()
        if args.model == "lti":
            model = wing_lti_model(params, weights=weights)
        else:
            model = wing_lpv_model(
                params, max_angle=args.max_angle, weights=weights
            )
        label = f"{args.model.upper()} wing model"
    gamma_ub = args.gamma_ub
    if args.sqrt_gamma_ub is not None:
        gamma_ub = args.sqrt_gamma_ub**2
    print(
        f"[design] {args.norm} on the {label}: "
        f"nx={model.nx}, nu={model.nu}, {model.vertices().shape[0]} "
        f"vertices, gamma0={args.gamma0:g}, gamma_ub={gamma_ub:g}, "
        f"W {'scheduled' if args.scheduling == 'scheduled' else 'constant'}"
    )
    t0 = time.time()
    design = design_sparse_actuators(
        model,
        norm=args.norm,
        gamma0=args.gamma0,
        gamma_ub=gamma_ub,
        scheduled=args.scheduling == "scheduled",
        max_iterations=args.max_iterations,
        prune_threshold=args.prune_threshold,
        solver=args.solver,
        formulation=args.formulation,
        progress=lambda line: print(f"[design] {line}", flush=True),
    )
    design.save(args.output)
    print(design.summary())
    print(f"[design] wrote {args.output} ({time.time() - t0:.1f} s)")
    if args.baselines:
        from drake_sparse.reweighting import compare_with_baselines

        report = compare_with_baselines(design)
        print(f"[baselines] reweighted: {report['reweighted']}")
        for name in ("exhaustive", "greedy"):
            if name in report:
                r = report[name]
                print(
                    f"[baselines] {name}: {r['actuators']} "
                    f"(cardinality {r['cardinality']}, {r['num_solves']} "
                    f"solves, {r['wall_time']:.1f} s): reweighted is "
                    f"{r['verdict']}"
                )
    return 0


_WING_FLAGS = {"model": "--model", "max_angle": "--max-angle",
               "num_bars": "--num-bars"}


def _model_from_file(args):
    """The plant of ``--model-file``; the wing's own flags do not apply."""
    from drake_sparse.model_file import load_lpv_model

    defaults = make_parser().parse_args(["design"])
    changed = [flag for key, flag in _WING_FLAGS.items()
               if getattr(args, key) != getattr(defaults, key)]
    if changed:
        raise ValueError(
            f"{changed[0]} describes the wing model and cannot be combined "
            "with --model-file (the file is the model)"
        )
    try:
        model = load_lpv_model(args.model_file)
    except FileNotFoundError as e:
        raise ValueError(f"--model-file: {e}") from None
    varying = [n for n in ("Bu", "Du") if model.depends_on_parameter(n)]
    if varying and args.scheduling == "scheduled":
        raise ValueError(
            f"{varying[0]} of {args.model_file} depends on rho, so a scheduled "
            "gain would make Bu(rho) W(rho) quadratic in rho: pass "
            "--scheduling robust (one constant gain over the box)"
        )
    return model


def _study(args):
    from drake_sparse.output import check_output_dir
    from drake_sparse.study import load_study_config, run_study

    config = load_study_config(args.config, overrides=args.set or ())
    check_output_dir(args.output, "--output", overwrite=args.overwrite)
    from drake_sparse.executor import make_executor

    with make_executor(args.workers, args.scheduler) as executor:
        run_study(
            config,
            output_dir=args.output,
            progress=lambda line: print(line, flush=True),
            overwrite=args.overwrite,
            executor=executor,
        )
    return 0


def _default_scenario():
    # Installed (drake_sparse/models) or in a checkout (models/).
    from drake_sparse.resources import model_path

    try:
        return str(model_path("study.yaml"))
    except FileNotFoundError:
        return None


def make_parser():
    """The argument parser of the ``drake-sparse`` command."""
    parser = argparse.ArgumentParser(
        prog="drake-sparse",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    d = sub.add_parser("design", help="one certified sparse wing design")
    d.add_argument("--model", choices=["lti", "lpv"], default="lpv")
    d.add_argument("--norm", choices=["hinf", "h2"], default="hinf")
    d.add_argument("--gamma0", type=float, default=0.15, help="bound on w -> z")
    ub = d.add_mutually_exclusive_group()
    ub.add_argument(
        "--gamma-ub",
        type=float,
        default=196.0,
        help="bound on every gamma_i (default 196 = 14^2)",
    )
    ub.add_argument(
        "--sqrt-gamma-ub",
        type=float,
        default=None,
        help="the same bound given as sqrt(gamma_UB), as in the paper",
    )
    d.add_argument(
        "--max-angle",
        type=float,
        default=0.5,
        help="largest joint angle of the LPV box [rad]",
    )
    d.add_argument(
        "--scheduling",
        choices=["scheduled", "robust"],
        default="scheduled",
        help="W(rho) affine in rho, or one constant W",
    )
    d.add_argument("--num-bars", type=int, default=5)
    d.add_argument(
        "--model-file",
        default=None,
        metavar="FILE",
        help="design for your own plant: an LPV model file (.json or .npz; "
        "see the README's 'LPV model file') instead of the wing; "
        "--model, --max-angle and --num-bars do not apply",
    )
    d.add_argument("--max-iterations", type=int, default=30)
    d.add_argument("--prune-threshold", type=float, default=1e-3)
    d.add_argument("--solver", default="clarabel")
    d.add_argument(
        "--formulation",
        choices=["vertices", "multiplier", "auto"],
        default="vertices",
        help="LMIs at the 2**p vertices (exact), with multipliers (size "
        "linear in p, sufficient only), or auto (vertices up to p = 6)",
    )
    d.add_argument(
        "--baselines",
        action="store_true",
        help="also run the exhaustive (nu <= 10) and greedy actuator "
        "searches at the same gamma0, gamma_UB and report the verdict",
    )
    d.add_argument("--output", "-o", default="design.json")
    d.set_defaults(func=_design)

    s = sub.add_parser("study", help="the paper's study, into one folder")
    s.add_argument(
        "--config",
        default=_default_scenario(),
        help="YAML scenario (default models/study.yaml)",
    )
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field, e.g. --set duration=20 "
        "--set sqrt_gamma_ub=[14]",
    )
    s.add_argument(
        "--output",
        "-o",
        default="study_out",
        help="output folder: new or empty (its parent must exist), or an "
        "earlier study output with --overwrite; never the current folder, "
        "one of its parents or the home folder; a symbolic link is followed",
    )
    s.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier study output (recognised by its "
        ".drake_sparse_study.json marker; refused if it holds other files)",
    )
    from drake_sparse.executor import add_executor_arguments

    add_executor_arguments(s)
    s.set_defaults(func=_study)

    from drake_sparse.sweep import add_sweep_parser

    add_sweep_parser(sub)
    return parser


def main(argv=None):
    """Entry point of ``drake-sparse``."""
    args = make_parser().parse_args(argv)
    # Drake logs every failed Clarabel attempt at INFO (through Python's
    # "drake" logger); our own progress lines already say when a solve
    # failed and what was done about it. Import pydrake first: it sets the
    # logger's level when it loads.
    import pydrake.all  # noqa: F401

    logging.getLogger("drake").setLevel(logging.WARNING)
    try:
        return args.func(args)
    except (ValueError, RuntimeError) as e:
        print(f"drake-sparse {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
