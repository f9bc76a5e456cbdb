"""The arguments of the ``drake-sparse`` sub-commands
(:mod:`drake_sparse.cli.main`).

Each ``add_*_arguments`` function adds one sub-command's options to its
parser; :func:`drake_sparse.cli.main.make_parser` binds them to the commands.
Kept apart from the commands so that the defaults can be read
(:func:`design_defaults`) without the parser of the whole program.
"""

import argparse
import json
import math
import os
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import (
    FAILURE_MODES,
    MAX_DURATION,
    NORMS,
    DesignSpec,
    validate_duration,
)
from drake_sparse.common.untrusted import for_terminal

if TYPE_CHECKING:
    # Imported when used: the command line starts without numpy (--help).
    from drake_sparse.model.lpv import AffineLpvModel

__all__: list[str] = []


# Beyond this box the quasi-LPV wing model means little: at |q| = pi/2 a
# bar stands perpendicular to its neighbour, so the force directions and
# mass matrix the model keeps from q = 0 are off by 100 %; its geometric
# error grows like |q|^2 (docs/formulations.md, "The quasi-LPV model").
BOX_WARNING_ANGLE = math.pi / 2

# The design options that describe the wing (not a --model-file plant).
_WING_FLAGS = {"model": "--model", "max_angle": "--max-angle",
               "num_bars": "--num-bars"}


def box_warning(max_angle: float, arg_name: str) -> str | None:
    """The warning for a box too large for the model, or None."""
    if max_angle <= BOX_WARNING_ANGLE:
        return None
    return (
        f"{arg_name} {max_angle:g} rad exceeds pi/2: the quasi-LPV model "
        "keeps the mass matrix and force directions at q = 0 (its error "
        "grows like |q|^2; docs/formulations.md, 'The quasi-LPV model'), so "
        "a certificate on this box says little about the wing there"
    )


def warn(command: str, message: str) -> None:
    """Prints ``drake-sparse <command>: warning: <message>`` on stderr,
    made safe for the terminal (the message may quote user text)."""
    print(
        for_terminal(f"drake-sparse {command}: warning: {message}"),
        file=sys.stderr,
        flush=True,
    )


def check_max_angle(
    max_angle: float | None,
    models: Iterable[str],
    *,
    command: str,
    name: str = "--max-angle",
    given: bool = True,
) -> str | None:
    """The one check of the LPV box angle, for ``design``, ``study`` and
    ``sweep``, made before any work.

    Finiteness and positivity first (so that ``nan`` gets the error, not
    the pi/2 warning), then: an angle given with no LPV model among
    ``models`` is refused, as it would have no effect; above pi/2 the
    warning of :func:`box_warning` is printed (:func:`warn`).

    Parameters
    ----------
    max_angle : float or None
        The angle [rad]; None: not given (the default applies).
    models : iterable of str
        The design models of the run (``"lti"``, ``"lpv"``).
    command : str
        The sub-command, for the warning.
    name : str
        The argument or field, for the messages.
    given : bool
        False when the angle is a config's value, which may be left at
        its default with LTI-only models (not refused).

    Returns
    -------
    str or None
        The warning printed, or None.

    Raises
    ------
    ValueError
        Naming ``name``.
    """
    if max_angle is None:
        return None
    models = list(models)
    if not (math.isfinite(max_angle) and max_angle > 0):
        raise InvalidArgumentError(
            f"{name} must be a finite number > 0 [rad], got {max_angle:g}"
        )
    if "lpv" not in models:
        if given:
            raise InvalidArgumentError(
                f"{name} has no effect with --model lti (the LTI model has "
                "no parameter box); drop it or use --model lpv"
            )
        return None
    warning = box_warning(max_angle, name)
    if warning:
        warn(command, warning)
    return warning


def check_sweep_args(args: argparse.Namespace) -> None:
    """The checks of ``sweep`` shared with ``design`` and ``study`` (the
    box angle, the simulated duration), before any work.

    ``args.max_angle`` None (not given) becomes the sweep's default.
    """
    from drake_sparse.workflows.sweep_config import SweepConfig

    if args.model_file is not None:
        given = [flag for flag, v, default in (
            ("--model", args.model, ["lti"]),
            ("--num-bars", args.num_bars, 5),
            ("--max-angle", args.max_angle, None)) if v != default]
        if given:
            raise InvalidArgumentError(
                f"{given[0]} describes the wing model and cannot be "
                "combined with --model-file (the file is the model)")
        if not os.path.isfile(args.model_file):
            raise InvalidArgumentError(
                f"--model-file: no model file {args.model_file!r}")
    check_max_angle(args.max_angle, args.model, command="sweep")
    if args.max_angle is None:
        args.max_angle = SweepConfig().max_angle
    validate_duration(args.duration, name="--duration")


def is_design_file(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` holds a JSON design file (``format`` matches)."""
    from drake_sparse.design.design_file import DESIGN_FORMAT

    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == DESIGN_FORMAT


def check_design_args(args: argparse.Namespace) -> None:
    """Input checks of ``design`` that need no model (before any work)."""
    t = args.exact_time_budget
    if not t > 0:
        raise InvalidArgumentError(
            f"--exact-time-budget must be > 0 [s] (inf for none), got {t:g}"
        )
    for name in ("gamma_ub", "sqrt_gamma_ub", "gamma0"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            flag = "--" + name.replace("_", "-")
            raise InvalidArgumentError(
                f"{flag} must be a finite number > 0, got {v:g}"
            )
    # The wing has one candidate actuator per bar (nu = N); a model file's
    # nu is checked once it is read.
    check_failure_args(args, None if args.model_file is not None
                       else args.num_bars)
    check_rate_bound_args(getattr(args, "rate_bound", None))
    if args.model_file is None:
        check_max_angle(args.max_angle, [args.model], command="design")


def check_failure_args(args: argparse.Namespace,
                       nu: int | None = None) -> None:
    """``--failures``, ``--gamma0-failed``, ``--failure-mode`` (and K
    against the ``nu`` candidate actuators when known): one line naming the
    flag."""
    k = args.failures
    if k < 0:
        raise InvalidArgumentError(
            f"--failures must be an integer >= 0, got {k}")
    g = args.gamma0_failed
    if g is not None:
        if not (math.isfinite(g) and g > 0):
            raise InvalidArgumentError(
                f"--gamma0-failed must be a finite number > 0, got {g:g}")
        if g < args.gamma0:
            raise InvalidArgumentError(
                f"--gamma0-failed = {g:g} must be >= --gamma0 = "
                f"{args.gamma0:g} (a failure cannot improve on the healthy "
                "bound)")
        if not k:
            raise InvalidArgumentError(
                "--gamma0-failed needs --failures K >= 1")
    if nu is not None and k and k > nu - 1:
        raise InvalidArgumentError(
            f"--failures = {k} must be at most {nu - 1}: one less than the "
            f"{nu} candidate actuators")
def _rate_value(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not v >= 0:
        raise InvalidArgumentError(
            f"--rate-bound must be a number >= 0 (inf: unbounded), got "
            f"{text!r}")
    return v


def check_rate_bound_args(values: list[str] | None) -> None:
    """Syntax of ``--rate-bound`` (before the model is read)."""
    for text in values or []:
        _rate_value(text.rpartition("=")[2] if "=" in text else text)


def rate_bounds_from_args(values: list[str] | None,
                          model: "AffineLpvModel") -> np.ndarray | None:
    """The rate bounds ``--rate-bound`` gives ``model`` (None: not given).

    One number sets every parameter's bound; ``NAME=NU`` one parameter's
    (by ``model.parameter_names``), the others keep the model's.

    Raises
    ------
    InvalidArgumentError
        In one line, for a bad number or an unknown name.
    """
    if not values:
        return None
    nu = np.array(model.rate_bounds, dtype=float)
    names = list(model.parameter_names)
    for text in values:
        if "=" in text:
            name, _, val = text.rpartition("=")
            if name not in names:
                raise InvalidArgumentError(
                    f"--rate-bound {text!r}: {name!r} is not a parameter "
                    f"of the model (parameters: {names})")
            nu[names.index(name)] = _rate_value(val)
        else:
            nu[:] = _rate_value(text)
    if model.num_params == 0:
        raise InvalidArgumentError(
            "--rate-bound needs a model with parameters (this one is LTI)")
    return nu


def model_from_file(
    args: argparse.Namespace, defaults: argparse.Namespace
) -> "AffineLpvModel":
    """The plant of ``--model-file``; the wing's own flags do not apply.

    ``defaults`` are the ``design`` options of an empty command line
    (:func:`drake_sparse.cli.arguments.design_defaults`): a wing flag that
    differs from its default was given.
    """
    from drake_sparse.model.model_file import load_lpv_model

    changed = [flag for key, flag in _WING_FLAGS.items()
               if getattr(args, key) != getattr(defaults, key)]
    if changed:
        raise InvalidArgumentError(
            f"{changed[0]} describes the wing model and cannot be combined "
            "with --model-file (the file is the model)"
        )
    try:
        model = load_lpv_model(args.model_file)
    except FileNotFoundError as e:
        raise InvalidArgumentError(f"--model-file: {e}") from None
    except OSError as e:
        # Unreadable in a way the loader does not name (an I/O error, a
        # loop of symbolic links): still one line naming the file.
        raise InvalidArgumentError(
            f"--model-file: model file {args.model_file}: "
            f"{e.strerror or type(e).__name__}"
        ) from None
    varying = [n for n in ("Bu", "Du") if model.depends_on_parameter(n)]
    if varying and args.scheduling == "scheduled":
        raise InvalidArgumentError(
            f"{varying[0]} of {args.model_file} depends on rho, so a scheduled "
            "gain would make Bu(rho) W(rho) quadratic in rho: pass "
            "--scheduling robust (one constant gain over the box)"
        )
    return model


class _AvailableSolvers:
    """``choices`` of ``--solver``: ``"auto"`` and the names of
    :func:`drake_sparse.solvers.registry.available_solvers`, looked up
    (importing Drake) only when ``--solver`` is given or the help is
    shown."""

    def __init__(self):
        self._names = None

    def _get(self):
        if self._names is None:
            from drake_sparse.solvers.registry import available_solvers

            self._names = ["auto", *available_solvers()]
        return self._names

    def __contains__(self, name):
        return name in self._get()

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2, no usage block)."""

    def error(self, message: str) -> NoReturn:
        from drake_sparse.common.untrusted import for_terminal

        # The message quotes the offending argument as typed.
        line = " ".join(f"{self.prog}: error: {message}".split())
        self.exit(2, for_terminal(f"{line} (see --help)") + "\n")


def default_scenario() -> str | None:
    """The default ``--config`` of ``study``: ``study.yaml``, installed
    (drake_sparse/models) or in a checkout (models/); None if absent."""
    from drake_sparse.common.resources import model_path

    try:
        return str(model_path("study.yaml"))
    except FileNotFoundError:
        return None


def add_design_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the options of ``drake-sparse design`` to ``parser``."""
    parser.add_argument("--model", choices=["lti", "lpv"], default="lpv")
    parser.add_argument(
        "--model-file",
        default=None,
        metavar="FILE",
        help="design for your own plant: an LPV model file (.json or .npz; "
        "see docs/file-formats.md, 'LPV model file') instead of the wing; "
        "--model, --max-angle and --num-bars do not apply",
    )
    parser.add_argument(
        "--norm", choices=list(NORMS), default=DesignSpec.norm
    )
    parser.add_argument(
        "--gamma0", type=float, default=DesignSpec.gamma0,
        help="bound on w -> z",
    )
    ub = parser.add_mutually_exclusive_group()
    ub.add_argument(
        "--gamma-ub",
        type=float,
        default=None,
        help="bound on every gamma_i, > 0 (default: for the wing the "
        "paper's 196 = 14^2; with --model-file none, DesignSpec.gamma_ub)",
    )
    ub.add_argument(
        "--sqrt-gamma-ub",
        type=float,
        default=None,
        help="the same bound given as sqrt(gamma_UB) > 0, as in the paper",
    )
    parser.add_argument(
        "--max-angle",
        type=float,
        default=None,
        help="largest joint angle of the LPV box [rad], finite and > 0 "
        "(default 0.5; --model lpv only; above pi/2 a warning)",
    )
    parser.add_argument(
        "--scheduling",
        choices=["scheduled", "robust"],
        default="scheduled",
        help="W(rho) affine in rho, or one constant W",
    )
    parser.add_argument(
        "--formulation",
        choices=["vertices", "multiplier", "cuts", "auto"],
        default=DesignSpec.formulation,
        help="LMIs at the 2**p vertices (exact), with multipliers (size "
        "linear in p, sufficient only), by vertex generation (cuts: the "
        "vertex form's answer from the vertices that bind, "
        "docs/formulations.md), or auto (vertices up to p = 6, cuts up to "
        "p = 8, multipliers beyond)",
    )
    parser.add_argument(
        "--rate-bound",
        action="append",
        default=None,
        metavar="NU",
        help="rate bound |d rho_j/dt| <= NU for a parameter-dependent "
        "Lyapunov matrix X(rho) (docs/lpv.md): one number for every "
        "parameter, or NAME=NU for one (repeatable); inf: unbounded; "
        "default: the model's (the wing: unbounded, a constant X); "
        "--formulation vertices only",
    )
    parser.add_argument("--num-bars", type=int, default=5)
    parser.add_argument(
        "--failures", type=int, default=DesignSpec.failures, metavar="K",
        help="tolerate the failure (force zero) of up to K actuators at "
        "once (default 0: none); docs/failures.md",
    )
    parser.add_argument(
        "--gamma0-failed", type=float, default=DesignSpec.gamma0_failed,
        help="bound on w -> z under each failure, >= --gamma0 (default: "
        "--gamma0)",
    )
    parser.add_argument(
        "--failure-mode", choices=list(FAILURE_MODES),
        default=DesignSpec.failure_mode,
        help="passive: one controller meets --gamma0-failed under every "
        "failure; reconfigure: a bank, one controller per failure using "
        "only its healthy actuators (default passive)",
    )
    # The reweighting's defaults are DesignSpec's (the one set).
    parser.add_argument(
        "--max-iterations", type=int, default=DesignSpec.max_iterations
    )
    parser.add_argument(
        "--prune-threshold", type=float, default=DesignSpec.prune_threshold
    )
    parser.add_argument(
        "--solver",
        default=DesignSpec.solver,
        choices=_AvailableSolvers(),
        help="SDP solver, one of those installed here "
        "(drake_sparse.solvers.registry.available_solvers()), or auto "
        "(default: the faster one per formulation and norm, now cvxopt for "
        "all; drake_sparse.solvers.registry.AUTO_SOLVERS)",
    )
    parser.add_argument(
        "--polish",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="after the reweighting, drop every actuator the set can do "
        "without (one minimum-gamma0 solve per actuator; default on); the "
        "design file records both sets (solver_stats.polish)",
    )
    parser.add_argument(
        "--exact",
        action=argparse.BooleanOptionalAction,
        default=DesignSpec.exact,
        help="end on the exact minimum set (the pruned subset search) "
        "where it is affordable: at most --exact-max-candidates "
        "candidates and a predicted time within --exact-time-budget; else "
        "the polished set, with a warning that a smaller set may exist "
        "(default on; --no-exact skips it)",
    )
    parser.add_argument(
        "--exact-time-budget",
        type=float,
        default=DesignSpec.exact_time_budget,
        metavar="SECONDS",
        help="the exact search's time budget (default "
        f"{DesignSpec.exact_time_budget:g} s; inf for none)",
    )
    parser.add_argument(
        "--baselines",
        action="store_true",
        help="also run the exhaustive (nu <= 10) and greedy actuator "
        "searches at the same gamma0, gamma_UB and report the verdict",
    )
    parser.add_argument(
        "--output",
        "-o",
        default="design.json",
        help="design file (its folder must exist; a trailing '/' is "
        "refused; an existing file is replaced only if it is a design "
        "file; a symbolic link is written through)",
    )


def add_study_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the options of ``drake-sparse study`` to ``parser``."""
    parser.add_argument(
        "--config",
        default=default_scenario(),
        help="YAML scenario (default models/study.yaml)",
    )
    parser.add_argument(
        "--model-file",
        default=None,
        metavar="FILE",
        help="study your own plant: an LPV model file (.json or .npz; "
        "docs/file-formats.md) instead of the wing (the scenario's "
        "plant.model_file): designs and summary, no simulation",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override one scenario field: KEY a dotted field name, VALUE "
        "one YAML scalar or [list], e.g. --set duration=20 --set "
        "sqrt_gamma_ub=[14] --set wing.num_bars=3; repeat --set for more "
        f"fields (duration: at most {MAX_DURATION:g} s)",
    )
    parser.add_argument(
        "--output",
        "-o",
        default="study_out",
        help="output folder: new or empty (its parent must exist), or an "
        "earlier study output with --overwrite; never the current folder, "
        "one of its parents or the home folder; a symbolic link is followed",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier study output (recognised by its "
        ".drake_sparse_study.json marker; refused if it holds other files)",
    )
    from drake_sparse.common.executor import add_executor_arguments

    add_executor_arguments(parser)


def add_verify_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the options of ``drake-sparse verify`` to ``parser``."""
    parser.add_argument(
        "file", help="a design file written by 'design' or 'study'"
    )
    parser.add_argument(
        "--recertify",
        action="store_true",
        help="re-run the independent certificate on the file's own data "
        "(norms, eigenvalues, LMIs), not only the stored one's fingerprints",
    )
    parser.add_argument(
        "--failures",
        type=int,
        default=None,
        metavar="K",
        help="also print the closed-loop norm under every failure of up to "
        "K of the active actuators (their force zero), at the "
        "certificate's frozen rho (docs/certification.md)",
    )
    parser.add_argument(
        "--gamma0-failed",
        type=float,
        default=None,
        metavar="G",
        help="with --failures: the bound each failure scenario is compared "
        "with (>= the design's gamma0)",
    )


def design_defaults() -> argparse.Namespace:
    """The ``design`` options as parsed from an empty command line.

    Returns
    -------
    argparse.Namespace
    """
    parser = OneLineParser(prog="drake-sparse design")
    add_design_arguments(parser)
    return parser.parse_args([])


def add_sweep_parser(
    sub: argparse._SubParsersAction,
) -> argparse.ArgumentParser:
    """Adds the ``sweep`` sub-command to the CLI's sub-parsers; returns
    its parser (the command is bound in :mod:`drake_sparse.cli.main`)."""
    from drake_sparse.common.executor import add_executor_arguments
    from drake_sparse.common.spec import NORMS
    from drake_sparse.workflows import sweep
    from drake_sparse.workflows.sweep_config import (
        MAX_SWEEP_POINTS,
        MODELS,
        check_seed,
        parse_values,
        solver_names,
    )

    def names(allowed, flag):
        def parse(text):
            v = [x.strip() for x in text.split(",")]
            bad = [x for x in v if x not in allowed]
            if bad or not v:
                raise InvalidArgumentError(
                    f"{flag} must be a comma list of {list(allowed)}")
            return v
        return parse

    def values(flag):
        return lambda text: parse_values(text, flag)

    def seed(text):
        try:
            value = int(text)
        except ValueError:
            value = text
        return check_seed(value, "--seed")

    def solver(text):
        allowed = solver_names()
        if text not in allowed:
            raise InvalidArgumentError(
                f"--solver must be one of {allowed}, got "
                             f"{text!r}")
        return text

    import argparse

    def wrap(f):
        def g(text):
            try:
                return f(text)
            except ValueError as e:
                raise argparse.ArgumentTypeError(str(e)) from None
        return g

    p = sub.add_parser(
        "sweep", help="the trade-off curve: actuators against gamma0",
        description=sweep.__doc__.split("\n\n")[0])
    p.add_argument("--model", type=wrap(names(MODELS, "--model")),
                   default=["lti"], help="lti,lpv (default lti)")
    p.add_argument("--norm", type=wrap(names(NORMS, "--norm")),
                   default=["hinf", "h2"], help="hinf,h2 (default both)")
    p.add_argument("--gamma0", type=wrap(values("--gamma0")),
                   default=[0.07, 0.1, 0.15, 0.2, 0.3, 0.5],
                   help="a,b,c or start:stop:count (default "
                   "0.07,0.1,0.15,0.2,0.3,0.5); a sweep has at most "
                   f"{MAX_SWEEP_POINTS:,} points in all")
    p.add_argument("--sqrt-gamma-ub", type=wrap(values("--sqrt-gamma-ub")),
                   default=[8.0, 14.0], help="actuator limits (default 8,14)")
    p.add_argument("--num-bars", type=int, default=5)
    p.add_argument(
        "--model-file", default=None, metavar="FILE",
        help="sweep your own plant: an LPV model file (.json or .npz; "
        "docs/file-formats.md) instead of the wing; --model, --max-angle "
        "and --num-bars do not apply, and there is no simulated peak "
        "control")

    # (--max-angle None: not given, see cli_inputs.check_sweep_args.)
    p.add_argument("--max-angle", type=float, default=None,
                   help="largest joint angle of the LPV box [rad] (default "
                   "0.5; --model lpv only; above pi/2 a warning)")
    p.add_argument("--duration", type=float, default=5.0,
                   help="nonlinear simulation per point [s] (peak control; "
                   f"at most {MAX_DURATION:g})")
    p.add_argument("--seed", type=wrap(seed), default=0,
                   help="noise seed of the simulations, 0 to 2**32 - 1")
    p.add_argument("--solver", type=wrap(solver), default="default",
                   help="SDP solver: default (the project's), auto, or one "
                   "installed here (drake_sparse.solvers.registry."
                   "available_solvers())")
    p.add_argument("--no-exact", action="store_true",
                   help="skip the exact minimum search")
    p.add_argument(
        "--failures", type=int, default=0, metavar="K",
        help="every design tolerates the failure (force zero) of up to K "
        "actuators at once (default 0: none); docs/failures.md")
    p.add_argument(
        "--gamma0-failed", type=float, default=None, metavar="G",
        help="with --failures: the bound on w -> z under each failure, one "
        "value >= every --gamma0")
    p.add_argument(
        "--failure-mode", choices=list(FAILURE_MODES), default="passive",
        help="passive (one controller) or reconfigure (a bank); default "
        "passive")
    add_executor_arguments(p)
    p.add_argument("--output", "-o", default="sweep_out",
                   help="output folder: new, empty, or an earlier sweep "
                   "output (resumed); locked while a run uses it")
    return p
