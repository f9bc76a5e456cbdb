"""Disturbance, closed-loop Diagram, simulation, replays and metrics.

This is the "closed-loop simulation" stage of the pipeline: the nonlinear
wing (``wing.MakeWingPlant``) under a gain-scheduled controller (or none, the
open loop), driven by the paper's disturbance (Section "Results"): a
non-zero initial condition plus, on every bar,

.. math::

    d(t) = 0.3\\, wn(t) + \\sin(0.005\\, t),

with :math:`wn` uniform white noise. Drake's ``RandomSource`` samples the
noise and holds it over a sample period; the noise is zero-mean,
:math:`wn \\sim U[-1, 1]` (the paper says only "uniform"; we take the
zero-mean unit-amplitude choice so that 0.3 is its amplitude). Note that
:math:`\\sin(0.005 t)` has a period of about 1257 s, so over a run of a
minute the "gust" is a slow ramp from 0 to about 0.3 N.

A run is repeatable: :func:`simulate` seeds the Diagram's random context
(``SetRandomContext`` with a ``RandomGenerator(seed)``), so the same seed
gives the same trajectory.

Example
-------
>>> from drake_sparse.closed_loop import build_closed_loop, simulate, metrics
>>> loop = build_closed_loop()                   # open loop, default wing
>>> traj = simulate(loop, duration=1.0, seed=3)  # doctest: +SKIP
>>> metrics(traj)["rms_q"]                       # doctest: +SKIP
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.geometry import (
    Cylinder,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import (
    DiagramBuilder,
    InputPortIndex,
    LeafSystem_,
    OutputPortIndex,
)
from pydrake.systems.primitives import (
    Adder,
    AffineSystem,
    ConstantVectorSource,
    Linearize,
    LogVectorOutput,
    RandomSource,
    Sine,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_sparse.controller import (
    GainScheduledController,
    box_excess,
)
from drake_sparse.wing import (
    MakeWingPlant,
    WingParams,
    wing_lpv_model,
    wing_plant,
    wing_scheduling,
)

__all__ = [
    "ClosedLoop",
    "DisturbanceConfig",
    "SchedulingMonitor",
    "SchedulingMonitor_",
    "Trajectory",
    "build_closed_loop",
    "default_simulator_config",
    "add_actuator_markers",
    "initial_condition",
    "linearize_closed_loop",
    "make_disturbance",
    "metrics",
    "simulate",
]

# Marker colours in the Meshcat replay: an active actuator is green, a
# pruned one (or every one in the open loop) grey and translucent.
_ACTIVE_RGBA = Rgba(0.1, 0.75, 0.2, 1.0)
_PRUNED_RGBA = Rgba(0.55, 0.55, 0.55, 0.45)
# MeshcatVisualizer's prefix: its geometry lives under /drake/<prefix>/.
_VISUALIZER_PREFIX = "visualizer"


@dataclass
class DisturbanceConfig:
    """The paper's disturbance: initial condition, noise and slow gust.

    The force on every bar is ``w(t) = noise_amplitude * wn(t) +
    gust_amplitude * sin(gust_frequency * t)`` with ``wn`` i.i.d.
    ``U[-1, 1]`` per bar, drawn every ``noise_period`` and held in between.
    Defaults reproduce the paper's ``d(t) = 0.3 wn(t) + sin(0.005 t)``.
    """

    # Amplitude of the white-noise part, a in a * wn(t) with wn ~ U[-1, 1]
    # (zero mean) [N]. The paper's 0.3.
    noise_amplitude: float = 0.3
    # Sample-and-hold period of the noise [s]. Each sample time is a
    # discrete event, so this also caps the integrator step, which sets most
    # of the simulation cost. 0.1 s is several samples per period of the
    # wing's fastest mode (about 16 rad/s, i.e. 0.4 s).
    noise_period: float = 0.1
    # Amplitude of the gust g * sin(f t) [N]. The paper's 1.
    gust_amplitude: float = 1.0
    # Angular frequency f of the gust [rad/s]. The paper's 0.005.
    gust_frequency: float = 0.005
    # Default seed of the noise; simulate(seed=...) overrides it.
    seed: int = 0
    # Initial joint angles q(0) [rad]: one value (used on every joint) or
    # one per joint. The paper's "non-zero initial condition".
    initial_angles: list[float] = field(default_factory=lambda: [0.1])
    # Initial joint rates v(0) [rad/s]: one value or one per joint.
    initial_rates: list[float] = field(default_factory=lambda: [0.0])

    def validate(self):
        """Raises ValueError naming the first field that is out of range."""
        for name in (
            "noise_amplitude",
            "gust_amplitude",
            "gust_frequency",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(
                    f"DisturbanceConfig.{name} must be finite and >= 0, got {v}"
                )
        if not (math.isfinite(self.noise_period) and self.noise_period > 0.0):
            raise ValueError(
                "DisturbanceConfig.noise_period must be finite and > 0 [s], "
                f"got {self.noise_period}"
            )
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(
                f"DisturbanceConfig.seed must be an integer >= 0, got "
                f"{self.seed}"
            )
        for name in ("initial_angles", "initial_rates"):
            v = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if v.size == 0 or not np.all(np.isfinite(v)):
                raise ValueError(
                    f"DisturbanceConfig.{name} must be one or more finite "
                    f"numbers, got {getattr(self, name)!r}"
                )


def _broadcast(values, n, name):
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 1:
        return np.full(n, float(v[0]))
    if v.size != n:
        raise ValueError(
            f"{name} must have 1 or {n} entries (one per joint), got {v.size}"
        )
    return v.copy()


def initial_condition(config, num_joints):
    """The initial state ``[q(0); v(0)]`` given by a disturbance config.

    Parameters
    ----------
    config : DisturbanceConfig
    num_joints : int

    Returns
    -------
    numpy.ndarray, shape (2 * num_joints,)
    """
    config.validate()
    return np.concatenate(
        [
            _broadcast(config.initial_angles, num_joints, "initial_angles"),
            _broadcast(config.initial_rates, num_joints, "initial_rates"),
        ]
    )


def make_disturbance(config=None, *, size):
    """Builds the disturbance source as a Diagram with one output ``w``.

    Parameters
    ----------
    config : DisturbanceConfig, optional
        Defaults to the paper's disturbance.
    size : int
        Number of disturbance channels (one per bar).

    Returns
    -------
    pydrake.systems.framework.Diagram
        Named ``"disturbance"``, output port ``"w"`` of ``size``. Built from
        ``RandomSource`` (``U[0, 1]``, mapped to ``a (2 U - 1)`` by an
        ``AffineSystem``) and ``Sine``, summed by an ``Adder``; a zero
        amplitude leaves that part out (a noise-free source has no sample
        events and does not cap the integrator step).
    """
    config = DisturbanceConfig() if config is None else config
    config.validate()
    if int(size) < 1:
        raise ValueError(f"size must be >= 1, got {size}")
    n = int(size)
    builder = DiagramBuilder()
    parts = []
    a = float(config.noise_amplitude)
    if a > 0.0:
        uniform = builder.AddSystem(
            RandomSource(RandomDistribution.kUniform, n, config.noise_period)
        )
        uniform.set_name("uniform_noise")
        # wn = 2 U - 1 ~ U[-1, 1]; a * wn = (2 a) U - a.
        shift = builder.AddSystem(
            AffineSystem(
                A=np.zeros((0, 0)),
                B=np.zeros((0, n)),
                f0=np.zeros(0),
                C=np.zeros((n, 0)),
                D=2.0 * a * np.eye(n),
                y0=-a * np.ones(n),
            )
        )
        shift.set_name("noise_scale")
        builder.Connect(uniform.get_output_port(0), shift.get_input_port(0))
        parts.append(shift.get_output_port(0))
    g = float(config.gust_amplitude)
    if g > 0.0:
        gust = builder.AddSystem(Sine(g, config.gust_frequency, 0.0, n))
        gust.set_name("gust")
        parts.append(gust.get_output_port(0))
    if not parts:
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
        zero.set_name("no_disturbance")
        parts.append(zero.get_output_port(0))
    if len(parts) == 1:
        builder.ExportOutput(parts[0], "w")
    else:
        adder = builder.AddSystem(Adder(len(parts), n))
        adder.set_name("sum")
        for k, port in enumerate(parts):
            builder.Connect(port, adder.get_input_port(k))
        builder.ExportOutput(adder.get_output_port(0), "w")
    diagram = builder.Build()
    diagram.set_name("disturbance")
    return diagram


@TemplateSystem.define("SchedulingMonitor_")
def SchedulingMonitor_(T):
    """Instantiates the monitor for scalar type ``T``."""

    class Impl(LeafSystem_[T]):
        """Evaluates the scheduling map on the state and checks the box.

        .. pydrake_system::

            name: SchedulingMonitor
            input_ports:
            - x
            output_ports:
            - rho
            - rho_excess

        ``rho`` is the raw (unclipped) ``scheduling(x)``; ``rho_excess`` is
        ``max(0, rho - rho_upper, rho_lower - rho)`` per entry (0 inside the
        box). It logs the quasi-LPV parameter in the open loop as well as in
        the closed loop.

        Parameters
        ----------
        scheduling : callable
            ``x -> rho`` (numpy array in, numpy array out; any Drake
            scalar).
        num_states : int
            Size of ``x``.
        rho_lower, rho_upper : array_like, shape (p,)
            The box to monitor.
        """

        def _construct(
            self,
            *,
            scheduling,
            num_states,
            rho_lower,
            rho_upper,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not callable(scheduling):
                raise ValueError(
                    f"scheduling must be a callable x -> rho, got "
                    f"{scheduling!r}"
                )
            nx = int(num_states)
            probe = np.asarray(scheduling(np.zeros(nx)), dtype=float)
            p = probe.size
            lo = np.array(rho_lower, dtype=float).reshape(-1)
            hi = np.array(rho_upper, dtype=float).reshape(-1)
            if lo.size != p or hi.size != p:
                raise ValueError(
                    f"rho_lower and rho_upper must have {p} entries (the "
                    f"size of scheduling(x)), got {lo.size} and {hi.size}"
                )
            self._scheduling, self._nx = scheduling, nx
            self._lo, self._hi = lo, hi
            self._x = self.DeclareVectorInputPort("x", nx)
            self.DeclareVectorOutputPort("rho", p, self._calc_rho)
            self.DeclareVectorOutputPort("rho_excess", p, self._calc_excess)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                scheduling=other._scheduling,
                num_states=other._nx,
                rho_lower=other._lo,
                rho_upper=other._hi,
                converter=converter,
            )

        def _rho(self, context):
            x = self._x.Eval(context)
            return np.asarray(self._scheduling(x)).reshape(-1)

        def _calc_rho(self, context, output):
            output.SetFromVector(self._rho(context))

        def _calc_excess(self, context, output):
            output.SetFromVector(
                box_excess(self._rho(context), self._lo, self._hi)
            )

    return Impl


SchedulingMonitor = SchedulingMonitor_[None]
"""The float instantiation of :class:`SchedulingMonitor_`."""


@dataclass
class ClosedLoop:
    """A built closed-loop (or open-loop) Diagram and handles into it.

    Attributes
    ----------
    diagram : pydrake.systems.framework.Diagram
        The whole simulation Diagram.
    wing : pydrake.systems.framework.Diagram
        The wing subsystem (``MakeWingPlant``).
    plant : pydrake.multibody.plant.MultibodyPlant
        The wing's plant (inside ``wing``).
    controller : GainScheduledController or None
        None for the open loop (``u`` is a zero ``ConstantVectorSource``).
    disturbance : pydrake.systems.framework.Diagram
        The source feeding the wing's ``w`` input.
    monitor : SchedulingMonitor
        Raw ``rho = scheduling(x)`` and its excess over ``rho_box``.
    loggers : dict of str to VectorLogSink
        Keys ``"state"``, ``"u"``, ``"w"``, ``"rho"``, ``"rho_excess"``.
    visualizer : MeshcatVisualizer or None
    meshcat : Meshcat or None
    wing_params : WingParams
    design : object or None
        The design the controller was built from.
    scheduling : callable
    disturbance_config : DisturbanceConfig
    actuators : list of int
        Active actuators (empty for the open loop).
    rho_box : tuple of numpy.ndarray
        ``(rho_lower, rho_upper)`` that ``rho_excess`` measures against.
    log_period : float
        Logger sample period [s].
    """

    diagram: object
    wing: object
    plant: object
    controller: object
    disturbance: object
    monitor: object
    loggers: dict
    visualizer: object
    meshcat: object
    wing_params: object
    design: object
    scheduling: object
    disturbance_config: DisturbanceConfig
    actuators: list
    rho_box: tuple
    log_period: float

    @property
    def num_joints(self):
        """Number of joints (bars) N."""
        return self.plant.num_positions()


@dataclass
class Trajectory:
    """A simulated run, sampled every ``log_period`` (time along axis 0).

    Attributes
    ----------
    t : numpy.ndarray, shape (T,)
        Sample times [s].
    q, v : numpy.ndarray, shape (T, N)
        Joint angles [rad] and rates [rad/s].
    u : numpy.ndarray, shape (T, nu)
        Control forces [N] (exactly 0 for pruned actuators).
    w : numpy.ndarray, shape (T, N)
        Disturbance forces [N]. A log sample at a noise draw instant holds
        the value from before that draw (the sample at ``t = 0`` shows the
        seeded initial value, replaced by the first draw at ``t = 0``), so
        the draw acting over ``[k h, (k + 1) h)`` is logged in
        ``(k h, (k + 1) h]``.
    rho : numpy.ndarray, shape (T, p)
        Raw scheduling parameter ``scheduling(x)`` (not clipped).
    rho_excess : numpy.ndarray, shape (T, p)
        How far ``rho`` lay outside the box (0 inside).
    actuators : list of int
        Active actuators of the run (empty for the open loop).
    seed : int
        Seed of the noise.
    wall_time : float
        Wall-clock time of the simulation [s] (excluding the HTML export).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    w: np.ndarray
    rho: np.ndarray
    rho_excess: np.ndarray
    actuators: list
    seed: int
    wall_time: float


def _default_box(wing_params, design, p):
    """The box rho_excess is measured against (design's, else the wing's)."""
    if design is not None:
        lo = np.asarray(design.model.rho_lower, dtype=float).reshape(-1)
        hi = np.asarray(design.model.rho_upper, dtype=float).reshape(-1)
        if lo.size == p:
            return lo, hi
    # Open loop or an LTI/robust design: the quasi-LPV wing model's box.
    model = wing_lpv_model(wing_params)
    return (
        np.asarray(model.rho_lower, dtype=float),
        np.asarray(model.rho_upper, dtype=float),
    )


def build_closed_loop(
    *,
    wing_params=None,
    design=None,
    scheduling=None,
    disturbance=None,
    meshcat=None,
    log_period=0.02,
    rho_box=None,
    visualizer_period=1.0 / 32.0,
):
    """Builds the wing, controller, disturbance and loggers as one Diagram.

    Parameters
    ----------
    wing_params : WingParams, optional
        The plant (default ``WingParams()``, the paper's wing).
    design : SparseDesign, optional
        Anything with ``gain_coefficients()``, ``model.rho_lower``/
        ``rho_upper`` and ``actuators``. None gives the open loop (``u``
        held at zero).
    scheduling : callable, optional
        ``x -> rho``; default ``drake_sparse.wing.wing_scheduling`` (``q**2``).
    disturbance : DisturbanceConfig, optional
        Default: the paper's (``DisturbanceConfig()``).
    meshcat : pydrake.geometry.Meshcat, optional
        When given, a MeshcatVisualizer is added (so the same code runs
        headless in tests with None).
    log_period : float
        Sample period of the loggers [s]. Each log sample is a publish
        event, so it also caps the integrator step.
    rho_box : tuple (rho_lower, rho_upper), optional
        Box for ``rho_excess``. Default: the design's box when it schedules
        on ``scheduling(x)``, else the quasi-LPV wing model's
        (``wing_lpv_model(wing_params)``).
    visualizer_period : float
        Publish period of the visualizer [s] (also the replay frame period).

    Returns
    -------
    ClosedLoop

    Raises
    ------
    ValueError
        For a non-positive ``log_period``/``visualizer_period`` or a design
        whose gains do not match the wing's size.
    """
    wing_params = WingParams() if wing_params is None else wing_params
    scheduling = wing_scheduling if scheduling is None else scheduling
    disturbance = DisturbanceConfig() if disturbance is None else disturbance
    disturbance.validate()
    if not (math.isfinite(log_period) and log_period > 0.0):
        raise ValueError(f"log_period must be > 0 [s], got {log_period}")
    if not (math.isfinite(visualizer_period) and visualizer_period > 0.0):
        raise ValueError(
            f"visualizer_period must be > 0 [s], got {visualizer_period}"
        )

    builder = DiagramBuilder()
    wing = builder.AddSystem(MakeWingPlant(wing_params))
    plant = wing_plant(wing)
    n = plant.num_positions()
    nx = plant.num_multibody_states()
    nu = wing.GetInputPort("u").size()
    state_port = wing.GetOutputPort("state")

    if design is None:
        controller = None
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(nu)))
        zero.set_name("zero_control")
        builder.Connect(zero.get_output_port(0), wing.GetInputPort("u"))
        u_port = zero.get_output_port(0)
        actuators = []
    else:
        K = np.asarray(design.gain_coefficients(), dtype=float)
        if K.ndim != 3 or K.shape[1:] != (nu, nx):
            raise ValueError(
                f"design gains have shape {K.shape}; the wing needs "
                f"(1 + p, {nu}, {nx})"
            )
        controller = GainScheduledController.AddToBuilder(
            builder=builder,
            design=design,
            scheduling=scheduling,
            state_port=state_port,
            control_input_port=wing.GetInputPort("u"),
        )
        u_port = controller.get_control_output_port()
        actuators = controller.actuators

    source = builder.AddSystem(make_disturbance(disturbance, size=n))
    builder.Connect(source.GetOutputPort("w"), wing.GetInputPort("w"))

    p = np.asarray(scheduling(np.zeros(nx)), dtype=float).size
    if rho_box is None:
        rho_box = _default_box(wing_params, design, p)
    lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in rho_box)
    monitor = builder.AddSystem(
        SchedulingMonitor(
            scheduling=scheduling, num_states=nx, rho_lower=lo, rho_upper=hi
        )
    )
    monitor.set_name("scheduling_monitor")
    builder.Connect(state_port, monitor.get_input_port(0))

    loggers = {}
    for key, port in (
        ("state", state_port),
        ("u", u_port),
        ("w", source.GetOutputPort("w")),
        ("rho", monitor.GetOutputPort("rho")),
        ("rho_excess", monitor.GetOutputPort("rho_excess")),
    ):
        loggers[key] = LogVectorOutput(port, builder, log_period)
        loggers[key].set_name(f"log_{key}")

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            wing.GetOutputPort("query_object"),
            meshcat,
            MeshcatVisualizerParams(
                publish_period=visualizer_period, prefix=_VISUALIZER_PREFIX
            ),
        )

    diagram = builder.Build()
    diagram.set_name("closed_loop" if design is not None else "open_loop")
    return ClosedLoop(
        diagram=diagram,
        wing=wing,
        plant=plant,
        controller=controller,
        disturbance=source,
        monitor=monitor,
        loggers=loggers,
        visualizer=visualizer,
        meshcat=meshcat,
        wing_params=wing_params,
        design=design,
        scheduling=scheduling,
        disturbance_config=disturbance,
        actuators=list(actuators),
        rho_box=(lo, hi),
        log_period=float(log_period),
    )


def linearize_closed_loop(
    *, wing_params=None, design=None, scheduling=None, state=None
):
    """Linearizes the nonlinear wing under the controller, from w to state.

    The Diagram is the wing with ``u`` from the controller (or zero when
    ``design`` is None) and ``w`` exported as the only input; it is
    converted to AutoDiffXd by ``Linearize``. At ``x = 0`` the result's
    ``A`` is ``A0 + Bu K0`` of the design (``rho = 0`` inside the box).

    Parameters
    ----------
    wing_params, design, scheduling
        As for :func:`build_closed_loop`.
    state : array_like, shape (2N,), optional
        Equilibrium state (default 0), with ``w = 0``.

    Raises
    ------
    ValueError
        For a wrong-size ``state``; Drake raises RuntimeError when the
        state is not an equilibrium.

    Returns
    -------
    pydrake.systems.primitives.LinearSystem
        ``A``, ``B`` (from ``w``), ``C`` (identity, the state output), ``D``.
    """
    wing_params = WingParams() if wing_params is None else wing_params
    scheduling = wing_scheduling if scheduling is None else scheduling
    builder = DiagramBuilder()
    wing = builder.AddSystem(MakeWingPlant(wing_params))
    plant = wing_plant(wing)
    nx = plant.num_multibody_states()
    nu = wing.GetInputPort("u").size()
    if design is None:
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(nu)))
        builder.Connect(zero.get_output_port(0), wing.GetInputPort("u"))
    else:
        GainScheduledController.AddToBuilder(
            builder=builder,
            design=design,
            scheduling=scheduling,
            state_port=wing.GetOutputPort("state"),
            control_input_port=wing.GetInputPort("u"),
        )
    builder.ExportInput(wing.GetInputPort("w"), "w")
    builder.ExportOutput(wing.GetOutputPort("state"), "state")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    x0 = np.zeros(nx) if state is None else np.asarray(state, dtype=float)
    if x0.shape != (nx,):
        raise ValueError(f"state must have shape ({nx},), got {x0.shape}")
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(context), x0
    )
    nw = wing.GetInputPort("w").size()
    diagram.get_input_port(0).FixValue(context, np.zeros(nw))
    return Linearize(
        diagram,
        context,
        input_port_index=InputPortIndex(0),
        output_port_index=OutputPortIndex(0),
    )


def default_simulator_config(closed_loop):
    """The integrator settings :func:`simulate` uses by default.

    Error-controlled third-order Runge-Kutta (Drake's default scheme) with
    accuracy 1e-5 and the step capped at the logger period (the noise and
    log samples are events the step lands on anyway). Measured on the
    5-bar wing over 60 s against accuracy 1e-8: the undamped open loop's
    RMS rate is off by 0.2 % at 1e-5 (1.5 % at Drake's default 1e-4); a
    stabilized loop's metrics by about 1e-4 relative even at 1e-4. Wall
    time on this machine: about 2 s per 60 s run at 1e-5.

    Returns
    -------
    pydrake.systems.analysis.SimulatorConfig
    """
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=min(
            closed_loop.log_period, closed_loop.disturbance_config.noise_period
        ),
        accuracy=1e-5,
        use_error_control=True,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


def _bar_paths(closed_loop, context):
    """Meshcat paths of each bar's frame and of its marker visual.

    MeshcatVisualizer puts a geometry at ``/drake/<prefix>/<frame>/<name>``
    where ``<frame>`` and ``<name>`` are SceneGraph's frame and geometry
    names with ``::`` turned into ``/`` (for the wing model:
    ``/drake/visualizer/wing/bar_0/wing/actuator_marker``).

    Returns
    -------
    list of (RigidBody, str, str or None)
        The bar, its frame path and the path of its illustration geometry
        named ``actuator_marker`` (None when the model has none).
    """
    plant = closed_loop.plant
    wing_context = closed_loop.wing.GetMyContextFromRoot(context)
    query = closed_loop.wing.GetOutputPort("query_object").Eval(wing_context)
    inspector = query.inspector()
    prefix = f"/drake/{_VISUALIZER_PREFIX}"
    out = []
    for j in range(closed_loop.num_joints):
        body = plant.GetBodyByName(f"bar_{j}")
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        frame_path = f"{prefix}/{inspector.GetName(frame_id)}".replace(
            "::", "/"
        )
        marker = None
        for geometry_id in inspector.GetGeometries(
            frame_id, Role.kIllustration
        ):
            name = inspector.GetName(geometry_id)
            if name.split("::")[-1] == "actuator_marker":
                marker = f"{frame_path}/{name}".replace("::", "/")
        out.append((body, frame_path, marker))
    return out


def add_actuator_markers(closed_loop, context):
    """Marks each bar's actuator in Meshcat: green active, grey pruned.

    The wing's SDF has a sphere named ``actuator_marker`` at each bar's
    centre of mass; it is recoloured (Meshcat ``color`` property), or, for
    a model without one, a sphere is added there. Active actuators also get
    a short rod along the bar's +z axis, the direction of a positive
    control force. Everything sits under the bar's frame, so it moves with
    the bar in live views and recordings. Call it after the visualizer's
    initialization (which deletes its tree and re-adds the geometry), as
    :func:`simulate` does.

    Parameters
    ----------
    closed_loop : ClosedLoop
        Must have a meshcat.
    context : Context
        A context of ``closed_loop.diagram``.

    Returns
    -------
    list of str
        Per bar, the Meshcat path of the marker that was coloured.

    Raises
    ------
    ValueError
        If the loop was built without a meshcat.
    """
    meshcat = closed_loop.meshcat
    if meshcat is None:
        raise ValueError("closed_loop has no meshcat (build it with meshcat=)")
    thickness = float(getattr(closed_loop.wing_params, "thickness", 0.04))
    radius = 0.06
    rod_length = 0.3
    active = set(closed_loop.actuators)
    paths = []
    for j, (body, frame_path, marker) in enumerate(
        _bar_paths(closed_loop, context)
    ):
        rgba = _ACTIVE_RGBA if j in active else _PRUNED_RGBA
        com = np.asarray(body.default_com(), dtype=float)
        if marker is None:
            marker = f"{frame_path}/actuator_marker"
            meshcat.SetObject(marker, Sphere(radius), rgba)
            meshcat.SetTransform(marker, RigidTransform(com))
        else:
            meshcat.SetProperty(
                marker, "color", [rgba.r(), rgba.g(), rgba.b(), rgba.a()]
            )
        if j in active:
            # Meshcat cylinders lie along their own z axis, here the bar's.
            rod = f"{frame_path}/actuator_force"
            meshcat.SetObject(rod, Cylinder(0.2 * radius, rod_length), rgba)
            meshcat.SetTransform(
                rod,
                RigidTransform(
                    com + [0.0, 0.0, 0.5 * (thickness + rod_length)]
                ),
            )
        paths.append(marker)
    return paths


def simulate(
    closed_loop,
    *,
    duration,
    initial_state=None,
    seed=None,
    record=False,
    html_path=None,
    simulator_config=None,
):
    """Simulates a built loop and returns the logged trajectory.

    Parameters
    ----------
    closed_loop : ClosedLoop
        From :func:`build_closed_loop`.
    duration : float
        Simulated time [s].
    initial_state : array_like, shape (2N,), optional
        ``[q(0); v(0)]``; default from the loop's ``DisturbanceConfig``
        (``initial_angles``, ``initial_rates``).
    seed : int, optional
        Noise seed; default the config's ``seed``. Same seed, same run.
    record : bool
        With a meshcat: record the run and publish it as a replay
        (StartRecording, simulate, StopRecording, PublishRecording).
    html_path : str or pathlib.Path, optional
        With ``record``: write ``meshcat.StaticHtml()`` there, a
        self-contained replay file.
    simulator_config : SimulatorConfig, optional
        Default :func:`default_simulator_config`.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        For a non-positive duration, a wrong-size initial state, a
        negative seed, or ``record``/``html_path`` without a meshcat.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be > 0 [s], got {duration}")
    if (record or html_path is not None) and closed_loop.meshcat is None:
        raise ValueError(
            "record and html_path need a loop built with a meshcat "
            "(build_closed_loop(meshcat=...))"
        )
    if html_path is not None and not record:
        raise ValueError("html_path needs record=True")
    n = closed_loop.num_joints
    if initial_state is None:
        x0 = initial_condition(closed_loop.disturbance_config, n)
    else:
        x0 = np.asarray(initial_state, dtype=float).reshape(-1)
        if x0.shape != (2 * n,) or not np.all(np.isfinite(x0)):
            raise ValueError(
                f"initial_state must be {2 * n} finite numbers [q; v], got "
                f"shape {x0.shape}"
            )
    seed = closed_loop.disturbance_config.seed if seed is None else seed
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed}")
    seed = int(seed)

    diagram = closed_loop.diagram
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    plant_context = closed_loop.plant.GetMyMutableContextFromRoot(context)
    closed_loop.plant.SetPositionsAndVelocities(plant_context, x0)

    simulator = Simulator(diagram, context)
    config = (
        default_simulator_config(closed_loop)
        if simulator_config is None
        else simulator_config
    )
    ApplySimulatorConfig(config, simulator)
    visualizer = closed_loop.visualizer
    start = time.perf_counter()
    if record:
        visualizer.StartRecording()
    simulator.Initialize()
    if closed_loop.meshcat is not None:
        add_actuator_markers(closed_loop, context)
        # Frame the whole wing (N bars along +x from the wall), seen from
        # the side and a little above, instead of meshcat's default view.
        span = closed_loop.wing_params.num_bars * closed_loop.wing_params.length
        closed_loop.meshcat.SetCameraPose(
            camera_in_world=[0.5 * span, -1.3 * span, 0.35 * span],
            target_in_world=[0.5 * span, 0.0, 0.0],
        )
    simulator.AdvanceTo(float(duration))
    wall = time.perf_counter() - start
    if record:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        if html_path is not None:
            with open(html_path, "w", encoding="utf-8") as f:
                f.write(closed_loop.meshcat.StaticHtml())

    logs = {
        key: logger.FindLog(context)
        for key, logger in closed_loop.loggers.items()
    }
    t = logs["state"].sample_times()
    data = {}
    for key, log in logs.items():
        values = log.data().T
        if values.shape[0] != t.size:
            raise RuntimeError(
                f"logger {key!r} has {values.shape[0]} samples, the state "
                f"logger {t.size}"
            )
        data[key] = values
    return Trajectory(
        t=np.array(t),
        q=data["state"][:, :n].copy(),
        v=data["state"][:, n:].copy(),
        u=data["u"],
        w=data["w"],
        rho=data["rho"],
        rho_excess=data["rho_excess"],
        actuators=list(closed_loop.actuators),
        seed=seed,
        wall_time=wall,
    )


def _trailing_rms(t, values, window):
    """RMS over all columns of ``values`` in the trailing time window."""
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(window / dt)))
    s = np.mean(values**2, axis=1)
    c = np.cumsum(np.concatenate([[0.0], s]))
    k = np.arange(1, s.size + 1)
    lo = np.maximum(0, k - n)
    return np.sqrt((c[k] - c[lo]) / (k - lo))


def _stays_within(t, signal, band):
    """First time after which ``signal <= band`` to the end (inf if never)."""
    outside = np.flatnonzero(signal > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def metrics(
    trajectory,
    *,
    design=None,
    settle_fraction=0.05,
    envelope_fraction=0.5,
    envelope_window=2.0,
):
    """Summary numbers of a run (peaks, RMS, overshoot, settling, box).

    Definitions (every RMS is over the samples, uniformly spaced):

    - ``peak_u[i]`` = max_t |u_i(t)|, the paper's ||u_i||_inf; ``rms_u[i]``.
    - ``peak_q[j]`` = max_t |q_j(t)|; ``peak_q_max`` = max over joints.
    - ``overshoot[j]``: the swing past zero, opposite to the initial
      deflection, relative to it: max_t max(0, -sign(q_j(0)) q_j(t)) /
      |q_j(0)| (nan when q_j(0) = 0). 1 means an undamped swing to the
      mirror angle. ``overshoot_max`` = max over joints (ignoring nan).
    - ``peak_ratio`` = ``peak_q_max`` / max_j |q_j(0)|.
    - ``settling_time``: the classic criterion on the angles, the first
      time after which max_j |q_j(t)| stays within ``settle_band`` =
      ``settle_fraction * max_j |q_j(0)|`` (5 % by default) to the end of
      the run, ``inf`` if the last sample is outside it. It measures the
      initial-condition response: under the paper's persistent noise and
      gust the angles never return to within 5 % of 0.1 rad, so it is
      meaningful on a run with ``DisturbanceConfig(noise_amplitude=0,
      gust_amplitude=0)``. With q(0) = 0 the band is relative to
      ``peak_q_max``.
    - ``envelope_settling_time``: a settling time that stays meaningful
      with persistent noise. The oscillation envelope is e(t), the RMS of
      the joint rates over all joints and the trailing ``envelope_window``
      seconds (rates, not angles, so the slow gust's quasi-static
      deflection does not count); it is the first time after which e(t)
      stays below ``envelope_fraction`` times its peak over the run (inf if
      the last sample is above: e.g. the undamped open loop, whose envelope
      the noise keeps growing). Under feedback the transient from the
      initial condition decays into the noise-driven floor, which with the
      paper's disturbance sits at roughly 30-40 % of the transient peak,
      hence the default 0.5.
    - ``rms_q``, ``rms_v``: over all joints and samples; ``rms_q_joint``.
    - ``rho_outside_fraction``: fraction of samples with any
      ``rho_excess > 0``; ``rho_outside_fraction_param`` per parameter;
      ``max_rho_excess``.
    - With ``design``: ``active_actuators``, ``pruned_actuators``,
      ``num_active`` and ``pruned_peak_u`` (max |u| over the pruned ones;
      0.0 when they were silent).

    Parameters
    ----------
    trajectory : Trajectory
    design : SparseDesign, optional
        For the active/pruned split (``design.actuators``).
    settle_fraction : float
        Band of ``settling_time``, relative to the initial deflection.
    envelope_fraction : float
        Band of ``envelope_settling_time``, relative to the envelope's peak.
    envelope_window : float
        Trailing window of the rate envelope [s].

    Returns
    -------
    dict
        Plain floats and lists (JSON-ready), keys as above plus
        ``duration``.

    Raises
    ------
    ValueError
        For fractions outside (0, 1), a non-positive window or a trajectory
        with fewer than 2 samples.
    """
    for name, value in (
        ("settle_fraction", settle_fraction),
        ("envelope_fraction", envelope_fraction),
    ):
        if not (0.0 < value < 1.0):
            raise ValueError(f"{name} must be in (0, 1), got {value}")
    if not (math.isfinite(envelope_window) and envelope_window > 0.0):
        raise ValueError(
            f"envelope_window must be > 0 [s], got {envelope_window}"
        )
    tr = trajectory
    if tr.t.size < 2:
        raise ValueError("trajectory must have at least 2 samples")
    q, v, u = tr.q, tr.v, tr.u
    abs_q = np.abs(q)
    q0 = q[0]
    peak_q = abs_q.max(axis=0)
    initial = float(np.max(np.abs(q0)))
    overshoot = []
    for j in range(q.shape[1]):
        if q0[j] == 0.0:
            overshoot.append(float("nan"))
        else:
            swing = np.max(np.maximum(0.0, -np.sign(q0[j]) * q[:, j]))
            overshoot.append(float(swing / abs(q0[j])))
    finite = [o for o in overshoot if not math.isnan(o)]
    reference = initial if initial > 0.0 else float(peak_q.max())
    band = settle_fraction * reference
    envelope = _trailing_rms(tr.t, v, envelope_window)
    excess = tr.rho_excess
    out_any = (
        np.any(excess > 0.0, axis=1)
        if excess.shape[1]
        else np.zeros(tr.t.size, dtype=bool)
    )
    result = {
        "duration": float(tr.t[-1] - tr.t[0]),
        "peak_u": np.abs(u).max(axis=0).tolist(),
        "rms_u": np.sqrt(np.mean(u**2, axis=0)).tolist(),
        "peak_q": peak_q.tolist(),
        "peak_q_max": float(peak_q.max()),
        "peak_ratio": (
            float(peak_q.max() / initial) if initial > 0.0 else float("nan")
        ),
        "overshoot": overshoot,
        "overshoot_max": max(finite) if finite else float("nan"),
        "settle_band": float(band),
        "settling_time": _stays_within(tr.t, abs_q.max(axis=1), band),
        "envelope_peak": float(envelope.max()),
        "envelope_settling_time": _stays_within(
            tr.t, envelope, envelope_fraction * float(envelope.max())
        ),
        "rms_q": float(np.sqrt(np.mean(q**2))),
        "rms_q_joint": np.sqrt(np.mean(q**2, axis=0)).tolist(),
        "rms_v": float(np.sqrt(np.mean(v**2))),
        "rho_outside_fraction": float(np.mean(out_any)),
        "rho_outside_fraction_param": (np.mean(excess > 0.0, axis=0).tolist()),
        "max_rho_excess": float(excess.max()) if excess.size else 0.0,
    }
    if design is not None:
        nu = u.shape[1]
        active = sorted(int(i) for i in design.actuators)
        pruned = [i for i in range(nu) if i not in active]
        result["active_actuators"] = active
        result["pruned_actuators"] = pruned
        result["num_active"] = len(active)
        result["pruned_peak_u"] = (
            float(np.abs(u[:, pruned]).max()) if pruned else 0.0
        )
    return result
