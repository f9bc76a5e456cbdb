"""A MathematicalProgram solved by the pip Clarabel (faer), without Drake.

Drake 1.51's ``ClarabelSolver`` factors the KKT system with qdldl only; the
pip ``clarabel`` package (0.11) defaults to the supernodal faer, about twice
as fast per iteration on the LMI programs of :mod:`drake_sparse.lmi.synthesis`
(``benchmarks/bench_synthesis.py``). :func:`solve_with_clarabel` reads the
program's costs and constraints and hands them to ``clarabel.DefaultSolver``
in its conic form

    minimise ``q^T x``  subject to  ``A x + s = b``, ``s`` in ``K``,

with ``K`` a product of zero, nonnegative and ``PSDTriangleConeT`` cones.
Clarabel's PSD cone holds a symmetric ``S`` as its upper triangle, column by
column, off-diagonal entries times ``sqrt(2)`` (so that the inner product
is the trace inner product; Clarabel's documentation, "PSDTriangleConeT",
and CVXPY's interface, ``PSD_TRIANGLE_KIND = UPPER``,
``PSD_SQRT2_SCALING = True``).

Supported: linear costs; ``LinearConstraint`` and its subclasses
``BoundingBoxConstraint`` and ``LinearEqualityConstraint``;
``LinearMatrixInequalityConstraint`` (``F0 + sum_k x_k F_k >= 0``) and
``PositiveSemidefiniteConstraint``. Anything else raises
:class:`NotImplementedError` naming the type.

A Rust panic inside Clarabel reaches Python as pyo3's ``PanicException``
(a ``BaseException``): it is turned into :class:`ClarabelError` here, as are
non-finite entries in the data, which are refused before Clarabel sees them
(Drake's bundled Clarabel aborts the interpreter on such data).
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import clarabel
import numpy as np
import scipy.sparse as sp
from pydrake.solvers import (
    ClarabelSolver,
    LinearConstraint,
    LinearCost,
    MathematicalProgram,
    SolutionResult,
    SolverOptions,
)

from drake_sparse.common.errors import (
    ClarabelError,
    InvalidArgumentError,
    NonFiniteDataError,
)
from drake_sparse.solvers.conic_program import read_program
from drake_sparse.solvers.contract import (
    Outcome,
    SdpSolver,
    SolverResult,
    adapter_settings,
)

__all__ = [
    "ClarabelResult",
    "ClarabelSdpSolver",
    "DEFAULT_SETTINGS",
    "STATUS_OUTCOMES",
    "STATUS_RESULTS",
    "drake_abort_risk",
    "solve_with_clarabel",
]

# Settings given to Clarabel unless the caller overrides them: the
# standard (not compact) chordal decomposition, as drake_sparse gives
# Drake's Clarabel (the compact one ends in NumericalError on the wing's
# bounded-real LMIs), and the faer factorisation.
DEFAULT_SETTINGS = {
    "verbose": False,
    "chordal_decomposition_compact": False,
    "direct_solve_method": "faer",
}

# Clarabel's statuses and the Drake SolutionResult each one stands for (as
# Drake's own ClarabelSolver maps them: an "Almost" status counts as its
# full form; the caller decides whether to trust it).
STATUS_RESULTS = {
    "Solved": SolutionResult.kSolutionFound,
    "AlmostSolved": SolutionResult.kSolutionFound,
    "PrimalInfeasible": SolutionResult.kInfeasibleConstraints,
    "AlmostPrimalInfeasible": SolutionResult.kInfeasibleConstraints,
    "DualInfeasible": SolutionResult.kDualInfeasible,
    "AlmostDualInfeasible": SolutionResult.kDualInfeasible,
    "MaxIterations": SolutionResult.kIterationLimit,
    "MaxTime": SolutionResult.kIterationLimit,
    "NumericalError": SolutionResult.kSolverSpecificError,
    "InsufficientProgress": SolutionResult.kSolverSpecificError,
    "Unsolved": SolutionResult.kSolverSpecificError,
}

# Clarabel's statuses as outcomes (the pip Clarabel's and Drake's bundled
# one's: the same words); a status not listed is a failure.
STATUS_OUTCOMES = {
    "Solved": Outcome.SOLVED,
    "AlmostSolved": Outcome.ALMOST_SOLVED,
    "PrimalInfeasible": Outcome.INFEASIBLE,
    "AlmostPrimalInfeasible": Outcome.ALMOST_INFEASIBLE,
    "DualInfeasible": Outcome.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": Outcome.DUAL_INFEASIBLE,
    "MaxIterations": Outcome.FAILED,
    "MaxTime": Outcome.FAILED,
    "NumericalError": Outcome.FAILED,
    "InsufficientProgress": Outcome.FAILED,
    "Unsolved": Outcome.FAILED,
}

_SQRT2 = math.sqrt(2.0)




@dataclass
class ClarabelResult:
    """The outcome of one :func:`solve_with_clarabel` call.

    Attributes
    ----------
    x : numpy.ndarray, shape (prog.num_vars(),)
        Clarabel's primal point in the order of
        ``prog.decision_variables()`` (whatever the status; it may be
        meaningless when the solve failed).
    status : str
        Clarabel's status name (``"Solved"``, ``"AlmostSolved"``,
        ``"PrimalInfeasible"``, ...; see :data:`STATUS_RESULTS`).
    outcome : drake_sparse.solvers.contract.Outcome
        What that status means (:data:`STATUS_OUTCOMES`).
    solution_result : pydrake.solvers.SolutionResult
        The Drake result that status stands for.
    iterations : int
        Interior-point iterations.
    solve_time : float
        Clarabel's own solve time [s].
    objective : float
        The program's cost at ``x`` (linear costs' constants included).
    settings : dict
        The Clarabel settings used (defaults and overrides).
    """

    x: np.ndarray
    status: str
    outcome: Outcome
    solution_result: SolutionResult
    iterations: int
    solve_time: float
    objective: float
    settings: dict = field(default_factory=dict)

    def is_success(self) -> bool:
        """True when Clarabel reports ``Solved`` or ``AlmostSolved``."""
        return self.solution_result == SolutionResult.kSolutionFound


def assemble(
    prog: MathematicalProgram,
) -> tuple[np.ndarray, float, sp.csc_matrix, np.ndarray, list[Any]]:
    """(q, const, A, b, cones) of Clarabel's conic form of ``prog``: the
    rows of :func:`drake_sparse.solvers.conic_program.read_program`'s data, PSD
    blocks as ``s = svec(F(x)) = b - A x`` (off-diagonals times sqrt 2)."""
    try:
        d = read_program(prog, "solve_with_clarabel",
                         infinity=clarabel.get_infinity())
    except NonFiniteDataError as e:
        raise ClarabelError(f"{e}: Clarabel needs finite data") from None
    # Clarabel's presolve drops rows whose bound is beyond its "infinity"
    # (1e20) and then panics in its chordal decomposition (a dimension
    # mismatch; Drake's bundled Clarabel aborts the process on it): such
    # a bound is no constraint, and read_program leaves it out.
    rows = [d.A_eq, d.G_l]  # a x + s = b: s = 0, s >= 0
    b = [d.b_eq, d.h_l]
    for blk in d.blocks:
        scale = np.where(blk.i == blk.j, 1.0, _SQRT2)
        rows.append(-sp.diags(scale) @ blk.C)
        b.append(scale * blk.f0)
    A = sp.vstack(rows, format="csc") if rows else sp.csc_matrix((0, d.n))
    A.sum_duplicates()
    A.eliminate_zeros()
    cones = []
    if d.A_eq.shape[0]:
        cones.append(clarabel.ZeroConeT(d.A_eq.shape[0]))
    if d.G_l.shape[0]:
        cones.append(clarabel.NonnegativeConeT(d.G_l.shape[0]))
    cones.extend(clarabel.PSDTriangleConeT(blk.m) for blk in d.blocks)
    return d.q, d.const, A, np.concatenate(b), cones


def drake_abort_risk(prog: MathematicalProgram) -> str | None:
    """Why Drake's bundled Clarabel would abort on ``prog``, or None.

    Drake 1.51's ClarabelSolver passes a finite bound beyond Clarabel's
    infinity (1e20) on to Clarabel, whose presolve drops the row and then
    panics in the chordal decomposition; the panic aborts the interpreter.
    Non-finite costs likewise reach Clarabel unchecked.

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram

    Returns
    -------
    str or None
    """
    big = clarabel.get_infinity()
    for binding in prog.GetAllConstraints():
        ev = binding.evaluator()
        if not isinstance(ev, LinearConstraint):
            continue
        for b in (ev.lower_bound(), ev.upper_bound()):
            if np.any(np.isnan(b)):
                return f"a NaN bound in {binding}"
            huge = np.isfinite(b) & (np.abs(b) >= big)
            if np.any(huge):
                return (f"a bound of {float(b[huge][0]):g} (beyond "
                        f"Clarabel's infinity {big:g}) in a linear "
                        "constraint")
    for cost in prog.GetAllCosts():
        cev = cost.evaluator()
        if type(cev).__name__ == "LinearCost":
            lin = cast(LinearCost, cev)  # (its type, just above)
            if not (np.all(np.isfinite(lin.a())) and np.isfinite(lin.b())):
                return "a non-finite linear cost"
    return None


def clarabel_settings(
    overrides: Mapping[str, Any] | None,
) -> tuple[clarabel.DefaultSettings, dict[str, Any]]:
    s = clarabel.DefaultSettings()
    merged: dict[str, Any] = dict(DEFAULT_SETTINGS)
    merged.update(overrides or {})
    for k, val in merged.items():
        if not hasattr(s, k):
            raise InvalidArgumentError(f"unknown Clarabel setting {k!r}")
        cur = getattr(s, k)
        if isinstance(cur, bool):
            val = bool(val)
        elif isinstance(cur, int) and not isinstance(val, bool):
            val = int(val)
        elif isinstance(cur, float):
            val = float(val)
        try:
            setattr(s, k, val)
        except (TypeError, ValueError, OverflowError) as e:
            raise InvalidArgumentError(
                f"Clarabel setting {k!r} cannot be {val!r}: {e}"
            ) from None
    return s, merged


def run_clarabel(
    P: sp.csc_matrix,
    q: np.ndarray,
    A: sp.csc_matrix,
    b: np.ndarray,
    cones: Sequence[Any],
    settings: clarabel.DefaultSettings,
) -> clarabel.DefaultSolution:
    """Clarabel's solve, a panic turned into ClarabelError."""
    try:
        return clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # pyo3's PanicException is a BaseException
        raise ClarabelError(
            f"Clarabel failed ({type(e).__name__}: {e})"
        ) from e


def solve_with_clarabel(
    prog: MathematicalProgram, settings: Mapping[str, Any] | None = None
) -> ClarabelResult:
    """Solves ``prog`` with the pip Clarabel.

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
        A program with linear costs and linear, LMI and PSD constraints.
    settings : dict, optional
        Clarabel settings (``clarabel.DefaultSettings`` attribute names)
        over :data:`DEFAULT_SETTINGS`.

    Returns
    -------
    ClarabelResult

    Raises
    ------
    NotImplementedError
        For a cost or constraint type Clarabel's conic form here does not
        cover (the message names it).
    ClarabelError
        For non-finite data, or when Clarabel panics.
    ValueError
        For an unknown setting.

    Examples
    --------
    >>> from pydrake.solvers import MathematicalProgram
    >>> prog = MathematicalProgram()
    >>> x = prog.NewContinuousVariables(2)
    >>> _ = prog.AddLinearCost([1.0, 1.0], 0.0, x)
    >>> _ = prog.AddBoundingBoxConstraint(1.0, 2.0, x)
    >>> r = solve_with_clarabel(prog)
    >>> r.status, round(r.objective, 6)
    ('Solved', 2.0)
    """
    if not isinstance(prog, MathematicalProgram):
        raise InvalidArgumentError(
            f"prog must be a MathematicalProgram, got {type(prog).__name__}"
        )
    s, merged = clarabel_settings(settings)
    q, const, A, b, cones = assemble(prog)
    n = prog.num_vars()
    sol = run_clarabel(sp.csc_matrix((n, n)), q, A, b, cones, s)
    status = str(sol.status)
    x = np.asarray(sol.x, dtype=float)
    if x.shape != (n,):
        x = np.full(n, np.nan)
    return ClarabelResult(
        x=x,
        status=status,
        outcome=STATUS_OUTCOMES.get(status, Outcome.FAILED),
        solution_result=STATUS_RESULTS.get(
            status, SolutionResult.kSolverSpecificError),
        iterations=int(sol.iterations),
        solve_time=float(sol.solve_time),
        objective=float(q @ x + const),
        settings=merged,
    )


# faer statuses after which the same program is solved once more with qdldl.
_FAER_FALLBACK = ("NumericalError", "InsufficientProgress")


class ClarabelSdpSolver(SdpSolver):
    """The pip Clarabel (faer) through :func:`solve_with_clarabel`.

    Its options live under Drake's Clarabel id (``"Clarabel"``): those of
    :data:`DEFAULT_SETTINGS` and the caller's. A faer solve that ends in
    ``NumericalError`` or ``InsufficientProgress`` is repeated once with
    qdldl in the same call (faer's outcome depends on the variables' order
    on some programs where qdldl, Drake's factorisation, converges); the
    status then says so (``"Solved (qdldl, after faer's
    NumericalError)"``).
    """

    name = "clarabel"
    solver_id = ClarabelSolver.id()
    lmi_margin = 1e-7
    default_options = dict(DEFAULT_SETTINGS)

    def solve(self, prog: MathematicalProgram, variables: np.ndarray,
              options: SolverOptions) -> SolverResult:
        """Solves ``prog`` (see :meth:`SdpSolver.solve`).

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
        variables : numpy.ndarray of pydrake.symbolic.Variable
        options : pydrake.solvers.SolverOptions

        Returns
        -------
        drake_sparse.solvers.contract.SolverResult
            A :class:`ClarabelError` is a FAILED result with its message
            as the status.
        """
        settings = adapter_settings(options, self.solver_id)
        idx = prog.FindDecisionVariableIndices(variables)
        try:
            r = solve_with_clarabel(prog, settings)
        except ClarabelError as e:
            return SolverResult(None, Outcome.FAILED, str(e),
                                SolutionResult.kSolverSpecificError, 0.0,
                                None)
        status, stime = r.status, r.solve_time
        if (r.status in _FAER_FALLBACK
                and r.settings.get("direct_solve_method") == "faer"):
            first = r
            try:
                r = solve_with_clarabel(
                    prog, dict(settings, direct_solve_method="qdldl"))
            except ClarabelError as e:
                return SolverResult(
                    None, Outcome.FAILED,
                    f"{first.status} (faer), then {e} (qdldl)",
                    SolutionResult.kSolverSpecificError, first.solve_time,
                    first.iterations)
            status = f"{r.status} (qdldl, after faer's {first.status})"
            stime = first.solve_time + r.solve_time
        return SolverResult(r.x[idx], r.outcome, status, r.solution_result,
                            stime, r.iterations)
