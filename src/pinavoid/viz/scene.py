"""The scene in meshcat: the robot's own visual meshes (through Pinocchio's MeshcatVisualizer), the obstacles, the
desired path, the task target (with a triad of the desired orientation for pose tasks), the critical points of the
robot–obstacle and robot–robot pairs with their normals, and the artificial forces as arrows. The robot's collision
geometry, on which the distances are computed, is there too, hidden (tick ``robot/collisions`` in the controls). With
the safety filter, a link whose distance barrier binds glows (:data:`BARRIER_COLOR`, from the run's
``safety_barriers``: in a replay and a snapshot).

:class:`SceneViewer` shows one instant (:meth:`~SceneViewer.show`) — live during a run — and records a whole
:class:`~pinavoid.sim.Result` as a meshcat animation (:meth:`~SceneViewer.record`), which :func:`write_replay` saves
as a standalone ``replay.html``. Replays subsample the trajectory to ``fps`` frames per simulated second (20 by
default) and keyframe each node only where it changes.

Framing: meshcat 0.3.2's orbit controls always look at, and orbit, the three.js origin. The viewer therefore shifts
the whole scene (``/meshcat``, the grid and the axes) so that the centre of the workspace — the bounding box of the
robot's joints at q0, the path and the bounded obstacles — sits at that origin, and moves the camera to the distance
at which the workspace fills the view: from above for a planar scene, obliquely for a 3-D one. Marker sizes, arrow
scales and the grid's cells follow the workspace's size, so a 10 m planar arm and a 1 m Panda both read well.
"""

from __future__ import annotations

import base64
import copy
import gzip
import json
import math
import warnings
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from ..distance import SELF, Distances, Obstacle, Proximity
from ..sim import Result, Simulation
from ..state import RobotState
from ..tasks import Target
from .server import VIEWER_FIXES_JS

OBSTACLE_COLOR = 0xC0392B
PATH_COLOR = 0x222222
TARGET_COLOR = 0x27AE60
#: robot–obstacle critical points and their normals
POINT_COLOR = 0xF1C40F
NORMAL_COLOR = 0x2980B9
#: robot–robot critical points (both links' nearest points) and their normals
SELF_POINT_COLOR = 0x17A589
SELF_NORMAL_COLOR = 0x0B5345
FORCE_COLOR = 0x8E44AD
CONTACT_COLOR = 0xE67E22
#: a link with a binding barrier row of the safety filter (its collision shape's hull, grown)
BARRIER_COLOR = 0x00BCD4
#: the desired orientation's x, y, z axes
TRIAD_COLORS = (0xE74C3C, 0x2ECC71, 0x3498DB)

#: vertical field of view of meshcat's default camera [deg]
CAMERA_FOV_DEG = 75.0
#: the narrowest window aspect ratio (width / height) the framing fills without cropping [-]
CAMERA_MIN_ASPECT = 4.0 / 3.0
#: fraction of the field of view the workspace fills [-]
CAMERA_FILL = 0.9
#: elevation of the oblique camera of 3-D scenes [rad], and its azimuth from the direction the robot reaches to
CAMERA_ELEVATION = math.radians(28.0)
CAMERA_AZIMUTH = math.radians(-45.0)

_HIDDEN = tf.scale_matrix(1e-6)


def _arrow(start: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Transform of a unit y-cylinder into a shaft from ``start`` along ``vector`` (hidden when the vector is 0)."""
    length = float(np.linalg.norm(vector))
    if length < 1e-9:
        return _HIDDEN
    axis = vector / length
    y = np.array([0.0, 1.0, 0.0])
    cross = np.cross(y, axis)
    sin, cos = float(np.linalg.norm(cross)), float(y @ axis)
    if sin < 1e-12:
        rotation = np.eye(4) if cos > 0 else tf.rotation_matrix(np.pi, [1.0, 0.0, 0.0])
    else:
        rotation = tf.rotation_matrix(np.arctan2(sin, cos), cross / sin)
    return tf.translation_matrix(start + vector / 2) @ rotation @ np.diag([1.0, length, 1.0, 1.0])


def _own_distances(distances: Distances) -> Distances:
    """The same pairs with their own coal data: coal warm-starts each pair's GJK from its last query, so drawing
    with the simulation's own :class:`~pinavoid.distance.Distances` would change a live run's results (~1e-5)."""
    model = distances.robot.collision_model
    self_pairs = [(model.getGeometryId(a), model.getGeometryId(b))
                  for (a, b), kind in zip(distances.pairs, distances.kinds, strict=True) if kind == SELF]  # fmt: skip
    if any(i >= model.ngeoms or j >= model.ngeoms for i, j in self_pairs):
        return distances  # names not found: share the simulation's
    own = Distances(distances.robot, distances.obstacles, distances.Kprox, self_pairs, distances.Kprox_self)
    return own if own.pairs == distances.pairs else distances


def bounded_points(obstacle: Obstacle) -> np.ndarray | None:
    """World points whose convex hull is the obstacle [m], shape (N, 3); ``None`` for an unbounded shape (a
    half-space has no finite point set: it never counts in the framing)."""
    try:
        local = obstacle.local_points()
    except NotImplementedError:
        return None
    placement = obstacle.placement()
    return np.asarray(local, dtype=float) @ placement.rotation.T + placement.translation


def grid_cell(radius: float) -> float:
    """Cell of the viewer's grid for a workspace of ``radius`` [m]: the largest of 1, 2, 5 × 10^k m not above
    radius / 4.5 (0.5 m for a 10 m planar arm, 0.1 m for a Panda)."""
    target = max(float(radius), 1e-3) / 4.5
    power = 10.0 ** math.floor(math.log10(target))
    return max(c * power for c in (1.0, 2.0, 5.0) if c * power <= target * (1 + 1e-9))


def _hull_mesh(geometry: Any, margin: float) -> g.TriangularMeshGeometry | None:
    """The convex hull of a coal shape grown by ``margin`` [m], as a meshcat mesh in the shape's frame (a capsule,
    sphere, cylinder or box sampled, a mesh or convex polytope from its vertices); None for another shape."""
    import coal
    from scipy.spatial import ConvexHull, QhullError

    from ..errors import RobotModelError
    from ..model.geometry import mesh_vertices

    k = np.arange(48) + 0.5  # a Fibonacci sphere of unit directions
    z = 1.0 - 2.0 * k / 48.0
    ring = np.sqrt(1.0 - z**2)
    dirs = np.column_stack(
        [ring * np.cos(np.pi * (1.0 + 5.0**0.5) * k), ring * np.sin(np.pi * (1.0 + 5.0**0.5) * k), z]
    )
    dirs = np.vstack([dirs, np.eye(3), -np.eye(3)])  # and the poles: the extents are the shape's
    circle = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 24, endpoint=False)),
                              np.sin(np.linspace(0, 2 * np.pi, 24, endpoint=False)), np.zeros(24)])  # fmt: skip
    if isinstance(geometry, coal.Capsule):
        r, h = float(geometry.radius) + margin, float(geometry.halfLength)
        points = np.vstack([r * dirs + [0.0, 0.0, h], r * dirs - [0.0, 0.0, h]])
    elif isinstance(geometry, coal.Sphere):
        points = (float(geometry.radius) + margin) * dirs
    elif isinstance(geometry, coal.Cylinder):
        r, h = float(geometry.radius) + margin, float(geometry.halfLength) + margin
        points = np.vstack([r * circle + [0.0, 0.0, h], r * circle - [0.0, 0.0, h]])
    elif isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float) + margin
        points = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    elif isinstance(geometry, (coal.BVHModelBase, coal.ConvexBase)):
        try:
            vertices = mesh_vertices(geometry)
        except RobotModelError:  # no vertex: nothing to draw
            return None
        centre = vertices.mean(axis=0)
        spread = np.linalg.norm(vertices - centre, axis=1).max()
        points = centre + (vertices - centre) * (1.0 + margin / max(spread, 1e-9))
    else:
        return None
    try:
        hull = ConvexHull(points)
    except QhullError:  # flat or degenerate: nothing to draw
        return None
    return g.TriangularMeshGeometry(points, hull.simplices)


def _scaled(transform: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``transform`` with its rotation columns scaled by ``scale`` (a mesh's ``meshScale``), as Pinocchio does."""
    if np.all(scale == 1.0):
        return transform
    out = transform.copy()
    out[:3, :3] = out[:3, :3] * scale
    return out


def _decompose(transform: np.ndarray) -> tuple[list[float], list[float], list[float]]:
    """(position, quaternion x y z w, scale) of a transform made of a translation, a rotation and a diagonal scale
    (three.js order; meshcat's own animation frames drop the scale)."""
    scale = np.linalg.norm(transform[:3, :3], axis=0)
    rotation = transform[:3, :3] / np.where(scale > 0.0, scale, 1.0)
    quaternion = pin.Quaternion(rotation).normalized().coeffs()
    return transform[:3, 3].tolist(), quaternion.tolist(), scale.tolist()


class SceneViewer:
    """Draws a :class:`~pinavoid.sim.Simulation`'s scene in a meshcat viewer.

    Args:
        sim: the simulation (robot, obstacles, path, controller).
        viewer: a connected ``meshcat.Visualizer`` (e.g. from :class:`~pinavoid.viz.MeshcatServer`); ``None`` makes
            an offline one, enough to record a replay.
        force_scale: arrow length per newton of artificial force [m/N]; default 0.001 × :attr:`radius` per newton.
        normal_length: length of the drawn normals [m]; default 8 × :attr:`marker`.

    Attributes:
        centre: centre of the workspace's bounding box, world frame [m], shape (3,); the scene is shifted so that
            it is the point the camera orbits.
        radius: radius of the workspace about :attr:`centre` [m]: the robot (joints, task frame, visual bounding
            boxes) at q0 or at the configurations last given to :meth:`frame_camera`, the path, the bounded
            obstacles.
        planar: the robot and its task stay in the world x-y plane (camera from above).
        distances: the simulation's pairs with their own coal data (drawing never changes a live run).
        marker: radius of the critical-point spheres [m] (0.015 √(radius / 1 m) m); other markers scale with it.
        camera_position: the camera's position relative to :attr:`centre`, world axes [m], shape (3,).
        grid_cell: the grid's cell size [m].
    """

    def __init__(
        self, sim: Simulation, viewer: meshcat.Visualizer | None = None, force_scale: float | None = None,
        normal_length: float | None = None,
    ) -> None:  # fmt: skip
        self.sim = sim
        self.viewer = viewer if viewer is not None else meshcat.Visualizer(window=_OfflineWindow())
        robot = sim.state.robot
        self.robot = robot
        self.task = sim.task
        self.distances = _own_distances(sim.distances)
        # its own controller too: a term that remembers (the tactile skin) must not see the viewer's instants
        self.controller = copy.deepcopy(sim.controller)
        # and its own contact model, to draw the plant's contact forces (the same pairs as the distances)
        world = getattr(sim.plant, "world", None)
        self._world = None
        if world is not None and world.contact is not None:
            from ..sim.contact import PlantWorld

            self._world = PlantWorld(world.robot, sim.distances.obstacles, world.contact, sim.distances.self_pairs)
        self.pairs = self.distances.pairs
        self.kinds = np.asarray(self.distances.kinds)
        self._state = RobotState(robot)
        self._zero = np.zeros(robot.nv)
        self._visual_data = pin.GeometryData(robot.visual_model)
        self._collision_data = pin.GeometryData(robot.collision_model)
        model = robot.model
        data = model.createData()
        pin.framesForwardKinematics(model, data, sim.q0)
        self._tip0 = data.oMf[self.task.frame_id].translation.copy()
        path = sim.path
        self._path_points = self._to_world(path.sample(np.linspace(0.0, path.duration, 100)), self._tip0)
        joints = np.array([data.oMi[j].translation for j in range(model.njoints)])
        chain = np.vstack([joints, self._path_points])
        self.planar = 2 not in self.task.position_rows and float(np.ptp(chain[:, 2])) < 1e-6
        self.centre, self.radius = self._workspace(sim.q0)
        self.marker = 0.015 * math.sqrt(self.radius)
        self.force_scale = 0.001 * self.radius if force_scale is None else float(force_scale)
        self.normal_length = 8.0 * self.marker if normal_length is None else float(normal_length)
        self.camera_position = np.zeros(3)
        self.grid_cell = 0.5
        self.viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
        self.viz.initViewer(viewer=self.viewer)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.viz.loadViewerModel(rootNodeName="robot")
        for warning in caught:  # Pinocchio's are several lines long: one line per geometry that could not be drawn
            text = " ".join(str(warning.message).split())
            warnings.warn(f"pinavoid viewer: {text}", warning.category, stacklevel=2)
        #: (node, mesh scale, geometry data, index) of every robot geometry, visual then collision (hidden)
        self._robot_nodes = [
            (self.viz.getViewerNodeName(obj, kind), np.asarray(obj.meshScale, dtype=float), data, index)
            for kind, model, data in ((pin.GeometryType.VISUAL, robot.visual_model, self._visual_data),
                                      (pin.GeometryType.COLLISION, robot.collision_model, self._collision_data))
            for index, obj in enumerate(model.geometryObjects)
        ]  # fmt: skip
        self._shown: dict[str, np.ndarray] = {}
        self._draw_static()
        self.frame_camera()

    # -- workspace and camera ------------------------------------------------------------------------------------

    def _to_world(self, x: np.ndarray, fill: np.ndarray) -> np.ndarray:
        """Positions of the task's position rows (..., p) as world points (..., 3), the other axes from ``fill``."""
        out = np.broadcast_to(np.asarray(fill, dtype=float), (*np.shape(x)[:-1], 3)).copy()
        out[..., self.task.position_rows] = x
        return out

    def _robot_points(self, configurations: np.ndarray) -> np.ndarray:
        """World points bounding the robot at each configuration [m], shape (N, 3): its joints, its task frame and
        the corners of its visual geometries' bounding boxes."""
        model, robot = self.robot.model, self.robot
        data, geometry_data = model.createData(), pin.GeometryData(robot.visual_model)
        boxes = []
        for obj in robot.visual_model.geometryObjects:
            obj.geometry.computeLocalAABB()
            box = obj.geometry.aabb_local
            lo, hi = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
            corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                                for k in (0, 1)]) * np.asarray(obj.meshScale, dtype=float)  # fmt: skip
            boxes.append(corners if np.all(np.isfinite(corners)) else np.zeros((0, 3)))
        points = []
        for q in np.atleast_2d(configurations):
            pin.framesForwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, robot.visual_model, geometry_data)
            points.append(np.array([data.oMi[j].translation for j in range(model.njoints)]))
            points.append(data.oMf[self.task.frame_id].translation[None])
            for corners, placement in zip(boxes, geometry_data.oMg, strict=True):
                points.append(corners @ placement.rotation.T + placement.translation)
        return np.vstack(points)

    def _workspace(self, configurations: np.ndarray) -> tuple[np.ndarray, float]:
        """Centre [m] and radius [m] of the workspace: the robot at ``configurations`` (nq,) or (n, nq), the path
        and the bounded obstacles."""
        clouds = [self._robot_points(configurations), self._path_points]
        for obstacle in self.sim.distances.obstacles:
            points = bounded_points(obstacle)
            if points is not None:
                clouds.append(points)
        cloud = np.vstack(clouds)
        self._cloud = cloud
        lo, hi = cloud.min(axis=0), cloud.max(axis=0)
        centre = (lo + hi) / 2.0
        radius = max(float(np.max(np.linalg.norm(cloud - centre, axis=1))), 0.05)
        return centre, radius

    def _view_axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d, right, up): unit vectors of the view, world frame; the camera sits at centre + D d, looking along −d."""
        if self.planar:  # from above, world y up on the screen (a hair towards −y keeps the orbit controls upright)
            d = np.array([0.0, -1e-3, 1.0])
            d /= np.linalg.norm(d)
            right = np.array([1.0, 0.0, 0.0])
            return d, right, np.cross(d, right)
        reach = self.centre[:2] - self.robot.model.jointPlacements[1].translation[:2]
        azimuth = math.atan2(reach[1], reach[0]) if np.linalg.norm(reach) > 0.1 * self.radius else 0.0
        azimuth += CAMERA_AZIMUTH
        c = math.cos(CAMERA_ELEVATION)
        d = np.array([c * math.cos(azimuth), c * math.sin(azimuth), math.sin(CAMERA_ELEVATION)])
        right = np.cross(-d, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        return d, right, np.cross(right, -d)

    def frame_camera(self, configurations: np.ndarray | None = None) -> None:
        """Shift the scene so the workspace's centre is at the orbit centre and place the camera so the workspace
        (the robot at ``configurations`` [rad], (nq,) or (n, nq), default q0; the path; the bounded obstacles)
        fills the view (:data:`CAMERA_FILL` of the field of view for windows at least :data:`CAMERA_MIN_ASPECT`
        wide): from above for a planar scene, obliquely (:data:`CAMERA_ELEVATION`, :data:`CAMERA_AZIMUTH` from
        the direction the robot reaches to) otherwise. The grid (40 cells wide) and the world axes are scaled to
        cells of :attr:`grid_cell` [m] (:func:`grid_cell`)."""
        if configurations is not None:
            self.centre, self.radius = self._workspace(configurations)
        d, right, up = self._view_axes()
        rel = self._cloud - self.centre
        tan_v = math.tan(math.radians(CAMERA_FOV_DEG) / 2.0) * CAMERA_FILL
        tan_h = tan_v * CAMERA_MIN_ASPECT
        depth = rel @ d
        needed = depth + np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v)
        distance = max(float(needed.max()), float(depth.max()) + 0.05 * self.radius)
        self.camera_position = distance * d
        shift = tf.translation_matrix(-self.centre)
        self.grid_cell = grid_cell(self.radius)
        scale = tf.scale_matrix(self.grid_cell / 0.5)  # meshcat's grid: 20 m wide, 0.5 m cells
        self.viewer.set_transform(shift)
        self.viewer["/Grid"].set_transform(shift @ scale)
        self.viewer["/Axes"].set_transform(shift @ scale)
        x, y, z = self.camera_position.tolist()
        # the camera's frame is meshcat's y-up one: its [x, y, z] is world [x, -z, y]
        self.viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    # -- drawing -------------------------------------------------------------------------------------------------

    def _draw_static(self) -> None:
        vis, u = self.viewer, self.marker
        vis["obstacles"].delete()
        for obstacle in self.sim.distances.obstacles:
            bounded = bounded_points(obstacle) is not None
            material = g.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=0.75 if bounded else 0.3, transparent=True)
            node = vis["obstacles"][obstacle.name]
            for i, (geometry, local) in enumerate(obstacle.viewer_parts()):
                if isinstance(geometry, g.Object):  # e.g. a point cloud: geometry and material in one
                    node[f"part{i}"].set_object(geometry)
                else:
                    node[f"part{i}"].set_object(geometry, material)
                node[f"part{i}"].set_transform(np.asarray(local, dtype=float))
            node.set_transform(obstacle.placement().homogeneous)
        path = self.sim.path
        points = self._to_world(path.sample(np.linspace(0.0, path.duration, 200)), self._tip0)
        vis["path"].set_object(g.Line(g.PointsGeometry(points.T.astype(np.float32)),
                                      g.LineBasicMaterial(color=PATH_COLOR, linewidth=2)))  # fmt: skip
        vis["target"].delete()
        vis["target"]["ball"].set_object(g.Sphere(1.3 * u), g.MeshLambertMaterial(color=TARGET_COLOR))
        if self.sim.path(0.0).R is not None:  # a pose task: the desired orientation's axes
            for axis, color in enumerate(TRIAD_COLORS):
                node = vis["target"]["triad"]["xyz"[axis]]
                node.set_object(g.Cylinder(1.0, 0.25 * u), g.MeshLambertMaterial(color=color))
                node.set_transform(_arrow(np.zeros(3), 6.0 * u * np.eye(3)[axis]))
        vis["critical"].delete()
        materials = {
            part: {kind: g.MeshLambertMaterial(color=color) for kind, color in colors.items()}
            for part, colors in (("point", {0: POINT_COLOR, 1: SELF_POINT_COLOR}),
                                 ("normal", {0: NORMAL_COLOR, 1: SELF_NORMAL_COLOR}),
                                 ("force", {0: FORCE_COLOR, 1: FORCE_COLOR}))
        }  # fmt: skip
        sphere, shaft, force = g.Sphere(u), g.Cylinder(1.0, 0.4 * u), g.Cylinder(1.0, 0.65 * u)
        vis["touched"].delete()
        self._touched_nodes: dict[int, str] = {}
        if self._world is not None:  # a touched link glows: its collision shape's hull, grown by a marker's size
            glow = g.MeshLambertMaterial(color=CONTACT_COLOR, opacity=0.45, transparent=True)
            objects = self.robot.collision_model.geometryObjects
            for gid in sorted(self._pair_geometries(range(len(self.pairs)))):
                mesh = _hull_mesh(objects[gid].geometry, 0.3 * u)
                if mesh is not None:
                    self._touched_nodes[gid] = f"touched/{gid:03d}_{objects[gid].name.replace('/', '_')}"
                    vis[self._touched_nodes[gid]].set_object(mesh, glow)
                    vis[self._touched_nodes[gid]].set_transform(_HIDDEN)
        vis["barriers"].delete()
        #: robot collision geometry id -> the node that glows while one of its barrier rows binds
        self._barrier_nodes: dict[int, str] = {}
        if getattr(self.sim, "safety", None) is not None:  # the safety filter's barriers: a link glows while one binds
            glow = g.MeshLambertMaterial(color=BARRIER_COLOR, opacity=0.4, transparent=True)
            objects = self.robot.collision_model.geometryObjects
            for gid in sorted(self._pair_geometries(range(len(self.pairs)))):
                mesh = _hull_mesh(objects[gid].geometry, 0.6 * u)
                if mesh is not None:
                    self._barrier_nodes[gid] = f"barriers/{gid:03d}_{objects[gid].name.replace('/', '_')}"
                    vis[self._barrier_nodes[gid]].set_object(mesh, glow)
                    vis[self._barrier_nodes[gid]].set_transform(_HIDDEN)
        if self._world is not None:  # the plant's contact force on each pair, an arrow at the contact point
            touch = g.MeshLambertMaterial(color=CONTACT_COLOR)
            for index in range(len(self.pairs)):
                node = vis[self._node(index, "contact")]
                node.set_object(force, touch)
                node.set_transform(_HIDDEN)
        for index in range(len(self.pairs)):
            kind = int(self.kinds[index])
            for part in self._parts(index):
                geometry = sphere if part in ("point", "other") else force if part in ("force", "reaction") else shaft
                material = materials["point" if part == "other" else "force" if part == "reaction" else part][kind]
                node = vis[self._node(index, part)]
                node.set_object(geometry, material)
                node.set_transform(_HIDDEN)

    def _parts(self, index: int) -> tuple[str, ...]:
        """Nodes of a pair's critical point: the point on the link, its normal and force; for a robot–robot pair
        also the nearest point on the second link and the reaction force on it."""
        if self.kinds[index] == SELF:
            return ("point", "normal", "force", "other", "reaction")
        return ("point", "normal", "force")

    def _node(self, index: int, part: str) -> str:
        first, second = self.pairs[index]
        return f"critical/{index:03d}_{first}_{second}/{part}"

    def _instant(self, q: np.ndarray, t: float, dq: np.ndarray | None = None) -> tuple[Target, Proximity, np.ndarray]:
        """Reference, distances and artificial forces [N] (k, 3) at (q, q̇ = ``dq`` or 0, t); the robot state is
        updated for the drawing."""
        state = self._state.update(np.asarray(q, dtype=float), self._zero if dq is None else np.asarray(dq, float))
        proximity = self.distances.compute(state.data, t, q=state.q)
        self._t = t
        target = self.sim.path(t)
        try:
            forces = self.controller.compute(t, state, proximity, target).forces
        except np.linalg.LinAlgError:  # a task frame no joint moves: no forces to show
            forces = np.zeros((proximity.n_points, 3))
        self._contact_arrows: list[tuple[int, np.ndarray, np.ndarray]] = []
        if self._world is not None:  # the plant's contact at this instant: (pair, point, force [N])
            self._world.torque(state.q, state.dq, t)
            touching = self._world.last_contacts
            if touching is not None:  # None: the plant feels pushes only, no contact
                for k, pair in enumerate(touching.pair_index.tolist()):
                    f_n = self._world.normal_forces[pair]
                    self._contact_arrows.append((pair, touching.p_robot[k], -f_n * touching.normals[k]))
        return target, proximity, forces

    def _frame(self, target: Target, proximity: Proximity, forces: np.ndarray,
               barriers: np.ndarray | None = None) -> dict[str, np.ndarray]:  # fmt: skip
        """Node path -> 4x4 transform at the instant :meth:`_instant` was last called for; ``barriers`` a row of the
        run's ``safety_barriers`` (> 0: the geometry's barrier binds; None: none shown)."""
        model, data = self.robot.model, self._state.data
        robot = self.robot
        pin.updateGeometryPlacements(model, data, robot.visual_model, self._visual_data)
        pin.updateGeometryPlacements(model, data, robot.collision_model, self._collision_data)
        transforms: dict[str, np.ndarray] = {}
        for name, scale, geometry_data, index in self._robot_nodes:
            transforms[name] = _scaled(geometry_data.oMg[index].homogeneous, scale)
        tip = pin.updateFramePlacement(model, data, self.task.frame_id).translation
        pose = np.eye(4)
        pose[:3, 3] = self._to_world(np.asarray(target.x, dtype=float), tip)
        if target.R is not None:
            pose[:3, :3] = target.R
        transforms["target"] = pose
        t = getattr(self, "_t", 0.0)
        for obstacle in self.sim.distances.obstacles:
            if obstacle.motion is not None:
                transforms[f"obstacles/{obstacle.name}"] = obstacle.placement_at(t).homogeneous
        for index in range(len(self.pairs)):
            for part in self._parts(index):
                transforms[self._node(index, part)] = _HIDDEN
        for k, index in enumerate(proximity.pair_index.tolist()):
            p, n, f = proximity.p_robot[k], proximity.normals[k], forces[k] if k < len(forces) else np.zeros(3)
            transforms[self._node(index, "point")] = tf.translation_matrix(p)
            transforms[self._node(index, "normal")] = _arrow(p, self.normal_length * n)
            transforms[self._node(index, "force")] = _arrow(p, self.force_scale * f)
            if self.kinds[index] == SELF:  # the second link: its point and the equal and opposite force
                other = proximity.p_other[k]
                transforms[self._node(index, "other")] = tf.translation_matrix(other)
                transforms[self._node(index, "reaction")] = _arrow(other, -self.force_scale * f)
        if self._barrier_nodes:
            binding = set() if barriers is None else set(np.flatnonzero(np.asarray(barriers) > 0.0).tolist())
            for gid, node in self._barrier_nodes.items():
                transforms[node] = self._collision_data.oMg[gid].homogeneous if gid in binding else _HIDDEN
        if self._world is not None:
            for index in range(len(self.pairs)):
                transforms[self._node(index, "contact")] = _HIDDEN
            arrows = getattr(self, "_contact_arrows", [])
            for index, point, push in arrows:
                transforms[self._node(index, "contact")] = _arrow(point, self.force_scale * push)
            touched = self._pair_geometries(index for index, _, _ in arrows)
            for gid, node in getattr(self, "_touched_nodes", {}).items():
                placement = self._collision_data.oMg[gid].homogeneous
                transforms[node] = placement if gid in touched else _HIDDEN
        return transforms

    def _pair_geometries(self, indices: Any) -> set[int]:
        """The robot collision geometries (ids) of the pairs ``indices``: the link of a robot–obstacle pair, both
        links of a robot–robot pair."""
        model = self.robot.collision_model
        out = set()
        for index in indices:
            first, second = self.pairs[index]
            out.add(model.getGeometryId(first))
            if self.kinds[index] == SELF:
                out.add(model.getGeometryId(second))
        return out

    def show(self, q: np.ndarray, t: float = 0.0, dq: np.ndarray | None = None,
             barriers: np.ndarray | None = None) -> None:  # fmt: skip
        """Draw the scene at configuration ``q`` [rad] and time ``t`` [s] (critical points and forces recomputed, at
        joint velocities ``dq`` [rad/s] or at rest), the links whose barrier binds glowing (``barriers``: the step's
        row of a run's ``safety_barriers``; None: none); only the transforms that changed since the last call are
        sent."""
        for path, transform in self._frame(*self._instant(q, t, dq), barriers).items():
            last = self._shown.get(path)
            if last is None or not np.array_equal(last, transform):
                self.viewer[path].set_transform(transform)
                self._shown[path] = transform

    def record(self, result: Result, fps: float = 20.0) -> meshcat.animation.Animation:
        """The run as a meshcat animation.

        One frame every 1/``fps`` simulated seconds (plus the last step): 181 frames for the 9 s of ``paper-fig2``
        at the default 20 fps. Forces are recomputed at the recorded (q, q̇). A node gets a keyframe only where its
        transform changes (and the frame before, so nothing is interpolated across a switch), which keeps hidden
        critical points and forces from costing a keyframe per frame. Nodes whose scale changes (critical points
        appearing, arrows) get a scale track: meshcat's own animation frames record only position and rotation. A
        link glows in a frame where the run's ``safety_barriers`` say its barrier bound at some step since the frame
        before (a run with the safety filter).
        """
        from meshcat.animation import Animation

        t = result.arrays["t"]
        animation = Animation(default_framerate=fps)
        if t.size == 0:
            return animation
        every = max(1, round(1.0 / (fps * float(result.meta["dt_s"]))))
        steps = list(range(0, t.size, every))
        if steps[-1] != t.size - 1:
            steps.append(t.size - 1)
        dq = result.arrays.get("dq")
        barriers = result.arrays.get("safety_barriers")  # the links whose barrier binds glow (the safety filter's)
        binding = None  # per frame: a geometry's barrier bound at some step since the frame before
        if barriers is not None:
            binding = [np.any(np.asarray(barriers[a + 1 : k + 1]) > 0.0, axis=0)
                       for a, k in zip([-1, *steps[:-1]], steps, strict=True)]  # fmt: skip
        frames = [self._frame(*self._instant(result.q[k], float(t[k]), None if dq is None else dq[k]),
                              None if binding is None else binding[i]) for i, k in enumerate(steps)]  # fmt: skip
        last = len(frames) - 1
        for path in frames[0]:
            track = [f[path] for f in frames]
            decomposed = [_decompose(m) for m in track]
            scaled = any(np.any(np.abs(np.asarray(s) - 1.0) > 1e-9) for _, _, s in decomposed)
            for i, transform in enumerate(track):
                keep = i in (0, last) or not np.array_equal(transform, track[i - 1]) or not np.array_equal(
                    transform, track[i + 1])  # fmt: skip
                if keep:
                    position, quaternion, scale = decomposed[i]
                    frame = animation.at_frame(self.viewer, i)[path]
                    frame.set_property("position", "vector3", position)
                    frame.set_property("quaternion", "quaternion", quaternion)
                    if scaled:
                        frame.set_property("scale", "vector3", scale)
        return animation


def replay_html(sim: Simulation, result: Result, fps: float = 20.0) -> str:
    """A standalone meshcat page (no server, no network) animating ``result``, as HTML text.

    The robot's visual meshes (DAE, STL, OBJ) are embedded; every scene command is gzip-compressed (decompressed by
    the browser's ``DecompressionStream``), which shrinks text meshes such as the Panda's DAE files about four times.
    """
    viewer = SceneViewer(sim)
    if result.steps:  # frame every recorded configuration, not only q0
        viewer.frame_camera(result.q[:: max(1, result.steps // 50)])
    animation = viewer.record(result, fps)
    viewer.viewer.set_animation(animation, play=True, repetitions=0)
    return viewer.viewer.static_html()


def write_replay(sim: Simulation, result: Result, path: str | Path, fps: float = 20.0) -> Path:
    """Write :func:`replay_html` to ``path`` (``replay.html``: open it by double-clicking)."""
    path = Path(path)
    path.write_text(replay_html(sim, result, fps))
    return path


def embed_replay(sim: Simulation, result: Result, height: int = 420, fps: float = 10.0) -> Any:
    """The replay inside a Jupyter cell (an ``<iframe srcdoc>``; 1–2 MB in the notebook for a planar arm, 6–7 MB for
    a Panda, whose DAE meshes dominate, if its output is saved)."""
    import html

    from IPython.display import HTML

    page = html.escape(replay_html(sim, result, fps), quote=True)
    with warnings.catch_warnings():  # IPython suggests IFrame, which cannot carry a srcdoc
        warnings.simplefilter("ignore", UserWarning)
        return HTML(f'<iframe srcdoc="{page}" style="width: 100%; height: {height}px; border: none"></iframe>')


class _OfflineWindow:
    """A meshcat window without a server: it keeps the scene tree the way meshcat's server does and renders a
    standalone HTML page (meshcat's JavaScript inlined, every command embedded), so replays need no process."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        node = find_node(self.tree, path)
        if kind == "set_transform":
            node.transform = packed
        elif kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """The scene as meshcat commands (msgpack), in the order the server would send them to a browser."""
        from meshcat.servers.tree import walk

        commands = []
        for node in walk(self.tree):
            blobs = [node.object, *node.properties, node.transform, node.animation]
            commands += [blob for blob in blobs if blob is not None]
        return commands

    def get_scene(self) -> str:
        from meshcat.servers.zmqserver import VIEWER_ROOT

        encoded = [base64.b64encode(gzip.compress(blob, compresslevel=6, mtime=0)).decode() for blob in self.commands()]
        script = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        return _PAGE.format(script=script, commands=json.dumps(encoded), fixes=VIEWER_FIXES_JS)


# The commands are decompressed in parallel, then run in one go in the server's order (a node's object before its
# properties): one render for the whole scene instead of one per command.
_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>pinavoid replay</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var pinavoid_commands = {commands};
async function pinavoid_unpack(blob) {{
  const packed = await fetch("data:application/gzip;base64," + blob);
  return new Response(packed.body.pipeThrough(new DecompressionStream("gzip"))).arrayBuffer();
}}
{fixes}
var pinavoid_loaded = Promise.all(pinavoid_commands.map(pinavoid_unpack)).then(buffers => {{
  for (const buffer of buffers) viewer.handle_command_bytearray(new Uint8Array(buffer));
  return buffers.length;
}});
</script>
</body>
</html>
"""


class LiveView:
    """An ``observe`` callback for :meth:`~pinavoid.sim.Simulation.run` that redraws a :class:`SceneViewer`.

    Args:
        viewer: the scene viewer.
        fps: redraws per simulated second [1/s].
        realtime: pace the run to the wall clock (else as fast as possible).
    """

    def __init__(self, viewer: SceneViewer, fps: float = 30.0, realtime: bool = True) -> None:
        import time

        self.viewer = viewer
        self.period = 1.0 / float(fps)
        self.realtime = realtime
        self._clock = time.perf_counter
        self._sleep = time.sleep
        self._next = 0.0
        self._start: float | None = None
        self.frames = 0
        #: set when the viewer stopped answering; the run then continues without it
        self.failed = False

    def __call__(self, step: int, t: float, q: np.ndarray) -> None:
        if self.failed or t + 1e-12 < self._next:
            return
        if self._start is None:
            self._start = self._clock() - t
        self._next = t + self.period
        if self.realtime and self._clock() - (self._start + t) > self.period:
            return  # behind the wall clock: skip this frame rather than fall further behind
        try:
            self.viewer.show(q, t)
        except Exception as exc:  # the server went away (zmq.Again after the socket timeout) or broke
            import sys

            self.failed = True
            print(f"pinavoid: warning: live view stopped ({type(exc).__name__}); the run goes on", file=sys.stderr)
            return
        self.frames += 1
        if self.realtime:
            ahead = self._start + t - self._clock()
            if ahead > 0:
                self._sleep(ahead)
