"""Tests of the gain-scheduled controller System
(drake_sparse.systems.controller).

Reference values are computed here with numpy from the definition
u = K(clip(rho(x))) x, K(rho) = K0 + sum_j rho_j K_j (the paper's u = K x
with K = W X^-1), or from the wing's LPV matrices (wing_lpv_model).
"""

import numpy as np
import pytest
import scipy.linalg
from conftest import GainDesign as _GainDesign
from pydrake.autodiffutils import (
    ExtractGradient,
    ExtractValue,
    InitializeAutoDiff,
)
from pydrake.symbolic import Expression, Variable
from pydrake.systems.framework import (
    DiagramBuilder,
    InputPortIndex,
    OutputPortIndex,
)
from pydrake.systems.primitives import Linearize

from drake_sparse.systems.controller import (
    GainScheduledController,
    GainScheduledController_,
)
from drake_sparse.systems.scheduling_box import box_excess, clip_to_box
from drake_sparse.wing.lpv import wing_lpv_model, wing_scheduling
from drake_sparse.wing.plant import MakeWingPlant

N = 5
NX = 2 * N
ACTIVE = [1, 3, 4]
PRUNED = [0, 2]
LOWER = np.zeros(N)
UPPER = np.full(N, 0.5**2)


def _random_gains(seed=0):
    rng = np.random.default_rng(seed)
    K = rng.normal(size=(1 + N, N, NX))
    K[:, PRUNED, :] = 0.0
    return K


def _reference_u(K, x):
    """numpy: u = K(clip(q**2)) x with pruned rows zero."""
    rho = np.clip(x[:N] ** 2, LOWER, UPPER)
    gain = K[0] + np.tensordot(rho, K[1:], axes=1)
    return gain @ x


def _controller(K, **kw):
    return GainScheduledController(
        gains=K,
        rho_lower=LOWER,
        rho_upper=UPPER,
        scheduling=wing_scheduling,
        actuators=ACTIVE,
        **kw,
    )


def _eval(system, x):
    context = system.CreateDefaultContext()
    system.get_state_input_port().FixValue(context, x)
    return (
        system.get_control_output_port().Eval(context),
        system.get_rho_output_port().Eval(context),
        system.get_rho_excess_output_port().Eval(context),
    )


def test_output_matches_numpy_inside_and_outside_the_box():
    K = _random_gains()
    controller = _controller(K)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(scale=0.4, size=NX)
        # Joints 0 and 3 far outside the box (|q| > 0.5), joint 1 inside.
        x[0], x[1], x[3] = 0.9, 0.2, -1.3
        u, rho, excess = _eval(controller, x)
        np.testing.assert_allclose(
            u, _reference_u(K, x), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            rho, np.clip(x[:N] ** 2, LOWER, UPPER), rtol=0, atol=1e-15
        )
        np.testing.assert_allclose(
            excess, np.maximum(0.0, x[:N] ** 2 - UPPER), rtol=0, atol=1e-15
        )
        assert excess[0] == pytest.approx(0.81 - 0.25, abs=1e-15)
        assert excess[1] == 0.0
        # Pruned actuators output exactly zero.
        assert np.all(u[PRUNED] == 0.0)
        assert np.all(np.abs(u[ACTIVE]) > 0.0)


def test_clipping_uses_nearest_box_gain_outside():
    # Outside the box the gain is the one at the box face: scaling q_0 from
    # 0.6 to 2.0 (both outside) changes u only through x, not through K.
    K = _random_gains(2)
    controller = _controller(K)
    x = np.zeros(NX)
    x[0] = 0.6
    u1, _, _ = _eval(controller, x)
    x[0] = 2.0
    u2, _, _ = _eval(controller, x)
    np.testing.assert_allclose(u2, u1 * 2.0 / 0.6, rtol=1e-12, atol=1e-14)
    expected = (K[0] + UPPER[0] * K[1]) @ x
    np.testing.assert_allclose(u2, expected, rtol=1e-12, atol=1e-14)


def test_autodiff_gradient_matches_analytic_jacobian():
    # d/dx [K(rho) x] = K(rho) + sum_j (K_j x) (d rho_j / dx), where
    # d rho_j / dx = 2 q_j e_j inside the box and 0 where rho is clipped.
    K = _random_gains(3)
    controller = _controller(K).ToAutoDiffXd()
    x = np.array([0.1, -0.3, 0.7, 0.2, -0.05, 0.3, 0.1, -0.2, 0.4, 0.0])
    context = controller.CreateDefaultContext()
    controller.get_state_input_port().FixValue(context, InitializeAutoDiff(x))
    u = controller.get_control_output_port().Eval(context)
    rho = np.clip(x[:N] ** 2, LOWER, UPPER)
    J = K[0] + np.tensordot(rho, K[1:], axes=1)
    for j in range(N):
        if LOWER[j] < x[j] ** 2 < UPPER[j]:
            J[:, j] += (K[1 + j] @ x) * 2.0 * x[j]
    np.testing.assert_allclose(
        ExtractValue(u).ravel(), _reference_u(K, x), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(ExtractGradient(u), J, rtol=1e-12, atol=1e-12)
    assert x[2] ** 2 > UPPER[2]  # joint 2 is clipped: no rho term there


def test_symbolic_output_evaluates_to_float_output():
    K = _random_gains(4)
    float_controller = _controller(K)
    controller = float_controller.ToSymbolic()
    xs = [Variable(f"x{i}") for i in range(NX)]
    context = controller.CreateDefaultContext()
    controller.get_state_input_port().FixValue(
        context, np.array([Expression(v) for v in xs])
    )
    u = controller.get_control_output_port().Eval(context)
    excess = controller.get_rho_excess_output_port().Eval(context)
    x = np.array([0.8, -0.1, 0.3, 0.6, 0.0, 0.2, -0.4, 0.1, 0.0, 0.5])
    env = dict(zip(xs, x, strict=True))
    u_num = np.array([e.Evaluate(env) for e in u])
    excess_num = np.array([e.Evaluate(env) for e in excess])
    u_ref, _, excess_ref = _eval(float_controller, x)
    np.testing.assert_allclose(u_num, u_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(excess_num, excess_ref, rtol=0, atol=1e-15)
    # Pruned rows are the constant 0, so they do not depend on x at all.
    for i in PRUNED:
        assert u[i].EqualTo(Expression(0.0))
    assert controller.HasDirectFeedthrough(0, 0)


def test_constant_gain_without_scheduling():
    # p = 0 (an LTI or robust design): u = K0 x, empty rho ports.
    rng = np.random.default_rng(5)
    K0 = rng.normal(size=(N, NX))
    controller = GainScheduledController(
        gains=K0, rho_lower=[], rho_upper=[], scheduling=None
    )
    x = rng.normal(size=NX)
    u, rho, excess = _eval(controller, x)
    np.testing.assert_allclose(u, K0 @ x, rtol=1e-12, atol=1e-12)
    assert rho.shape == (0,) and excess.shape == (0,)
    assert controller.num_params == 0
    assert controller.actuators == list(range(N))


def test_clip_and_excess_helpers_per_scalar_type():
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    rho = np.array([1.5, -3.0])
    np.testing.assert_array_equal(clip_to_box(rho, lo, hi), [1.0, -1.0])
    np.testing.assert_array_equal(box_excess(rho, lo, hi), [0.5, 2.0])
    ad = InitializeAutoDiff(np.array([0.5, -3.0])).ravel()
    clipped = clip_to_box(ad, lo, hi)
    np.testing.assert_array_equal(ExtractValue(clipped).ravel(), [0.5, -1.0])
    # Inside: derivative 1; clipped: derivative 0.
    np.testing.assert_array_equal(
        ExtractGradient(clipped), [[1.0, 0.0], [0.0, 0.0]]
    )


def test_pruned_rows_enforced_and_validated():
    K = _random_gains(6)
    K[:, 0, :] = 1e-14  # numerical dust on a pruned row: zeroed
    controller = _controller(K)
    assert np.all(controller.gains[:, PRUNED, :] == 0.0)
    assert controller.actuators == ACTIVE
    K[:, 0, 0] = 0.1  # a real gain on a pruned actuator: an error
    with pytest.raises(ValueError, match="pruned actuators"):
        _controller(K)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gains": np.zeros((2, 2))[None, None]}, "gains must have shape"),
        ({"gains": np.full((6, 5, 10), np.nan)}, "non-finite"),
        ({"rho_lower": np.zeros(4)}, "rho_lower has 4 entries"),
        ({"rho_upper": -np.ones(N)}, "inverted"),
        ({"actuators": [0, 5]}, "0-based indices below nu = 5"),
        ({"actuators": [1, 1]}, "repeated"),
        ({"scheduling": lambda x: x[:2]}, "must return 5 values"),
        ({"scheduling": None}, "scheduling must be a callable"),
    ],
)
def test_bad_input_raises(kwargs, match):
    args = dict(
        gains=np.zeros((1 + N, N, NX)),
        rho_lower=LOWER,
        rho_upper=UPPER,
        scheduling=wing_scheduling,
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        GainScheduledController(**args)


def test_template_instantiations_exist():
    from pydrake.autodiffutils import AutoDiffXd

    assert GainScheduledController_[float] is GainScheduledController
    K = _random_gains(7)
    ad = GainScheduledController_[AutoDiffXd](
        gains=K,
        rho_lower=LOWER,
        rho_upper=UPPER,
        scheduling=wing_scheduling,
        actuators=ACTIVE,
    )
    assert ad.num_params == N


def test_closed_loop_linearization_is_A0_plus_Bu_K0():
    # Linearizing wing + controller at x = 0 must give A0 + Bu K0 of the
    # wing's LPV model at rho = 0 (the K_j terms drop out: rho = q**2 and its
    # derivative vanish at 0). K0 is a genuine stabilizing LQR gain for the
    # active actuators; K_j are random.
    model = wing_lpv_model()
    A0, Bu = model.A[0], model.Bu[0]
    Bs = Bu[:, ACTIVE]
    P = scipy.linalg.solve_continuous_are(A0, Bs, np.eye(NX), np.eye(3))
    K = _random_gains(8)
    K[0][ACTIVE] = -Bs.T @ P
    design = _GainDesign(K, model, ACTIVE)

    builder = DiagramBuilder()
    wing = builder.AddSystem(MakeWingPlant())
    controller = GainScheduledController.AddToBuilder(
        builder=builder,
        design=design,
        scheduling=wing_scheduling,
        state_port=wing.GetOutputPort("state"),
        control_input_port=wing.GetInputPort("u"),
        name="my_controller",
    )
    builder.ExportInput(wing.GetInputPort("w"), "w")
    builder.ExportOutput(wing.GetOutputPort("state"), "state")
    diagram = builder.Build()
    assert controller.get_name() == "my_controller"
    np.testing.assert_array_equal(controller.rho_upper, model.rho_upper)
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, np.zeros(N))
    lin = Linearize(
        diagram,
        context,
        input_port_index=InputPortIndex(0),
        output_port_index=OutputPortIndex(0),
    )
    expected = A0 + Bu @ K[0]
    np.testing.assert_allclose(lin.A(), expected, rtol=1e-9, atol=1e-9)
    # The LQR closed loop is Hurwitz (margin from the Riccati solution).
    assert np.max(np.linalg.eigvals(lin.A()).real) < -1e-2


# ------------------------------------ certified designs and bad states --


@pytest.fixture(scope="module")
def oscillator_design():
    """A certified SparseDesign of conftest's two_oscillators (p = 1)."""
    from conftest import two_oscillators

    from drake_sparse.certify.certify import certify_design
    from drake_sparse.design.sparse_design import SparseDesign
    from drake_sparse.lmi.synthesis import solve_sparse_lmi

    model = two_oscillators(damping=0.1)
    sol = solve_sparse_lmi(model, norm="hinf", gamma0=2.0, gamma_ub=5.0,
                           actuators=[0, 1])
    cert = certify_design(model, norm="hinf", gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, actuators=sol.actuators,
                          num_samples=4)
    assert cert.passed, cert.failures
    return SparseDesign(
        norm="hinf", gamma0=2.0, gamma_ub=5.0, actuators=sol.actuators,
        gammas=sol.gammas, X=sol.X, W=sol.W, Z=None, model=model,
        scheduled=True, certificate=cert,
    )


def _osc_scheduling(x):
    # Any map into R^1 (clipped to [0, 1]); scalar * scalar, so no numpy
    # ufunc on object arrays (which warns spuriously for Expression).
    return np.array([x[0] * x[0]])


def test_add_to_builder_refuses_an_uncertified_design(oscillator_design):
    import dataclasses

    from drake_sparse.common.errors import UncertifiedDesignError

    d = oscillator_design
    GainScheduledController.AddToBuilder(
        builder=DiagramBuilder(), design=d, scheduling=_osc_scheduling)
    none = dataclasses.replace(d, certificate=None)
    with pytest.raises(UncertifiedDesignError, match="has no certificate"):
        GainScheduledController.AddToBuilder(
            builder=DiagramBuilder(), design=none, scheduling=_osc_scheduling)
    failed = dataclasses.replace(d, certificate=dataclasses.replace(
        d.certificate, passed=False, failures=["LMI 'gramian' violated"]))
    with pytest.raises(UncertifiedDesignError,
                       match=r"certificate failed \(LMI 'gramian' violated\)"
                             r"; pass allow_uncertified=True"):
        GainScheduledController.AddToBuilder(
            builder=DiagramBuilder(), design=failed,
            scheduling=_osc_scheduling)
    # The explicit override runs it, with the same gains.
    c = GainScheduledController.AddToBuilder(
        builder=DiagramBuilder(), design=failed, scheduling=_osc_scheduling,
        allow_uncertified=True)
    np.testing.assert_array_equal(c.gains, d.gain_coefficients())


def _oscillator_loop(design, x0):
    """two_oscillators at rho = 0 as a LinearSystem (x -> x output) under
    the controller, with u logged every 0.125 s."""
    from pydrake.systems.primitives import LinearSystem, LogVectorOutput

    m = design.model.evaluate([0.0])
    builder = DiagramBuilder()
    plant = builder.AddSystem(LinearSystem(
        m.A, m.Bu, np.eye(4), np.zeros((4, 4))))
    controller = GainScheduledController.AddToBuilder(
        builder=builder, design=design, scheduling=_osc_scheduling,
        state_port=plant.get_output_port(),
        control_input_port=plant.get_input_port())
    logger = LogVectorOutput(controller.get_control_output_port(), builder,
                             publish_period=0.125)
    diagram = builder.Build()
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    ctx.SetContinuousState(x0)
    return simulator, logger


def test_nan_state_in_simulation_is_an_error(oscillator_design):
    # A finite state simulates and logs finite forces.
    simulator, logger = _oscillator_loop(oscillator_design,
                                         [0.1, -0.1, 0.0, 0.0])
    simulator.AdvanceTo(1.0)
    u = logger.FindLog(simulator.get_context()).data()
    assert u.shape == (4, 9) and np.all(np.isfinite(u))
    # A NaN in the state: the first evaluation (t = 0) raises, naming the
    # port, the time and the entry, instead of commanding a NaN force.
    # (The plant's output C x with C = I spreads it: 0 * nan = nan.)
    simulator, _ = _oscillator_loop(oscillator_design,
                                    [np.nan, 0.1, 0.0, 0.0])
    with pytest.raises(RuntimeError,
                       match=r"'controller': input port 'x' has a "
                             r"non-finite entry at t = 0 s \(x\[0\] = nan\)"):
        simulator.AdvanceTo(1.0)


def test_state_turning_infinite_mid_run_names_the_time():
    # A source that is finite before t = 0.5 and +inf from then on, logged
    # every 0.125 s: the error is raised at the sample t = 0.5 (= 4 * 0.125
    # exactly in binary).
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem
    from pydrake.systems.primitives import LogVectorOutput

    class Source(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("y", NX, self._calc)

        def _calc(self, context, output):
            bad = context.get_time() >= 0.5
            output.SetFromVector(np.full(NX, np.inf if bad else 0.1))

    builder = DiagramBuilder()
    source = builder.AddSystem(Source())
    controller = builder.AddSystem(_controller(_random_gains(9)))
    controller.set_name("ctl")
    builder.Connect(source.get_output_port(),
                    controller.get_state_input_port())
    LogVectorOutput(controller.get_rho_output_port(), builder,
                    publish_period=0.125)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.4)
    with pytest.raises(RuntimeError,
                       match=r"'ctl': input port 'x' has a non-finite entry "
                             r"at t = 0.5 s \(x\[0\] = inf\)"):
        simulator.AdvanceTo(1.0)
