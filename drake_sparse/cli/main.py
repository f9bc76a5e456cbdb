"""drake-sparse: sparse actuator co-design for a plant in LPV form.

Every command runs on the paper's flexible wing by default, or on your own
plant with ``--model-file`` (an LPV model file, docs/file-formats.md).
Sub-commands:

- ``design``: one certified sparse design (reweighted l1 on Theorem 1 or 2,
  then the polish, which drops every actuator the set can do without, then
  the exact minimum set where it is affordable; ``--no-polish`` and
  ``--no-exact`` skip them), written as a JSON design file;
- ``study``: the paper's whole study (designs, nonlinear simulations,
  figures, summary tables, Meshcat replays) into one folder; for a model
  file, the designs and the summary;
- ``sweep``: the trade-off curve, actuators against gamma0
  (:mod:`drake_sparse.workflows.sweep`).

Output paths are checked before any work. ``design -o FILE`` replaces an
existing file only if it is a design file; ``study -o DIR`` writes a new or
empty folder, or replaces an earlier study output with ``--overwrite``.
Symbolic links are followed (the link is kept, its target written). Ctrl-C
or SIGTERM removes the unfinished output (the sweep keeps its folder with
the finished points, to resume) and exits with 130 or 143. Errors are one
line on stderr, exit code 2.
"""

# (The docstring is the --help text.) The commands and the entry point are
# here; the options of each command are in drake_sparse.cli.arguments, the
# checks made before any work in drake_sparse.cli.arguments.

import argparse
import logging
import os
import re
import sys
import time
from collections.abc import Sequence

from drake_sparse.cli.arguments import (
    OneLineParser,
    add_design_arguments,
    add_study_arguments,
    add_sweep_parser,
    add_verify_arguments,
    check_design_args,
    check_failure_args,
    check_max_angle,
    check_sweep_args,
    design_defaults,
    is_design_file,
    model_from_file,
    rate_bounds_from_args,
    warn,
)
from drake_sparse.common.errors import DrakeSparseError
from drake_sparse.common.untrusted import for_terminal

__all__ = [
    "main",
    "make_parser",
]


class _Progress:
    """Progress lines on stdout; tells the supervisor what runs next.

    Call it with each progress line; :meth:`step` announces a step. The
    supervising process (:func:`drake_sparse.common.interrupt.supervise`)
    prints
    ``<prefix> still <doing> (<t> s)`` on stderr while a step is silent
    for longer than the heartbeat period, so a long solve is never silent.
    """

    def __init__(self, prefix):
        self.prefix = prefix
        self.doing = "working"

    def __call__(self, line):
        # Lines quote user text (a model's name, a file name): made safe
        # for the terminal here, where they are printed.
        print(for_terminal(f"{self.prefix} {line}"), flush=True)
        self.set_doing(next_step(line))

    def step(self, doing):
        """Announces a step (``building the model``) and tracks it."""
        print(for_terminal(f"{self.prefix} {doing} ..."), flush=True)
        self.set_doing(doing)

    def set_doing(self, doing):
        """What the heartbeat says runs now."""
        from drake_sparse.common.interrupt import notify

        # The supervisor prints it as it is on stderr.
        doing = for_terminal(doing)
        self.doing = doing
        notify("step", f"{self.prefix} still {doing}")


def next_step(line: str) -> str:
    """What runs after a progress line of the reweighting loop or study."""
    stage = re.search(r"; now ((?:designing|simulating) .*)$", line)
    if stage:
        # The line says it (the study:
        # drake_sparse.workflows.study_tasks.study_stage).
        return stage.group(1)
    for key, doing in (
        ("[reweight", "solving the next reweighting SDP"),
        ("[prune]", "solving the final SDP on the kept actuators"),
        ("[final]", "certifying the design"),
        ("[restore]", "certifying the design"),
        ("[polish]", "polishing the set (minimum-gamma0 solves)"),
        ("[exact]", "running the exact minimum search"),
        ("designing", "solving the first reweighting SDP"),
        ("model built", "solving the first reweighting SDP"),
        ("building the", "building the model"),
        ("[exhaustive]", "running the exhaustive search"),
        ("[greedy]", "running the greedy elimination"),
        ("simulating", "simulating"),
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



def _design(args):
    from drake_sparse.workflows.output import check_output_file

    # (Warns about a box beyond pi/2, after its errors.)
    check_design_args(args)
    from drake_sparse.wing.scenario import WING_MAX_ANGLE

    max_angle = WING_MAX_ANGLE if args.max_angle is None else args.max_angle
    output = check_output_file(
        args.output, "--output", may_replace=is_design_file
    )
    _quiet_drake()
    from drake_sparse.common.spec import DesignSpec
    from drake_sparse.sparsity.minimum import smallest_design
    from drake_sparse.sparsity.reweighting import design_sparse_actuators
    from drake_sparse.wing.lpv import (
        OutputWeights,
        wing_lpv_model,
        wing_lti_model,
    )
    from drake_sparse.wing.plant import WingParams
    from drake_sparse.wing.scenario import WING_SQRT_GAMMA_UB

    t0 = time.time()
    say = _Progress("[design]")
    if args.model_file is not None:
        say.step(f"reading the model file {args.model_file}")
        model = model_from_file(args, design_defaults())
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
    check_failure_args(args, model.nu)
    g_failed = (args.gamma0 if args.gamma0_failed is None
                else args.gamma0_failed)
    nu_rate = rate_bounds_from_args(args.rate_bound, model)
    if nu_rate is not None:
        from drake_sparse.lmi.formulations import resolve_formulation
        from drake_sparse.lmi.pdlf import check_pdlf_formulation

        model = model.with_scheduling(rate_bounds=nu_rate)
        check_pdlf_formulation(
            model, resolve_formulation(model, args.formulation))
        label += f", rate bounds {nu_rate.tolist()}"
    gamma_ub = args.gamma_ub
    if args.sqrt_gamma_ub is not None:
        gamma_ub = args.sqrt_gamma_ub**2
    elif gamma_ub is None:
        # The wing's default is the paper's; a plant of your own has none.
        gamma_ub = (DesignSpec.gamma_ub if args.model_file is not None
                    else WING_SQRT_GAMMA_UB**2)
    say(
        f"model built in {time.time() - t0:.1f} s: {args.norm} on the "
        f"{label}, "
        # 2**p as a number: listing the vertices to count them hangs at
        # p = 40 (issue 15, defect 9).
        f"nx={model.nx}, nu={model.nu}, {2**model.num_params} "
        f"vertices, gamma0={args.gamma0:g}, gamma_ub={gamma_ub:g}, "
        f"W {'scheduled' if args.scheduling == 'scheduled' else 'constant'}"
        + ("" if not args.failures else
           f", tolerating {args.failures} failure(s) ({args.failure_mode}, "
           f"gamma0_failed={g_failed:g})")
    )
    say.set_doing("solving the first reweighting SDP")
    spec = DesignSpec(
        norm=args.norm,
        gamma0=args.gamma0,
        gamma_ub=gamma_ub,
        scheduled=args.scheduling == "scheduled",
        max_iterations=args.max_iterations,
        prune_threshold=args.prune_threshold,
        solver=args.solver,
        formulation=args.formulation,
        failures=args.failures,
        gamma0_failed=args.gamma0_failed,
        failure_mode=args.failure_mode,
        polish=args.polish,
        exact=args.exact,
        exact_time_budget=args.exact_time_budget,
        rate_bounds=None if nu_rate is None else dict(zip(
            model.parameter_names, nu_rate.tolist(), strict=True)),
    )
    spec.validate()
    # The reweighting, then the polish and the exact minimum: what
    # design_sparse_actuators does, in two calls so that the baselines
    # judge the reweighting's own set.
    design = design_sparse_actuators(
        model, spec.replace(polish=False, exact=False), progress=say)
    reweighted_design = design
    if spec.polish or spec.exact:
        say.step(f"polishing and searching below the reweighted set "
                 f"{list(design.actuators)}")
        # The warning is printed below, once (not also by the logger).
        logging.getLogger("drake_sparse.sparsity.minimum").addHandler(
            logging.NullHandler())
        design = smallest_design(design, spec, progress=say)
    design.save(output)
    print(for_terminal(design.summary()))
    selection = design.solver_stats.get("selection")
    if selection is not None:
        # (Its path is the summary's "set found by" line.)
        if selection["warning"]:
            warn("design", selection["warning"])
    else:
        say(f"actuator set: reweighted {list(design.actuators)} (no "
            "polish, no exact search)")
    say(f"wrote {args.output} ({time.time() - t0:.1f} s)")
    if args.baselines:
        from drake_sparse.sparsity.baselines import compare_with_baselines

        say.step("running the exhaustive and greedy baselines")
        # The baselines judge the reweighting's own set.
        report = compare_with_baselines(reweighted_design, progress=say)
        _print_baselines(report)
    return 0


def _print_baselines(report):
    print(for_terminal(f"[baselines] reweighted: {report['reweighted']}"))
    for name in ("exhaustive", "greedy"):
        if name in report:
            r = report[name]
            print(for_terminal(
                f"[baselines] {name}: {r['actuators']} "
                f"(cardinality {r['cardinality']}, {r['num_solves']} "
                f"solves, {r['wall_time']:.1f} s): reweighted is "
                f"{r['verdict']}"
            ))


def _study(args):
    from drake_sparse.workflows.output import check_output_dir

    check_output_dir(args.output, "--output", overwrite=args.overwrite)
    _quiet_drake()
    from drake_sparse.workflows.study import run_study
    from drake_sparse.workflows.study_config import load_study_config

    # Loaded and validated whole (every field) before any work.
    config = load_study_config(args.config, overrides=args.set or ())
    if args.model_file is not None:
        config.plant.model_file = args.model_file
        config.plant.validate()
    else:
        check_max_angle(config.max_angle, config.models, command="study",
                        name="max_angle", given=False)
    say = _Progress("[study]")
    from drake_sparse.common.executor import make_executor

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
    from drake_sparse.certify.failures import (
        analyze_failures,
        validate_failure_count,
        validate_gamma0_failed,
    )
    from drake_sparse.common.errors import InvalidArgumentError
    from drake_sparse.common.untrusted import for_terminal
    from drake_sparse.design.sparse_design import SparseDesign

    k, g1 = args.failures, args.gamma0_failed
    if g1 is not None and k is None:
        raise InvalidArgumentError("--gamma0-failed needs --failures K")
    if k is not None:
        # The bounds that need no file, before any work.
        validate_failure_count(k, max(k, 1), name="--failures")
        if g1 is not None:
            validate_gamma0_failed(g1, 0.0, name="--gamma0-failed")
    if args.recertify:
        _quiet_drake()
    # load() checks every cheap invariant; --recertify re-runs the whole
    # certificate on the file's own data (design_checks.recertify).
    design = SparseDesign.load(args.file, recertify=args.recertify)
    if k is not None:
        validate_failure_count(k, len(design.actuators), name="--failures")
        if g1 is not None:
            validate_gamma0_failed(g1, design.gamma0, name="--gamma0-failed")
    print(for_terminal(design.summary()))
    how = ("re-certified from the file's data" if args.recertify
           else "invariants and certificate fingerprints checked")
    print(for_terminal(f"[verify] {args.file}: OK ({how})"))
    if args.recertify and design.failures is not None:
        # Every failure scenario, by the same means as the healthy loop.
        from drake_sparse.design.checks import recertify_failures

        failure_cert = recertify_failures(design)
        assert failure_cert is not None
        print(for_terminal(failure_cert.summary()))
    if k is not None:
        if g1 is None and design.failures is not None:
            g1 = design.failures.gamma0_failed
        analysis = analyze_failures(design, k=k, gamma0_failed=g1)
        print(for_terminal(analysis.table()))
    return 0


def _sweep(args):
    from drake_sparse.common.executor import make_executor
    from drake_sparse.workflows.plant import configured_plant
    from drake_sparse.workflows.sweep import check_sweep_folder, run_sweep
    from drake_sparse.workflows.sweep_config import PlantConfig, SweepConfig

    # The box angle and duration checks of design and study (issue 15).
    check_sweep_args(args)

    config = SweepConfig(
        models=args.model, norms=args.norm, gamma0=args.gamma0,
        sqrt_gamma_ub=args.sqrt_gamma_ub, num_bars=args.num_bars,
        max_angle=args.max_angle, exact=not args.no_exact,
        solver=args.solver, duration=args.duration, seed=args.seed,
        plant=PlantConfig(model_file=args.model_file or ""),
        failures=args.failures, gamma0_failed=args.gamma0_failed,
        failure_mode=args.failure_mode)
    # The failure flags under their own names, then every setting, before
    # anything is created.
    flags = {"failures": "--failures", "gamma0_failed": "--gamma0-failed",
             "failure_mode": "--failure-mode"}
    config.validate_failures(None if args.model_file else args.num_bars,
                             names=flags)
    config.validate()
    # The model file, read and checked before any work.
    plant = configured_plant(config.plant)
    if plant is not None:
        config.validate_failures(plant.nu, names=flags)
    check_sweep_folder(args.output)  # before any work
    with make_executor(workers=args.workers,
                       scheduler=args.scheduler) as ex:
        run_sweep(config, output_dir=args.output, executor=ex,
                  progress=lambda line: print(line, flush=True),
                  plant=plant)
    return 0


def make_parser() -> OneLineParser:
    """The argument parser of the ``drake-sparse`` command."""
    parser = OneLineParser(
        prog="drake-sparse",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=OneLineParser
    )

    d = sub.add_parser(
        "design",
        help="one certified sparse design (the wing, or --model-file)",
    )
    add_design_arguments(d)
    d.set_defaults(func=_design)

    s = sub.add_parser(
        "study", help="the paper's study (the wing, or --model-file), into "
        "one folder")
    add_study_arguments(s)
    s.set_defaults(func=_study)

    v = sub.add_parser(
        "verify",
        help="check a design file: its invariants, or the whole certificate",
    )
    add_verify_arguments(v)
    v.set_defaults(func=_verify)

    add_sweep_parser(sub).set_defaults(func=_sweep)
    return parser


def _interrupt_message(command, output=None):
    """The line printed after SIGINT/SIGTERM: what was kept and why.

    ``design`` and ``study`` remove their unfinished output; ``sweep``
    keeps its folder ``output`` with the finished points, so that the same
    command resumes it (:mod:`drake_sparse.workflows.sweep`).
    """
    if command == "sweep":
        return lambda name: for_terminal(
            f"drake-sparse sweep: interrupted by {name}; the sweep folder "
            f"{output} is kept with its finished points; rerun the same "
            "command to resume"
        )
    return lambda name: (
        f"drake-sparse {command}: interrupted by {name}; the unfinished "
        "output was removed, earlier outputs are untouched"
    )


def run_command(args: argparse.Namespace) -> int:
    """Runs a parsed command; the user's errors become one line (2).

    The user's errors, by class: every :class:`DrakeSparseError` (bad
    input, infeasible specifications, solver failures, failed
    certificates), ``OSError`` (the file system said no) and
    ``ValueError`` (a bad value, as argparse, YAML and numpy report it).
    Anything else is a bug and keeps its traceback.
    """
    try:
        return args.func(args)
    except (DrakeSparseError, OSError, ValueError) as e:
        message = " ".join(str(e).split())  # one line
        print(
            for_terminal(f"drake-sparse {args.command}: error: {message}"),
            file=sys.stderr,
        )
        return 2


def _worker_main(argv):
    """The supervised child process of :func:`main` (see interrupt.py)."""
    from drake_sparse.common import interrupt

    interrupt.install_worker_handlers()
    args = make_parser().parse_args(argv)
    try:
        return run_command(args)
    except interrupt.Interrupted as e:
        return e.exit_code  # the supervisor prints the line


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``drake-sparse``.

    Parameters
    ----------
    argv : list of str, optional
        None (the real command line, ``sys.argv``): the work runs in a
        supervised child process
        (:func:`drake_sparse.common.interrupt.supervise`:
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
        return run_command(args)
    from drake_sparse.common.interrupt import supervise

    # The child imports this very checkout, whatever the current folder
    # (this file is <root>/drake_sparse/cli/main.py).
    root = os.path.dirname(
        os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    )
    code = (
        f"import sys; sys.path.insert(0, {root!r}); "
        "from drake_sparse.cli.main import _worker_main; "
        "sys.exit(_worker_main(sys.argv[1:]))"
    )
    return supervise(
        [sys.executable, "-c", code, *sys.argv[1:]],
        message=_interrupt_message(
            args.command, getattr(args, "output", None)),
    )


if __name__ == "__main__":
    sys.exit(main())
