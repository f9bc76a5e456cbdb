"""The arguments of the ``drake-sparse`` sub-commands (:mod:`drake_sparse.cli`).

Each ``add_*_arguments`` function adds one sub-command's options to its
parser; :func:`drake_sparse.cli.make_parser` binds them to the commands.
Kept apart from the commands so that the defaults can be read
(:func:`design_defaults`) without the parser of the whole program.
"""

import argparse

from drake_sparse.spec import MAX_DURATION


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


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2, no usage block)."""

    def error(self, message):
        from drake_sparse.untrusted import for_terminal

        # The message quotes the offending argument as typed.
        line = " ".join(f"{self.prog}: error: {message}".split())
        self.exit(2, for_terminal(f"{line} (see --help)") + "\n")


def default_scenario():
    """The default ``--config`` of ``study``: ``study.yaml``, installed
    (drake_sparse/models) or in a checkout (models/); None if absent."""
    from drake_sparse.resources import model_path

    try:
        return str(model_path("study.yaml"))
    except FileNotFoundError:
        return None


def add_design_arguments(parser):
    """Adds the options of ``drake-sparse design`` to ``parser``."""
    parser.add_argument("--model", choices=["lti", "lpv"], default="lpv")
    parser.add_argument(
        "--model-file",
        default=None,
        metavar="FILE",
        help="design for your own plant: an LPV model file (.json or .npz; "
        "see the README's 'LPV model file') instead of the wing; "
        "--model, --max-angle and --num-bars do not apply",
    )
    parser.add_argument("--norm", choices=["hinf", "h2"], default="hinf")
    parser.add_argument(
        "--gamma0", type=float, default=0.15, help="bound on w -> z"
    )
    ub = parser.add_mutually_exclusive_group()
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
        choices=["vertices", "multiplier", "auto"],
        default="vertices",
        help="LMIs at the 2**p vertices (exact), with multipliers (size "
        "linear in p, sufficient only), or auto (vertices up to p = 6)",
    )
    parser.add_argument("--num-bars", type=int, default=5)
    parser.add_argument("--max-iterations", type=int, default=30)
    parser.add_argument("--prune-threshold", type=float, default=1e-3)
    parser.add_argument(
        "--solver",
        default="auto",
        choices=_AvailableSolvers(),
        help="SDP solver, one of those installed here "
        "(drake_sparse.lmi_solve.available_solvers()), or auto (default: "
        "the faster one per formulation and norm, now cvxopt for all; "
        "drake_sparse.formulations.AUTO_SOLVERS)",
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


def add_study_arguments(parser):
    """Adds the options of ``drake-sparse study`` to ``parser``."""
    parser.add_argument(
        "--config",
        default=default_scenario(),
        help="YAML scenario (default models/study.yaml)",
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
    from drake_sparse.executor import add_executor_arguments

    add_executor_arguments(parser)


def add_verify_arguments(parser):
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


def design_defaults():
    """The ``design`` options as parsed from an empty command line.

    Returns
    -------
    argparse.Namespace
    """
    parser = OneLineParser(prog="drake-sparse design")
    add_design_arguments(parser)
    return parser.parse_args([])
