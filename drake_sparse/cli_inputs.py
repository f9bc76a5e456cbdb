"""Input checks of the ``drake-sparse`` commands, made before any work.

Bad input is reported as a ValueError naming the argument (the command
line prints it as one line, exit code 2) before a model is built or an
output is touched.
"""

import json
import math
import sys
from collections.abc import Iterable

from drake_sparse.spec import validate_duration
from drake_sparse.untrusted import for_terminal

# Beyond this box the quasi-LPV wing model means little: at |q| = pi/2 a
# bar stands perpendicular to its neighbour, so the force directions and
# mass matrix the model keeps from q = 0 are off by 100 %; its geometric
# error grows like |q|^2 (README, "The quasi-LPV model").
BOX_WARNING_ANGLE = math.pi / 2

# The design options that describe the wing (not a --model-file plant).
_WING_FLAGS = {"model": "--model", "max_angle": "--max-angle",
               "num_bars": "--num-bars"}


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
        raise ValueError(
            f"{name} must be a finite number > 0 [rad], got {max_angle:g}"
        )
    if "lpv" not in models:
        if given:
            raise ValueError(
                f"{name} has no effect with --model lti (the LTI model has "
                "no parameter box); drop it or use --model lpv"
            )
        return None
    warning = box_warning(max_angle, name)
    if warning:
        warn(command, warning)
    return warning


def check_sweep_args(args) -> None:
    """The checks of ``sweep`` shared with ``design`` and ``study`` (the
    box angle, the simulated duration), before any work.

    ``args.max_angle`` None (not given) becomes the sweep's default.
    """
    from drake_sparse.sweep_config import SweepConfig

    check_max_angle(args.max_angle, args.model, command="sweep")
    if args.max_angle is None:
        args.max_angle = SweepConfig().max_angle
    validate_duration(args.duration, name="--duration")


def is_design_file(path):
    """True if ``path`` holds a JSON design file (``format`` matches)."""
    from drake_sparse.design import DESIGN_FORMAT

    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == DESIGN_FORMAT


def check_design_args(args):
    """Input checks of ``design`` that need no model (before any work)."""
    for name in ("gamma_ub", "sqrt_gamma_ub", "gamma0"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            flag = "--" + name.replace("_", "-")
            raise ValueError(f"{flag} must be a finite number > 0, got {v:g}")
    if args.model_file is None:
        check_max_angle(args.max_angle, [args.model], command="design")


def model_from_file(args, defaults):
    """The plant of ``--model-file``; the wing's own flags do not apply.

    ``defaults`` are the ``design`` options of an empty command line
    (:func:`drake_sparse.cli_args.design_defaults`): a wing flag that
    differs from its default was given.
    """
    from drake_sparse.model_file import load_lpv_model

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
    except OSError as e:
        # Unreadable in a way the loader does not name (an I/O error, a
        # loop of symbolic links): still one line naming the file.
        raise ValueError(
            f"--model-file: model file {args.model_file}: "
            f"{e.strerror or type(e).__name__}"
        ) from None
    varying = [n for n in ("Bu", "Du") if model.depends_on_parameter(n)]
    if varying and args.scheduling == "scheduled":
        raise ValueError(
            f"{varying[0]} of {args.model_file} depends on rho, so a scheduled "
            "gain would make Bu(rho) W(rho) quadratic in rho: pass "
            "--scheduling robust (one constant gain over the box)"
        )
    return model
