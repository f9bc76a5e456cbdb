"""Tests of the wing plant (wing/plant.py) and its LPV model (wing/lpv.py).

Every reference value is derived here, independently of Drake, from the
planar kinematics of a chain of uniform bars with relative joint angles
``q`` (absolute angles ``phi = cumsum(q)``): see ``_chain_mass_matrix`` and
``_chain_force_jacobian``.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.geometry import Role
from pydrake.multibody.plant import MultibodyPlant_
from pydrake.symbolic import Expression, Variable
from pydrake.systems.primitives import Linearize

from drake_sparse.wing.lpv import (
    OutputWeights,
    wing_lpv_model,
    wing_lti_model,
    wing_scheduling,
)
from drake_sparse.wing.plant import (
    MakeWingPlant,
    WingForce,
    WingForce_,
    WingParams,
    wing_plant,
    wing_sdf,
)

MODELS = Path(__file__).resolve().parents[2] / "models"


# --- Independent analytic model of the planar bar chain --------------------


def _com_jacobians(q, length):
    """d p_i / d phi for every bar's COM, p_i = (x, z), phi absolute angles.

    p_i = sum_{k<i} l (cos phi_k, sin phi_k) + (l/2)(cos phi_i, sin phi_i),
    so column k of J_i is l (-sin phi_k, cos phi_k) for k < i, half that
    for k = i and zero beyond.
    """
    n = len(q)
    phi = np.cumsum(q)
    jacs = []
    for i in range(n):
        J = np.zeros((2, n))
        for k in range(i + 1):
            arm = length if k < i else length / 2
            J[:, k] = arm * np.array([-np.sin(phi[k]), np.cos(phi[k])])
        jacs.append(J)
    return phi, jacs


def _chain_mass_matrix(q, mass, length):
    """Mass matrix in relative angles: T^T (sum m J^T J + I_c e e^T) T.

    The kinetic energy is sum_i (m |dp_i/dt|^2 + (m l^2/12) dphi_i^2) / 2
    with dphi = T dq, T the lower-triangular matrix of ones.
    """
    n = len(q)
    _, jacs = _com_jacobians(q, length)
    T = np.tril(np.ones((n, n)))
    M_phi = sum(mass * J.T @ J for J in jacs)
    M_phi = M_phi + mass * length**2 / 12 * np.eye(n)
    return T.T @ M_phi @ T


def _chain_force_jacobian(q, length):
    """B(q): column i is the generalized force of a unit normal force on bar i.

    Virtual work of f n_i at the COM of bar i, n_i = (-sin phi_i,
    cos phi_i): Q_phi = J_i^T n_i, Q_q = T^T Q_phi. Entry (j, i) is
    sum_{k=j}^{i-1} l cos(phi_k - phi_i) + l/2 for j <= i, else 0.
    """
    n = len(q)
    phi, jacs = _com_jacobians(q, length)
    T = np.tril(np.ones((n, n)))
    B = np.zeros((n, n))
    for i in range(n):
        normal = np.array([-np.sin(phi[i]), np.cos(phi[i])])
        B[:, i] = T.T @ (jacs[i].T @ normal)
    return B


def _chain_force_jacobian_cosines(q, length):
    """The same B(q) written out with cosines of absolute-angle differences."""
    n = len(q)
    phi = np.cumsum(q)
    B = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            B[j, i] = length / 2 + sum(
                length * np.cos(phi[k] - phi[i]) for k in range(j, i)
            )
    return B


def _analytic_linear_model(params):
    """(A0, Bu, M0) of the chain at rest, from the formulas above."""
    n, ell = params.num_bars, params.length
    M0 = _chain_mass_matrix(np.zeros(n), params.mass, ell)
    # B0[j, i] = l/2 + (i - j) l for j <= i (all cosines are 1 at q = 0).
    B0 = np.array(
        [
            [ell / 2 + (i - j) * ell if j <= i else 0.0 for i in range(n)]
            for j in range(n)
        ]
    )
    M0_inv = np.linalg.inv(M0)
    A0 = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-params.k1 * M0_inv, -params.damping * M0_inv],
        ]
    )
    Bu = np.vstack([np.zeros((n, n)), M0_inv @ B0])
    return A0, Bu, M0


# --- Helpers on the Drake side --------------------------------------------


class _Wing:
    """A wing Diagram with a context and its plant's subcontext."""

    def __init__(self, params=None):
        self.params = params or WingParams()
        self.n = self.params.num_bars
        self.diagram = MakeWingPlant(self.params)
        self.context = self.diagram.CreateDefaultContext()
        self.plant = wing_plant(self.diagram)
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.set(np.zeros(2 * self.n), np.zeros(self.n))

    def set(self, x, u, w=None):
        w = np.zeros(self.n) if w is None else w
        self.diagram.GetInputPort("u").FixValue(self.context, u)
        self.diagram.GetInputPort("w").FixValue(self.context, w)
        self.context.SetContinuousState(x)

    def xdot(self, x, u, w=None):
        self.set(x, u, w)
        return self.diagram.EvalTimeDerivatives(self.context).CopyToVector()

    def mass_matrix(self, q):
        self.plant.SetPositions(self.plant_context, q)
        return self.plant.CalcMassMatrix(self.plant_context)

    def bias(self, x):
        self.context.SetContinuousState(x)
        return self.plant.CalcBiasTerm(self.plant_context)


@pytest.fixture(scope="module")
def wing():
    return _Wing()


@pytest.fixture(scope="module")
def lpv():
    return wing_lpv_model(max_angle=0.5)


def _lpv_rhs(model, x, u):
    """A(rho(x)) x + Bu u with rho = q**2 (the quasi-LPV right-hand side)."""
    frozen = model.evaluate(wing_scheduling(x))
    return frozen.A @ x + frozen.Bu @ u


# --- The plant ---------------------------------------------------------------


def test_sdf_file_is_generator_output():
    text = (MODELS / "wing5.sdf").read_text()
    assert text == wing_sdf(WingParams())


def test_plant_structure(wing):
    p, n = wing.plant, wing.n
    assert wing.diagram.get_name() == "wing"
    assert p.get_name() == "plant"
    assert p.num_actuators() == 0
    assert p.num_positions() == n and p.num_velocities() == n
    assert p.is_finalized() and p.time_step() == 0.0
    np.testing.assert_array_equal(p.gravity_field().gravity_vector(), 0.0)
    for i in range(n):
        assert p.HasBodyNamed(f"bar_{i}")
        joint = p.GetJointByName(f"joint_{i}")
        np.testing.assert_array_equal(joint.revolute_axis(), [0, -1, 0])
        assert joint.default_damping() == 0.0
    d = wing.diagram
    assert [d.get_input_port(k).get_name() for k in range(2)] == ["u", "w"]
    assert d.GetInputPort("u").size() == n
    assert d.GetInputPort("w").size() == n
    assert d.GetOutputPort("state").size() == 2 * n
    d.GetOutputPort("query_object")  # raises if absent
    # One actuator marker a bar, for replays.
    inspector = d.GetSubsystemByName("scene_graph").model_inspector()
    markers = [
        inspector.GetName(inspector.GetFrameId(g))
        for g in inspector.GetAllGeometryIds(Role.kIllustration)
        if inspector.GetName(g).endswith("actuator_marker")
    ]
    assert sorted(markers) == [f"wing::bar_{i}" for i in range(n)]


def test_positive_angle_lifts_tip(wing):
    # Convention: bars along +x, positive q lifts the tip (+z). Reference:
    # bar_0 alone at q_0 = 0.3 has its end at l (cos 0.3, 0, sin 0.3).
    q = np.zeros(wing.n)
    q[0] = 0.3
    wing.plant.SetPositions(wing.plant_context, q)
    bar0 = wing.plant.GetBodyByName("bar_0").body_frame()
    tip = wing.plant.CalcPointsPositions(
        wing.plant_context, bar0, [1.0, 0, 0], wing.plant.world_frame()
    ).ravel()
    np.testing.assert_allclose(
        tip, [math.cos(0.3), 0, math.sin(0.3)], rtol=0, atol=1e-14
    )


@pytest.mark.parametrize(
    "params",
    [
        WingParams(),
        WingParams(num_bars=1),
        WingParams(num_bars=3, mass=0.7, length=0.6, k1=4.0, damping=0.2),
    ],
    ids=["default", "one_bar", "three_bars_damped"],
)
def test_linearization_matches_analytic_chain(params):
    # Reference: _analytic_linear_model (planar chain of uniform bars).
    A0_ref, Bu_ref, M0_ref = _analytic_linear_model(params)
    w = _Wing(params)
    np.testing.assert_allclose(
        w.mass_matrix(np.zeros(w.n)), M0_ref, rtol=1e-12, atol=1e-12
    )
    lin = Linearize(
        w.diagram,
        w.context,
        input_port_index=w.diagram.GetInputPort("u").get_index(),
        output_port_index=w.diagram.GetOutputPort("state").get_index(),
    )
    np.testing.assert_allclose(lin.A(), A0_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lin.B(), Bu_ref, rtol=0, atol=1e-9)
    # The LPV model's linear part is this linearisation; Bw = Bu.
    model = wing_lpv_model(params)
    np.testing.assert_allclose(model.A[0], A0_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.Bu[0], Bu_ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(model.Bw, model.Bu)


def test_mass_matrix_at_nonzero_q_matches_analytic(wing):
    # Reference: _chain_mass_matrix; checks the SDF inertia (m l^2/12 about
    # the COM) away from q = 0, where the off-diagonal cosines matter.
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, wing.n)
        np.testing.assert_allclose(
            wing.mass_matrix(q),
            _chain_mass_matrix(q, wing.params.mass, wing.params.length),
            rtol=0,
            atol=1e-9,
        )


def test_generalized_force_of_normal_force_at_nonzero_q(wing):
    # Reference: the planar formula with cosines of absolute-angle
    # differences (_chain_force_jacobian_cosines), cross-checked against the
    # virtual-work form (_chain_force_jacobian). The plant's generalized
    # force is M(q) vdot at v = 0 (no Coriolis), plus the spring.
    n, prm = wing.n, wing.params
    rng = np.random.default_rng(2)
    q = rng.uniform(-0.8, 0.8, n)
    B_ref = _chain_force_jacobian_cosines(q, prm.length)
    np.testing.assert_allclose(
        _chain_force_jacobian(q, prm.length), B_ref, rtol=0, atol=1e-12
    )
    spring = -prm.k1 * q - prm.k2 * q**3
    M = _chain_mass_matrix(q, prm.mass, prm.length)
    x = np.concatenate([q, np.zeros(n)])
    for i in range(n):
        u = np.zeros(n)
        u[i] = 2.5
        w = np.zeros(n)
        w[(i + 2) % n] = -1.25
        vdot = wing.xdot(x, u, w)[n:]
        np.testing.assert_allclose(
            M @ vdot, spring + B_ref @ (u + w), rtol=0, atol=1e-9
        )
    # And the WingForce output port itself.
    u, w = rng.normal(size=n), rng.normal(size=n)
    wing.set(x, u, w)
    force = wing.diagram.GetSubsystemByName("wing_force")
    tau = force.get_generalized_force_output_port().Eval(
        force.GetMyContextFromRoot(wing.context)
    )
    np.testing.assert_allclose(tau, spring + B_ref @ (u + w), rtol=0, atol=1e-9)


def test_spring_nonlinearity_is_exact(wing, lpv):
    # At v = 0 and u = w = 0 the plant obeys M(q) vdot = -k1 q - k2 q^3
    # (reference: the spring law), and so does the LPV model with M0 in
    # place of M(q): the mass matrix is the only difference.
    n, prm = wing.n, wing.params
    M0 = wing.mass_matrix(np.zeros(n))
    for j in range(n):
        for a in (0.5, -0.3):
            q = np.zeros(n)
            q[j] = a
            x = np.concatenate([q, np.zeros(n)])
            spring = -prm.k1 * q - prm.k2 * q**3
            vdot = wing.xdot(x, np.zeros(n))[n:]
            np.testing.assert_allclose(
                wing.mass_matrix(q) @ vdot, spring, rtol=0, atol=1e-9
            )
            vdot_lpv = _lpv_rhs(lpv, x, np.zeros(n))[n:]
            np.testing.assert_allclose(M0 @ vdot_lpv, spring, rtol=0, atol=1e-9)


def _sample_states(rng, num, n, max_angle, params):
    """States in the box and forces of a comparable size.

    q_j uniform in [-max_angle, max_angle]; v_j uniform in +-2 rad/s
    times max_angle (about the second mode's frequency, 1.9 rad/s, times
    the amplitude); u_i uniform in +-k1 max_angle / l (a force whose
    moment matches the spring torque at the box edge).
    """
    q = rng.uniform(-max_angle, max_angle, (num, n))
    v = rng.uniform(-2 * max_angle, 2 * max_angle, (num, n))
    u_max = params.k1 * max_angle / params.length
    u = rng.uniform(-u_max, u_max, (num, n))
    return np.hstack([q, v]), u


def _relative_error(wing, model, x, u):
    f = wing.xdot(x, u)
    return np.linalg.norm(_lpv_rhs(model, x, u) - f) / np.linalg.norm(f)


def test_lpv_rhs_against_plant(wing):
    """The quasi-LPV rhs against the plant's own derivatives.

    The LPV model keeps the spring exactly but freezes the mass matrix and
    the force Jacobian at q = 0 and drops the Coriolis terms. So, with
    ``g = A(rho(x)) x + Bu u`` and ``f`` the plant's ``dx/dt``, the q rows
    agree and the v rows obey the identity

        M(q) (f_v - g_v) = (M0 - M(q)) g_v + (B(q) - B0) u - c(q, v),

    checked here to 1e-9 (M, B from the analytic chain, c from Drake's
    bias term). That identity is also the justified bound: by the triangle
    inequality ``|f - g| <= |M(q)^-1| (|M0 - M(q)| |g_v| + |B(q) - B0| |u|
    + |c|)`` for every sample. All three terms are O(|q|^2) relative (cos
    of angle differences, Coriolis ~ q v^2), so the error is not small at
    the edge of a 0.5 rad box: a zigzag deflection changes the bent
    chain's high-mode inertia a lot (cond(M0) ~ 2.7e3).
    """
    n, prm = wing.n, dataclasses.replace(wing.params, damping=0.3)
    w = _Wing(prm)  # damping checks that -M0^-1 d v cancels exactly
    M0 = w.mass_matrix(np.zeros(n))
    B0 = _chain_force_jacobian(np.zeros(n), prm.length)
    rng = np.random.default_rng(3)
    for max_angle in (0.5, 0.1):
        model = wing_lpv_model(prm, max_angle=max_angle)
        X, U = _sample_states(rng, 40, n, max_angle, prm)
        errors = []
        for x, u in zip(X, U, strict=True):
            q = x[:n]
            f = w.xdot(x, u)
            g = _lpv_rhs(model, x, u)
            np.testing.assert_array_equal(g[:n], f[:n])  # dq/dt = v
            M = _chain_mass_matrix(q, prm.mass, prm.length)
            dB = _chain_force_jacobian(q, prm.length) - B0
            c = w.bias(x)
            np.testing.assert_allclose(
                M @ (f[n:] - g[n:]),
                (M0 - M) @ g[n:] + dB @ u - c,
                rtol=0,
                atol=1e-9,
            )
            bound = np.linalg.norm(np.linalg.inv(M), 2) * (
                np.linalg.norm(M0 - M, 2) * np.linalg.norm(g[n:])
                + np.linalg.norm(dB, 2) * np.linalg.norm(u)
                + np.linalg.norm(c)
            )
            gap = np.linalg.norm(f - g)
            assert gap <= bound * (1 + 1e-9)
            errors.append(gap / np.linalg.norm(f))
        errors = np.array(errors)
        print(
            f"\nLPV rhs relative error, |q_j| <= {max_angle} rad, "
            f"{len(errors)} samples: median {np.median(errors):.3g}, "
            f"max {errors.max():.3g}"
        )
    # Box corners (v = 0, u = 0): same-sign and zigzag deflections. There
    # c = 0 and u = 0, so the plant's v rows are M(q)^-1 s and the model's
    # M0^-1 s with s the spring torque: the relative error is derived in
    # closed form from the analytic chain mass matrix (measured: 0.17
    # same-sign, 3.4 zigzag, where bending changes the high-mode inertia).
    model = wing_lpv_model(max_angle=0.5)
    corner = {}
    for label, sign in (("same-sign", 1.0), ("zigzag", -1.0)):
        q = 0.5 * sign ** np.arange(n)
        x = np.concatenate([q, np.zeros(n)])
        e = _relative_error(wing, model, x, np.zeros(n))
        s = -wing.params.k1 * q - wing.params.k2 * q**3
        f_v = np.linalg.solve(
            _chain_mass_matrix(q, wing.params.mass, wing.params.length), s
        )
        g_v = np.linalg.solve(M0, s)
        expected = np.linalg.norm(f_v - g_v) / np.linalg.norm(
            np.concatenate([np.zeros(n), f_v])
        )
        np.testing.assert_allclose(e, expected, rtol=1e-9)
        corner[label] = e
    # The zigzag corner is the worse one (regression value: measured a
    # factor of 20; asserted with a margin of 2).
    assert corner["zigzag"] > 10 * corner["same-sign"]


def test_lpv_rhs_exact_at_rest_with_force(wing, lpv):
    # At q = 0, v = 0 the model is exact for any u (M = M0, B = B0, c = 0).
    n = wing.n
    u = np.array([3.0, -1.0, 0.5, 2.0, -4.0])
    x = np.zeros(2 * n)
    f = wing.xdot(x, u)
    np.testing.assert_allclose(_lpv_rhs(lpv, x, u), f, rtol=1e-12, atol=0)


def test_lpv_rhs_error_scales_like_q_squared(wing, lpv):
    # Every neglected term is O(s^3) against O(s) terms when (q, v, u) are
    # scaled by s, so halving s quarters the relative error, up to O(s^2)
    # corrections (tolerance 0.01 on the ratio at |q| <= 0.02 rad).
    n = wing.n
    rng = np.random.default_rng(4)
    x0, u0 = _sample_states(rng, 3, n, 1.0, wing.params)
    for x, u in zip(x0, u0, strict=True):
        e1 = _relative_error(wing, lpv, 0.02 * x, 0.02 * u)
        e2 = _relative_error(wing, lpv, 0.01 * x, 0.01 * u)
        print(f"\nrel. error at s = 0.02: {e1:.3e}, at 0.01: {e2:.3e}")
        # Loose sanity bounds around the O(s^2) size; the derived check is
        # the ratio below.
        assert 1e-7 < e2 < e1 < 1e-2
        assert abs(e2 / e1 - 0.25) < 0.01


def test_natural_frequencies_match_analytic(lpv):
    # Reference: sqrt(eig(M0^-1 K)), K = k1 I, M0 from _chain_mass_matrix.
    prm = WingParams()
    n = prm.num_bars
    M0 = _chain_mass_matrix(np.zeros(n), prm.mass, prm.length)
    ref = np.sqrt(
        np.sort(np.linalg.eigvals(np.linalg.solve(M0, prm.k1 * np.eye(n))).real)
    )
    stiffness = -lpv.A[0][n:, :n]  # M0^-1 K from Drake's linearisation
    omega = np.sqrt(np.sort(np.linalg.eigvals(stiffness).real))
    print(f"\nopen-loop natural frequencies [rad/s]: {omega}")
    np.testing.assert_allclose(omega, ref, rtol=1e-9, atol=0)
    # Undamped: the open loop is marginally stable (eigenvalues +-i omega).
    eig = np.linalg.eigvals(lpv.A[0])
    np.testing.assert_allclose(eig.real, 0.0, rtol=0, atol=1e-9)


def _pbh_margin(A, B):
    """min over eigenvalues lambda of sigma_min([A - lambda I, B]) / |[A B]|."""
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    return (
        min(
            np.linalg.svd(
                np.hstack([A - lam * np.eye(n), B]), compute_uv=False
            )[-1]
            for lam in np.linalg.eigvals(A)
        )
        / scale
    )


def test_controllable_at_vertices(lpv):
    # PBH test: rank [A - lambda I, B] = nx for every eigenvalue. Numerical
    # rank tolerance: sigma_min > 1e-8 |[A B]|, far above round-off
    # (nx eps ~ 2e-15) and far below the margins measured (~1e-5 to 3e-4).
    for label, cols in [("all", list(range(lpv.nu)))] + [
        (f"only u_{i}", [i]) for i in range(lpv.nu)
    ]:
        margin = min(
            _pbh_margin(lpv.evaluate(r).A, lpv.Bu[0][:, cols])
            for r in lpv.vertices()
        )
        print(
            f"\nPBH margin over the {len(lpv.vertices())} vertices, {label}: "
            f"{margin:.2e}"
        )
        assert margin > 1e-8


# --- Scalar types ------------------------------------------------------------


def test_autodiff_diagram_matches_finite_differences(wing):
    # d(xdot)/dx from the AutoDiffXd Diagram at a state away from rest,
    # against central differences of the float Diagram (step 1e-6, so
    # truncation ~1e-11 and round-off ~1e-9; tolerance 1e-6).
    n = wing.n
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-0.4, 0.4, n), rng.uniform(-1, 1, n)])
    u = rng.normal(size=n)
    ad = wing.diagram.ToAutoDiffXd()
    assert isinstance(wing_plant(ad), MultibodyPlant_[AutoDiffXd])
    ctx = ad.CreateDefaultContext()
    ad.GetInputPort("u").FixValue(ctx, u.astype(AutoDiffXd))
    ad.GetInputPort("w").FixValue(ctx, np.zeros(n, dtype=AutoDiffXd))
    ctx.SetContinuousState(InitializeAutoDiff(x).ravel())
    xdot_ad = ad.EvalTimeDerivatives(ctx).CopyToVector()
    J_ad = np.vstack([e.derivatives() for e in xdot_ad])
    h = 1e-6
    J_fd = np.column_stack(
        [
            (wing.xdot(x + h * e, u) - wing.xdot(x - h * e, u)) / (2 * h)
            for e in np.eye(2 * n)
        ]
    )
    np.testing.assert_allclose(
        [e.value() for e in xdot_ad], wing.xdot(x, u), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(J_ad, J_fd, rtol=0, atol=1e-6)


def test_symbolic_wing_force_matches_float():
    # The Expression instantiation (used by Build's feedthrough analysis)
    # evaluated at numbers equals the float one (tolerance 1e-12).
    prm = WingParams(num_bars=3)
    n = prm.num_bars
    sym = WingForce_[Expression](params=prm)
    num = WingForce(params=prm)
    xs = [Variable(f"x{k}") for k in range(2 * n)]
    us = [Variable(f"u{k}") for k in range(n)]
    ws = [Variable(f"w{k}") for k in range(n)]
    ctx = sym.CreateDefaultContext()
    sym.get_state_input_port().FixValue(ctx, [Expression(v) for v in xs])
    sym.get_u_input_port().FixValue(ctx, [Expression(v) for v in us])
    sym.get_w_input_port().FixValue(ctx, [Expression(v) for v in ws])
    tau_sym = sym.get_generalized_force_output_port().Eval(ctx)
    rng = np.random.default_rng(6)
    x, u, w = rng.normal(size=2 * n), rng.normal(size=n), rng.normal(size=n)
    env = dict(zip(xs + us + ws, np.concatenate([x, u, w]), strict=True))
    ctx_f = num.CreateDefaultContext()
    num.get_state_input_port().FixValue(ctx_f, x)
    num.get_u_input_port().FixValue(ctx_f, u)
    num.get_w_input_port().FixValue(ctx_f, w)
    np.testing.assert_allclose(
        [e.Evaluate(env) for e in tau_sym],
        num.get_generalized_force_output_port().Eval(ctx_f),
        rtol=0,
        atol=1e-12,
    )
    # The whole Diagram converts, and u, w do not feed the state through.
    diagram = MakeWingPlant(prm)
    diagram.ToSymbolic()
    state = diagram.GetOutputPort("state").get_index()
    for name in ("u", "w"):
        port = diagram.GetInputPort(name).get_index()
        assert not diagram.HasDirectFeedthrough(port, state)


def test_wing_scheduling_scalar_types():
    x = np.array([0.1, -0.2, 3.0, 4.0])
    np.testing.assert_allclose(wing_scheduling(x), [0.01, 0.04], rtol=1e-15)
    rho = wing_scheduling(InitializeAutoDiff(x).ravel())
    np.testing.assert_allclose(
        np.vstack([r.derivatives() for r in rho]),
        [[0.2, 0, 0, 0], [0, -0.4, 0, 0]],
        rtol=1e-15,
    )
    a = Variable("a")
    rho = wing_scheduling(np.array([Expression(a), Expression(0), a, a]))
    assert rho[0].EqualTo(a * a)


# --- The LPV and LTI models -------------------------------------------------


def test_lpv_model_structure(wing, lpv):
    n, prm = wing.n, wing.params
    # Default z = x: the control block has weight 0 and is left out.
    assert (lpv.nx, lpv.nu, lpv.nw, lpv.nz, lpv.num_params) == (
        2 * n,
        n,
        n,
        2 * n,
        n,
    )
    np.testing.assert_array_equal(lpv.Cz[0], np.eye(2 * n))
    np.testing.assert_array_equal(lpv.Du[0], 0.0)
    np.testing.assert_array_equal(lpv.rho_lower, np.zeros(n))
    np.testing.assert_array_equal(lpv.rho_upper, np.full(n, 0.25))
    assert lpv.parameter_names[3] == "rho_3 = q_3^2"
    for name in ("Bu", "Bw", "Cz", "Du", "Dw"):
        assert not lpv.depends_on_parameter(name)
    # A(rho) v rows = -M0^-1 (k1 I + k2 diag(rho)) (reference: the spring).
    M0_inv = np.linalg.inv(wing.mass_matrix(np.zeros(n)))
    rho = np.array([0.01, 0.2, 0.0, 0.25, 0.1])
    A = lpv.evaluate(rho).A
    np.testing.assert_allclose(
        A[n:, :n],
        -M0_inv @ (prm.k1 * np.eye(n) + prm.k2 * np.diag(rho)),
        rtol=0,
        atol=1e-9,
    )
    for j in range(n):
        Aj = lpv.A[1 + j]
        assert np.count_nonzero(Aj[:, :n] != 0) == n  # column j, v rows
        np.testing.assert_allclose(
            Aj[n:, j], -prm.k2 * M0_inv[:, j], rtol=1e-12, atol=0
        )
    # z = [2 q; 0.5 v; 0.3 u] with all three weights > 0; Dw = 0.
    wts = OutputWeights(angle_weight=2.0, rate_weight=0.5, control_weight=0.3)
    m = wing_lpv_model(max_angle=0.2, weights=wts)
    x, u = np.arange(1.0, 2 * n + 1), np.arange(1.0, n + 1)
    frozen = m.evaluate(np.zeros(n))
    np.testing.assert_allclose(
        frozen.Cz @ x + frozen.Du @ u,
        np.concatenate([2.0 * x[:n], 0.5 * x[n:], 0.3 * u]),
        rtol=1e-15,
    )
    np.testing.assert_array_equal(frozen.Dw, 0.0)
    np.testing.assert_allclose(m.rho_upper, 0.04, rtol=1e-15)
    # A zero weight drops its block of rows: z = [v; 0.3 u].
    m = wing_lpv_model(
        weights=OutputWeights(angle_weight=0.0, control_weight=0.3)
    )
    frozen = m.evaluate(np.zeros(n))
    np.testing.assert_allclose(
        frozen.Cz @ x + frozen.Du @ u,
        np.concatenate([x[n:], 0.3 * u]),
        rtol=1e-15,
    )


def test_lti_model(lpv):
    lti = wing_lti_model()
    assert lti.num_params == 0 and lti.is_lti
    assert lti.vertices().shape == (1, 0)
    frozen = lti.evaluate()
    np.testing.assert_allclose(frozen.A, lpv.A[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(frozen.Bu, lpv.Bu[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(frozen.Bw, frozen.Bu)
    np.testing.assert_array_equal(frozen.Cz, lpv.Cz[0])


# --- Bad input ---------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("num_bars", 0),
        ("num_bars", 2.0),
        ("num_bars", True),
        ("mass", 0.0),
        ("mass", float("nan")),
        ("length", -1.0),
        ("length", float("inf")),
        ("k1", -1.0),
        ("k2", -0.5),
        ("damping", -0.1),
        ("chord", 0.0),
        ("thickness", "0.04"),
    ],
)
def test_bad_wing_params(field, value):
    params = dataclasses.replace(WingParams(), **{field: value})
    with pytest.raises(ValueError, match=f"WingParams.{field}"):
        params.validate()
    with pytest.raises(ValueError, match=f"WingParams.{field}"):
        MakeWingPlant(params)
    with pytest.raises(ValueError, match=f"WingParams.{field}"):
        wing_lpv_model(params)


@pytest.mark.parametrize("value", [0.0, -0.1, float("nan"), float("inf"), "1"])
def test_bad_max_angle(value):
    with pytest.raises(ValueError, match="max_angle"):
        wing_lpv_model(max_angle=value)


def test_bad_other_arguments():
    with pytest.raises(ValueError, match="OutputWeights.control_weight"):
        wing_lpv_model(weights=OutputWeights(control_weight=-1.0))
    with pytest.raises(ValueError, match="all 0"):
        wing_lpv_model(weights=OutputWeights(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="OutputWeights.angle_weight"):
        wing_lti_model(weights=OutputWeights(angle_weight=-1.0))
    with pytest.raises(ValueError, match="weights"):
        wing_lpv_model(weights={"angle_weight": 1.0})
    with pytest.raises(ValueError, match="params"):
        MakeWingPlant({"num_bars": 3})
    with pytest.raises(ValueError, match="diagram"):
        wing_plant(WingForce())
    for x in ([0.1, 0.2, 0.3], np.zeros((2, 2)), []):
        with pytest.raises(ValueError, match="x must"):
            wing_scheduling(x)
