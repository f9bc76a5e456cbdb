"""Meshcat replays of a closed loop: visualizer, actuator markers, HTML.

A loop built with a ``meshcat`` (and the plant's SceneGraph
``query_object`` output) gets a ``MeshcatVisualizer``;
:func:`drake_sparse.systems.simulation.simulate` records the run and can write
``meshcat.StaticHtml()``, a self-contained replay file. Actuators are drawn
from :class:`ActuatorMarker` data the application gives (a callback
``(closed_loop, context) -> list of ActuatorMarker``): active ones green
with a rod along the force direction, pruned ones grey and translucent.
:func:`actuator_markers` makes them for the candidates of a
:class:`~drake_sparse.systems.point_forces.PointForces` group (point forces
and joint torques), one per actuator with its name, at the point or joint
it acts at, so two actuators on one link get their own Meshcat paths and
colours; :func:`body_markers` makes one per body, at its centre of mass.

Examples
--------
>>> m = ActuatorMarker(frame_path="/drake/visualizer/robot/link",
...                    position=(0.0, 0.0, 0.1))
>>> m.marker_path
'/drake/visualizer/robot/link/actuator_marker'
>>> ActuatorMarker(frame_path="/drake/visualizer/robot/link",
...                position=(0.0, 0.0, 0.1), name="tip force",
...                index=3).marker_path
'/drake/visualizer/robot/link/actuator_3_tip_force'
"""

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatAnimation,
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
from drake_sparse.systems.point_forces import JointTorque, PointForce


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
    "ARROW_SHAFT",
    "PRUNED_RGBA",
    "VISUALIZER_PREFIX",
    "ActuatorMarker",
    "GeometrySource",
    "actuator_markers",
    "add_actuator_markers",
    "add_visualizer",
    "animate_force_arrows",
    "body_markers",
]

# Marker colours in the Meshcat replay: an active actuator is green, a
# pruned one (or every one in the open loop) grey and translucent.
ACTIVE_RGBA = Rgba(0.1, 0.75, 0.2, 1.0)
PRUNED_RGBA = Rgba(0.55, 0.55, 0.55, 0.45)
# The node under an actuator's force arrow that a replay scales with the
# force (animate_force_arrows).
ARROW_SHAFT = "shaft"
# The longest arrow, in rod lengths (animate_force_arrows).
_LONGEST = 1.5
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
    name : str
        What the actuator is (e.g. ``"tau1 at joint1"``); part of the
        sphere's path when ``index`` is given.
    index : int or None
        The actuator's column in the model; given, the sphere's path is
        its own (``actuator_<index>_<name>``), so several actuators on one
        body are drawn apart.
    """

    frame_path: str
    position: ArrayLike
    direction: ArrayLike = (0.0, 0.0, 1.0)
    clearance: float = 0.0
    geometry_path: str | None = field(default=None)
    name: str = ""
    index: int | None = None

    @property
    def marker_path(self) -> str:
        """The path that is coloured: the visual's, or the added sphere's."""
        if self.geometry_path is not None:
            return self.geometry_path
        if self.index is None:
            return f"{self.frame_path}/actuator_marker"
        tail = re.sub(r"[^A-Za-z0-9_.-]+", "_", self.name).strip("_")
        key = f"{self.index}_{tail}" if tail else f"{self.index}"
        return f"{self.frame_path}/actuator_{key}"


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


def _frame_path(inspector, plant, body):
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    return f"/drake/{VISUALIZER_PREFIX}/{inspector.GetName(frame_id)}".replace(
        "::", "/")


def actuator_markers(
    plant: Any,
    candidates: Sequence[PointForce | JointTorque],
    *,
    names: Sequence[str] | None = None,
    clearance: float = 0.0,
) -> Callable[[GeometrySource, Context], list[ActuatorMarker]]:
    """A ``markers`` callback for :func:`build_closed_loop`: one marker per
    candidate actuator, at the point or joint it acts at.

    A :class:`~drake_sparse.systems.point_forces.PointForce` is drawn at its
    point on its body, the rod along its direction (a ``"world"`` direction
    is drawn as given, in the body's axes at the start); a
    :class:`~drake_sparse.systems.point_forces.JointTorque` at its joint
    (the origin of the joint's child frame), the rod along the joint axis.
    Each marker has its own Meshcat path (``actuator_<k>_<name>``) under
    its body, so two actuators on one link keep their own colours.

    Parameters
    ----------
    plant : MultibodyPlant
        The plant (inside the loop's plant Diagram) the candidates act on.
    candidates : sequence of PointForce or JointTorque
        In the order of the model's actuator columns (all of ``u``).
    names : sequence of str, optional
        One per candidate; default ``"u<k> <body or joint>"``.
    clearance : float
        See :class:`ActuatorMarker` [m].

    Returns
    -------
    callable
        ``(closed_loop, context) -> list of ActuatorMarker``.

    Raises
    ------
    InvalidArgumentError
        For ``names`` of another length, or a candidate that is neither.
    """
    items = list(candidates)
    if names is not None and len(names) != len(items):
        raise InvalidArgumentError(
            f"names has {len(names)} entries for {len(items)} candidates"
        )
    for k, c in enumerate(items):
        if not isinstance(c, PointForce | JointTorque):
            raise InvalidArgumentError(
                f"candidates[{k}] must be a PointForce or a JointTorque, got "
                f"{type(c).__name__}"
            )

    def markers(closed_loop: GeometrySource,
                context: Context) -> list[ActuatorMarker]:
        port = closed_loop.geometry_port
        if port is None:
            raise InvalidArgumentError("closed_loop has no geometry_output")
        # A geometry output holds a QueryObject (the stubs say object).
        query = cast(
            QueryObject,
            port.Eval(closed_loop.plant.GetMyContextFromRoot(context)),
        )
        inspector = query.inspector()
        out = []
        for k, c in enumerate(items):
            if isinstance(c, JointTorque):
                joint = (plant.GetJointByName(c.joint) if c.model_instance is
                         None else plant.GetJointByName(
                             c.joint,
                             plant.GetModelInstanceByName(c.model_instance)))
                body = joint.child_body()
                X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
                axis = (joint.revolute_axis() if joint.type_name() ==
                        "revolute" else joint.translation_axis())
                position = X_BM.translation()
                direction = X_BM.rotation().multiply(np.asarray(axis))
                where = c.joint
            else:
                body = (plant.GetBodyByName(c.body) if c.model_instance is
                        None else plant.GetBodyByName(
                            c.body,
                            plant.GetModelInstanceByName(c.model_instance)))
                position = np.asarray(c.point, dtype=float)
                direction = np.asarray(c.direction, dtype=float)
                where = c.body
            name = f"u{k} {where}" if names is None else str(names[k])
            out.append(ActuatorMarker(
                frame_path=_frame_path(inspector, plant, body),
                position=np.asarray(position, dtype=float),
                direction=direction, clearance=clearance, name=name,
                index=k,
            ))
        return out

    return markers


def add_actuator_markers(
    meshcat: Meshcat,
    markers: Sequence[ActuatorMarker],
    active: Sequence[int],
    *,
    radius: float = 0.06,
    rod_length: float = 1.0,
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
            # The force arrow: a frame at the rod's foot whose z axis is
            # the force direction (Meshcat cylinders lie along their own
            # z axis), a "shaft" node that a replay scales along z with
            # u_j(t) (animate_force_arrows), and the rod itself from the
            # foot to rod_length along z.
            arrow = f"{marker.frame_path}/actuator_force_{j}"
            direction = np.asarray(marker.direction, dtype=float)
            direction = direction / np.linalg.norm(direction)
            meshcat.SetTransform(
                arrow,
                RigidTransform(
                    RotationMatrix.MakeFromOneVector(direction, 2),
                    position + direction * marker.clearance,
                ),
            )
            rod = f"{arrow}/{ARROW_SHAFT}/rod"
            meshcat.SetObject(rod, Cylinder(0.4 * radius, rod_length), rgba)
            meshcat.SetTransform(
                rod, RigidTransform([0.0, 0.0, 0.5 * rod_length]))
        paths.append(path)
    return paths


def animate_force_arrows(
    animation: MeshcatAnimation,
    markers: Sequence[ActuatorMarker],
    active: Sequence[int],
    t: ArrayLike,
    u: ArrayLike,
    *,
    duration: float,
) -> float:
    """Makes each active actuator's force arrow follow ``u_j(t)`` in a
    replay.

    The arrow drawn by :func:`add_actuator_markers` is scaled along the
    force direction, frame by frame of the recording, by ``u_j(t) / F``,
    ``F`` the 99th percentile of ``abs(u)`` over the run and the active
    actuators (``F`` draws the full ``rod_length``; a larger force at
    most 1.5 times it; a negative force points the other way). Call it
    between the visualizer's ``StopRecording`` and ``PublishRecording``.

    Parameters
    ----------
    animation : MeshcatAnimation
        The visualizer's recording (``get_mutable_recording()``).
    markers : sequence of ActuatorMarker
        As given to ``add_actuator_markers``.
    active : sequence of int
        The active actuators (the ones with an arrow).
    t : array_like, shape (N,)
        Log times [s], increasing.
    u : array_like, shape (N, nu)
        The applied forces at those times.
    duration : float
        The recording's length [s].

    Returns
    -------
    float
        The force drawn at full length (0: no arrow is animated).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    on = [int(j) for j in active if 0 <= int(j) < len(markers)]
    if t.size == 0 or not on:
        return 0.0
    # The 99th percentile, so that a few large forces (a loop diverging
    # after a failure) do not shrink every other arrow to nothing.
    full = float(np.percentile(np.abs(u[:, on]), 99))
    if not full > 0.0:
        full = float(np.max(np.abs(u[:, on])))
    if not full > 0.0:
        return 0.0
    last = int(animation.frame(float(duration)))
    frames = np.arange(last + 1)
    times = np.minimum(frames / animation.frames_per_second(), t[-1])
    for j in on:
        path = f"{markers[j].frame_path}/actuator_force_{j}/{ARROW_SHAFT}"
        # A zero scale makes a singular matrix in three.js: at least 1e-3.
        scale = np.clip(np.interp(times, t, u[:, j]) / full, -_LONGEST,
                        _LONGEST)
        scale = np.where(np.abs(scale) < 1e-3, 1e-3, scale)
        for f, s in zip(frames, scale, strict=True):
            animation.SetProperty(int(f), path, "scale", [1.0, 1.0, float(s)])
    return full
