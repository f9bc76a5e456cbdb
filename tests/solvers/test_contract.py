"""The solver contract: every backend answers a SolverResult with an
Outcome; the registry answers from its table."""

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, SolutionResult

from drake_sparse.common.errors import SolverUnavailableError
from drake_sparse.solvers.contract import Outcome, SdpSolver, SolverResult
from drake_sparse.solvers.cvxopt_solver import VERDICTS, verdict
from drake_sparse.solvers.registry import (
    SOLVERS,
    available_solvers,
    get_solver,
    merged_options,
    resolve_auto,
)


def _tiny_sdp():
    # min t s.t. [[t, 1], [1, 1]] >= 0: the determinant t - 1 >= 0 (and
    # t >= 0), so the optimum is t = 1.
    prog = MathematicalProgram()
    t = prog.NewContinuousVariables(1, "t")
    prog.AddLinearCost(np.array([1.0]), 0.0, t)
    F0 = np.array([[0.0, 1.0], [1.0, 1.0]])
    F1 = np.array([[1.0, 0.0], [0.0, 0.0]])
    prog.AddLinearMatrixInequalityConstraint([F0, F1], t)
    return prog, t


def _infeasible_sdp():
    # [[t, 1], [1, 1]] >= 0 needs t >= 1, and t <= 0.5 is imposed.
    prog, t = _tiny_sdp()
    prog.AddBoundingBoxConstraint(-10.0, 0.5, t)
    return prog, t


def test_every_backend_implements_the_contract():
    assert list(SOLVERS) == ["cvxopt", "clarabel", "clarabel-drake",
                             "mosek", "scs", "csdp"]
    for name, backend in SOLVERS.items():
        assert isinstance(backend, SdpSolver)
        assert backend.name == name
        assert backend.solver_id.name()
        assert backend.lmi_margin > 0
        assert isinstance(dict(backend.default_options), dict)
        assert isinstance(backend.available(), bool)
        assert (backend.unavailable_reason() == "") == backend.available()
    assert SOLVERS["cvxopt"].available() and SOLVERS["clarabel"].available()
    # Today's margins: SCS, first order, is less accurate.
    assert {n: b.lmi_margin for n, b in SOLVERS.items()} == {
        "cvxopt": 1e-7, "clarabel": 1e-7, "clarabel-drake": 1e-7,
        "mosek": 1e-7, "scs": 1e-5, "csdp": 1e-7}


def test_available_solvers_answers_from_the_table():
    assert available_solvers() == [
        n for n, b in SOLVERS.items() if b.available()]


def test_get_solver_validates():
    assert get_solver("CVXOPT") is SOLVERS["cvxopt"]
    with pytest.raises(SolverUnavailableError, match="one of the SDP"):
        get_solver("nope")
    for name, backend in SOLVERS.items():
        if not backend.available():
            with pytest.raises(SolverUnavailableError,
                               match=f"solver '{name}' is "):
                get_solver(name)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_tiny_sdp_is_solved(name):
    backend = SOLVERS[name]
    if not backend.available():
        pytest.skip(f"{name}: {backend.unavailable_reason()}")
    prog, t = _tiny_sdp()
    r = backend.solve(prog, t, merged_options(name, None))
    assert isinstance(r, SolverResult)
    assert r.outcome is Outcome.SOLVED, r.status
    assert r.solution_result == SolutionResult.kSolutionFound
    assert abs(r.x[0] - 1.0) < 1e-6
    assert r.solve_time >= 0


@pytest.mark.parametrize("name", ["cvxopt", "clarabel"])
def test_tiny_infeasible_sdp(name):
    prog, t = _infeasible_sdp()
    r = SOLVERS[name].solve(prog, t, merged_options(name, None))
    assert r.outcome in (Outcome.INFEASIBLE, Outcome.ALMOST_INFEASIBLE)
    assert r.outcome.infeasible and not r.outcome.found
    assert r.status == "PrimalInfeasible"
    assert r.solution_result == SolutionResult.kInfeasibleConstraints


def _sol(status="unknown", pres=None, dres=None, gap=None, pinf=None,
         dinf=None, iterations=10):
    return {"status": status, "primal infeasibility": pres,
            "dual infeasibility": dres, "relative gap": gap,
            "residual as primal infeasibility certificate": pinf,
            "residual as dual infeasibility certificate": dinf,
            "iterations": iterations}


# One CVXOPT answer per verdict, and what it must mean (the status words
# recorded in design files are Clarabel's, as before the contract).
_CVXOPT_CASES = {
    "optimal": (_sol("optimal"), Outcome.SOLVED, "Solved",
                SolutionResult.kSolutionFound),
    "primal infeasible": (_sol("primal infeasible"), Outcome.INFEASIBLE,
                          "PrimalInfeasible",
                          SolutionResult.kInfeasibleConstraints),
    "dual infeasible": (_sol("dual infeasible"), Outcome.DUAL_INFEASIBLE,
                        "DualInfeasible", SolutionResult.kDualInfeasible),
    "unknown, near optimal": (
        _sol(pres=1e-5, dres=1e-5, gap=1e-5), Outcome.ALMOST_SOLVED,
        "AlmostSolved", SolutionResult.kSolutionFound),
    "unknown, near primal infeasible": (
        _sol(pres=1e-2, dres=1e-5, gap=1e-5, pinf=1e-6),
        Outcome.ALMOST_INFEASIBLE, "AlmostPrimalInfeasible",
        SolutionResult.kInfeasibleConstraints),
    "unknown, near dual infeasible": (
        _sol(pinf=1e-2, dinf=1e-6), Outcome.DUAL_INFEASIBLE,
        "AlmostDualInfeasible", SolutionResult.kDualInfeasible),
    "unknown, iteration limit": (
        _sol(pres=1e-2, dres=1e-2, gap=1e-2, iterations=100),
        Outcome.FAILED, "MaxIterations", SolutionResult.kIterationLimit),
    "unknown": (_sol(pres=1e-2, dres=1e-2, gap=1e-2, iterations=12),
                Outcome.FAILED, "NumericalError",
                SolutionResult.kSolverSpecificError),
}


def test_cvxopt_verdict_table_entry_by_entry():
    assert set(VERDICTS) == set(_CVXOPT_CASES)
    for key, (sol, outcome, status, result) in _CVXOPT_CASES.items():
        assert verdict(sol, maxiters=100) == key
        v = VERDICTS[key]
        assert (v.outcome, v.status, v.solution_result) == (
            outcome, status, result), key


def test_outcome_properties():
    assert {o for o in Outcome if o.found} == {
        Outcome.SOLVED, Outcome.ALMOST_SOLVED}
    assert {o for o in Outcome if o.infeasible} == {
        Outcome.INFEASIBLE, Outcome.ALMOST_INFEASIBLE}
    assert {o for o in Outcome if o.almost} == {
        Outcome.ALMOST_SOLVED, Outcome.ALMOST_INFEASIBLE}


def test_solver_result_is_frozen():
    r = SolverResult(None, Outcome.FAILED, "x",
                     SolutionResult.kSolverSpecificError, 0.0, None)
    with pytest.raises(AttributeError):
        r.status = "y"


def test_auto_by_formulation_and_norm():
    assert resolve_auto("auto", "multiplier", "h2") == "cvxopt"
    assert resolve_auto("AUTO", "vertices") == "cvxopt"
    assert resolve_auto("scs", "vertices") == "scs"
