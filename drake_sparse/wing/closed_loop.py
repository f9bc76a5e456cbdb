"""The wing in the core's closed loop: plant, ports, box, markers, camera.

The generic :func:`drake_sparse.systems.closed_loop.build_closed_loop` takes any
plant; this module fills it in for the wing (:func:`MakeWingPlant`, ports
``u``, ``w``, ``state`` and ``query_object``, the scheduling map ``q**2``,
the quasi-LPV model's box for monitoring, a marker per bar and a side
view framing the whole wing).

Examples
--------
>>> from drake_sparse import simulate
>>> loop = build_wing_closed_loop()        # open loop, the paper's wing
>>> loop.num_states, loop.actuators
(10, [])
"""

from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, Diagram
from pydrake.systems.primitives import LinearSystem

from drake_sparse.systems.actuator_failures import FailureSchedule
from drake_sparse.systems.closed_loop import (
    ClosedLoop,
    build_closed_loop,
    linearize_closed_loop,
)
from drake_sparse.systems.disturbance import DisturbanceConfig
from drake_sparse.systems.plant_model import (
    MODEL_ATOL,
    MODEL_RTOL,
    Box,
    Scheduling,
)
from drake_sparse.systems.replay import ActuatorMarker, body_markers
from drake_sparse.wing.lpv import wing_lpv_model, wing_scheduling
from drake_sparse.wing.plant import MakeWingPlant, WingParams, wing_plant
from drake_sparse.wing.scenario import wing_disturbance

__all__ = [
    "WING_PORTS",
    "build_wing_closed_loop",
    "linearize_wing_closed_loop",
    "wing_camera",
    "wing_markers",
]

#: The wing's ports, as build_closed_loop's keyword arguments.
WING_PORTS: dict[str, Any] = dict(
    actuation_input="u", disturbance_input="w", state_output="state"
)


def wing_markers(
    params: WingParams,
) -> Callable[[ClosedLoop, Context], list[ActuatorMarker]]:
    """The marker callback for a wing: each bar's force point and normal.

    The wing's SDF has a sphere named ``actuator_marker`` at each bar's
    centre of mass (recoloured); the force rod starts at the bar's top
    face along its +z axis, the direction of a positive force.

    Returns
    -------
    callable
        ``(closed_loop, context) -> list of ActuatorMarker``.
    """
    n, thickness = int(params.num_bars), float(params.thickness)

    def markers(
        closed_loop: ClosedLoop, context: Context
    ) -> list[ActuatorMarker]:
        # The wing loop's plant is MakeWingPlant's Diagram (ClosedLoop types
        # it as any System).
        plant = wing_plant(cast(Diagram, closed_loop.plant))
        bodies = [plant.GetBodyByName(f"bar_{j}") for j in range(n)]
        found: list[ActuatorMarker] = body_markers(
            closed_loop, context, plant, bodies, clearance=0.5 * thickness
        )
        return found

    return markers


def wing_camera(
    params: WingParams,
) -> tuple[Sequence[float], Sequence[float]]:
    """A side view, a little above, framing the N bars along +x (the
    wall's end and the tip at the picture's edges, room for the tip's
    swing above and below)."""
    span = params.num_bars * params.length
    return [0.5 * span, -0.75 * span, 0.25 * span], [0.5 * span, 0.0, 0.0]


def _wing_box(params):
    model = wing_lpv_model(params)
    return (
        np.asarray(model.rho_lower, dtype=float),
        np.asarray(model.rho_upper, dtype=float),
    )


def build_wing_closed_loop(
    *,
    wing_params: WingParams | None = None,
    design: Any = None,
    scheduling: Scheduling | None = None,
    disturbance: DisturbanceConfig | None = None,
    meshcat: Meshcat | None = None,
    log_period: float = 0.02,
    rho_box: Box | None = None,
    visualizer_period: float = 1.0 / 32.0,
    model_rtol: float = MODEL_RTOL,
    model_atol: float = MODEL_ATOL,
    failures: FailureSchedule | None = None,
) -> ClosedLoop:
    """:func:`~drake_sparse.systems.closed_loop.build_closed_loop` on the wing.

    Parameters
    ----------
    wing_params : WingParams, optional
        The plant (default ``WingParams()``, the paper's wing).
    design : SparseDesign, optional
        None gives the open loop.
    scheduling : callable, optional
        Default :func:`wing_scheduling` (``q**2``).
    rho_box : tuple, optional
        Box for ``rho_excess``. Default: the design's box when it schedules
        on ``scheduling(x)``, else the quasi-LPV wing model's
        (``wing_lpv_model(wing_params)``).
    disturbance, meshcat, log_period, visualizer_period, model_rtol,
    model_atol, failures
        As for :func:`~drake_sparse.systems.closed_loop.build_closed_loop`.

    Returns
    -------
    ClosedLoop
    """
    params = WingParams() if wing_params is None else wing_params
    scheduling = wing_scheduling if scheduling is None else scheduling
    p = np.asarray(scheduling(np.zeros(2 * params.num_bars))).size
    if rho_box is None and design is not None:
        if design.model.num_params == p:
            rho_box = (design.model.rho_lower, design.model.rho_upper)
    if rho_box is None:
        # Open loop or an LTI/robust design: the quasi-LPV model's box.
        rho_box = _wing_box(params)
    return build_closed_loop(
        MakeWingPlant(params),
        **WING_PORTS,
        scheduling=scheduling,
        design=design,
        # The wing's own default (the paper's), not the core's.
        disturbance=wing_disturbance() if disturbance is None
        else disturbance,
        rho_box=rho_box,
        log_period=log_period,
        num_positions=params.num_bars,
        meshcat=meshcat,
        geometry_output="query_object",
        visualizer_period=visualizer_period,
        markers=wing_markers(params),
        camera=wing_camera(params),
        model_rtol=model_rtol,
        model_atol=model_atol,
        failures=failures,
    )


def linearize_wing_closed_loop(
    *,
    wing_params: WingParams | None = None,
    design: Any = None,
    scheduling: Scheduling | None = None,
    state: np.ndarray | None = None,
) -> LinearSystem:
    """:func:`~drake_sparse.systems.closed_loop.linearize_closed_loop` on the
    wing.

    At ``x = 0`` the result's ``A`` is ``A0 + Bu K0`` of the design.
    """
    params = WingParams() if wing_params is None else wing_params
    return linearize_closed_loop(
        MakeWingPlant(params),
        **WING_PORTS,
        scheduling=wing_scheduling if scheduling is None else scheduling,
        design=design,
        state=state,
    )
