"""Tests of from_drake.py and point_forces.py: Drake Systems to models.

Reference values: Drake's own ``Linearize`` (single input and output port)
for the Jacobians, the pendulum's textbook linearisation
``[[0, 1], [-g/l, -b/(m l^2)]]`` written out here, the hand-derived forces
of a thruster that turns with its body, and the certificate of
:func:`design_sparse_actuators` together with an independent closed-loop
H-infinity norm (Hamiltonian bisection) for the done-when test.
"""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize

from drake_sparse.certify.norms import hinf_norm
from drake_sparse.model.fit import lpv_from_samples
from drake_sparse.model.lpv import LtiMatrices
from drake_sparse.sparsity.reweighting import design_sparse_actuators
from drake_sparse.systems.from_drake import (
    linearize_ports,
    lpv_from_drake_system,
    lti_from_drake_system,
    trim_actuation,
)
from drake_sparse.systems.point_forces import PointForce, add_point_forces

G = 9.81  # MultibodyPlant's default gravity [m/s^2]

PENDULUM = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="arm">
    <inertial><origin xyz="0 0 -0.5"/><mass value="2.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="pin" type="revolute">
    <parent link="world"/><child link="arm"/><axis xyz="0 1 0"/>
    <dynamics damping="0.3"/>
  </joint>
  <transmission type="SimpleTransmission" name="t">
    <actuator name="motor"/><joint name="pin"/>
  </transmission>
</robot>
"""

# An inverted pendulum on a cart, written for this test: candidate
# horizontal forces on the cart, at the middle and at the tip of the pole.
CART_POLE = """<?xml version="1.0"?>
<robot name="cart_pole">
  <link name="cart">
    <inertial><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="pole">
    <inertial><origin xyz="0 0 0.5"/><mass value="0.2"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="world"/><child link="cart"/><axis xyz="1 0 0"/>
  </joint>
  <joint name="hinge" type="continuous">
    <parent link="cart"/><child link="pole"/><axis xyz="0 1 0"/>
  </joint>
</robot>
"""


def _pendulum(time_step=0.0):
    plant = MultibodyPlant(time_step)
    Parser(plant).AddModelsFromString(PENDULUM, "urdf")
    plant.Finalize()
    return plant


def test_matches_drakes_linearize_away_from_rest():
    plant = _pendulum()
    ctx = plant.CreateDefaultContext()
    # Held at 0.4 rad by the motor torque m g l sin(0.4) (a trimmed,
    # non-trivial operating point).
    plant.SetPositions(ctx, [0.4])
    tau0 = 2.0 * G * 0.5 * np.sin(0.4)
    plant.get_actuation_input_port().FixValue(ctx, [tau0])
    lin = linearize_ports(plant, ctx, actuation="actuation",
                          disturbance=None)
    ref = Linearize(
        plant, ctx,
        input_port_index=plant.get_actuation_input_port().get_index(),
        output_port_index=plant.get_state_output_port().get_index(),
    )
    np.testing.assert_allclose(lin.A, ref.A(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.Bu, ref.B(), rtol=1e-12, atol=1e-12)
    # Textbook: d(theta_ddot)/d(theta) = -g cos(0.4) / l, -b / (m l^2).
    np.testing.assert_allclose(
        lin.A, [[0, 1], [-G * np.cos(0.4) / 0.5, -0.3 / 0.5]], atol=1e-12
    )
    np.testing.assert_allclose(lin.xdot0, 0.0, atol=1e-12)
    assert trim_actuation(plant, ctx, actuation="actuation") == (
        pytest.approx([tau0], rel=1e-12))


@pytest.mark.parametrize(
    "setup, kw, message",
    [
        (lambda p, c: None, dict(actuation="actuation", disturbance=None),
         "not an equilibrium: |dx/dt[1]|"),
        (lambda p, c: None, dict(actuation="nope", disturbance=None),
         "no input port 'nope'"),
        (lambda p, c: None,
         dict(actuation="actuation", disturbance="actuation"),
         "distinct ports"),
        (lambda p, c: None, dict(actuation=[], disturbance=None),
         "at least one input port"),
    ],
)
def test_bad_operating_points_and_ports(setup, kw, message):
    plant = _pendulum()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, [0.4])  # not at rest without a torque
    with pytest.raises(ValueError, match=message.replace("|", r"\|")
                       .replace("[", r"\[")):
        linearize_ports(plant, ctx, **kw)


def test_unfixed_inputs_and_discrete_plants_are_refused():
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, 0.0)
    Parser(plant).AddModelsFromString(CART_POLE, "urdf")
    plant.Finalize()
    forces = add_point_forces(b, plant, {
        "u": [PointForce("cart", direction=(1, 0, 0))],
        "w": [PointForce("pole", (0, 0, 1), (1, 0, 0), frame="world")],
    })
    b.ExportInput(forces.GetInputPort("u"), "u")
    b.ExportInput(forces.GetInputPort("w"), "w")
    d = b.Build()
    with pytest.raises(ValueError,
                       match=r"cannot evaluate.*\(w\).*not connected"):
        linearize_ports(d, d.CreateDefaultContext(), actuation="u",
                        disturbance=None)
    discrete = _pendulum(time_step=0.01)
    ctx = discrete.CreateDefaultContext()
    discrete.get_actuation_input_port().FixValue(ctx, [0.0])
    with pytest.raises(ValueError, match="continuous-time"):
        linearize_ports(discrete, ctx, actuation="actuation",
                        disturbance=None)
    with pytest.raises(ValueError, match="no body 'wing'"):
        add_point_forces(DiagramBuilder(), plant,
                         {"u": [PointForce("wing")]})


def test_body_frame_thruster_turns_with_the_body():
    # The pole turns about y by th: a thrust T along the pole's z axis
    # acts along R_y(th) (0, 0, 1) = (sin th, 0, cos th) in world axes, at
    # its body point (p, 0, 0.5).
    urdf = CART_POLE
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, 0.0)
    Parser(plant).AddModelsFromString(urdf, "urdf")
    plant.Finalize()
    p = 0.3
    forces = add_point_forces(b, plant, {
        "u": [PointForce("pole", (p, 0, 0.5), (0, 0, 1))],
    })
    b.ExportInput(forces.GetInputPort("u"), "u")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    th = 0.7
    plant.SetPositions(pc, [0.0, th])
    d.GetInputPort("u").FixValue(ctx, [2.0])
    F = forces.GetOutputPort("spatial_forces").Eval(
        forces.GetMyContextFromRoot(ctx))[0]
    np.testing.assert_allclose(F.F_Bq_W.translational(),
                               [2.0 * np.sin(th), 0.0, 2.0 * np.cos(th)],
                               atol=1e-14)
    np.testing.assert_allclose(F.p_BoBq_B, [p, 0, 0.5])


def _cart_pole_diagram():
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, 0.0)
    Parser(plant).AddModelsFromString(CART_POLE, "urdf")
    plant.Finalize()
    candidates = [
        PointForce("cart", direction=(1, 0, 0)),
        PointForce("pole", (0, 0, 0.5), (1, 0, 0), frame="world"),
        PointForce("pole", (0, 0, 1.0), (1, 0, 0), frame="world"),
    ]
    gust = [PointForce("pole", (0, 0, 1.0), (1, 0, 0), frame="world")]
    forces = add_point_forces(b, plant, {"u": candidates, "w": gust})
    b.ExportInput(forces.GetInputPort("u"), "u")
    b.ExportInput(forces.GetInputPort("w"), "w")
    b.ExportOutput(plant.get_state_output_port(), "state")
    return b.Build()


def test_urdf_string_to_certified_design():
    # Done-when: a Drake System built from a URDF string becomes a
    # certified design through the documented API.
    d = _cart_pole_diagram()
    ctx = d.CreateDefaultContext()  # upright pole: an unstable equilibrium
    d.GetInputPort("u").FixValue(ctx, np.zeros(3))
    d.GetInputPort("w").FixValue(ctx, np.zeros(1))
    model = lti_from_drake_system(
        d, ctx, actuation="u", disturbance="w",
        state_weights=[1.0, 1.0, 0.1, 0.1], control_weight=0.1,
        name="cart_pole",
    )
    assert (model.nx, model.nu, model.nw, model.nz) == (4, 3, 1, 7)
    assert np.max(np.linalg.eigvals(model.A[0]).real) > 0  # unstable
    design = design_sparse_actuators(
        model, norm="hinf", gamma0=3.0, gamma_ub=400.0, progress=None,
        num_samples=0,
    )
    assert design.certificate.passed
    f = model.evaluate()
    K = design.gain()
    Acl, Bw, Ccl, Dw = f.closed_loop(K)
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    assert hinf_norm(Acl, Bw, Ccl, Dw) < 3.0
    assert 1 <= len(design.actuators) <= 3


def test_lpv_by_sampling_a_parameter_in_the_context():
    plant = _pendulum()
    joint = plant.GetJointByName("pin")
    body = plant.GetBodyByName("arm")

    def configure(rho, *, mass=False):
        ctx = plant.CreateDefaultContext()
        if mass:
            body.SetMass(ctx, rho[0])
        else:
            joint.SetDamping(ctx, rho[0])
        plant.get_actuation_input_port().FixValue(ctx, [0.0])
        return plant, ctx

    m = lpv_from_drake_system(
        configure, rho_lower=[0.1], rho_upper=[0.5],
        actuation="actuation", disturbance=None, control_weight=1.0,
        parameter_names=["damping"],
    )
    # Hanging at rest: A(b) = [[0, 1], [-g/l, -b/(m l^2)]], m l^2 = 0.5.
    np.testing.assert_allclose(m.A[0], [[0, 1], [-G / 0.5, 0]], atol=1e-9)
    np.testing.assert_allclose(m.A[1], [[0, 0], [0, -1 / 0.5]], atol=1e-9)
    assert not m.depends_on_parameter("Bu")
    # -b/(m l^2) in A (and 1/(m l^2) in Bu) are not affine in the mass.
    with pytest.raises(ValueError, match=r"A\[1, 1\] is not affine in rho: "
                       r"the least-squares fit misses sample \d \(rho = "):
        lpv_from_drake_system(
            lambda r: configure(r, mass=True), rho_lower=[1.0],
            rho_upper=[3.0], actuation="actuation", disturbance=None,
        )


def test_lpv_from_samples_needs_enough_samples():
    at = LtiMatrices(A=-np.eye(1), Bu=np.eye(1), Bw=np.eye(1),
                     Cz=np.eye(1), Du=np.zeros((1, 1)), Dw=np.zeros((1, 1)))
    with pytest.raises(ValueError, match="at least p \\+ 2 = 3 samples"):
        lpv_from_samples([[0.0], [1.0]], [at, at], rho_lower=[0.0],
                         rho_upper=[1.0])


def test_performance_output_port_gives_cz_and_du():
    # A LinearSystem's own matrices are the reference: z = C x + D u.
    from pydrake.systems.primitives import LinearSystem

    A = np.array([[-1.0, 2.0], [0.0, -3.0]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, -1.0], [0.0, 2.0], [3.0, 0.0]])
    D = np.array([[0.0], [0.25], [-1.0]])
    sys = LinearSystem(A=A, B=B, C=C, D=D)
    ctx = sys.CreateDefaultContext()
    m = lti_from_drake_system(sys, ctx, actuation=0, disturbance=None,
                              performance=0, control_weight=0.5)
    np.testing.assert_array_equal(m.A[0], A)
    np.testing.assert_array_equal(m.Bu[0], B)
    np.testing.assert_array_equal(m.Cz[0], np.vstack([C, np.zeros((1, 2))]))
    np.testing.assert_array_equal(m.Du[0], np.vstack([D, [[0.5]]]))
    assert m.nw == 0
    with pytest.raises(ValueError, match="state_weights applies only"):
        lti_from_drake_system(sys, ctx, actuation=0, disturbance=None,
                              performance=0, state_weights=[1, 1])
