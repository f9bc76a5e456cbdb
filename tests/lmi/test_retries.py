"""``solve_sparse_lmi(retries=False)``: one solver attempt, then the error.

A numerical failure is simulated by turning every attempt's status into
Clarabel's ``NumericalError`` (``solve_once`` wrapped): the retry ladder
(``lmi_solve.STATE_SCALINGS``, then a larger margin) is then counted.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.solvers import SolutionResult

from drake_sparse.common.errors import SolverFailureError
from drake_sparse.lmi import solve as lmi_solve
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.solvers.contract import Outcome


def _model():
    # A stable scalar plant with one actuator, H2 with u in z: the open-loop
    # norm of 1/(s + 1) is sqrt(1/2) = 0.707, the smallest achievable
    # with gamma_ub = 10 is 0.6436 (minimum_gamma0): 0.68 is between.
    return AffineLpvModel(A=-np.eye(1), Bu=np.ones((1, 1)),
                          Bw=np.ones((1, 1)), Cz=np.array([[1.0], [0.0]]),
                          Du=np.array([[0.0], [1.0]]), Dw=np.zeros((2, 1)))


@pytest.fixture
def failing(monkeypatch):
    calls = []
    real = lmi_solve.solve_once

    def fake(problem, name, options, *, scaling=1.0):
        att = real(problem, name, options, scaling=scaling)
        # The l1 problem costs the gamma_i; the minimum-gamma0 one does not.
        l1 = bool(np.any(problem.cost[problem.layout.sgam] != 0))
        calls.append((l1, scaling))
        if l1:
            return dataclasses.replace(
                att, status="NumericalError", outcome=Outcome.FAILED,
                result=SolutionResult.kSolverSpecificError)
        return att

    monkeypatch.setattr(lmi_solve, "solve_once", fake)
    return calls


def test_one_attempt_without_retries(failing):
    with pytest.raises(SolverFailureError):
        solve_sparse_lmi(_model(), norm="h2", gamma0=0.68, gamma_ub=10.0,
                         solver="clarabel", retries=False)
    # One l1 attempt, at the first state scaling; the other solves are the
    # infeasibility diagnosis (minimum-gamma0 problems, not faked).
    assert [s for l1, s in failing if l1] == [lmi_solve.STATE_SCALINGS[0]]
    assert any(not l1 for l1, _ in failing)


def test_full_ladder_with_retries(failing):
    with pytest.raises(SolverFailureError):
        solve_sparse_lmi(_model(), norm="h2", gamma0=0.68, gamma_ub=10.0,
                         solver="clarabel")
    # Every state scaling of the ladder was tried on the l1 problem.
    l1 = [s for is_l1, s in failing if is_l1]
    assert set(l1) == set(lmi_solve.STATE_SCALINGS)
    assert len(l1) >= len(lmi_solve.STATE_SCALINGS)


def test_retries_false_same_solution_when_it_works():
    a = solve_sparse_lmi(_model(), norm="h2", gamma0=0.68, gamma_ub=10.0,
                         solver="clarabel")
    b = solve_sparse_lmi(_model(), norm="h2", gamma0=0.68, gamma_ub=10.0,
                         solver="clarabel", retries=False)
    # The same first attempt: the same point (solver determinism).
    np.testing.assert_allclose(a.gammas, b.gammas, rtol=1e-9, atol=1e-12)
