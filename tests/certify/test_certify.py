"""Tests of drake_sparse.certify.certify: norms against references computed
here,
and certificates that pass on LMI designs and fail on broken ones."""

import json
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
from conftest import two_oscillators

from drake_sparse.certify.certificate import (
    Certificate,
    check_record,
    design_fingerprints,
)
from drake_sparse.certify.certify import certify_design
from drake_sparse.certify.norms import h2_norm, hinf_norm
from drake_sparse.model.lpv import AffineLpvModel

# ------------------------------------------------------------- helpers --


def second_order(zeta, wn):
    """wn^2 / (s^2 + 2 zeta wn s + wn^2): unit DC gain."""
    A = np.array([[0.0, 1.0], [-wn**2, -2.0 * zeta * wn]])
    B = np.array([[0.0], [wn**2]])
    C = np.array([[1.0, 0.0]])
    return A, B, C


def random_stable(seed, n=5, m=2, p=3, with_d=True):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(p, n))
    D = 0.3 * rng.normal(size=(p, m)) if with_d else np.zeros((p, m))
    return A, B, C, D


def sigma_max(A, B, C, D, w):
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return np.linalg.norm(G, 2)


def sweep_peak(A, B, C, D):
    """Dense log sweep, then a bounded scalar search around the best point."""
    w = np.concatenate([[0.0], np.logspace(-3, 3, 20001)])
    s = np.array([sigma_max(A, B, C, D, x) for x in w])
    k = int(np.argmax(s))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    res = scipy.optimize.minimize_scalar(
        lambda x: -sigma_max(A, B, C, D, x), bounds=(lo, hi),
        method="bounded", options={"xatol": 1e-12},
    )
    return max(s.max(), -res.fun, np.linalg.norm(D, 2))


def solve_lmis_cvxpy(model, norm, gamma0, gamma_ub, actuators):
    """Theorem 1/2 written directly in cvxpy (independent of synthesis.py).

    Non-strict LMIs (<= 0): the optimum sits on the boundary up to
    Clarabel's accuracy, which exercises the certificate's LMI tolerance.
    """
    cp = pytest.importorskip("cvxpy")
    nx, nu, nz, p = model.nx, model.nu, model.nz, model.num_params
    act = list(actuators)
    X = cp.Variable((nx, nx), symmetric=True)
    Ws = [cp.Variable((len(act), nx)) for _ in range(1 + p)]
    g = cp.Variable(len(act))
    Z = cp.Variable((nz, nz), symmetric=True) if norm == "h2" else None
    S = np.zeros((nu, len(act)))
    S[act, range(len(act))] = 1.0
    cons = [g <= gamma_ub]
    for rho in model.vertices():
        m = model.evaluate(rho)
        Wr = Ws[0] + sum(rho[j] * Ws[1 + j] for j in range(p))
        M = m.A @ X + m.Bu @ (S @ Wr)
        He = M + M.T
        CX = m.Cz @ X + m.Du @ (S @ Wr)
        if norm == "hinf":
            nw = m.Bw.shape[1]
            L = cp.bmat([
                [He, m.Bw, CX.T],
                [m.Bw.T, -gamma0 * np.eye(nw), m.Dw.T],
                [CX, m.Dw, -gamma0 * np.eye(nz)],
            ])
        else:
            L = cp.bmat([[-Z, CX], [CX.T, -X]])
        cons.append(0.5 * (L + L.T) << 0)
        G = He + m.Bw @ m.Bw.T
        cons.append(0.5 * (G + G.T) << 0)
        for k in range(len(act)):
            Lk = cp.bmat([
                [cp.reshape(-g[k], (1, 1), order="C"), Wr[k:k + 1, :]],
                [Wr[k:k + 1, :].T, -X],
            ])
            cons.append(0.5 * (Lk + Lk.T) << 0)
    if norm == "h2":
        cons.append(cp.trace(Z) <= gamma0**2)
    prob = cp.Problem(cp.Minimize(cp.sum(g)), cons)
    prob.solve(solver="CLARABEL")
    assert prob.status == "optimal", prob.status
    W = np.zeros((1 + p, nu, nx))
    for j in range(1 + p):
        W[j][act] = Ws[j].value
    gammas = np.zeros(nu)
    gammas[act] = g.value
    return {
        "X": X.value, "W": W, "gammas": gammas,
        "Z": None if Z is None else Z.value, "actuators": act,
    }


@pytest.fixture(scope="module")
def model():
    return two_oscillators()


@pytest.fixture(scope="module", params=["hinf", "h2"])
def lmi_design(request, model):
    norm = request.param
    gamma0 = 2.0
    return norm, gamma0, solve_lmis_cvxpy(model, norm, gamma0, 5.0, [0, 1])


# ---------------------------------------------------------------- norms --


@pytest.mark.parametrize("a", [0.1, 1.0, 7.0])
def test_first_order_closed_form(a):
    # 1/(s + a): peak at w = 0 is 1/a; ||G||_2^2 = int e^{-2at} dt = 1/(2a).
    A, B, C = [[-a]], [[1.0]], [[1.0]]
    assert hinf_norm(A, B, C) == pytest.approx(1.0 / a, rel=1e-6)
    assert hinf_norm(A, B, C) >= 1.0 / a  # an upper bound by construction
    assert h2_norm(A, B, C) == pytest.approx(1.0 / math.sqrt(2 * a),
                                             rel=1e-12)


@pytest.mark.parametrize("zeta", [0.5, 0.1, 0.01, 1e-4])
def test_second_order_resonance_peak(zeta):
    # |G(jw)| peaks at w = wn sqrt(1 - 2 zeta^2) with value
    # 1 / (2 zeta sqrt(1 - zeta^2)) (standard result, zeta < 1/sqrt(2)).
    A, B, C = second_order(zeta, 3.0)
    peak = 1.0 / (2.0 * zeta * math.sqrt(1.0 - zeta**2))
    assert hinf_norm(A, B, C, rtol=1e-9) == pytest.approx(peak, rel=1e-8)
    # H2: ||G||_2^2 = wn / (4 zeta) for this normalisation.
    assert h2_norm(A, B, C) == pytest.approx(math.sqrt(3.0 / (4 * zeta)),
                                             rel=1e-9)


def test_second_order_without_peak():
    # zeta >= 1/sqrt(2): |G(jw)| is maximal at w = 0, value 1.
    A, B, C = second_order(0.9, 2.0)
    assert hinf_norm(A, B, C) == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_hinf_matches_dense_frequency_sweep(seed):
    A, B, C, D = random_stable(seed)
    ref = sweep_peak(A, B, C, D)
    val = hinf_norm(A, B, C, D, rtol=1e-9)
    # The sweep is a lower bound; the bisection result an upper bound.
    assert val >= ref * (1 - 1e-9)
    assert val == pytest.approx(ref, rel=1e-7)


@pytest.mark.parametrize("seed", [0, 4])
def test_h2_matches_impulse_response_integral(seed):
    # ||G||_2^2 = int_0^inf ||C e^{At} B||_F^2 dt (impulse response energy),
    # integrated numerically with adaptive quadrature.
    A, B, C, _ = random_stable(seed, with_d=False)
    decay = -np.max(np.linalg.eigvals(A).real)
    T = 60.0 / decay  # e^{-2 decay T} is negligible
    val, _ = scipy.integrate.quad(
        lambda t: np.sum((C @ scipy.linalg.expm(A * t) @ B) ** 2), 0.0, T,
        limit=400, epsabs=1e-12, epsrel=1e-10,
    )
    assert h2_norm(A, B, C) == pytest.approx(math.sqrt(val), rel=1e-6)


def test_norms_of_unstable_marginal_and_zero_systems():
    B, C = [[1.0], [0.0]], [[1.0, 0.0]]
    oscillator = [[0.0, 1.0], [-1.0, 0.0]]  # marginally stable
    unstable = [[0.1, 0.0], [0.0, -1.0]]
    for A in (oscillator, unstable):
        assert hinf_norm(A, B, C) == math.inf
        assert h2_norm(A, B, C) == math.inf
    # Feedthrough makes the H2 norm infinite but not the H-infinity norm.
    assert h2_norm([[-1.0]], [[1.0]], [[1.0]], [[0.5]]) == math.inf
    # 1/(s+1) + 0.5: peak 1.5 at w = 0.
    assert hinf_norm([[-1.0]], [[1.0]], [[1.0]], [[0.5]]) == pytest.approx(
        1.5, rel=1e-6)
    # Unobservable input: G = 0.
    assert hinf_norm([[-1.0]], [[1.0]], [[0.0]]) == 0.0
    assert h2_norm([[-1.0]], [[1.0]], [[0.0]]) == 0.0


def test_norm_shape_validation():
    with pytest.raises(ValueError, match="A must be a square"):
        hinf_norm(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="B must have shape"):
        hinf_norm(-np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
    with pytest.raises(ValueError, match="C must have shape"):
        h2_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="D must have shape"):
        hinf_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)),
                  np.ones((2, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        h2_norm([[np.nan]], [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="rtol"):
        hinf_norm([[-1.0]], [[1.0]], [[1.0]], rtol=0.0)


# ---------------------------------------------------------- certificate --


def test_certificate_passes_on_lmi_design(model, lmi_design):
    norm, gamma0, d = lmi_design
    cert = certify_design(model, norm=norm, gamma0=gamma0, gamma_ub=5.0,
                          **d)
    assert cert.passed, cert.failures
    mg = cert.margins
    # 2 vertices + 64 interior samples.
    assert (mg["num_vertices"], mg["num_samples"], mg["num_points"]) == (
        2, 64, 66)
    assert mg["min_eig_X"] > 0
    assert mg["max_closed_loop_real_part"] < 0
    assert mg["performance_ratio"] <= 1 + 1e-6
    # The LMIs are affine in rho: the interior is no worse than the vertices
    # (lambda_max is convex), up to rounding.
    for fam, v in mg["lmi_max_eigenvalue_samples"].items():
        assert v <= max(mg["lmi_max_eigenvalue"][fam], 0.0) + 1e-9
    # Per-actuator H2 bound and the pruned actuators' exact zeros.
    for i in (0, 1):
        assert mg["actuator_h2_ratio"][i] <= 1 + 1e-6
    assert mg["actuator_h2_norm"][2] == 0.0 and mg["actuator_h2_norm"][3] == 0
    assert mg["actuator_h2_ratio"][2] is None
    if norm == "h2":
        # At the H2 optimum the actuator bounds are tight: the certificate
        # measures ||G_{w->u_i}|| = sqrt(gamma_i) to solver accuracy.
        assert mg["actuator_h2_ratio"][0] == pytest.approx(1.0, abs=1e-4)


def test_certificate_passes_on_synthesis_design(model):
    from drake_sparse.lmi import synthesis
    sol = synthesis.solve_sparse_lmi(model, norm="hinf", gamma0=2.0,
                                     gamma_ub=5.0, actuators=[0, 1])
    cert = certify_design(model, norm="hinf", gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z,
                          actuators=sol.actuators, gamma_ub=5.0)
    assert cert.passed, cert.failures


def test_certificate_fails_when_gains_are_scaled(model, lmi_design):
    norm, gamma0, d = lmi_design
    bad = dict(d, W=3.0 * d["W"])  # K = 3 K*: bounds no longer hold
    cert = certify_design(model, norm=norm, gamma0=gamma0, **bad)
    assert not cert.passed
    text = " | ".join(cert.failures)
    assert "LMI" in text
    assert "w -> u_0" in text  # ||G_{w->u_0}|| > sqrt(gamma_0)
    assert max(cert.margins["actuator_h2_ratio"][:2]) > 1.0


def test_certificate_fails_when_gammas_too_small(model, lmi_design):
    norm, gamma0, d = lmi_design
    bad = dict(d, gammas=0.5 * d["gammas"])
    cert = certify_design(model, norm=norm, gamma0=gamma0, **bad)
    assert not cert.passed
    assert any("LMI 'actuator" in f for f in cert.failures)
    # The measured norms exceed the halved bounds (ratio about 1/sqrt(0.5)
    # times the true ratio, which is > 0.8 here).
    assert any("w -> u_" in f for f in cert.failures)
    assert cert.margins["actuator_h2_ratio"][0] > 1.0


def test_certificate_fails_when_gamma0_is_not_met(model, lmi_design):
    norm, gamma0, d = lmi_design
    # The design's closed-loop norm is above 0.9 gamma0 (measured here).
    cert = certify_design(model, norm=norm, gamma0=0.5 * gamma0, **d)
    assert not cert.passed
    assert any("norm of w -> z" in f for f in cert.failures)
    assert cert.margins["performance_ratio"] > 1.0


def test_certificate_fails_on_pruned_rows_and_gamma_ub(model, lmi_design):
    norm, gamma0, d = lmi_design
    W = d["W"].copy()
    W[0, 3, 0] = 1e-12  # actuator 3 pruned but not exactly zero
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          **dict(d, W=W), gamma_ub=1e-3)
    assert not cert.passed
    assert any("actuator 3 is pruned" in f for f in cert.failures)
    assert any("exceeds gamma_ub" in f for f in cert.failures)


def test_certificate_fails_on_indefinite_x(model, lmi_design):
    norm, gamma0, d = lmi_design
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          **dict(d, X=-d["X"]))
    assert not cert.passed
    assert "positive definite" in cert.failures[0]


def test_certificate_fails_for_unstabilised_mode(model, lmi_design):
    # Only actuator 0 kept: the undamped second mass is not stabilised.
    norm, gamma0, d = lmi_design
    W = d["W"].copy()
    W[:, 1, :] = 0.0
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          **dict(d, W=W, actuators=[0]))
    assert not cert.passed
    assert any("not Hurwitz" in f for f in cert.failures)
    # The undamped mode: real part 0 up to rounding.
    assert abs(cert.margins["max_closed_loop_real_part"]) < 1e-9


def test_certificate_on_lti_model_checks_one_point():
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    m = AffineLpvModel(A=A, Bu=B, Bw=B,
                       Cz=np.vstack([np.eye(2), np.zeros((1, 2))]),
                       Du=np.array([[0.0], [0.0], [0.1]]),
                       Dw=np.zeros((3, 1)))
    d = solve_lmis_cvxpy(m, "h2", 2.0, 100.0, [0])
    cert = certify_design(m, norm="h2", gamma0=2.0, **d)
    assert cert.passed, cert.failures
    assert cert.margins["num_points"] == 1


def test_certificate_json_round_trip(model, lmi_design):
    norm, gamma0, d = lmi_design
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          **dict(d, X=-d["X"]))
    cert2 = certify_design(model, norm=norm, gamma0=gamma0, **d)
    for c in (cert, cert2):
        text = json.dumps(c.to_dict(), allow_nan=False)  # strict JSON
        back = Certificate.from_dict(json.loads(text))
        assert back == c
    with pytest.raises(ValueError, match="margins"):
        Certificate.from_dict({"passed": True, "failures": []})


def test_certify_validates_input(model, lmi_design):
    norm, gamma0, d = lmi_design
    with pytest.raises(ValueError, match="norm must be one of"):
        certify_design(model, norm="h3", gamma0=gamma0, **d)
    with pytest.raises(ValueError, match="W must have shape"):
        certify_design(model, norm=norm, gamma0=gamma0,
                       **dict(d, W=d["W"][:, :2]))
    with pytest.raises(ValueError, match="actuators must be 0-based"):
        certify_design(model, norm=norm, gamma0=gamma0,
                       **dict(d, actuators=[0, 9]))
    with pytest.raises(ValueError, match="gamma0"):
        certify_design(model, norm=norm, gamma0=-1.0, **d)
    with pytest.raises(ValueError, match="Z is required"):
        certify_design(model, norm="h2", gamma0=gamma0, **dict(d, Z=None))


# ------------------------------------------- what the certificate says --


@pytest.mark.parametrize(
    "value, relation, threshold, tolerance, strict, passed",
    [
        (-1e-3, "<", 0.0, 1e-7, True, True),
        (0.0, "<", 0.0, 1e-7, False, True),  # on the boundary: tolerance
        (5e-8, "<", 0.0, 1e-7, False, True),
        (2e-7, "<", 0.0, 1e-7, False, False),
        (0.0, "<", 0.0, 0.0, False, False),  # no tolerance: exact
        (5.0, "<=", 5.0, 0.0, True, True),
        (5.000001, "<=", 5.0, 5e-6, False, True),
        (1e-300, ">", 0.0, 0.0, True, True),
        (0.0, ">", 0.0, 0.0, False, False),
        (0.0, "==", 0.0, 0.0, True, True),
        (1e-12, "==", 0.0, 1e-9, False, True),
        (1e-12, "==", 0.0, 0.0, False, False),
    ],
)
def test_check_record_strict_and_within_tolerance(
        value, relation, threshold, tolerance, strict, passed):
    r = check_record("c", value, relation, threshold, tolerance)
    assert (r["strict"], r["passed"]) == (strict, passed)
    assert (r["value"], r["threshold"], r["tolerance"]) == (
        value, threshold, tolerance)
    assert r["num_not_strict"] == (0 if strict else 1)


def test_margin_design_passes_every_check_strictly(model):
    # solve_sparse_lmi imposes M <= -delta I with delta = 1e-7 max(1,
    # |data|), so every LMI eigenvalue is below zero, not only within the
    # tolerance; the norms then sit strictly below their bounds.
    from drake_sparse.lmi import synthesis
    sol = synthesis.solve_sparse_lmi(model, norm="hinf", gamma0=2.0,
                                     gamma_ub=5.0, actuators=[0, 1])
    cert = certify_design(model, norm="hinf", gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z, actuators=sol.actuators,
                          gamma_ub=5.0, solver_status=sol.status,
                          num_samples=8, seed=3)
    assert cert.passed, cert.failures
    assert cert.num_within_tolerance == 0
    assert cert.num_strict == len(cert.checks)
    names = [c["name"] for c in cert.checks]
    # X (2), pruned rows, gamma_ub, gamma_i > 0, 4 LMI families (bounded
    # real, gramian, actuators 0 and 1), Hurwitz, w -> z, w -> u_0, u_1.
    assert len(names) == 13, names
    for c in cert.checks:
        if c["name"].startswith("LMI"):
            assert c["value"] < 0 and c["threshold"] == 0
            assert c["num_points"] == 10 and c["num_not_strict"] == 0
            assert 0 < c["tolerance"] <= 1e-7 * 1e3
    perf = next(c for c in cert.checks if "w -> z" in c["name"])
    assert perf["value"] == cert.margins["performance_norm"]
    assert (perf["threshold"], perf["tolerance"]) == (2.0, 2.0 * 1e-6)
    assert cert.solver_status == sol.status and cert.seed == 3
    assert cert.gamma_ub == 5.0
    assert cert.fingerprints == design_fingerprints(
        model, X=sol.X, W=sol.W, gammas=sol.gammas)


def test_check_passed_only_within_tolerance_is_reported(model):
    # Theorem 2's tr(Z) < gamma0^2 made to fail strictly by 5e-8 relative
    # (< lmi_rtol = 1e-7): the certificate passes, and says that this one
    # check held only within its tolerance.
    from drake_sparse.lmi import synthesis
    sol = synthesis.solve_sparse_lmi(model, norm="h2", gamma0=2.0,
                                     gamma_ub=5.0, actuators=[0, 1])
    tr = float(np.trace(sol.Z))
    gamma0 = math.sqrt(tr * (1 - 5e-8))
    cert = certify_design(model, norm="h2", gamma0=gamma0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z, actuators=sol.actuators,
                          num_samples=4)
    assert cert.passed, cert.failures
    loose = [c for c in cert.checks if c["passed"] and not c["strict"]]
    assert [c["name"] for c in loose] == ["trace(Z) < gamma0^2"]
    c = loose[0]
    assert c["value"] == tr
    assert c["threshold"] == pytest.approx(tr * (1 - 5e-8), rel=1e-15)
    assert c["tolerance"] == pytest.approx(1e-7 * gamma0**2, rel=1e-15)
    assert cert.num_within_tolerance == 1
    assert cert.num_strict == len(cert.checks) - 1
    # 1e-7 beyond the bound: now it fails, with the same record.
    gamma0 = math.sqrt(tr * (1 - 2e-7))
    cert = certify_design(model, norm="h2", gamma0=gamma0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z, actuators=sol.actuators,
                          num_samples=4)
    assert not cert.passed
    assert any("LMI 'trace'" in f for f in cert.failures)


def test_reduced_accuracy_solve_is_noted(model, lmi_design):
    norm, gamma0, d = lmi_design
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          solver_status="AlmostSolved", **d)
    assert cert.solver_status == "AlmostSolved"
    assert cert.full_accuracy_solve is False
    assert any("'AlmostSolved', not full accuracy" in n for n in cert.notes)
    cert = certify_design(model, norm=norm, gamma0=gamma0,
                          solver_status="Solved", **d)
    assert cert.full_accuracy_solve is True and not any(
        "full accuracy" in n for n in cert.notes)
    assert certify_design(model, norm=norm, gamma0=gamma0,
                          **d).full_accuracy_solve is None


def test_old_certificate_dict_is_still_readable(model, lmi_design):
    # A certificate written before checks/solver_status/fingerprints/seed/
    # gamma_ub were kept reads with their empty defaults.
    norm, gamma0, d = lmi_design
    full = certify_design(model, norm=norm, gamma0=gamma0, **d).to_dict()
    old = {k: full[k] for k in ("passed", "failures", "margins", "norm",
                                "gamma0", "actuators", "tolerances",
                                "notes")}
    back = Certificate.from_dict(json.loads(json.dumps(old)))
    assert back.passed and back.checks == [] and back.fingerprints == {}
    assert (back.solver_status, back.seed, back.gamma_ub) == (None, 0, None)
    with pytest.raises(ValueError, match="'checks'"):
        Certificate.from_dict({**full, "checks": [{"name": "x"}]})
    with pytest.raises(ValueError, match="'fingerprints'"):
        Certificate.from_dict({**full, "fingerprints": {"X": 1}})
