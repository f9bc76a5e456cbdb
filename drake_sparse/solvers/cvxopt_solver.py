"""A MathematicalProgram solved by CVXOPT's ``conelp`` with a sparse KKT
solver.

CVXOPT's homogeneous self-dual interior-point method (``conelp``; with
infeasibility certificates) solves

    minimise ``c^T x``  subject to  ``G x + s = h``, ``A x = b``,
    ``s`` in the product of a nonnegative cone and PSD cones,

a PSD cone's ``s`` stored as its full ``m x m`` matrix, column by column.
The program is read by :func:`drake_sparse.solvers.conic_program.read_program`
(the reading :mod:`drake_sparse.solvers.clarabel_solver` uses too) and each
iteration's KKT systems are solved by
:class:`drake_sparse.solvers.kkt.sparse_lmi_kkt.SparseLmiKkt`, which forms
the Schur complement from the LMIs' sparse coefficients instead of CVXOPT's
dense ``n m^3`` scaling of every column (on the 16-bar wing's multiplier
program about 25 times faster an iteration than CVXOPT's own KKT solver;
``benchmarks/bench_synthesis.py``, figures in docs/performance.md).

Variables that occur in no constraint are left out (0 when their cost is 0;
a nonzero cost on one makes the program unbounded: ``DualInfeasible``).
Non-finite data is refused with :class:`CvxoptError`, before CVXOPT sees
it.
"""

import importlib.util
import math
import re
import sys
import time
from collections.abc import Mapping
from contextlib import redirect_stdout
from typing import Any, NamedTuple, TextIO

import numpy as np
import scipy.sparse as sp
from pydrake.solvers import (
    MathematicalProgram,
    SolutionResult,
    SolverId,
    SolverOptions,
)
from threadpoolctl import threadpool_limits

from drake_sparse.common.errors import (
    CvxoptError,
    InvalidArgumentError,
    NonFiniteDataError,
)
from drake_sparse.solvers.clarabel_solver import ClarabelResult
from drake_sparse.solvers.conic_program import check_finite, read_program
from drake_sparse.solvers.contract import (
    Outcome,
    PreparedProgram,
    SdpSolver,
    SolverResult,
    adapter_settings,
)
from drake_sparse.solvers.kkt.sparse_lmi_kkt import SparseLmiKkt, full_vec

__all__ = [
    "CvxoptProgram",
    "CvxoptSdpSolver",
    "CvxoptVerdict",
    "ProgressWatch",
    "CvxoptResult",
    "DEFAULT_SETTINGS",
    "PreparedCvxopt",
    "VERDICTS",
    "solve_with_cvxopt",
    "verdict",
]

# CVXOPT's options unless the caller overrides them: CVXOPT's own
# tolerances (the normal equations do not reach Clarabel's 1e-8 on these
# programs, see drake_sparse.solvers.kkt.sparse_lmi_kkt).
DEFAULT_SETTINGS = {
    "show_progress": False,
    "maxiters": 100,
    "abstol": 1e-7,
    "reltol": 1e-6,
    "feastol": 1e-7,
    "refinement": 1,
    # See drake_sparse.solvers.kkt.sparse_lmi_kkt: the largest loss of a
    # Cholesky pivot before the solve stops with its last iterate.
    "max_pivot_loss": 1e9,
    # ... or, when CVXOPT's QR solver's dense array (sum m^2 x n entries)
    # has at most qr_max_entries entries, the remaining iterations with it
    # from a pivot loss of switch_pivot_loss on.
    "switch_pivot_loss": 1e8,
    "qr_max_entries": 2e7,
    # BLAS threads during the solve: the dense kernels are small (order
    # 1000), and two OpenBLAS threads on the loaded 2-core machine made a
    # Cholesky of order 424 16x slower (43 ms instead of 2.7 ms).
    "blas_threads": 1,
}

# A stop with status 'unknown' (iteration limit, the pivot-loss stop) whose
# last iterate meets these reduced tolerances counts as "AlmostSolved" (or
# almost infeasible): Clarabel's reduced tolerances (reduced_tol_feas 1e-4,
# reduced_tol_gap_rel 5e-5, reduced_tol_infeas_rel 5e-5).
_ALMOST = {"feas": 1e-4, "relgap": 5e-5, "infeas": 5e-5}


class ProgressWatch:
    """Reads CVXOPT's progress lines (``show_progress``) as they are
    printed and tells when the iterates diverge after nearly converging.

    Near the optimum the normal equations (and at times the QR endgame)
    lose the accuracy the last steps need: the residuals, after reaching
    about 1e-7, grow by orders of magnitude in a step and CVXOPT carries on
    to its iteration cap (78 wasted iterations on the 10-bar wing's H2
    program). ``diverged()`` is true once an iterate that met the
    reduced tolerances (:data:`_ALMOST`) was followed by one whose largest
    residual is ``growth`` times the best; the KKT solver then stops
    CVXOPT (``ArithmeticError``) with that iterate, judged like any other
    stop by its residuals. The lines are echoed to ``echo`` when given.
    """

    _LINE = re.compile(
        r"^\s*(\d+):\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s+\S+\s*$")

    # CVXOPT's own lines other than the progress lines (not echoed unless
    # asked; anything else printed meanwhile goes to ``passthrough``).
    _OWN = re.compile(r"^\s*(pcost\b|Optimal solution found|Terminated|"
                      r"Certificate of|Primal infeasib|Dual infeasib)")

    def __init__(
        self,
        echo: TextIO | None = None,
        growth: float = 5.0,
        passthrough: TextIO | None = None,
    ) -> None:
        self.echo = echo
        self.passthrough = passthrough
        self.growth = growth
        self.best = math.inf  # the smallest max(pres, dres) of an iterate
        self.near = False     # some iterate met the reduced tolerances
        self.last = math.inf
        self.lines = 0
        self._buf = ""

    def write(self, text: str) -> int:
        self._buf += text
        *done, self._buf = self._buf.split("\n")
        for line in done:
            own = self._parse(line) or bool(self._OWN.match(line))
            out = self.echo if own else self.passthrough
            if out is not None:
                out.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        for out in (self.echo, self.passthrough):
            if out is not None:
                out.flush()

    def _parse(self, line):
        """Records a progress line; whether ``line`` was one."""
        m = self._LINE.match(line)
        if not m:
            return False
        try:
            pcost, dcost, gap, pres, dres = (float(v) for v in m.groups()[1:])
        except ValueError:
            return False
        self.lines += 1
        res = max(pres, dres)
        rel = gap / max(abs(pcost), abs(dcost), 1e-300)
        self.last = res
        if res <= _ALMOST["feas"] and rel <= _ALMOST["relgap"]:
            self.near = True
        self.best = min(self.best, res)
        return True

    def diverged(self) -> bool:
        """Whether the latest iterate diverges from a nearly converged
        one (see the class docstring)."""
        return self.near and self.last > self.growth * self.best




# The same fields as Clarabel's result (``status`` in Clarabel's names, as
# recorded in design files; ``outcome`` and ``solution_result`` from
# VERDICTS).
CvxoptResult = ClarabelResult


def _settings(overrides):
    merged = dict(DEFAULT_SETTINGS)
    for k, val in (overrides or {}).items():
        if k == "verbose":
            k, val = "show_progress", bool(val)
        if k not in DEFAULT_SETTINGS:
            raise InvalidArgumentError(
                f"unknown CVXOPT setting {k!r}; known: "
                f"{sorted(DEFAULT_SETTINGS)} (and verbose)")
        if k == "show_progress":
            val = bool(val)
        elif k in ("maxiters", "refinement", "blas_threads"):
            if isinstance(val, bool) or int(val) != val or val < (
                    0 if k == "refinement" else 1):
                raise InvalidArgumentError(
                    f"CVXOPT setting {k!r} cannot be {val!r}"
                )
            val = int(val)
        else:
            if not (isinstance(val, (int, float)) and math.isfinite(val)
                    and val > 0):
                raise InvalidArgumentError(
                    f"CVXOPT setting {k!r} cannot be {val!r}"
                )
            val = float(val)
        merged[k] = val
    return merged


def _spmatrix(M):
    from cvxopt import matrix, spmatrix

    # From numpy through the buffer protocol (5x faster than lists).
    M = sp.coo_matrix(M)
    return spmatrix(matrix(M.data.astype(float)),
                    matrix(M.row.astype(np.int64)),
                    matrix(M.col.astype(np.int64)), M.shape, "d")


class CvxoptVerdict(NamedTuple):
    """What one CVXOPT verdict means: the outcome, the status recorded
    (Clarabel's words, as in design files) and Drake's result code."""

    outcome: Outcome
    status: str
    solution_result: SolutionResult


# CVXOPT's verdicts (its own status, and for "unknown" what the last
# iterate's residuals show, see :func:`verdict`) and what each means: the
# one place where CVXOPT's statuses are mapped.
VERDICTS = {
    "optimal": CvxoptVerdict(
        Outcome.SOLVED, "Solved", SolutionResult.kSolutionFound),
    "primal infeasible": CvxoptVerdict(
        Outcome.INFEASIBLE, "PrimalInfeasible",
        SolutionResult.kInfeasibleConstraints),
    "dual infeasible": CvxoptVerdict(
        Outcome.DUAL_INFEASIBLE, "DualInfeasible",
        SolutionResult.kDualInfeasible),
    # status "unknown" (iteration limit, the pivot-loss stop, the watch):
    "unknown, near optimal": CvxoptVerdict(
        Outcome.ALMOST_SOLVED, "AlmostSolved",
        SolutionResult.kSolutionFound),
    "unknown, near primal infeasible": CvxoptVerdict(
        Outcome.ALMOST_INFEASIBLE, "AlmostPrimalInfeasible",
        SolutionResult.kInfeasibleConstraints),
    "unknown, near dual infeasible": CvxoptVerdict(
        Outcome.DUAL_INFEASIBLE, "AlmostDualInfeasible",
        SolutionResult.kDualInfeasible),
    "unknown, iteration limit": CvxoptVerdict(
        Outcome.FAILED, "MaxIterations", SolutionResult.kIterationLimit),
    "unknown": CvxoptVerdict(
        Outcome.FAILED, "NumericalError",
        SolutionResult.kSolverSpecificError),
}


def verdict(sol: Mapping[str, Any], maxiters: int) -> str:
    """The key of :data:`VERDICTS` for CVXOPT's answer ``sol``.

    Parameters
    ----------
    sol : dict
        What ``cvxopt.solvers.conelp`` returned (``status``, the
        residuals, ``iterations``).
    maxiters : int
        The iteration limit it ran with.

    Returns
    -------
    str
        CVXOPT's status, and for ``"unknown"`` whether the last iterate
        meets the reduced tolerances (``_ALMOST``) as a solution or as an
        infeasibility certificate, or the iteration limit was reached.
    """
    s = sol["status"]
    if s != "unknown" and s in VERDICTS:
        return s
    pres, dres = sol["primal infeasibility"], sol["dual infeasibility"]
    rel = sol["relative gap"]
    if (pres is not None and dres is not None and rel is not None
            and max(pres, dres) <= _ALMOST["feas"]
            and rel <= _ALMOST["relgap"]):
        return "unknown, near optimal"
    pinf = sol["residual as primal infeasibility certificate"]
    if pinf is not None and pinf <= _ALMOST["infeas"]:
        return "unknown, near primal infeasible"
    dinf = sol["residual as dual infeasibility certificate"]
    if dinf is not None and dinf <= _ALMOST["infeas"]:
        return "unknown, near dual infeasible"
    return ("unknown, iteration limit" if sol["iterations"] >= maxiters
            else "unknown")


def _result(x, key, iters, elapsed, q, const, merged):
    v = VERDICTS[key]
    return CvxoptResult(
        x=x, status=v.status, outcome=v.outcome,
        solution_result=v.solution_result,
        iterations=iters, solve_time=elapsed,
        objective=float(q @ x + const) if np.all(np.isfinite(x))
        else math.nan,
        settings=merged)


def solve_with_cvxopt(
    prog: MathematicalProgram, settings: Mapping[str, Any] | None = None
) -> CvxoptResult:
    """Solves ``prog`` with CVXOPT's ``conelp`` and the sparse KKT solver.

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
        A program with linear costs and linear, LMI and PSD constraints.
    settings : dict, optional
        CVXOPT options overriding :data:`DEFAULT_SETTINGS`
        (``abstol``, ``reltol``, ``feastol``, ``maxiters``, ``refinement``,
        ``show_progress`` or ``verbose``).

    Returns
    -------
    CvxoptResult
        ``x`` in the order of ``prog.decision_variables()`` (NaN after an
        infeasibility verdict); ``status`` in Clarabel's names,
        ``outcome`` from :data:`VERDICTS`.

    Raises
    ------
    CvxoptError
        Non-finite data, or CVXOPT refused the program (rank defect).
    NotImplementedError
        An unsupported cost or constraint (named).

    Examples
    --------
    >>> import numpy as np
    >>> from pydrake.solvers import MathematicalProgram
    >>> prog = MathematicalProgram()
    >>> x = prog.NewContinuousVariables(2)
    >>> _ = prog.AddLinearCost(np.array([1.0, 0.0]), 0.0, x)
    >>> # [[t, a], [a, t]] >= 0 with a = 1: the least t is 1.
    >>> _ = prog.AddLinearMatrixInequalityConstraint(
    ...     [np.zeros((2, 2)), np.eye(2), np.array([[0., 1], [1, 0]])], x)
    >>> _ = prog.AddBoundingBoxConstraint(1.0, 1.0, x[1])
    >>> r = solve_with_cvxopt(prog)
    >>> r.status, round(r.objective, 6)
    ('Solved', 1.0)
    """
    program = CvxoptProgram(prog, settings)
    r = program.solve(settings=settings)
    # (The time of the program's preparation counts, as it did when this
    # function did both.)
    r.solve_time += program.setup_time
    return r


class CvxoptProgram:
    """A program read once for CVXOPT and solved for any linear cost.

    What does not depend on the cost is done once: the program read
    (:func:`~drake_sparse.solvers.conic_program.read_program`), ``G``,
    ``h``, the cone dimensions, ``A``, ``b`` in CVXOPT's storage and the
    structure of :class:`~drake_sparse.solvers.kkt.sparse_lmi_kkt.
    SparseLmiKkt` (blocks, compressed columns, groups); each
    :meth:`solve` hands CVXOPT the same data with its cost, so its answer
    is the one :func:`solve_with_cvxopt` gives for the program with that
    cost (the same iterates).

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
        A program with linear costs and linear, LMI and PSD constraints
        (its cost is the default of :meth:`solve`).
    settings : dict, optional
        Checked only (as :func:`solve_with_cvxopt`'s); each solve takes
        its own.

    Attributes
    ----------
    n : int
        The program's number of variables.
    q : numpy.ndarray
        The program's own cost (by ``prog.decision_variables()``).
    setup_time : float
        [s] The preparation's time, the reading excluded.

    Raises
    ------
    CvxoptError
        Non-finite data.
    NotImplementedError
        An unsupported cost or constraint (named).

    Examples
    --------
    >>> import numpy as np
    >>> from pydrake.solvers import MathematicalProgram
    >>> prog = MathematicalProgram()
    >>> x = prog.NewContinuousVariables(2)
    >>> # [[t, a], [a, t]] >= 0 with 0 <= a <= 1, t <= 5.
    >>> _ = prog.AddLinearMatrixInequalityConstraint(
    ...     [np.zeros((2, 2)), np.eye(2), np.array([[0., 1], [1, 0]])], x)
    >>> _ = prog.AddBoundingBoxConstraint([0.0, 0.0], [5.0, 1.0], x)
    >>> program = CvxoptProgram(prog)
    >>> [round(program.solve(q).objective, 6)
    ...  for q in (np.array([1.0, 0.0]), np.array([1.0, -3.0]))]
    [0.0, -2.0]
    """

    def __init__(self, prog: MathematicalProgram,
                 settings: Mapping[str, Any] | None = None) -> None:
        from cvxopt import misc

        if not isinstance(prog, MathematicalProgram):
            raise InvalidArgumentError(
                "prog must be a MathematicalProgram, got "
                f"{type(prog).__name__}")
        _settings(settings)
        try:
            d = read_program(prog, "solve_with_cvxopt")
        except NonFiniteDataError as e:
            raise CvxoptError(f"{e}: CVXOPT needs finite data") from None
        t0 = time.perf_counter()
        self.n, self.q, self.const = d.n, d.q, d.const
        used = np.zeros(d.n, bool)
        for M in [d.A_eq, d.G_l] + [b.C for b in d.blocks]:
            used[sp.csr_matrix(M).indices] = True
        self.used = used
        self.cols = cols = np.flatnonzero(used)
        self.kkt: SparseLmiKkt | None = None
        if cols.size == 0:
            self.setup_time = time.perf_counter() - t0
            return
        G_l = d.G_l[:, cols]
        blocks = [b for b in d.blocks if b.C[:, cols].nnz or np.any(b.f0)]
        h_s = []
        for b in blocks:
            F0 = np.zeros((b.m, b.m))
            F0[b.i, b.j] = b.f0
            F0[b.j, b.i] = b.f0
            h_s.append(F0.ravel(order="F"))
        # The blocks' rows of G (both G and the KKT solver use them).
        G_S = sp.vstack([sp.csr_matrix((0, cols.size))]
                        + [full_vec(b, cols) for b in blocks], format="csr")
        G = sp.vstack([G_l, G_S], format="csr")
        self.h = np.concatenate([d.h_l] + h_s)
        if G.shape[0] == 0:
            # conelp needs a cone: 0 <= 1.
            G, self.h, G_l = sp.csr_matrix((1, cols.size)), np.ones(1), None
        A = d.A_eq[:, cols]
        self.b = d.b_eq.reshape(-1, 1)
        self.Gc, self.Ac = _spmatrix(G), _spmatrix(A)
        self.dims = {"l": G.shape[0] - sum(b.m ** 2 for b in blocks),
                     "q": [], "s": [b.m for b in blocks]}
        self.qr_entries = G.shape[0] * cols.size
        Gc, dims, Ac = self.Gc, self.dims, self.Ac

        def accurate():
            return misc.kkt_qr(Gc, dims, Ac)

        self._accurate = accurate
        # The structure only: each solve sets its own options (reset).
        self.kkt = SparseLmiKkt(G_l if G_l is not None else G, blocks, A,
                                cols, G_S=G_S if G_l is not None else None)
        self.setup_time = time.perf_counter() - t0

    def solve(self, q: np.ndarray | None = None, const: float | None = None,
              settings: Mapping[str, Any] | None = None) -> CvxoptResult:
        """Solves the program with the cost ``q @ x + const``.

        Parameters
        ----------
        q : numpy.ndarray, optional
            The cost on ``prog.decision_variables()`` (default the
            program's own).
        const : float, optional
            The cost's constant (default the program's own with its own
            cost, else 0).
        settings : dict, optional
            As :func:`solve_with_cvxopt`'s.

        Returns
        -------
        CvxoptResult
            As :func:`solve_with_cvxopt`'s; ``solve_time`` this solve's.
        """
        from cvxopt import matrix, solvers

        merged = _settings(settings)
        if q is None:
            q, const = self.q, self.const if const is None else const
        else:
            q = np.asarray(q, dtype=float).reshape(-1)
            if q.size != self.n:
                raise InvalidArgumentError(
                    f"q must have {self.n} entries (the program's "
                    f"variables), got {q.size}")
            check_finite("the cost q", q)
            const = 0.0 if const is None else float(const)
        t0 = time.perf_counter()
        used, cols = self.used, self.cols
        x = np.zeros(self.n)
        if np.any(q[~used] != 0):
            # A free variable with a cost: unbounded below (when feasible).
            x[:] = np.nan
            return _result(x, "dual infeasible", 0, 0.0, q, const, merged)
        if self.kkt is None:
            return _result(x, "optimal", 0, 0.0, q, const, merged)
        watch = ProgressWatch(sys.stdout if merged["show_progress"] else None,
                              passthrough=sys.stdout)
        self.kkt.reset(
            max_pivot_loss=merged["max_pivot_loss"],
            accurate=(self._accurate
                      if self.qr_entries <= merged["qr_max_entries"]
                      else None),
            switch_pivot_loss=merged["switch_pivot_loss"],
            qr_max_entries=merged["qr_max_entries"],
            diverged=watch.diverged)
        opts = {k: v for k, v in merged.items()
                if k not in ("blas_threads", "max_pivot_loss",
                             "switch_pivot_loss", "qr_max_entries")}
        opts["show_progress"] = True  # read by the watch
        try:
            with threadpool_limits(limits=merged["blas_threads"],
                                   user_api="blas"), redirect_stdout(watch):
                sol = solvers.conelp(
                    matrix(q[cols]), self.Gc, matrix(self.h), self.dims,
                    self.Ac, matrix(self.b), kktsolver=self.kkt,
                    options=opts)
        except (ValueError, ArithmeticError) as e:
            raise CvxoptError(f"CVXOPT refused the program: {e}") from None
        elapsed = time.perf_counter() - t0
        key = verdict(sol, merged["maxiters"])
        if sol["x"] is not None and key not in ("primal infeasible",
                                                "dual infeasible"):
            x[cols] = np.array(sol["x"]).ravel()
        else:
            x[:] = np.nan
        return _result(x, key, int(sol["iterations"]), elapsed, q, const,
                       merged)


class PreparedCvxopt(PreparedProgram):
    """:meth:`CvxoptSdpSolver.prepare`'s program: a
    :class:`CvxoptProgram` (read once), solved for each cost."""

    def __init__(self, solver: "CvxoptSdpSolver", prog: MathematicalProgram,
                 variables: np.ndarray) -> None:
        super().__init__(solver, prog, variables)
        self.idx = np.asarray(prog.FindDecisionVariableIndices(variables))
        self.error = ""
        self.program: CvxoptProgram | None = None
        try:
            self.program = CvxoptProgram(prog)
        except CvxoptError as e:
            self.error = str(e)

    def solve(self, cost: np.ndarray, options: SolverOptions) -> SolverResult:
        """As :meth:`PreparedProgram.solve` (the program is not read
        again).

        Parameters
        ----------
        cost : numpy.ndarray
        options : pydrake.solvers.SolverOptions

        Returns
        -------
        SolverResult
        """
        settings = adapter_settings(options, self.solver.solver_id)
        if self.program is None:
            _settings(settings)
            return _failed(self.error)
        q = np.zeros(self.program.n)
        q[self.idx] = np.asarray(cost, dtype=float)
        try:
            r = self.program.solve(q, 0.0, settings)
        except CvxoptError as e:
            return _failed(str(e))
        return SolverResult(r.x[self.idx], r.outcome, r.status,
                            r.solution_result, r.solve_time, r.iterations)


def _failed(message):
    return SolverResult(None, Outcome.FAILED, message,
                        SolutionResult.kSolverSpecificError, 0.0, None)


class CvxoptSdpSolver(SdpSolver):
    """CVXOPT's ``conelp`` with the sparse KKT solver, through
    :func:`solve_with_cvxopt` (options under the id ``"CVXOPT"``, over
    :data:`DEFAULT_SETTINGS`, which the adapter applies)."""

    name = "cvxopt"
    solver_id = SolverId("CVXOPT")
    lmi_margin = 1e-7
    default_options: Mapping[str, Any] = {}

    def available(self) -> bool:
        """Whether CVXOPT is installed.

        Returns
        -------
        bool
        """
        return importlib.util.find_spec("cvxopt") is not None

    def unavailable_reason(self) -> str:
        """Why CVXOPT cannot be used ("" when it can).

        Returns
        -------
        str
        """
        return "" if self.available() else "not installed (pip cvxopt)"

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
            A :class:`CvxoptError` is a FAILED result with its message as
            the status.
        """
        settings = adapter_settings(options, self.solver_id)
        idx = prog.FindDecisionVariableIndices(variables)
        try:
            r = solve_with_cvxopt(prog, settings)
        except CvxoptError as e:
            return _failed(str(e))
        return SolverResult(r.x[idx], r.outcome, r.status,
                            r.solution_result, r.solve_time, r.iterations)

    def prepare(self, prog: MathematicalProgram,
                variables: np.ndarray) -> PreparedProgram:
        """``prog`` read once into a :class:`CvxoptProgram` (see
        :meth:`SdpSolver.prepare`).

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
        variables : numpy.ndarray of pydrake.symbolic.Variable

        Returns
        -------
        PreparedProgram
            Its solves fail (FAILED, the message as the status) when
            CVXOPT cannot take the program (non-finite data).
        """
        return PreparedCvxopt(self, prog, variables)
