"""The direct Clarabel adapter against Drake's ClarabelSolver and known
optima."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    SolutionResult,
    SolverOptions,
)

from drake_sparse.common.errors import ClarabelError
from drake_sparse.solvers import clarabel_solver as clarabel_direct
from drake_sparse.solvers.clarabel_solver import solve_with_clarabel
from tests.conftest import two_oscillators


def _drake(prog):
    opts = SolverOptions()
    opts.SetOption(ClarabelSolver.id(), "chordal_decomposition_compact", 0)
    result = ClarabelSolver().Solve(prog, None, opts)
    assert result.is_success()
    return result


def test_lambda_max_lmi_and_linear_rows():
    # min t s.t. t I - M >= 0 (an LMI), 0 <= s <= 2, s + t >= 1 (a
    # two-sided linear row) with the cost t + s: optimum t = lambda_max(M)
    # (numpy's eigvalsh) and s = max(0, 1 - t).
    rng = np.random.default_rng(0)
    B = rng.standard_normal((4, 4))
    M = B + B.T
    prog = MathematicalProgram()
    t = prog.NewContinuousVariables(1, "t")
    s = prog.NewContinuousVariables(1, "s")
    prog.AddLinearMatrixInequalityConstraint([-M, np.eye(4)], t)
    prog.AddBoundingBoxConstraint(0.0, 2.0, s)
    prog.AddLinearConstraint(np.array([[1.0, 1.0]]), [1.0], [10.0],
                             np.concatenate([s, t]))
    prog.AddLinearCost([1.0, 1.0], 0.5, np.concatenate([t, s]))
    r = solve_with_clarabel(prog)
    lam = float(np.max(np.linalg.eigvalsh(M)))
    assert r.status == "Solved" and r.is_success()
    expect = lam + max(0.0, 1.0 - lam) + 0.5
    assert r.objective == pytest.approx(expect, rel=1e-7)
    # x is in the program's variable order: t first, then s.
    assert r.x[0] == pytest.approx(lam, rel=1e-7)
    assert r.objective == pytest.approx(_drake(prog).get_optimal_cost(),
                                        rel=1e-6)


def test_psd_constraint_and_equality():
    # min tr(C X) s.t. tr(X) = 1, X PSD: the optimum is lambda_min(C)
    # (numpy's eigvalsh), X the projector on its eigenvector.
    C = np.array([[2.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 1.5]])
    prog = MathematicalProgram()
    X = prog.NewSymmetricContinuousVariables(3, "X")
    prog.AddPositiveSemidefiniteConstraint(X)
    with np.errstate(invalid="ignore"):  # numpy's object-array algebra
        prog.AddLinearEqualityConstraint(np.trace(X) == 1.0)
        prog.AddLinearCost(np.trace(C @ X))
    r = solve_with_clarabel(prog)
    assert r.status == "Solved"
    lam = float(np.min(np.linalg.eigvalsh(C)))
    assert r.objective == pytest.approx(lam, rel=1e-7)
    assert r.objective == pytest.approx(_drake(prog).get_optimal_cost(),
                                        rel=1e-6)
    # The point satisfies the constraints (to the solver's tolerance).
    idx = prog.FindDecisionVariableIndices(X.reshape(-1))
    Xv = r.x[np.asarray(idx)].reshape(3, 3)
    assert np.trace(Xv) == pytest.approx(1.0, abs=1e-8)
    assert np.min(np.linalg.eigvalsh(Xv)) > -1e-8


def _h2_program(model):
    """The LTI H2 state-feedback LMIs (rho = 0) of `model` in
    MathematicalProgram, with expression-valued PSD constraints (Drake adds
    slack variables and equalities for them)."""
    m = model.evaluate(np.zeros(model.num_params))
    nx, nu, nz = model.nx, model.nu, model.nz
    prog = MathematicalProgram()
    X = prog.NewSymmetricContinuousVariables(nx, "X")
    Y = prog.NewContinuousVariables(nu, nx, "Y")
    Z = prog.NewSymmetricContinuousVariables(nz, "Z")
    with np.errstate(invalid="ignore"):  # numpy's object-array matmul
        F = m.Cz @ X + m.Du @ Y
        AX = m.A @ X + m.Bu @ Y
        G = -(AX + AX.T) - m.Bw @ m.Bw.T
    prog.AddLinearMatrixInequalityConstraint(np.block([[Z, F], [F.T, X]]))
    prog.AddLinearMatrixInequalityConstraint(G)
    with np.errstate(invalid="ignore"):
        prog.AddLinearCost(np.trace(Z))
    return prog, m


def test_h2_lmi_matches_drake_and_riccati():
    # The two-oscillator test model with light damping, frozen at rho = 0.
    # The H2 LMI's infimum is the Riccati optimum tr(Bw^T P Bw) (Cz^T Du =
    # 0, Q = Cz^T Cz, R = Du^T Du; scipy's solve_continuous_are).
    model = two_oscillators(damping=0.1, nu_extra=0)
    prog, m = _h2_program(model)
    r = solve_with_clarabel(prog)
    assert r.status in ("Solved", "AlmostSolved")
    d = _drake(prog)
    assert r.objective == pytest.approx(d.get_optimal_cost(), rel=1e-6)
    # Only the two effective actuators enter R (the others' columns of Bu
    # are zero or a copy: keep actuators 0 and 1).
    Bu = m.Bu[:, :2]
    Du = m.Du[:, :2]
    P = scipy.linalg.solve_continuous_are(m.A, Bu, m.Cz.T @ m.Cz,
                                          Du.T @ Du)
    # Actuator 2 is a weaker copy of 0: with it the optimum is lower.
    Bu3, Du3 = m.Bu[:, :3], m.Du[:, :3]
    P3 = scipy.linalg.solve_continuous_are(m.A, Bu3, m.Cz.T @ m.Cz,
                                           Du3.T @ Du3)
    assert np.trace(m.Bw.T @ P3 @ m.Bw) <= np.trace(m.Bw.T @ P @ m.Bw)
    assert r.objective == pytest.approx(np.trace(m.Bw.T @ P3 @ m.Bw),
                                        rel=1e-5)


def test_non_finite_data_is_an_exception():
    # Drake refuses non-finite LMI and constraint matrices itself, but not
    # a NaN cost or an infinite equality bound.
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddLinearCost([np.nan, 1.0], 0.0, x)
    with pytest.raises(ClarabelError, match="non-finite"):
        solve_with_clarabel(prog)


def _tridiagonal_program(bound):
    """min sum(x) s.t. diag(x) + T >= 0 (T: ones beside the diagonal, 4 x
    4, a chordal pattern Clarabel decomposes) and sum(x) <= bound. The
    optimum is 2 (n - 1) = 6: the dual is max -tr(T Y) over diag(Y) = 1,
    Y PSD, attained by Y = s s^T, s = (1, -1, 1, -1)."""
    n = 4
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(n)
    T = np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    F = [T] + [np.diag(np.eye(n)[i]) for i in range(n)]
    prog.AddLinearMatrixInequalityConstraint(F, x)
    prog.AddLinearConstraint(np.ones((1, n)), [-np.inf], [bound], x)
    prog.AddLinearCost(np.ones(n), 0.0, x)
    return prog


def test_huge_bound_neither_panics_nor_aborts():
    # A bound beyond Clarabel's infinity (1e20) made Clarabel's presolve
    # drop the row and then panic in the chordal decomposition (Drake's
    # bundled Clarabel aborts the interpreter on it: `design --model lti
    # --norm h2 --gamma0 1e12`). The adapter leaves such a bound out.
    r = solve_with_clarabel(_tridiagonal_program(1e24))
    assert r.status == "Solved"
    assert r.objective == pytest.approx(6.0, rel=1e-7)


def test_panic_is_an_exception():
    # The same data handed to Clarabel as it is: the panic (pyo3's
    # PanicException, a BaseException) becomes a ClarabelError.
    q, const, A, b, cones = clarabel_direct.assemble(
        _tridiagonal_program(1.0))
    b = b.copy()
    b[0] = 1e24  # the linear row comes first (nonnegative cone)
    s, _ = clarabel_direct.clarabel_settings(None)
    with pytest.raises(ClarabelError, match="PanicException"):
        clarabel_direct.run_clarabel(sp.csc_matrix((4, 4)), q, A, b, cones, s)


def test_unsupported_constraint_is_named():
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3)
    prog.AddLorentzConeConstraint(x)
    with pytest.raises(NotImplementedError, match="LorentzConeConstraint"):
        solve_with_clarabel(prog)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddQuadraticCost(np.eye(2), np.zeros(2), x)
    with pytest.raises(NotImplementedError, match="QuadraticCost"):
        solve_with_clarabel(prog)


def test_infeasible_status():
    # x >= 1 and x <= 0: Clarabel's PrimalInfeasible.
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1)
    prog.AddLinearConstraint(np.array([[1.0]]), [1.0], [np.inf], x)
    prog.AddLinearConstraint(np.array([[1.0]]), [-np.inf], [0.0], x)
    prog.AddLinearCost([1.0], 0.0, x)
    r = solve_with_clarabel(prog)
    assert r.status == "PrimalInfeasible"
    assert r.solution_result == SolutionResult.kInfeasibleConstraints
    assert not r.is_success()


def test_unknown_setting_named():
    prog = MathematicalProgram()
    prog.NewContinuousVariables(1)
    with pytest.raises(ValueError, match="no_such_setting"):
        solve_with_clarabel(prog, {"no_such_setting": 1})


def test_synthesis_default_is_the_adapter_and_agrees_with_drake():
    # The two-oscillator LPV model through the public entry point: the
    # default "clarabel" (this adapter, faer) and Drake's ClarabelSolver
    # ("clarabel-drake") solve the same LMIs to the same optimum.
    from drake_sparse.lmi.synthesis import solve_sparse_lmi
    from drake_sparse.solvers.registry import available_solvers

    assert {"clarabel", "clarabel-drake"} <= set(available_solvers())
    model = two_oscillators(damping=0.1)
    for norm, g0 in (("hinf", 2.0), ("h2", 3.0)):
        a, b = (solve_sparse_lmi(model, norm=norm, gamma0=g0, gamma_ub=50.0,
                                 solver=s)
                for s in ("clarabel", "clarabel-drake"))
        assert a.solver == "clarabel" and b.solver == "clarabel-drake"
        assert a.objective == pytest.approx(b.objective, rel=1e-6)
        np.testing.assert_allclose(a.gammas, b.gammas, rtol=1e-5,
                                   atol=1e-7)


def test_drake_clarabel_guard_refuses_abort_inputs():
    # Handed to Drake's bundled Clarabel this program aborts the
    # interpreter; the solve step refuses it instead.
    from drake_sparse.solvers.contract import Outcome
    from drake_sparse.solvers.registry import get_solver, merged_options

    prog = _tridiagonal_program(1e24)
    assert "beyond Clarabel's infinity" in clarabel_direct.drake_abort_risk(
        prog)
    assert clarabel_direct.drake_abort_risk(_tridiagonal_program(1.0)) is None
    v = prog.decision_variables()
    r = get_solver("clarabel-drake").solve(
        prog, v, merged_options("clarabel-drake", None))
    assert r.x is None and r.solution_result == SolutionResult.kInvalidInput
    assert r.outcome is Outcome.FAILED
    assert "not handed to Drake's Clarabel" in r.status
