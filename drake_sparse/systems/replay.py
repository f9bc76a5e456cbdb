"""Meshcat replays of a closed loop: visualizer, actuator markers, HTML.

A loop built with a ``meshcat`` (and the plant's SceneGraph
``query_object`` output) gets a ``MeshcatVisualizer``;
:func:`drake_sparse.systems.simulation.simulate` records the run and can write
``meshcat.StaticHtml()``, a self-contained replay file. Actuators are drawn
from :class:`ActuatorMarker` data the application gives (a callback
``(closed_loop, context) -> list of ActuatorMarker``): active ones green
with a rod along the force direction, pruned ones grey and translucent.
:func:`body_markers` makes them for point forces at bodies of a
MultibodyPlant.

Examples
--------
>>> m = ActuatorMarker(frame_path="/drake/visualizer/robot/link",
...                    position=(0.0, 0.0, 0.1))
>>> m.marker_path
'/drake/visualizer/robot/link/actuator_marker'
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    QueryObject,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort

from drake_sparse.common.errors import InvalidArgumentError


class GeometrySource(Protocol):
    """What :func:`body_markers` needs of a closed loop: the plant system
    and its geometry output (a
    :class:`~drake_sparse.systems.closed_loop.ClosedLoop` is one; typed
    by this protocol so that this module does not import the closed loop,
    which imports it)."""

    plant: Any
    geometry_port: OutputPort | None

__all__ = [
    "ACTIVE_RGBA",
    "PRUNED_RGBA",
    "VISUALIZER_PREFIX",
    "ActuatorMarker",
    "GeometrySource",
    "add_actuator_markers",
    "add_visualizer",
    "body_markers",
]

# Marker colours in the Meshcat replay: an active actuator is green, a
# pruned one (or every one in the open loop) grey and translucent.
ACTIVE_RGBA = Rgba(0.1, 0.75, 0.2, 1.0)
PRUNED_RGBA = Rgba(0.55, 0.55, 0.55, 0.45)
# MeshcatVisualizer's prefix: its geometry lives under /drake/<prefix>/.
VISUALIZER_PREFIX = "visualizer"


@dataclass
class ActuatorMarker:
    """Where one actuator is drawn in Meshcat.

    Attributes
    ----------
    frame_path : str
        Meshcat path of the frame the actuator moves with.
    position : sequence of float
        Point of application in that frame [m].
    direction : sequence of float
        Unit direction of a positive force in that frame.
    clearance : float
        Distance from ``position`` along ``direction`` where the force rod
        starts [m] (e.g. half the body's thickness).
    geometry_path : str or None
        Path of an existing visual to recolour; None adds a sphere at
        ``position``.
    """

    frame_path: str
    position: ArrayLike
    direction: ArrayLike = (0.0, 0.0, 1.0)
    clearance: float = 0.0
    geometry_path: str | None = field(default=None)

    @property
    def marker_path(self) -> str:
        """The path that is coloured: the visual's, or the added sphere's."""
        if self.geometry_path is not None:
            return self.geometry_path
        return f"{self.frame_path}/actuator_marker"


def add_visualizer(
    builder: DiagramBuilder,
    query_object: OutputPort,
    meshcat: Meshcat,
    *,
    publish_period: float,
) -> MeshcatVisualizer:
    """Adds a MeshcatVisualizer under ``/drake/visualizer``."""
    return MeshcatVisualizer.AddToBuilder(
        builder,
        query_object,
        meshcat,
        MeshcatVisualizerParams(
            publish_period=publish_period, prefix=VISUALIZER_PREFIX
        ),
    )


def body_markers(
    closed_loop: GeometrySource,
    context: Context,
    plant: Any,
    bodies: Sequence[Any],
    *,
    geometry_name: str = "actuator_marker",
    direction: ArrayLike = (0.0, 0.0, 1.0),
    clearance: float = 0.0,
) -> list[ActuatorMarker]:
    """Markers for point forces at the centres of mass of ``bodies``.

    MeshcatVisualizer puts a geometry at ``/drake/<prefix>/<frame>/<name>``
    where ``<frame>`` and ``<name>`` are SceneGraph's frame and geometry
    names with ``::`` turned into ``/``. A body's illustration geometry
    named ``geometry_name`` is recoloured; without one a sphere is added.

    Parameters
    ----------
    closed_loop : ClosedLoop
        Built with a ``geometry_output``.
    context : Context
        A context of ``closed_loop.diagram``.
    plant : MultibodyPlant
        The plant (inside ``closed_loop.plant``) the bodies belong to.
    bodies : sequence of RigidBody
        One per actuator, in actuator order.
    geometry_name, direction, clearance
        See :class:`ActuatorMarker`.

    Returns
    -------
    list of ActuatorMarker
    """
    port = closed_loop.geometry_port
    if port is None:
        raise InvalidArgumentError("closed_loop has no geometry_output")
    # A geometry output holds a QueryObject (the stubs say object).
    query = cast(
        QueryObject,
        port.Eval(closed_loop.plant.GetMyContextFromRoot(context)),
    )
    inspector = query.inspector()
    prefix = f"/drake/{VISUALIZER_PREFIX}"
    out = []
    for body in bodies:
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        frame_path = f"{prefix}/{inspector.GetName(frame_id)}".replace(
            "::", "/"
        )
        geometry = None
        for geometry_id in inspector.GetGeometries(
            frame_id, Role.kIllustration
        ):
            name = inspector.GetName(geometry_id)
            if name.split("::")[-1] == geometry_name:
                geometry = f"{frame_path}/{name}".replace("::", "/")
        out.append(
            ActuatorMarker(
                frame_path=frame_path,
                position=np.asarray(body.default_com(), dtype=float),
                direction=direction,
                clearance=clearance,
                geometry_path=geometry,
            )
        )
    return out


def add_actuator_markers(
    meshcat: Meshcat,
    markers: Sequence[ActuatorMarker],
    active: Sequence[int],
    *,
    radius: float = 0.06,
    rod_length: float = 0.3,
) -> list[str]:
    """Draws each actuator in Meshcat: green active, grey pruned.

    Everything sits under the marker's frame, so it moves with the body in
    live views and recordings. Call it after the visualizer's
    initialization (which deletes its tree and re-adds the geometry), as
    :func:`drake_sparse.systems.simulation.simulate` does.

    Parameters
    ----------
    meshcat : Meshcat
    markers : sequence of ActuatorMarker
        One per actuator.
    active : sequence of int
        Active actuators (indices into ``markers``).
    radius, rod_length : float
        Size of an added sphere and of the force rod [m].

    Returns
    -------
    list of str
        Per actuator, the Meshcat path that was coloured.
    """
    on = {int(i) for i in active}
    paths = []
    for j, marker in enumerate(markers):
        rgba = ACTIVE_RGBA if j in on else PRUNED_RGBA
        position = np.asarray(marker.position, dtype=float)
        path = marker.marker_path
        if marker.geometry_path is None:
            meshcat.SetObject(path, Sphere(radius), rgba)
            meshcat.SetTransform(path, RigidTransform(position))
        else:
            meshcat.SetProperty(
                path, "color", [rgba.r(), rgba.g(), rgba.b(), rgba.a()]
            )
        if j in on:
            # Meshcat cylinders lie along their own z axis: turn it onto
            # the force direction.
            rod = f"{marker.frame_path}/actuator_force_{j}"
            direction = np.asarray(marker.direction, dtype=float)
            direction = direction / np.linalg.norm(direction)
            meshcat.SetObject(rod, Cylinder(0.2 * radius, rod_length), rgba)
            meshcat.SetTransform(
                rod,
                RigidTransform(
                    RotationMatrix.MakeFromOneVector(direction, 2),
                    position
                    + direction * (marker.clearance + 0.5 * rod_length),
                ),
            )
        paths.append(path)
    return paths
