"""SdpSolver.prepare: a program read once, solved for several linear
costs (drake_sparse.solvers.contract.PreparedProgram, CVXOPT's
drake_sparse.solvers.cvxopt_solver.CvxoptProgram).

Reference values: the same program built with each cost and solved
afresh. The prepared solve hands the solver the same data, so they agree
to rounding (relative 1e-9)."""

import numpy as np
import pytest
from conftest import two_oscillators
from pydrake.solvers import SolverOptions

from drake_sparse.lmi.formulations import build_lmi_problem
from drake_sparse.solvers.cvxopt_solver import CvxoptProgram
from drake_sparse.solvers.registry import get_solver


def _problem(weights):
    # Four actuators, H-infinity, one vertex: the weights reach the cost
    # only (tests/lmi/test_program_reuse.py).
    return build_lmi_problem(two_oscillators(damping=0.1), norm="hinf",
                             gamma0=2.0, gamma_ub=50.0, weights=weights,
                             formulation="vertices")


@pytest.mark.parametrize("name", ["cvxopt", "clarabel"])
def test_prepared_equals_fresh(name):
    solver = get_solver(name)
    if not solver.available():
        pytest.skip(f"{name} not available")
    base = _problem([1.0, 1.0, 1.0, 1.0])
    prog, v, _ = base.to_program()
    prepared = solver.prepare(prog, v)
    for weights in ([1.0, 1.0, 1.0, 1.0], [0.2, 1.0, 3.0, 1.0],
                    [1.0, 0.05, 1.0, 0.5]):
        p = _problem(weights)
        fresh = solver.solve(*p.to_program()[:2], SolverOptions())
        kept = prepared.solve(p.cost, SolverOptions())
        assert kept.outcome == fresh.outcome and kept.outcome.found
        assert kept.iterations == fresh.iterations
        np.testing.assert_allclose(kept.x, fresh.x, rtol=1e-9, atol=1e-9)


def test_cvxopt_program_checks_its_cost():
    program = CvxoptProgram(_problem([1.0, 1.0, 1.0, 1.0]).to_program()[0])
    with pytest.raises(ValueError, match="q must have"):
        program.solve(np.ones(program.n + 1))
