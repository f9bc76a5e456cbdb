"""Calling one SDP solver on a MathematicalProgram: the solver registry.

The solver names accepted by ``solver=`` (:func:`available_solvers`), the
LMI margin of each (``EPS``), their default options and the single solve
step :func:`solve_program` that :func:`drake_sparse.lmi.solve.solve_once`
calls.

Solver ``"cvxopt"`` is CVXOPT's ``conelp`` with the sparse Schur-complement
KKT solver of :mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt`, given the program by
:mod:`drake_sparse.solvers.cvxopt_solver` (the default for the multiplier
formulation: ``solver="auto"``, :data:`drake_sparse.lmi.formulations.AUTO_SOLVERS`).
Solver ``"clarabel"`` is the pip Clarabel, given the program by
:mod:`drake_sparse.solvers.clarabel_solver` and factoring with the supernodal faer;
``"clarabel-drake"`` is Drake's bundled ``ClarabelSolver``, which always
factors with qdldl (Drake 1.51 has no ``direct_solve_method`` option and
ignores ``chordal_decomposition_enable``), about twice as slow on these SDPs
(``benchmarks/bench_synthesis.py``). Both run with
``chordal_decomposition_compact = 0``: the default (compact) chordal
decomposition of the bounded-real LMIs ends in ``NumericalError`` on the
wing (from two vertices on); the standard decomposition converges. faer
ends some programs in ``NumericalError`` or ``InsufficientProgress`` where
qdldl converges (the 10-bar wing's H2 problem with ``u`` in ``z``: the
outcome depends on the order of the variables); such an attempt is
repeated once with qdldl, in the same call, before the retries of
:func:`drake_sparse.lmi.solve.solve_with_retries`.

Drake's bundled Clarabel aborts the interpreter (a Rust panic) on a bound
beyond Clarabel's "infinity" 1e20 (its presolve drops the row, then the
chordal decomposition panics on the mismatched dimensions: ``design --model
lti --norm h2 --gamma0 1e12`` posed ``tr(Z) < 1e24``). The adapter leaves
such bounds out and turns any panic into an exception; before Drake's
Clarabel is called the program's data is checked for them and for
non-finite entries (:class:`SolverFailureError` instead of an abort).
"""

import time

from pydrake.solvers import (
    ClarabelSolver,
    CommonSolverOption,
    CsdpSolver,
    MosekSolver,
    ScsSolver,
    SolutionResult,
    SolverId,
    SolverOptions,
)

from drake_sparse.common.errors import SolverUnavailableError
from drake_sparse.solvers import clarabel_solver as clarabel_direct
from drake_sparse.solvers import cvxopt_solver as cvxopt_direct


class _DirectClarabel:
    """The pip Clarabel through :mod:`drake_sparse.solvers.clarabel_solver` (the
    few SolverInterface methods this module uses)."""

    def available(self):
        return True

    def enabled(self):
        return True

    def solver_id(self):
        return ClarabelSolver.id()


class _DirectCvxopt:
    """CVXOPT's conelp with the sparse KKT solver, through
    :mod:`drake_sparse.solvers.cvxopt_solver` (options under the id "CVXOPT")."""

    _ID = SolverId("CVXOPT")

    def available(self):
        return True

    def enabled(self):
        return True

    def solver_id(self):
        return self._ID


# Solver names accepted by `solver=`, in order of preference.
SOLVERS = {
    "cvxopt": _DirectCvxopt,
    "clarabel": _DirectClarabel,
    "clarabel-drake": ClarabelSolver,
    "mosek": MosekSolver,
    "scs": ScsSolver,
    "csdp": CsdpSolver,
}

# Relative LMI margin (strictness): M <= -delta I with delta = eps *
# max(1, largest |entry| of the problem's LMI data). Solvers meet their
# tolerances relative to the data, so the margin is relative too;
# first-order SCS is less accurate than the interior-point solvers.
EPS = {"cvxopt": 1e-7, "clarabel": 1e-7, "clarabel-drake": 1e-7,
        "mosek": 1e-7, "csdp": 1e-7, "scs": 1e-5}

# Strictness of the numpy check, relative to the LMI's size at the point.
STRICT = 1e-12

# Statuses that mean "the specification is infeasible" (Drake's results).
INFEASIBLE = (
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kInfeasibleOrUnbounded,
)


def available_solvers():
    """The SDP solver names usable here (installed and, for MOSEK, licensed).

    Returns
    -------
    list of str
        A subset of ``["cvxopt", "clarabel", "clarabel-drake", "mosek",
        "scs", "csdp"]`` (``"cvxopt"``: CVXOPT's conelp with the sparse
        KKT solver of :mod:`drake_sparse.solvers.kkt.sparse_lmi_kkt`; ``"clarabel"``: the
        pip Clarabel with faer; ``"clarabel-drake"``: Drake's bundled
        ClarabelSolver).
    """
    return [n for n, cls in SOLVERS.items() if _usable(cls())]


def _usable(solver):
    return bool(solver.available() and solver.enabled())


def make_solver(name):
    if not isinstance(name, str) or name.lower() not in SOLVERS:
        raise SolverUnavailableError(
            f"solver must be one of the SDP solvers "
            f"{list(SOLVERS)}, got {name!r}; available here: "
            f"{available_solvers()}",
            available=available_solvers(),
        )
    name = name.lower()
    solver = SOLVERS[name]()
    if not _usable(solver):
        why = "not built into this Drake" if not solver.available() else (
            "not enabled (MOSEK needs a license: MOSEKLM_LICENSE_FILE)"
        )
        raise SolverUnavailableError(
            f"solver {name!r} is {why}; available here: "
            f"{available_solvers()}",
            available=available_solvers(),
        )
    return name, solver

def _solver_stats(name, result, elapsed):
    d = result.get_solver_details()
    if name == "clarabel-drake":
        return d.status, float(d.solve_time), int(d.iterations)
    if name == "scs":
        # Drake reports SCS's times in milliseconds.
        t = (d.scs_setup_time + d.scs_solve_time) / 1e3
        return f"scs_status {d.scs_status}", float(t), int(d.iter)
    if name == "mosek":
        return (f"rescode {d.rescode}, solution_status {d.solution_status}",
                float(d.optimizer_time), None)
    return f"return_code {d.return_code}", float(elapsed), None


# Defaults given to each solver (the caller's solver_options override them).
DEFAULT_OPTIONS = {
    # Clarabel decomposes the sparse bounded-real LMIs into cliques; its
    # "compact" form of that decomposition stalls with NumericalError on the
    # wing (2 vertices suffice to trigger it), the standard form converges.
    # (Drake 1.51 ignores chordal_decomposition_enable.)
    "clarabel-drake": {"chordal_decomposition_compact": 0},
    # The pip Clarabel: the same, and the faer factorisation
    # (clarabel_direct.DEFAULT_SETTINGS).
    "clarabel": dict(clarabel_direct.DEFAULT_SETTINGS),
    # CVXOPT: cvxopt_direct.DEFAULT_SETTINGS, applied by the adapter.
    "cvxopt": {},
    # SCS's default accuracy (1e-4) is far from the LMI margins.
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000},
    "csdp": {},
    "mosek": {},
}


def merged_options(name, solver_options):
    """The SolverOptions of solver `name`: defaults, then the caller's."""
    opts = SolverOptions()
    sid = SOLVERS[name]().solver_id()
    for k, val in DEFAULT_OPTIONS[name].items():
        opts.SetOption(sid, k, int(val) if isinstance(val, bool) else val)
    if solver_options is None:
        return opts
    if isinstance(solver_options, SolverOptions):
        # Keep the common options and those of this solver (options meant
        # for other solvers are ignored, as Drake does).
        for who, entries in solver_options.options.items():
            for k, val in entries.items():
                if who == "Drake":
                    opts.SetOption(getattr(CommonSolverOption, k), val)
                elif who == sid.name():
                    opts.SetOption(sid, k, val)
        return opts
    if not isinstance(solver_options, dict):
        raise ValueError(
            "solver_options must be a pydrake SolverOptions or a dict of "
            f"{name} option names to values, got "
            f"{type(solver_options).__name__}"
        )
    for k, val in solver_options.items():
        if isinstance(k, CommonSolverOption):
            opts.SetOption(k, val)
        else:
            opts.SetOption(sid, str(k), int(val) if isinstance(val, bool)
                           else val)
    return opts


def solve_program(name, prog, v, options):
    """``(x, status, SolutionResult, solver time, iterations)`` of one
    solve of ``prog`` (``x`` of ``v``; None when nothing came back)."""
    if name == "clarabel":
        return _solve_direct(prog, v, options)
    if name == "cvxopt":
        return _solve_cvxopt(prog, v, options)
    if name == "clarabel-drake":
        # Drake's bundled Clarabel aborts the process on these inputs.
        why = clarabel_direct.drake_abort_risk(prog)
        if why:
            return (None, f"not handed to Drake's Clarabel: {why}",
                    SolutionResult.kInvalidInput, 0.0, None)
    solver = SOLVERS[name]()
    t0 = time.perf_counter()
    result = solver.Solve(prog, None, options)
    elapsed = time.perf_counter() - t0
    status, stime, iters = _solver_stats(name, result, elapsed)
    return (result.GetSolution(v), status, result.get_solution_result(),
            stime, iters)


# faer statuses after which the same program is solved once more with qdldl.
_FAER_FALLBACK = ("NumericalError", "InsufficientProgress")


def _direct_settings(options, sid=None):
    """A direct adapter's settings (Clarabel's unless ``sid`` says) from
    the SolverOptions (see :func:`merged_options`)."""
    entries = options.options
    sid = ClarabelSolver.id() if sid is None else sid
    settings = dict(entries.get(sid.name(), {}))
    if entries.get("Drake", {}).get("kPrintToConsole"):
        settings["verbose"] = True
    return settings


def _solve_direct(prog, v, options):
    settings = _direct_settings(options)
    idx = prog.FindDecisionVariableIndices(v)
    try:
        r = clarabel_direct.solve_with_clarabel(prog, settings)
    except clarabel_direct.ClarabelError as e:
        return (None, str(e), SolutionResult.kSolverSpecificError, 0.0,
                None)
    status, stime = r.status, r.solve_time
    if (r.status in _FAER_FALLBACK
            and r.settings.get("direct_solve_method") == "faer"):
        # faer's outcome depends on the variables' order on some programs
        # where qdldl (Drake's factorisation) converges: once more, qdldl.
        first = r
        try:
            r = clarabel_direct.solve_with_clarabel(
                prog, dict(settings, direct_solve_method="qdldl"))
        except clarabel_direct.ClarabelError as e:
            return (None, f"{first.status} (faer), then {e} (qdldl)",
                    SolutionResult.kSolverSpecificError, first.solve_time,
                    first.iterations)
        status = f"{r.status} (qdldl, after faer's {first.status})"
        stime = first.solve_time + r.solve_time
    return r.x[idx], status, r.solution_result, stime, r.iterations


def _solve_cvxopt(prog, v, options):
    settings = _direct_settings(options, _DirectCvxopt._ID)
    idx = prog.FindDecisionVariableIndices(v)
    try:
        r = cvxopt_direct.solve_with_cvxopt(prog, settings)
    except cvxopt_direct.CvxoptError as e:
        return (None, str(e), SolutionResult.kSolverSpecificError, 0.0,
                None)
    return r.x[idx], r.status, r.solution_result, r.solve_time, r.iterations
