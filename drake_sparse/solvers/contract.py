"""The contract every SDP solver backend implements.

A backend (:class:`SdpSolver`) solves a MathematicalProgram and answers
with a solver-neutral :class:`SolverResult`: the values of the requested
variables, an :class:`Outcome` (the package's one status vocabulary, which
the LMI layer acts on), and the backend's own status words (``status``,
recorded as they are in design files). Each backend maps its native
statuses to :class:`Outcome` in one place, next to its code:
:mod:`drake_sparse.solvers.cvxopt_solver`,
:mod:`drake_sparse.solvers.clarabel_solver` and
:mod:`drake_sparse.solvers.drake_solvers`; the table of backends is
:data:`drake_sparse.solvers.registry.SOLVERS`.
"""

import abc
import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.solvers import (
    MathematicalProgram,
    SolutionResult,
    SolverId,
    SolverOptions,
)

__all__ = [
    "Outcome",
    "PreparedProgram",
    "SdpSolver",
    "SolverResult",
    "adapter_settings",
]


class Outcome(enum.Enum):
    """What one solve came to, in the package's own words.

    Attributes
    ----------
    SOLVED
        Converged to the solver's full accuracy.
    ALMOST_SOLVED
        Converged to reduced accuracy only (Clarabel's ``AlmostSolved``,
        CVXOPT's stop whose last iterate meets Clarabel's reduced
        tolerances, SCS's "solved inaccurate"); the point is used, and
        checked like any other.
    INFEASIBLE
        A certificate of primal infeasibility: the specification is
        infeasible.
    ALMOST_INFEASIBLE
        A certificate of primal infeasibility met only to reduced
        accuracy (Clarabel's ``AlmostPrimalInfeasible``): worth a second
        opinion.
    DUAL_INFEASIBLE
        A certificate of dual infeasibility (to full or reduced accuracy):
        the program is unbounded below, if feasible.
    FAILED
        No verdict: a numerical error, the iteration or time limit,
        insufficient progress, or an error of the solver or its adapter
        (the program was then perhaps not solved at all).
    """

    SOLVED = "solved"
    ALMOST_SOLVED = "almost solved"
    INFEASIBLE = "infeasible"
    ALMOST_INFEASIBLE = "almost infeasible"
    DUAL_INFEASIBLE = "dual infeasible"
    FAILED = "failed"

    @property
    def found(self) -> bool:
        """Whether a solution was found (:attr:`SOLVED` or
        :attr:`ALMOST_SOLVED`)."""
        return self in (Outcome.SOLVED, Outcome.ALMOST_SOLVED)

    @property
    def infeasible(self) -> bool:
        """Whether the verdict is primal infeasibility (:attr:`INFEASIBLE`
        or :attr:`ALMOST_INFEASIBLE`)."""
        return self in (Outcome.INFEASIBLE, Outcome.ALMOST_INFEASIBLE)

    @property
    def almost(self) -> bool:
        """Whether the verdict holds to reduced accuracy only."""
        return self in (Outcome.ALMOST_SOLVED, Outcome.ALMOST_INFEASIBLE)


@dataclass(frozen=True)
class SolverResult:
    """The solver-neutral answer of :meth:`SdpSolver.solve`.

    Attributes
    ----------
    x : numpy.ndarray or None
        The values of the requested variables, in their order; None when
        nothing came back (the solver was not run, or failed before it
        had a point). May be NaN after an infeasibility verdict.
    outcome : Outcome
        What the solve came to.
    status : str
        The backend's own status words, as recorded in design files
        (``"Solved"``, ``"Solved (qdldl, after faer's NumericalError)"``,
        ``"scs_status 1"``, ``"return_code 0"``, or an error message).
    solution_result : pydrake.solvers.SolutionResult
        Drake's result code for the same outcome.
    solve_time : float
        The solver's own time [s].
    iterations : int or None
        Iterations, when the solver reports them.
    """

    x: np.ndarray | None
    outcome: Outcome
    status: str
    solution_result: SolutionResult
    solve_time: float
    iterations: int | None


class SdpSolver(abc.ABC):
    """An SDP solver backend: what the registry and the LMI layer use.

    Subclasses set the class attributes :attr:`name`, :attr:`solver_id`,
    :attr:`lmi_margin` and :attr:`default_options`, and implement
    :meth:`solve` (and :meth:`available` / :meth:`unavailable_reason` when
    the solver may be missing).

    Attributes
    ----------
    name : str
        The name accepted by ``solver=``.
    solver_id : pydrake.solvers.SolverId
        The id under which the backend's options live in a SolverOptions.
    lmi_margin : float
        The relative LMI margin ``eps``: every LMI ``M < 0`` is posed as
        ``M <= -delta I``, ``delta = eps * max(1, largest |entry| of the
        problem's LMI data)`` (solvers meet their tolerances relative to
        the data, so the margin is relative too).
    default_options : Mapping
        The options given to the solver unless the caller overrides them.
    """

    name: str
    solver_id: SolverId
    lmi_margin: float
    default_options: Mapping[str, Any]

    def available(self) -> bool:
        """Whether the solver can be used here (installed, licensed).

        Returns
        -------
        bool
        """
        return True

    def unavailable_reason(self) -> str:
        """Why the solver cannot be used here ("" when it can).

        Returns
        -------
        str
            Completes "solver 'name' is ...".
        """
        return ""

    @abc.abstractmethod
    def solve(self, prog: MathematicalProgram, variables: np.ndarray,
              options: SolverOptions) -> SolverResult:
        """Solves ``prog`` once.

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
            The program.
        variables : numpy.ndarray of pydrake.symbolic.Variable
            The decision variables whose values are returned.
        options : pydrake.solvers.SolverOptions
            The options (see
            :func:`drake_sparse.solvers.registry.merged_options`).

        Returns
        -------
        SolverResult
        """

    def prepare(self, prog: MathematicalProgram,
                variables: np.ndarray) -> "PreparedProgram":
        """``prog`` made ready for solves that change only its linear
        cost (:meth:`PreparedProgram.solve`).

        The default keeps the program and rewrites its cost before each
        :meth:`solve`; a backend that can keep what it reads from the
        program overrides this.

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
            The program; its constraints must not change afterwards.
        variables : numpy.ndarray of pydrake.symbolic.Variable
            The decision variables the cost is given on and whose values
            are returned.

        Returns
        -------
        PreparedProgram
        """
        return PreparedProgram(self, prog, variables)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


class PreparedProgram:
    """A program prepared by :meth:`SdpSolver.prepare`, solved once per
    linear cost.

    This default rewrites the program's costs (one ``LinearCost`` on the
    variables with a nonzero entry) and calls the backend's
    :meth:`SdpSolver.solve`: the same answer as a program built with that
    cost, for every backend.

    Parameters
    ----------
    solver : SdpSolver
    prog : pydrake.solvers.MathematicalProgram
    variables : numpy.ndarray of pydrake.symbolic.Variable
    """

    def __init__(self, solver: SdpSolver, prog: MathematicalProgram,
                 variables: np.ndarray) -> None:
        self.solver = solver
        self.prog = prog
        self.variables = np.asarray(variables)

    def solve(self, cost: np.ndarray, options: SolverOptions) -> SolverResult:
        """Minimises ``cost @ variables`` over the program's constraints.

        Parameters
        ----------
        cost : numpy.ndarray
            The linear cost, one entry per variable of ``variables``.
        options : pydrake.solvers.SolverOptions

        Returns
        -------
        SolverResult
        """
        # (Any: pydrake's stubs type the coefficients oddly.)
        c: Any = np.asarray(cost, dtype=float)
        prog = self.prog
        for binding in prog.GetAllCosts():
            prog.RemoveCost(binding)
        used = np.flatnonzero(c)
        if used.size:
            prog.AddLinearCost(c[used], 0.0, self.variables[used])
        return self.solver.solve(prog, self.variables, options)


def adapter_settings(options: SolverOptions,
                     solver_id: SolverId) -> dict[str, Any]:
    """The settings dict a direct adapter takes, from SolverOptions.

    Parameters
    ----------
    options : pydrake.solvers.SolverOptions
        The options (see
        :func:`drake_sparse.solvers.registry.merged_options`).
    solver_id : pydrake.solvers.SolverId
        The adapter's id: its entries are the settings.

    Returns
    -------
    dict
        Those entries, and ``verbose=True`` when Drake's common option
        ``kPrintToConsole`` is set.
    """
    entries = options.options
    settings = dict(entries.get(solver_id.name(), {}))
    if entries.get("Drake", {}).get("kPrintToConsole"):
        settings["verbose"] = True
    return settings
