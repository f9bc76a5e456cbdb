"""Tests of drake_sparse.lmi.synthesis (Theorems 1 and 2 as LMIs).

Every reference is computed here by other means: the LQR Riccati equation
(H2 optimum), a bisection on the state-feedback H-infinity Riccati equation
(H-infinity optimum), Lyapunov equations (closed-loop H2 norms) and a
Hamiltonian bisection (closed-loop H-infinity norms), all with scipy.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.solvers import ClarabelSolver, ScsSolver, SolverOptions

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    SolverFailureError,
    SolverUnavailableError,
)
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.lmi.solution import LmiSolution
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.solvers.registry import available_solvers

# Relative tolerance of the LMI optima against the Riccati references: the
# LMI margins (1e-6 relative) and Clarabel's 1e-8 tolerances are far below.
RTOL_OPT = 1e-3

# ------------------------------------------------------------- helpers --


def random_plant(seed=3, nx=4, nu=2, nw=2, r=0.5, bw=0.1):
    """A random stabilisable plant, z = [x; r u] (so Cz^T Du = 0).

    ``bw`` scales Bw so that the optimal H-infinity level is below 1, where
    Theorem 1's Gramian bound He(AX + Bu W) + Bw Bw^T < 0 is implied by the
    bounded-real LMI (above 1 it is an extra constraint and Theorem 1's
    optimum exceeds the Riccati one).
    """
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    Bu = rng.normal(size=(nx, nu))
    Bw = bw * rng.normal(size=(nx, nw))
    Cz = np.vstack([np.eye(nx), np.zeros((nu, nx))])
    Du = np.vstack([np.zeros((nx, nu)), r * np.eye(nu)])
    # Stabilisable: PBH rank test at every unstable eigenvalue.
    for lam in np.linalg.eigvals(A):
        if lam.real >= 0:
            M = np.hstack([A - lam * np.eye(nx), Bu])
            assert np.linalg.matrix_rank(M) == nx
    return A, Bu, Bw, Cz, Du


def lti_model(seed=3, **kw):
    A, Bu, Bw, Cz, Du = random_plant(seed, **kw)
    return AffineLpvModel(A=A, Bu=Bu, Bw=Bw, Cz=Cz, Du=Du,
                          Dw=np.zeros((Cz.shape[0], Bw.shape[1])))


def lpv_model(seed=5, nu=2):
    """Two parameters entering A (rank one each), rho in [0, 1] x [-1, 1]."""
    A, Bu, Bw, Cz, Du = random_plant(seed, nx=3, nu=nu, nw=1)
    rng = np.random.default_rng(seed + 100)
    A1 = 0.5 * np.outer(rng.normal(size=3), rng.normal(size=3))
    A2 = 0.5 * np.outer(rng.normal(size=3), rng.normal(size=3))
    return AffineLpvModel(
        A=[A, A1, A2], Bu=Bu, Bw=Bw, Cz=Cz, Du=Du,
        Dw=np.zeros((Cz.shape[0], 1)), rho_lower=[0.0, -1.0],
        rho_upper=[1.0, 1.0],
    )


def lqr_h2_optimum(m):
    """sqrt(trace(Bw^T P Bw)), P the LQR Riccati solution, Q = Cz^T Cz."""
    f = m.evaluate()
    assert np.allclose(f.Cz.T @ f.Du, 0.0)
    P = scipy.linalg.solve_continuous_are(f.A, f.Bu, f.Cz.T @ f.Cz,
                                          f.Du.T @ f.Du)
    return math.sqrt(np.trace(f.Bw.T @ P @ f.Bw))


def _stabilising_solution_exists(f, g):
    """A^T P + P A + P (Bw Bw^T/g^2 - Bu R^-1 Bu^T) P + Q = 0, P >= 0."""
    n = f.A.shape[0]
    R = f.Du.T @ f.Du
    S = f.Bw @ f.Bw.T / g**2 - f.Bu @ np.linalg.solve(R, f.Bu.T)
    H = np.block([[f.A, S], [-f.Cz.T @ f.Cz, -f.A.T]])
    if np.min(np.abs(np.linalg.eigvals(H).real)) < 1e-10:
        return False  # eigenvalues on the imaginary axis
    _, U, sdim = scipy.linalg.schur(H, sort="lhp")
    if sdim != n:
        return False
    U1, U2 = U[:n, :n], U[n:, :n]
    if np.linalg.cond(U1) > 1e12:
        return False
    P = U2 @ np.linalg.inv(U1)
    P = 0.5 * (P + P.T)
    return bool(np.min(np.linalg.eigvalsh(P)) > -1e-9)


def hinf_riccati_optimum(m):
    """The optimal state-feedback H-infinity level, by bisection."""
    f = m.evaluate()
    lo, hi = 1e-6, 1.0
    while not _stabilising_solution_exists(f, hi):
        lo, hi = hi, 2 * hi
    while hi / lo > 1 + 1e-10:
        mid = math.sqrt(lo * hi)
        if _stabilising_solution_exists(f, mid):
            hi = mid
        else:
            lo = mid
    return hi


def h2_norm(A, B, C):
    """Closed-loop H2 norm from a Lyapunov equation (inf if unstable)."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return math.inf
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return math.sqrt(max(np.trace(C @ P @ C.T), 0.0))


def hinf_norm(A, B, C):
    """H-infinity norm (D = 0) by Hamiltonian bisection (inf if unstable):
    ||G|| < g iff [[A, B B^T / g^2], [-C^T C, -A^T]] has no eigenvalue on
    the imaginary axis."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return math.inf

    def below(g):
        H = np.block([[A, B @ B.T / g**2], [-C.T @ C, -A.T]])
        return np.min(np.abs(np.linalg.eigvals(H).real)) > 1e-9

    w = np.logspace(-3, 3, 400)
    n = A.shape[0]
    lo = max(np.linalg.norm(C @ np.linalg.solve(1j * x * np.eye(n) - A, B),
                            2) for x in w)
    hi = 2 * lo + 1e-12
    while not below(hi):
        hi *= 2
    while hi / lo > 1 + 1e-9:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if below(mid) else (mid, hi)
    return hi


def closed_loop_norms(m, sol, rho):
    """(norm w->z, [H2 norm w->u_i]) of the design frozen at rho."""
    r = np.asarray(rho, dtype=float)
    K = sol.gain(r if sol.W.shape[0] > 1 else ())
    f = m.evaluate(r)
    Acl, Bw, Ccl, _ = f.closed_loop(K)
    perf = hinf_norm(Acl, Bw, Ccl) if sol.norm == "hinf" else \
        h2_norm(Acl, Bw, Ccl)
    per_act = [h2_norm(Acl, Bw, K[i:i + 1]) for i in range(m.nu)]
    return perf, per_act


def sym_form_model(m):
    """The paper's sym(.) = (.)/2 + (.)^T/2 in place of He: the LMIs of the
    model with A/2 and Bu/2 (sym(AX + Bu W) = He(A X/2 + Bu W/2))."""
    return AffineLpvModel(A=list(m.A / 2), Bu=list(m.Bu / 2),
                          Bw=list(m.Bw), Cz=list(m.Cz), Du=list(m.Du),
                          Dw=list(m.Dw), rho_lower=m.rho_lower,
                          rho_upper=m.rho_upper)


# ------------------------------------------------ optima vs Riccati --


def test_h2_optimum_equals_lqr():
    m = lti_model()
    ref = lqr_h2_optimum(m)
    got = minimum_gamma0(m, norm="h2", gamma_ub=math.inf)
    np.testing.assert_allclose(got, ref, rtol=RTOL_OPT)
    # A design just above the optimum: its closed loop (Lyapunov, not the
    # LMI) meets the bound and is within 1% of the optimum.
    sol = solve_sparse_lmi(m, norm="h2", gamma0=1.01 * ref, gamma_ub=1e6)
    perf, _ = closed_loop_norms(m, sol, ())
    assert ref * (1 - 1e-6) <= perf < 1.01 * ref


def test_hinf_optimum_equals_riccati_bisection():
    m = lti_model()
    ref = hinf_riccati_optimum(m)
    got = minimum_gamma0(m, norm="hinf", gamma_ub=math.inf)
    np.testing.assert_allclose(got, ref, rtol=RTOL_OPT)
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=1.01 * ref, gamma_ub=1e6)
    perf, _ = closed_loop_norms(m, sol, ())
    assert ref * (1 - 1e-6) <= perf < 1.01 * ref


def test_he_form_is_the_bounded_real_lemma_and_sym_form_is_not():
    """The paper's sym (with 1/2) is the LMI of the model with A/2, Bu/2.

    Its minimum gamma0 is twice the Riccati optimum (H-infinity) and sqrt(2)
    times the LQR optimum (H2): its gamma0 is not the closed-loop norm it
    certifies. The He form gives the optimum itself (tests above) and a
    bound that the closed loop reaches.
    """
    m = lti_model()
    hinf_ref, h2_ref = hinf_riccati_optimum(m), lqr_h2_optimum(m)
    ms = sym_form_model(m)
    g_sym = minimum_gamma0(ms, norm="hinf", gamma_ub=math.inf)
    np.testing.assert_allclose(g_sym, 2 * hinf_ref, rtol=RTOL_OPT)
    h_sym = minimum_gamma0(ms, norm="h2", gamma_ub=math.inf)
    np.testing.assert_allclose(h_sym, math.sqrt(2) * h2_ref, rtol=RTOL_OPT)
    # A design of the sym form at 1.01 x its own minimum: the closed loop of
    # the real plant has about half that norm, i.e. sym's gamma0 is off by
    # the factor 2 that He(M) = M + M^T removes.
    sol = solve_sparse_lmi(ms, norm="hinf", gamma0=1.01 * g_sym,
                           gamma_ub=1e6)
    perf, _ = closed_loop_norms(m, sol, ())
    assert perf < 0.51 * sol.gamma0


# ------------------------------------------------ LPV frozen checks --


@pytest.mark.parametrize("norm", ["hinf", "h2"])
@pytest.mark.parametrize("scheduled", [True, False])
def test_lpv_frozen_closed_loops_respect_the_bounds(norm, scheduled):
    m = lpv_model()
    gmin = minimum_gamma0(m, norm=norm, gamma_ub=50.0, scheduled=scheduled)
    sol = solve_sparse_lmi(m, norm=norm, gamma0=1.2 * gmin, gamma_ub=50.0,
                           scheduled=scheduled)
    assert isinstance(sol, LmiSolution)
    assert sol.W.shape == ((3 if scheduled else 1), m.nu, m.nx)
    assert np.all(sol.gammas > 0) and np.all(sol.gammas <= 50.0)
    assert np.min(np.linalg.eigvalsh(sol.X)) > 0
    if norm == "h2":
        assert sol.Z.shape == (m.nz, m.nz)
        assert np.trace(sol.Z) < sol.gamma0**2
        # Theorem 2's output LMI as written, with the constant Z returned.
        for rho in m.vertices():
            f = m.evaluate(rho)
            Wr = sol.W[0] + (np.tensordot(rho, sol.W[1:], axes=1)
                             if scheduled else 0.0)
            F = f.Cz @ sol.X + f.Du @ Wr
            L = np.block([[-sol.Z, F], [F.T, -sol.X]])
            assert np.max(np.linalg.eigvalsh(L)) < 0
    rhos = np.vstack([m.vertices(), m.sample(12, seed=1)])
    for rho in rhos:
        perf, per_act = closed_loop_norms(m, sol, rho)
        # Frozen-rho norms, computed without the LMI, meet the certified
        # bounds (the LMIs hold strictly, so no tolerance is needed).
        assert perf < sol.gamma0, (rho, perf)
        for i in range(m.nu):
            assert per_act[i] < math.sqrt(sol.gammas[i]), (rho, i)


def test_h2_without_u_in_z():
    """z = x (Du = 0): Theorem 2's output LMI does not depend on rho (one
    copy) and the congruence leaves [[-Z + Cz X Cz^T, 0], [0, -X]]."""
    full = lpv_model()
    nx = full.nx
    m = AffineLpvModel(A=list(full.A), Bu=list(full.Bu), Bw=list(full.Bw),
                       Cz=np.eye(nx), Du=np.zeros((nx, full.nu)),
                       Dw=np.zeros((nx, full.nw)), rho_lower=full.rho_lower,
                       rho_upper=full.rho_upper)
    gmin = minimum_gamma0(m, norm="h2", gamma_ub=20.0)
    sol = solve_sparse_lmi(m, norm="h2", gamma0=1.2 * gmin, gamma_ub=20.0)
    for rho in np.vstack([m.vertices(), m.sample(8, seed=3)]):
        perf, per_act = closed_loop_norms(m, sol, rho)
        assert perf < sol.gamma0
        assert all(per_act[i] < math.sqrt(sol.gammas[i]) for i in range(2))
    # Theorem 2's LMI as written holds at the returned Z (constant).
    for rho in m.vertices():
        f = m.evaluate(rho)
        F = f.Cz @ sol.X + f.Du @ (sol.W[0] + np.tensordot(rho, sol.W[1:],
                                                            axes=1))
        L = np.block([[-sol.Z, F], [F.T, -sol.X]])
        assert np.max(np.linalg.eigvalsh(L)) < 0


def test_selected_actuators_only():
    # Three candidate actuators; {1, 2} suffices (actuator 0 alone, or with
    # either other one, does not: checked when writing the test).
    m = lpv_model(nu=3)
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=0.2, gamma_ub=50.0,
                           actuators=[2, 1], weights=[2.0, 3.0])
    assert sol.actuators == [1, 2]
    assert np.all(sol.W[:, 0, :] == 0.0) and sol.gammas[0] == 0.0
    # A short weights vector follows the order of `actuators`: alpha_2 = 2,
    # alpha_1 = 3.
    np.testing.assert_allclose(
        sol.objective, 3.0 * sol.gammas[1] + 2.0 * sol.gammas[2],
        rtol=1e-12)
    # Variables: X (6), rows 1, 2 of W_0..W_2 (18), gamma_1, gamma_2 (2)
    # and their Gram bounds G_a (3 x 3 symmetric, 2 x 6): no slack matrices.
    assert sol.num_variables == 6 + 18 + 2 + 12
    for rho in np.vstack([m.vertices(), m.sample(5, seed=2)]):
        perf, per_act = closed_loop_norms(m, sol, rho)
        assert perf < 0.2 and per_act[0] == 0.0
    # Weights of full length are accepted as well.
    sol2 = solve_sparse_lmi(m, norm="hinf", gamma0=0.2, gamma_ub=50.0,
                            actuators=[1, 2], weights=[7.0, 3.0, 2.0])
    np.testing.assert_allclose(sol2.gammas, sol.gammas, rtol=1e-3)


def test_lti_model_gives_one_gain_and_counts():
    m = lti_model()
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=3.0, gamma_ub=1e3,
                           solver="clarabel")
    assert sol.W.shape == (1, m.nu, m.nx)
    # X (10), W (8), gamma (2).
    assert sol.num_variables == 10 + 8 + 2
    # One bounded-real LMI, one per-actuator LMI each; the Gramian bound is
    # imposed as gamma0 > 1 (it is implied only for gamma0 <= 1).
    assert sol.num_lmi_constraints == 1 + 1 + 2
    assert sol.solver == "clarabel" and sol.status in ("Solved",
                                                       "AlmostSolved")
    assert sol.solver_time > 0 and sol.wall_time >= sol.solver_time
    assert sol.iterations > 0 and sol.scaling == 1.0


# ------------------------------------------------------------- errors --


def test_infeasible_gamma0_reports_the_feasible_one():
    m = lti_model()
    g_min = minimum_gamma0(m, norm="hinf", gamma_ub=20.0)
    with pytest.raises(InfeasibleSpecificationError) as info:
        solve_sparse_lmi(m, norm="hinf", gamma0=0.8 * g_min, gamma_ub=20.0)
    e = info.value
    assert isinstance(e, ValueError)
    assert e.bound == "gamma0" and e.requested == pytest.approx(0.8 * g_min)
    np.testing.assert_allclose(e.feasible_gamma0, g_min, rtol=1e-3)
    assert "gamma0" in str(e) and f"{e.feasible_gamma0:.6g}" in str(e)
    # H2 too.
    h_min = minimum_gamma0(m, norm="h2", gamma_ub=20.0)
    with pytest.raises(InfeasibleSpecificationError) as info:
        solve_sparse_lmi(m, norm="h2", gamma0=0.9 * h_min, gamma_ub=20.0)
    np.testing.assert_allclose(info.value.feasible_gamma0, h_min, rtol=1e-3)


def test_infeasible_gamma_ub():
    """dx = x + u + w: stabilising u = -k x (k > 1) gives
    ||G_{w->u}||_2^2 = k^2 / (2 (k - 1)) >= 2 (at k = 2), so gamma_ub < 2
    admits no design, whatever gamma0."""
    one = np.ones((1, 1))
    m = AffineLpvModel(A=one, Bu=one, Bw=one, Cz=np.array([[1.0], [0.0]]),
                       Du=np.array([[0.0], [1.0]]), Dw=np.zeros((2, 1)))
    with pytest.raises(InfeasibleSpecificationError) as info:
        solve_sparse_lmi(m, norm="hinf", gamma0=100.0, gamma_ub=1.9)
    assert info.value.bound == "gamma_ub"
    assert info.value.feasible_gamma0 is None
    assert "gamma_ub" in str(info.value)
    with pytest.raises(InfeasibleSpecificationError):
        minimum_gamma0(m, norm="h2", gamma_ub=1.9)
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=100.0, gamma_ub=2.2)
    assert 2.0 < sol.gammas[0] <= 2.2


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"norm": "hinfinity"}, "norm"),
        ({"gamma0": 0.0}, "gamma0"),
        ({"gamma0": -1.0}, "gamma0"),
        ({"gamma0": math.nan}, "gamma0"),
        ({"gamma0": math.inf}, "gamma0"),
        ({"gamma0": "big"}, "gamma0"),
        ({"gamma_ub": 0.0}, "gamma_ub"),
        ({"gamma_ub": math.nan}, "gamma_ub"),
        ({"weights": [1.0, 2.0, 3.0]}, "weights"),
        ({"weights": [1.0, -2.0]}, "weights"),
        ({"weights": [1.0, math.inf]}, "weights"),
        ({"actuators": [0, 2]}, "actuators"),
        ({"actuators": [1, 1]}, "actuators"),
        ({"actuators": [0.5]}, "actuators"),
        # (A bool was accepted before lmi_args used spec.validate_actuators.)
        ({"actuators": [True]}, "actuators"),
        ({"actuators": ["1"]}, "actuators"),
        ({"scheduled": "yes"}, "scheduled"),
        ({"solver_options": 3}, "solver_options"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, name):
    m = lti_model()
    args = dict(norm="hinf", gamma0=3.0, gamma_ub=10.0) | kwargs
    with pytest.raises(ValueError, match=name):
        solve_sparse_lmi(m, **args)


def test_bad_models():
    with pytest.raises(ValueError, match="model"):
        solve_sparse_lmi("wing", norm="h2", gamma0=1.0, gamma_ub=1.0)
    A, Bu, Bw, Cz, Du = random_plant()
    m = AffineLpvModel(A=A, Bu=Bu, Bw=Bw, Cz=Cz, Du=Du,
                       Dw=np.ones((Cz.shape[0], Bw.shape[1])))
    with pytest.raises(ValueError, match="Dw"):
        solve_sparse_lmi(m, norm="h2", gamma0=10.0, gamma_ub=10.0)
    # Bu depending on rho: a scheduled W would make the LMIs quadratic in
    # rho; a robust W is fine.
    m = AffineLpvModel(A=A, Bu=[Bu, 0.1 * Bu], Bw=Bw, Cz=Cz, Du=Du,
                       Dw=np.zeros((Cz.shape[0], Bw.shape[1])),
                       rho_lower=[0.0], rho_upper=[1.0])
    with pytest.raises(ValueError, match="scheduled"):
        solve_sparse_lmi(m, norm="hinf", gamma0=5.0, gamma_ub=1e3)
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=5.0, gamma_ub=1e3,
                           scheduled=False)
    for rho in ([0.0], [1.0], [0.5]):
        perf, _ = closed_loop_norms(m, sol, rho)
        assert perf < 5.0


def test_unknown_and_unavailable_solvers():
    avail = available_solvers()
    assert "clarabel" in avail
    with pytest.raises(SolverUnavailableError, match="clarabel") as info:
        solve_sparse_lmi(lti_model(), norm="h2", gamma0=5.0, gamma_ub=10.0,
                         solver="gurobi")
    assert isinstance(info.value, ValueError)
    assert info.value.available == avail
    if "mosek" not in avail:
        with pytest.raises(SolverUnavailableError, match="mosek"):
            minimum_gamma0(lti_model(), norm="h2", gamma_ub=10.0,
                           solver="mosek")


@pytest.mark.mosek
def test_mosek_matches_lqr():
    m = lti_model()
    got = minimum_gamma0(m, norm="h2", gamma_ub=math.inf, solver="mosek")
    np.testing.assert_allclose(got, lqr_h2_optimum(m), rtol=RTOL_OPT)
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=3.0, gamma_ub=1e3,
                           solver="mosek")
    perf, _ = closed_loop_norms(m, sol, ())
    assert perf < 3.0 and sol.solver == "mosek"


def test_solver_failure_is_reported_with_status():
    m = lti_model()
    # Two Clarabel iterations cannot converge: retried, then reported.
    with pytest.raises(SolverFailureError, match="MaxIterations") as info:
        solve_sparse_lmi(m, norm="hinf", gamma0=3.0, gamma_ub=1e3,
                         solver="clarabel", solver_options={"max_iter": 2})
    assert info.value.status == "MaxIterations"
    # The same through a pydrake SolverOptions (options for other solvers
    # are ignored).
    opts = SolverOptions()
    opts.SetOption(ClarabelSolver().solver_id(), "max_iter", 2)
    opts.SetOption(ScsSolver().solver_id(), "max_iters", 1)
    with pytest.raises(SolverFailureError, match="MaxIterations"):
        solve_sparse_lmi(m, norm="hinf", gamma0=3.0, gamma_ub=1e3,
                         solver="clarabel", solver_options=opts)


def test_solver_success_with_violated_lmis_is_a_failure():
    """SCS at a loose tolerance reports success at a point that misses the
    LMIs; the numpy check catches it."""
    m = lti_model()
    with pytest.raises(SolverFailureError, match="violates"):
        solve_sparse_lmi(m, norm="hinf", gamma0=3.0, gamma_ub=1e3,
                         solver="scs",
                         solver_options={"eps_abs": 1e-1, "eps_rel": 1e-1})


def test_other_solvers_agree_with_clarabel():
    """CSDP (interior point) to 1e-3; SCS (first order) lands within 2% of
    the optimum at the tolerances set here (measured: 1.0% for H2)."""
    m = lti_model()
    for norm in ("h2", "hinf"):
        ref = minimum_gamma0(m, norm=norm, gamma_ub=math.inf)
        for name, rtol in (("csdp", 1e-3), ("scs", 2e-2)):
            if name not in available_solvers():
                continue
            got = minimum_gamma0(m, norm=norm, gamma_ub=math.inf,
                                 solver=name)
            # Every solver's answer is checked to satisfy the LMIs, so it
            # can only be above the optimum.
            assert ref * (1 - 1e-6) <= got <= ref * (1 + rtol), (name, norm)
