"""Simulation of a built closed loop, and its logged trajectory.

A run is repeatable: :func:`simulate` seeds the Diagram's random context
(``SetRandomContext`` with a ``RandomGenerator(seed)``), so the same seed
gives the same trajectory.

Examples
--------
A mass on a damped spring, ``x = [q; v]``, with one actuator and one
disturbance force, as a Diagram with ports ``u``, ``w`` and ``state``:

>>> import numpy as np
>>> from pydrake.systems.framework import DiagramBuilder
>>> from pydrake.systems.primitives import LinearSystem, Multiplexer
>>> builder = DiagramBuilder()
>>> mux = builder.AddSystem(Multiplexer([1, 1]))
>>> A = np.array([[0.0, 1.0], [-1.0, -0.1]])
>>> B = np.array([[0.0, 0.0], [1.0, 1.0]])
>>> mass = builder.AddSystem(LinearSystem(A, B, np.eye(2), np.zeros((2, 2))))
>>> builder.Connect(mux.get_output_port(), mass.get_input_port())
>>> _ = builder.ExportInput(mux.get_input_port(0), "u")
>>> _ = builder.ExportInput(mux.get_input_port(1), "w")
>>> _ = builder.ExportOutput(mass.get_output_port(), "state")
>>> plant = builder.Build()
>>> ports = dict(actuation_input="u", disturbance_input="w",
...              state_output="state")
>>> from drake_sparse import build_closed_loop
>>> loop = build_closed_loop(plant, **ports, scheduling=lambda x: x[:0])
>>> traj = simulate(loop, duration=1.0, seed=0)
>>> float(traj.t[-1]), traj.q.shape, traj.x.shape
(1.0, (51, 1), (51, 2))
>>> float(traj.q[0, 0])  # DisturbanceConfig().initial_angles
0.1
"""

import logging
import math
import time
from dataclasses import dataclass, field
from os import PathLike

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import EventStatus

from drake_sparse.common.errors import InvalidArgumentError, SimulationError
from drake_sparse.systems.actuator_failures import add_failure_markers
from drake_sparse.systems.closed_loop import ClosedLoop
from drake_sparse.systems.disturbance import initial_condition
from drake_sparse.systems.plant_model import set_plant_state
from drake_sparse.systems.replay import (
    add_actuator_markers,
    animate_force_arrows,
)
from drake_sparse.systems.scheduling_signal import rate_exceedance

__all__ = ["Trajectory", "default_simulator_config", "simulate"]

_log = logging.getLogger(__name__)


@dataclass
class Trajectory:
    """A simulated run, sampled every ``log_period`` (time along axis 0).

    Attributes
    ----------
    t : numpy.ndarray, shape (T,)
        Sample times [s].
    q, v : numpy.ndarray, shape (T, N) and (T, nx - N)
        The state ``x = [q; v]`` split after ``num_positions`` entries
        (for the wing: joint angles [rad] and rates [rad/s]).
    u : numpy.ndarray, shape (T, nu)
        Control forces (exactly 0 for pruned actuators).
    w : numpy.ndarray, shape (T, nw)
        Disturbance. A log sample at a noise draw instant holds the value
        from before that draw (the sample at ``t = 0`` shows the seeded
        initial value, replaced by the first draw at ``t = 0``), so the draw
        acting over ``[k h, (k + 1) h)`` is logged in ``(k h, (k + 1) h]``.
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
    u_commanded : numpy.ndarray, shape (T, nu), or None
        With failures injected: the controller's command (``u`` is then
        the force applied, 0 for a failed actuator).
    failure_mask : numpy.ndarray, shape (T, nu), or None
        With failures injected: 1 where the actuator had failed.
    scenario : numpy.ndarray, shape (T,), or None
        With a controller bank: the index of the scenario whose gain
        acted (``ControllerBank.scenarios``; 0 healthy).
    failure_times : dict of int to float
        ``{actuator: failure time [s]}`` of the run (empty: none).
    rate_exceeded : numpy.ndarray, shape (p,)
        Per parameter, the fraction of the run's time in which the logged
        rho changed faster than the loop's rate bound (``|d rho_j/dt| >
        nu_j`` between log samples,
        :func:`~drake_sparse.systems.scheduling_signal.rate_exceedance`);
        0 for unbounded parameters and for the open loop.
    stopped : str or None
        Why the run ended before its ``duration`` (a diverging loop
        stopped by ``simulate(max_angle=...)``); None when it ran to the
        end.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    w: np.ndarray
    rho: np.ndarray
    rho_excess: np.ndarray
    actuators: list[int]
    seed: int
    wall_time: float
    u_commanded: np.ndarray | None = None
    failure_mask: np.ndarray | None = None
    scenario: np.ndarray | None = None
    failure_times: dict[int, float] = field(default_factory=dict)
    #: Why the run ended before ``duration`` (``simulate(max_angle=...)``:
    #: the first time some ``abs(q_j)`` exceeded it), None when it did not.
    stopped: str | None = None
    rate_exceeded: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def x(self) -> np.ndarray:
        """The whole state ``[q, v]``, shape (T, nx)."""
        return np.hstack([self.q, self.v])


def default_simulator_config(closed_loop: ClosedLoop) -> SimulatorConfig:
    """The integrator settings :func:`simulate` uses by default.

    Error-controlled third-order Runge-Kutta (Drake's default scheme) with
    accuracy 1e-5 and the step capped at the logger period (the noise and
    log samples are events the step lands on anyway). Measured on the
    5-bar wing over 60 s against accuracy 1e-8: the undamped open loop's
    RMS rate is off by 0.2 % at 1e-5 (1.5 % at Drake's default 1e-4); a
    stabilized loop's metrics by about 1e-4 relative even at 1e-4. Its
    wall time per run: docs/performance.md.

    Returns
    -------
    SimulatorConfig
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


def _initial_state(closed_loop, initial_state):
    nx, n = closed_loop.num_states, closed_loop.num_positions
    if initial_state is None:
        if nx != 2 * n:
            raise InvalidArgumentError(
                f"the state has {nx} entries, not [q; v] with {n} positions: "
                "pass initial_state"
            )
        x0 = initial_condition(closed_loop.disturbance_config, n)
        # About an operating point the configured start is a deviation.
        return closed_loop.operating_state + x0
    x0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
        raise InvalidArgumentError(
            f"initial_state must be {nx} finite numbers [q; v], got "
            f"shape {x0.shape}"
        )
    return x0


def simulate(
    closed_loop: ClosedLoop,
    *,
    duration: float,
    initial_state: np.ndarray | None = None,
    seed: int | None = None,
    record: bool = False,
    html_path: str | PathLike | None = None,
    simulator_config: SimulatorConfig | None = None,
    max_angle: float | None = None,
) -> Trajectory:
    """Simulates a built loop and returns the logged trajectory.

    Parameters
    ----------
    closed_loop : ClosedLoop
        From :func:`~drake_sparse.systems.closed_loop.build_closed_loop`.
    duration : float
        Simulated time [s].
    initial_state : array_like, shape (nx,), optional
        ``x(0)``; default ``[q(0); v(0)]`` from the loop's
        ``DisturbanceConfig`` (``initial_angles``, ``initial_rates``),
        added to the loop's operating point ``x_op`` when it has one.
    seed : int, optional
        Noise seed; default the config's ``seed``. Same seed, same run.
    record : bool
        With a meshcat: record the run and publish it as a replay
        (StartRecording, simulate, StopRecording, PublishRecording).
    html_path : str or path, optional
        With ``record``: write ``meshcat.StaticHtml()`` there, a
        self-contained replay file.
    simulator_config : SimulatorConfig, optional
        Default :func:`default_simulator_config`.
    max_angle : float, optional
        Stop the run when some ``abs(q_j)`` exceeds this (a diverging
        loop, e.g. one destabilised by a failure, whose growing angles
        only make the integrator's steps smaller);
        :attr:`Trajectory.stopped` then says when. None (default): run
        to ``duration``.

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
        raise InvalidArgumentError(f"duration must be > 0 [s], got {duration}")
    if (record or html_path is not None) and closed_loop.meshcat is None:
        raise InvalidArgumentError(
            "record and html_path need a loop built with a meshcat "
            "(build_closed_loop(meshcat=...))"
        )
    if html_path is not None and not record:
        raise InvalidArgumentError("html_path needs record=True")
    x0 = _initial_state(closed_loop, initial_state)
    seed = closed_loop.disturbance_config.seed if seed is None else seed
    if int(seed) != seed or seed < 0:
        raise InvalidArgumentError(f"seed must be an integer >= 0, got {seed}")
    seed = int(seed)

    diagram = closed_loop.diagram
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    plant = closed_loop.plant
    set_plant_state(plant, plant.GetMyMutableContextFromRoot(context), x0)

    simulator = Simulator(diagram, context)
    config = (
        default_simulator_config(closed_loop)
        if simulator_config is None
        else simulator_config
    )
    ApplySimulatorConfig(config, simulator)
    visualizer = closed_loop.visualizer
    meshcat = closed_loop.meshcat
    start = time.perf_counter()
    marks: list = []
    if record:
        visualizer.StartRecording()
    simulator.Initialize()
    if meshcat is not None:
        if closed_loop.markers is not None:
            marks = closed_loop.markers(closed_loop, context)
            add_actuator_markers(meshcat, marks, closed_loop.actuators)
        if closed_loop.camera is not None:
            camera, target = closed_loop.camera
            # pydrake's stubs want ndarray[float64]; pybind takes sequences.
            meshcat.SetCameraPose(
                camera_in_world=camera,  # type: ignore[arg-type]
                target_in_world=target,  # type: ignore[arg-type]
            )
    if max_angle is not None:
        if not (math.isfinite(max_angle) and max_angle > 0):
            raise InvalidArgumentError(
                f"max_angle must be finite and > 0 [rad], got {max_angle}")
        n = closed_loop.num_positions
        port = closed_loop.state_port

        def monitor(root):
            q = np.asarray(port.Eval(port.get_system()
                                     .GetMyContextFromRoot(root)))[:n]
            if np.max(np.abs(q), initial=0.0) > max_angle:
                return EventStatus.ReachedTermination(
                    diagram, f"an angle exceeded {max_angle:g} rad")
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
    simulator.AdvanceTo(float(duration))
    end = float(context.get_time())
    stopped = None
    if end < float(duration):
        stopped = (f"stopped at t = {end:.3g} s: an angle exceeded "
                   f"{max_angle:g} rad")
        duration = end
    wall = time.perf_counter() - start
    if record:
        visualizer.StopRecording()
        if marks and meshcat is not None:
            # Each force arrow's length follows the applied force.
            u_log = closed_loop.loggers["u"].FindLog(context)
            animate_force_arrows(
                visualizer.get_mutable_recording(), marks,
                closed_loop.actuators, u_log.sample_times(),
                u_log.data().T, duration=float(duration))
        if marks and meshcat is not None and (
                closed_loop.failures is not None):
            # The failed actuators turn red from their failure frames on.
            add_failure_markers(
                meshcat, visualizer.get_mutable_recording(), marks,
                closed_loop.failures.schedule.failure_times(),
                closed_loop.actuators, duration=float(duration))
        visualizer.PublishRecording()
        if html_path is not None and meshcat is not None:
            with open(html_path, "w", encoding="utf-8") as f:
                f.write(meshcat.StaticHtml())

    logs = {
        key: logger.FindLog(context)
        for key, logger in closed_loop.loggers.items()
    }
    t = logs["state"].sample_times()
    data = {}
    for key, log in logs.items():
        values = log.data().T
        if values.shape[0] != t.size:
            raise SimulationError(
                f"logger {key!r} has {values.shape[0]} samples, the state "
                f"logger {t.size}"
            )
        data[key] = values
    n = closed_loop.num_positions
    nu_rate = getattr(closed_loop, "rate_bounds", None)
    p = data["rho"].shape[1]
    exceeded = (np.zeros(p) if nu_rate is None
                else rate_exceedance(t, data["rho"], nu_rate))
    if np.any(exceeded > 0):
        # The certificate of a parameter-dependent X assumes the bounds.
        _log.warning(
            "the scheduling parameters exceeded their rate bounds %s for "
            "%s of the run (Trajectory.rate_exceeded)",
            np.asarray(nu_rate).tolist(),
            [f"{100 * v:.1f} %" for v in exceeded])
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
        u_commanded=data.get("u_commanded"),
        failure_mask=data.get("failure_mask"),
        scenario=(None if "scenario" not in data
                  else data["scenario"][:, 0].copy()),
        failure_times=(
            {} if closed_loop.failures is None
            else closed_loop.failures.schedule.failure_times()),
        rate_exceeded=exceeded,
        stopped=stopped,
    )
