"""Drake's bundled SDP solvers as backends: Clarabel, MOSEK, SCS, CSDP.

Each is called through Drake's ``SolverInterface.Solve``; what Drake
reports is read per solver (:meth:`DrakeSdpSolver.stats`: the status
words recorded in design files, the solver's time and iterations) and
mapped to :class:`drake_sparse.solvers.contract.Outcome` in
:meth:`DrakeSdpSolver.outcome`: from Drake's SolutionResult (Drake has
mapped its solvers' statuses), the reduced-accuracy forms read off
Clarabel's status words (those of the pip Clarabel,
:data:`drake_sparse.solvers.clarabel_solver.STATUS_OUTCOMES`) and SCS's
"solved inaccurate".

``"clarabel-drake"`` is Drake's bundled ``ClarabelSolver``, which always
factors with qdldl (Drake 1.51 has no ``direct_solve_method`` option and
ignores ``chordal_decomposition_enable``). It aborts the interpreter (a
Rust panic) on a bound beyond Clarabel's "infinity" 1e20 (its presolve
drops the row, then the chordal decomposition panics on the mismatched
dimensions: ``design --model lti --norm h2 --gamma0 1e12`` posed ``tr(Z) <
1e24``) and on non-finite costs: before it is called the program is
checked for them (:func:`drake_sparse.solvers.clarabel_solver.
drake_abort_risk`), and such a program is not handed over (a FAILED
result with ``SolutionResult.kInvalidInput``).
"""

import time
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    ClarabelSolverDetails,
    CsdpSolver,
    MathematicalProgram,
    MathematicalProgramResult,
    MosekSolver,
    MosekSolverDetails,
    ScsSolver,
    ScsSolverDetails,
    SolutionResult,
    SolverOptions,
)

from drake_sparse.solvers.clarabel_solver import (
    STATUS_OUTCOMES,
    drake_abort_risk,
)
from drake_sparse.solvers.contract import Outcome, SdpSolver, SolverResult

__all__ = [
    "DRAKE_OUTCOMES",
    "DrakeClarabelSolver",
    "DrakeCsdpSolver",
    "DrakeMosekSolver",
    "DrakeSdpSolver",
    "DrakeScsSolver",
]

# Drake's results as outcomes (its solvers' own statuses already mapped by
# Drake); any other result is a failure.
DRAKE_OUTCOMES = {
    SolutionResult.kSolutionFound: Outcome.SOLVED,
    SolutionResult.kInfeasibleConstraints: Outcome.INFEASIBLE,
    SolutionResult.kInfeasibleOrUnbounded: Outcome.INFEASIBLE,
    SolutionResult.kDualInfeasible: Outcome.DUAL_INFEASIBLE,
    SolutionResult.kUnbounded: Outcome.DUAL_INFEASIBLE,
}


class DrakeSdpSolver(SdpSolver):
    """A solver Drake bundles, called through its ``SolverInterface``.

    Subclasses set :attr:`drake_class` and :meth:`stats`.

    Attributes
    ----------
    drake_class : type
        Drake's solver class (``ClarabelSolver``, ...).
    """

    drake_class: type
    lmi_margin = 1e-7
    default_options: Mapping[str, Any] = {}

    def available(self) -> bool:
        """Whether this Drake has the solver and it is enabled (MOSEK:
        licensed).

        Returns
        -------
        bool
        """
        s = self.drake_class()
        return bool(s.available() and s.enabled())

    def unavailable_reason(self) -> str:
        """Why the solver cannot be used ("" when it can).

        Returns
        -------
        str
        """
        s = self.drake_class()
        if not s.available():
            return "not built into this Drake"
        if not s.enabled():
            return "not enabled (MOSEK needs a license: MOSEKLM_LICENSE_FILE)"
        return ""

    def stats(self, result: MathematicalProgramResult,
              elapsed: float) -> tuple[str, float, int | None]:
        """``(status, solver time [s], iterations)`` of a solve.

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
            Drake's result.
        elapsed : float
            The wall time of the call [s] (for solvers that report none).

        Returns
        -------
        tuple
        """
        # The solver's own details type (CSDP's has return_code).
        d: Any = result.get_solver_details()
        return f"return_code {d.return_code}", float(elapsed), None

    def outcome(self, result: MathematicalProgramResult,
                status: str) -> Outcome:
        """The outcome of a solve (:data:`DRAKE_OUTCOMES`).

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
            Drake's result.
        status : str
            The status words of :meth:`stats`.

        Returns
        -------
        Outcome
        """
        return DRAKE_OUTCOMES.get(result.get_solution_result(),
                                  Outcome.FAILED)

    def refusal(self, prog: MathematicalProgram) -> str | None:
        """Why ``prog`` must not be handed to the solver, or None.

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram

        Returns
        -------
        str or None
        """
        return None

    def solve(self, prog: MathematicalProgram, variables: np.ndarray,
              options: SolverOptions) -> SolverResult:
        """Solves ``prog`` with Drake's solver (see
        :meth:`SdpSolver.solve`).

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
        variables : numpy.ndarray of pydrake.symbolic.Variable
        options : pydrake.solvers.SolverOptions

        Returns
        -------
        drake_sparse.solvers.contract.SolverResult
        """
        why = self.refusal(prog)
        if why:
            who = self.drake_class.__name__.removesuffix("Solver")
            return SolverResult(None, Outcome.FAILED,
                                f"not handed to Drake's {who}: {why}",
                                SolutionResult.kInvalidInput, 0.0, None)
        t0 = time.perf_counter()
        result = self.drake_class().Solve(prog, None, options)
        elapsed = time.perf_counter() - t0
        status, stime, iters = self.stats(result, elapsed)
        return SolverResult(result.GetSolution(variables),
                            self.outcome(result, status), status,
                            result.get_solution_result(), stime, iters)


# An outcome and its reduced-accuracy form.
_ALMOST = {Outcome.SOLVED: Outcome.ALMOST_SOLVED,
           Outcome.INFEASIBLE: Outcome.ALMOST_INFEASIBLE}


class DrakeClarabelSolver(DrakeSdpSolver):
    """Drake's bundled Clarabel (qdldl), with the abort-risk guard.

    Run with ``chordal_decomposition_compact = 0``: the default (compact)
    chordal decomposition of the bounded-real LMIs ends in
    ``NumericalError`` on the wing (from two vertices on); the standard
    decomposition converges.
    """

    name = "clarabel-drake"
    drake_class = ClarabelSolver
    solver_id = ClarabelSolver.id()
    # (Drake 1.51 ignores chordal_decomposition_enable.)
    default_options = {"chordal_decomposition_compact": 0}

    def stats(self, result: MathematicalProgramResult,
              elapsed: float) -> tuple[str, float, int | None]:
        """Clarabel's status, solve time and iterations (see
        :meth:`DrakeSdpSolver.stats`).

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
        elapsed : float

        Returns
        -------
        tuple
        """
        d = cast(ClarabelSolverDetails, result.get_solver_details())
        return d.status, float(d.solve_time), int(d.iterations)

    def outcome(self, result: MathematicalProgramResult,
                status: str) -> Outcome:
        """Drake's result, its accuracy read off Clarabel's status
        (:data:`drake_sparse.solvers.clarabel_solver.STATUS_OUTCOMES`):
        an ``AlmostSolved`` solution or an ``AlmostPrimalInfeasible``
        verdict holds to reduced accuracy only.

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
        status : str

        Returns
        -------
        Outcome
        """
        out = super().outcome(result, status)
        almost = _ALMOST.get(out)
        if almost is not None and STATUS_OUTCOMES.get(status) is almost:
            return almost
        return out

    def refusal(self, prog: MathematicalProgram) -> str | None:
        """Why Drake's Clarabel would abort on ``prog``, or None
        (:func:`drake_sparse.solvers.clarabel_solver.drake_abort_risk`).

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram

        Returns
        -------
        str or None
        """
        return drake_abort_risk(prog)


class DrakeMosekSolver(DrakeSdpSolver):
    """MOSEK through Drake (needs a license)."""

    name = "mosek"
    drake_class = MosekSolver
    solver_id = MosekSolver.id()

    def stats(self, result: MathematicalProgramResult,
              elapsed: float) -> tuple[str, float, int | None]:
        """MOSEK's response code and solution status, and its optimizer
        time (see :meth:`DrakeSdpSolver.stats`).

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
        elapsed : float

        Returns
        -------
        tuple
        """
        d = cast(MosekSolverDetails, result.get_solver_details())
        return (f"rescode {d.rescode}, solution_status {d.solution_status}",
                float(d.optimizer_time), None)


# SCS's "solved inaccurate" (Drake: kSolutionFound).
_SCS_SOLVED_INACCURATE = 2


class DrakeScsSolver(DrakeSdpSolver):
    """SCS through Drake: first order, so a larger LMI margin and tighter
    tolerances than its default accuracy (1e-4, far from the margins)."""

    name = "scs"
    drake_class = ScsSolver
    solver_id = ScsSolver.id()
    # First-order SCS is less accurate than the interior-point solvers.
    lmi_margin = 1e-5
    default_options = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000}

    def stats(self, result: MathematicalProgramResult,
              elapsed: float) -> tuple[str, float, int | None]:
        """SCS's status, its setup and solve time and iterations (see
        :meth:`DrakeSdpSolver.stats`).

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
        elapsed : float

        Returns
        -------
        tuple
        """
        d = cast(ScsSolverDetails, result.get_solver_details())
        # Drake reports SCS's times in milliseconds.
        t = (d.scs_setup_time + d.scs_solve_time) / 1e3
        return f"scs_status {d.scs_status}", float(t), int(d.iter)

    def outcome(self, result: MathematicalProgramResult,
                status: str) -> Outcome:
        """As Drake's result says, "solved inaccurate" as ALMOST_SOLVED
        (SCS's inaccurate infeasibility verdicts count as full ones, as
        Drake reports them).

        Parameters
        ----------
        result : pydrake.solvers.MathematicalProgramResult
        status : str

        Returns
        -------
        Outcome
        """
        out = super().outcome(result, status)
        d = cast(ScsSolverDetails, result.get_solver_details())
        if out is Outcome.SOLVED and d.scs_status == _SCS_SOLVED_INACCURATE:
            return Outcome.ALMOST_SOLVED
        return out


class DrakeCsdpSolver(DrakeSdpSolver):
    """CSDP through Drake (its return code as the status, the call's wall
    time as its time)."""

    name = "csdp"
    drake_class = CsdpSolver
    solver_id = CsdpSolver.id()
