"""drake-sparse: sparse actuator co-design for the flexible wing.

Sub-commands:

- ``design``: one certified sparse design (reweighted l1 on Theorem 1 or 2,
  then the polish, which drops every actuator the set can do without;
  ``--no-polish`` skips it) for the wing, or for your own plant with
  ``--model-file`` (an LPV model file, see the README), written as a JSON
  design file;
- ``study``: the paper's whole study (designs, nonlinear simulations,
  figures, summary tables, Meshcat replays) into one folder;
- ``sweep``: the trade-off curve, actuators against gamma0
  (:mod:`drake_sparse.sweep`).

Output paths are checked before any work. ``design -o FILE`` replaces an
existing file only if it is a design file; ``study -o DIR`` writes a new or
empty folder, or replaces an earlier study output with ``--overwrite``.
Symbolic links are followed (the link is kept, its target written). Ctrl-C
or SIGTERM removes the unfinished output and exits with 130 or 143. Errors
are one line on stderr, exit code 2.
"""

import argparse
import json
import logging
import math
import os
import sys
import time

# Beyond this box the quasi-LPV wing model means little: at |q| = pi/2 a
# bar stands perpendicular to its neighbour, so the force directions and
# mass matrix the model keeps from q = 0 are off by 100 %; its geometric
# error grows like |q|^2 (README, "The quasi-LPV model").
BOX_WARNING_ANGLE = math.pi / 2


class _AvailableSolvers:
    """``choices`` of ``--solver``: ``"auto"`` and the names of
    :func:`drake_sparse.lmi_solve.available_solvers`, looked up (importing
    Drake) only when ``--solver`` is given or the help is shown."""

    def __init__(self):
        self._names = None

    def _get(self):
        if self._names is None:
            from drake_sparse.lmi_solve import available_solvers

            self._names = ["auto", *available_solvers()]
        return self._names

    def __contains__(self, name):
        return name in self._get()

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2, no usage block)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


class _Progress:
    """Progress lines on stdout; tells the supervisor what runs next.

    Call it with each progress line; :meth:`step` announces a step. The
    supervising process (:func:`drake_sparse.interrupt.supervise`) prints
    ``<prefix> still <doing> (<t> s)`` on stderr while a step is silent
    for longer than the heartbeat period, so a long solve is never silent.
    """

    def __init__(self, prefix):
        self.prefix = prefix
        self.doing = "working"

    def __call__(self, line):
        print(f"{self.prefix} {line}", flush=True)
        self.set_doing(_next_step(line))

    def step(self, doing):
        """Announces a step (``building the model``) and tracks it."""
        print(f"{self.prefix} {doing} ...", flush=True)
        self.set_doing(doing)

    def set_doing(self, doing):
        """What the heartbeat says runs now."""
        from drake_sparse.interrupt import notify

        self.doing = doing
        notify("step", f"{self.prefix} still {doing}")


def _next_step(line):
    """What runs after a progress line of the reweighting loop or study."""
    for key, doing in (
        ("[reweight", "solving the next reweighting SDP"),
        ("[prune]", "solving the final SDP on the kept actuators"),
        ("[final]", "certifying the design"),
        ("[restore]", "certifying the design"),
        ("[polish]", "polishing the set (minimum-gamma0 solves)"),
        ("designing", "solving the first reweighting SDP"),
        ("model built", "solving the first reweighting SDP"),
        ("building the", "building the model"),
        ("[exhaustive]", "running the exhaustive search"),
        ("[greedy]", "running the greedy elimination"),
        ("simulating", "simulating"),
        ("simulated", "simulating"),
        ("reweighted", "designing"),
    ):
        if key in line:
            return doing
    return "working"


def _quiet_drake():
    # Drake logs every failed Clarabel attempt at INFO (through Python's
    # "drake" logger); our own progress lines already say when a solve
    # failed and what was done about it. Import pydrake first: it sets the
    # logger's level when it loads.
    import pydrake.all  # noqa: F401

    logging.getLogger("drake").setLevel(logging.WARNING)


def _warn(command, message):
    print(f"drake-sparse {command}: warning: {message}", file=sys.stderr)


def box_warning(max_angle, arg_name):
    """The warning for a box too large for the model, or None."""
    if max_angle <= BOX_WARNING_ANGLE:
        return None
    return (
        f"{arg_name} {max_angle:g} rad exceeds pi/2: the quasi-LPV model "
        "keeps the mass matrix and force directions at q = 0 (its error "
        "grows like |q|^2; README 'The quasi-LPV model'), so a certificate "
        "on this box says little about the wing there"
    )


def _is_design_file(path):
    """True if ``path`` holds a JSON design file (``format`` matches)."""
    from drake_sparse.design import DESIGN_FORMAT

    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == DESIGN_FORMAT


def _check_design_args(args):
    """Input checks that need no model (before any work)."""
    for name in ("gamma_ub", "sqrt_gamma_ub", "gamma0"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            flag = "--" + name.replace("_", "-")
            raise ValueError(f"{flag} must be a finite number > 0, got {v:g}")
    if args.model == "lti" and args.max_angle is not None:
        raise ValueError(
            "--max-angle has no effect with --model lti (the LTI model has "
            "no parameter box); drop it or use --model lpv"
        )


def _design(args):
    from drake_sparse.output import check_output_file

    _check_design_args(args)
    max_angle = 0.5 if args.max_angle is None else args.max_angle
    if args.model_file is None and args.model == "lpv":
        warning = box_warning(max_angle, "--max-angle")
        if warning:
            _warn("design", warning)
    output = check_output_file(
        args.output, "--output", may_replace=_is_design_file
    )
    _quiet_drake()
    from drake_sparse.reweighting import design_sparse_actuators
    from drake_sparse.wing import (
        OutputWeights,
        WingParams,
        wing_lpv_model,
        wing_lti_model,
    )

    t0 = time.time()
    say = _Progress("[design]")
    if args.model_file is not None:
        say.step(f"reading the model file {args.model_file}")
        model = _model_from_file(args)
        label = f"model file {args.model_file} ({model.name or 'unnamed'})"
    else:
        params = WingParams(num_bars=args.num_bars)
        params.validate()
        say.step(
            f"building the {args.model.upper()} wing model "
            f"({args.num_bars} bars)"
        )
        weights = OutputWeights()
        if args.model == "lti":
            model = wing_lti_model(params, weights=weights)
        else:
            model = wing_lpv_model(
                params, max_angle=max_angle, weights=weights
            )
        label = f"{args.model.upper()} wing model"
    gamma_ub = args.gamma_ub
    if args.sqrt_gamma_ub is not None:
        gamma_ub = args.sqrt_gamma_ub**2
    say(
        f"model built in {time.time() - t0:.1f} s: {args.norm} on the "
        f"{label}, "
        f"nx={model.nx}, nu={model.nu}, {model.vertices().shape[0]} "
        f"vertices, gamma0={args.gamma0:g}, gamma_ub={gamma_ub:g}, "
        f"W {'scheduled' if args.scheduling == 'scheduled' else 'constant'}"
    )
    say.set_doing("solving the first reweighting SDP")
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
        progress=say,
    )
    reweighted, reweighted_design = list(design.actuators), design
    if args.polish:
        from drake_sparse.reweighting import polish_design

        say.step(f"polishing the reweighted set {reweighted}")
        design, report = polish_design(design, progress=say)
        polished = f"{report['actuators']}" + (
            "" if report["changed"] else " (nothing could be dropped)")
        if report["error"]:
            polished += f"; the design on {report['failed_set']} failed"
    else:
        polished = "not run (--no-polish)"
    design.save(output)
    print(design.summary())
    say(f"reweighted set {reweighted}; polished set {polished}")
    say(f"wrote {args.output} ({time.time() - t0:.1f} s)")
    if args.baselines:
        from drake_sparse.reweighting import compare_with_baselines

        say.step("running the exhaustive and greedy baselines")
        # The baselines judge the reweighting's own set.
        report = compare_with_baselines(reweighted_design, progress=say)
        _print_baselines(report)
    return 0


def _print_baselines(report):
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

    check_output_dir(args.output, "--output", overwrite=args.overwrite)
    _quiet_drake()
    from drake_sparse.study import load_study_config, run_study

    config = load_study_config(args.config, overrides=args.set or ())
    if "lpv" in config.models:
        warning = box_warning(config.max_angle, "max_angle")
        if warning:
            _warn("study", warning)
    say = _Progress("[study]")
    from drake_sparse.executor import make_executor

    with make_executor(args.workers, args.scheduler) as executor:
        run_study(
            config,
            output_dir=args.output,
            progress=lambda line: say(line.removeprefix("[study] ")),
            overwrite=args.overwrite,
            executor=executor,
        )
    return 0


def _verify(args):
    from drake_sparse.design import SparseDesign

    if args.recertify:
        _quiet_drake()
    # load() checks every cheap invariant; --recertify re-runs the whole
    # certificate on the file's own data (design_checks.recertify).
    design = SparseDesign.load(args.file, recertify=args.recertify)
    print(design.summary())
    how = ("re-certified from the file's data" if args.recertify
           else "invariants and certificate fingerprints checked")
    print(f"[verify] {args.file}: OK ({how})")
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
    parser = _Parser(
        prog="drake-sparse",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser
    )

    d = sub.add_parser(
        "design",
        help="one certified sparse design (the wing, or --model-file)",
    )
    d.add_argument("--model", choices=["lti", "lpv"], default="lpv")
    d.add_argument(
        "--model-file",
        default=None,
        metavar="FILE",
        help="design for your own plant: an LPV model file (.json or .npz; "
        "see the README's 'LPV model file') instead of the wing; "
        "--model, --max-angle and --num-bars do not apply",
    )
    d.add_argument("--norm", choices=["hinf", "h2"], default="hinf")
    d.add_argument("--gamma0", type=float, default=0.15, help="bound on w -> z")
    ub = d.add_mutually_exclusive_group()
    ub.add_argument(
        "--gamma-ub",
        type=float,
        default=196.0,
        help="bound on every gamma_i, > 0 (default 196 = 14^2)",
    )
    ub.add_argument(
        "--sqrt-gamma-ub",
        type=float,
        default=None,
        help="the same bound given as sqrt(gamma_UB) > 0, as in the paper",
    )
    d.add_argument(
        "--max-angle",
        type=float,
        default=None,
        help="largest joint angle of the LPV box [rad] (default 0.5; "
        "--model lpv only; above pi/2 a warning)",
    )
    d.add_argument(
        "--scheduling",
        choices=["scheduled", "robust"],
        default="scheduled",
        help="W(rho) affine in rho, or one constant W",
    )
    d.add_argument(
        "--formulation",
        choices=["vertices", "multiplier", "auto"],
        default="vertices",
        help="LMIs at the 2**p vertices (exact), with multipliers (size "
        "linear in p, sufficient only), or auto (vertices up to p = 6)",
    )
    d.add_argument("--num-bars", type=int, default=5)
    d.add_argument("--max-iterations", type=int, default=30)
    d.add_argument("--prune-threshold", type=float, default=1e-3)
    d.add_argument(
        "--solver",
        default="auto",
        choices=_AvailableSolvers(),
        help="SDP solver, one of those installed here "
        "(drake_sparse.lmi_solve.available_solvers()), or auto (default: "
        "cvxopt, except clarabel for the vertex form's H2 LMIs; "
        "drake_sparse.formulations.AUTO_SOLVERS)",
    )
    d.add_argument(
        "--polish",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="after the reweighting, drop every actuator the set can do "
        "without (one minimum-gamma0 solve per actuator; default on); the "
        "design file records both sets (solver_stats.polish)",
    )
    d.add_argument(
        "--baselines",
        action="store_true",
        help="also run the exhaustive (nu <= 10) and greedy actuator "
        "searches at the same gamma0, gamma_UB and report the verdict",
    )
    d.add_argument(
        "--output",
        "-o",
        default="design.json",
        help="design file (its folder must exist; a trailing '/' is "
        "refused; an existing file is replaced only if it is a design "
        "file; a symbolic link is written through)",
    )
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

    v = sub.add_parser(
        "verify",
        help="check a design file: its invariants, or the whole certificate",
    )
    v.add_argument("file", help="a design file written by 'design' or 'study'")
    v.add_argument(
        "--recertify",
        action="store_true",
        help="re-run the independent certificate on the file's own data "
        "(norms, eigenvalues, LMIs), not only the stored one's fingerprints",
    )
    v.set_defaults(func=_verify)

    from drake_sparse.sweep import add_sweep_parser

    add_sweep_parser(sub)
    return parser


def _ours(exc):
    """True for a documented error: a drake_sparse exception class, or one
    raised by drake_sparse code itself (not deep inside a library)."""
    if type(exc).__module__.split(".")[0] == "drake_sparse":
        return True
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.abspath(tb.tb_frame.f_code.co_filename).startswith(
        here + os.sep
    )


def _interrupt_message(command):
    return lambda name: (
        f"drake-sparse {command}: interrupted by {name}; the unfinished "
        "output was removed, earlier outputs are untouched"
    )


def _run(args):
    """Runs a parsed command; documented errors become one line (2)."""
    try:
        return args.func(args)
    except (ValueError, OSError, RuntimeError) as e:
        if isinstance(e, RuntimeError) and not _ours(e):
            raise
        message = " ".join(str(e).split())  # one line
        print(
            f"drake-sparse {args.command}: error: {message}", file=sys.stderr
        )
        return 2


def _worker_main(argv):
    """The supervised child process of :func:`main` (see interrupt.py)."""
    from drake_sparse import interrupt

    interrupt.install_worker_handlers()
    args = make_parser().parse_args(argv)
    try:
        return _run(args)
    except interrupt.Interrupted as e:
        return e.exit_code  # the supervisor prints the line


def main(argv=None):
    """Entry point of ``drake-sparse``.

    Parameters
    ----------
    argv : list of str, optional
        None (the real command line, ``sys.argv``): the work runs in a
        supervised child process (:func:`drake_sparse.interrupt.supervise`:
        heartbeat during long solves, SIGINT/SIGTERM remove the unfinished
        output and exit with 130/143). A list: runs in this process, no
        signal handling (for tests and scripts).

    Returns
    -------
    int
        The exit code: 0, 2 for an error (one line on stderr), 130 or 143
        after SIGINT or SIGTERM. Unexpected exceptions (bugs) propagate
        with their traceback.
    """
    args = make_parser().parse_args(argv)
    if argv is not None:
        return _run(args)
    from drake_sparse.interrupt import supervise

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    # The child imports this very checkout, whatever the current folder.
    code = (
        f"import sys; sys.path.insert(0, {root!r}); "
        "from drake_sparse.cli import _worker_main; "
        "sys.exit(_worker_main(sys.argv[1:]))"
    )
    return supervise(
        [sys.executable, "-c", code, *sys.argv[1:]],
        message=_interrupt_message(args.command),
    )


if __name__ == "__main__":
    sys.exit(main())
