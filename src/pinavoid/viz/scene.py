"""The scene in meshcat: the robot's own URDF geometry (through Pinocchio's MeshcatVisualizer), the obstacles, the
desired path, the task target, the critical points with their normals and the artificial forces as arrows.

:class:`SceneViewer` shows one instant (:meth:`show`) — live during a run — and records a whole
:class:`~pinavoid.sim.Result` as a meshcat animation (:meth:`record`), which :func:`write_replay` saves as a
standalone ``replay.html``. Replays subsample the trajectory to ``fps`` frames per simulated second (20 by
default) and keyframe each node only where it changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from ..distance import DistanceQuery, Obstacle
from ..sim import Result, Simulation

OBSTACLE_COLOR = 0xC0392B
PATH_COLOR = 0x222222
TARGET_COLOR = 0x27AE60
POINT_COLOR = 0xF1C40F
NORMAL_COLOR = 0x2980B9
FORCE_COLOR = 0x8E44AD


def _obstacle_geometry(obstacle: Obstacle) -> tuple[Any, np.ndarray]:
    """meshcat geometry of an obstacle and its local transform (meshcat cylinders run along y, coal's along z)."""
    along_z = tf.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])
    radius, length = float(obstacle.radius or 0.0), float(obstacle.length or 0.0)
    if obstacle.shape == "sphere":
        return g.Sphere(radius), np.eye(4)
    if obstacle.shape == "box":
        return g.Box(list(map(float, obstacle.size or (0, 0, 0)))), np.eye(4)
    return g.Cylinder(length, radius), along_z  # a capsule's caps are added by the caller


def _to_3d(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Task coordinates (m rows of x, y, z) as world points (missing axes at 0), shape (..., 3)."""
    out = np.zeros((*np.shape(x)[:-1], 3))
    out[..., rows] = x
    return out


def _arrow(start: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Transform of a unit y-cylinder into a shaft from ``start`` along ``vector`` (hidden when the vector is 0)."""
    length = float(np.linalg.norm(vector))
    if length < 1e-9:
        return tf.scale_matrix(1e-6)
    axis = vector / length
    y = np.array([0.0, 1.0, 0.0])
    cross = np.cross(y, axis)
    sin, cos = float(np.linalg.norm(cross)), float(y @ axis)
    if sin < 1e-12:
        rotation = np.eye(4) if cos > 0 else tf.rotation_matrix(np.pi, [1.0, 0.0, 0.0])
    else:
        rotation = tf.rotation_matrix(np.arctan2(sin, cos), cross / sin)
    return tf.translation_matrix(start + vector / 2) @ rotation @ np.diag([1.0, length, 1.0, 1.0])


class SceneViewer:
    """Draws a :class:`~pinavoid.sim.Simulation`'s scene in a meshcat viewer.

    Args:
        sim: the simulation (robot, obstacles, path, strategy).
        viewer: a connected ``meshcat.Visualizer`` (e.g. from :class:`~pinavoid.viz.MeshcatServer`); ``None`` makes
            an offline one, enough to record a replay.
        force_scale: arrow length per newton of artificial force [m/N].
        normal_length: length of the drawn normals [m].
    """

    def __init__(
        self, sim: Simulation, viewer: meshcat.Visualizer | None = None, force_scale: float = 0.004,
        normal_length: float = 0.25,
    ) -> None:  # fmt: skip
        self.sim = sim
        self.viewer = viewer if viewer is not None else meshcat.Visualizer(window=_OfflineWindow())
        robot = sim.state.robot
        self.robot = robot
        self.force_scale = float(force_scale)
        self.normal_length = float(normal_length)
        self._data = robot.model.createData()
        self._visual_data = pin.GeometryData(robot.visual_model)
        self._state = type(sim.state)(robot, sim.state.task_frame, "".join("xyz"[r] for r in sim.state.rows))
        self.viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
        self.viz.initViewer(viewer=self.viewer)
        self.viz.loadViewerModel(rootNodeName="robot")
        self.pairs = sim.distances.pairs
        self._shown: dict[str, np.ndarray] = {}
        self._draw_static()
        self.frame_camera()

    def frame_camera(self) -> None:
        """Place the camera so the whole scene is in view: from above for a planar scene (everything at z = 0),
        obliquely otherwise. meshcat 0.3.2's orbit controls always look at the world origin, so the camera is
        moved, not aimed."""
        path = self.sim.path
        points = [_to_3d(path.sample(np.linspace(0.0, path.duration, 50)), self.sim.state.rows)]
        points += [np.asarray(o.position, dtype=float)[None] for o in self.sim.distances.obstacles]
        data = self._data
        pin.forwardKinematics(self.robot.model, data, self.sim.q0)
        points.append(np.array([data.oMi[j].translation for j in range(self.robot.model.njoints)]))
        cloud = np.vstack(points)
        reach = float(max(np.max(np.linalg.norm(cloud, axis=1)), 0.5))  # radius about the origin to keep in view
        planar = float(np.ptp(cloud[:, 2])) < 1e-6
        # the camera's frame is meshcat's y-up one: its [x, y, z] is world [x, -z, y]
        position = [0.0, 1.45 * reach, 0.01] if planar else [1.2 * reach, 0.9 * reach, 1.2 * reach]
        self.viewer["/Cameras/default/rotated/<object>"].set_property("position", position)

    def _draw_static(self) -> None:
        vis = self.viewer
        vis["obstacles"].delete()
        for obstacle in self.sim.distances.obstacles:
            geometry, local = _obstacle_geometry(obstacle)
            material = g.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=0.75, transparent=True)
            node = vis["obstacles"][obstacle.name]
            node["body"].set_object(geometry, material)
            node["body"].set_transform(local)
            if obstacle.shape == "capsule":
                half = float(obstacle.length or 0.0) / 2
                for end, z in (("cap_a", half), ("cap_b", -half)):
                    node[end].set_object(g.Sphere(float(obstacle.radius or 0.0)), material)
                    node[end].set_transform(tf.translation_matrix([0.0, 0.0, z]))
            node.set_transform(obstacle.placement().homogeneous)
        path = self.sim.path
        points = _to_3d(path.sample(np.linspace(0.0, path.duration, 200)), self.sim.state.rows)
        vis["path"].set_object(g.Line(g.PointsGeometry(points.T.astype(np.float32)),
                                      g.LineBasicMaterial(color=PATH_COLOR, linewidth=2)))  # fmt: skip
        vis["target"].set_object(g.Sphere(0.04), g.MeshLambertMaterial(color=TARGET_COLOR))
        shaft = g.Cylinder(1.0, 0.012)
        for index, (link, other) in enumerate(self.pairs):
            node = vis["critical"][f"{index:03d}_{link}_{other}"]
            node["point"].set_object(g.Sphere(0.03), g.MeshLambertMaterial(color=POINT_COLOR))
            node["normal"].set_object(shaft, g.MeshLambertMaterial(color=NORMAL_COLOR))
            node["force"].set_object(g.Cylinder(1.0, 0.02), g.MeshLambertMaterial(color=FORCE_COLOR))
            for part in ("point", "normal", "force"):
                node[part].set_transform(tf.scale_matrix(1e-6))

    def _frame(self, q: np.ndarray, target: np.ndarray, query: DistanceQuery, forces: np.ndarray
               ) -> dict[str, np.ndarray]:  # fmt: skip
        """Node path -> 4x4 transform for one instant."""
        robot, data = self.robot, self._data
        pin.forwardKinematics(robot.model, data, q)
        transforms: dict[str, np.ndarray] = {}
        model, geometry_data = robot.visual_model, self._visual_data
        pin.updateGeometryPlacements(robot.model, data, model, geometry_data)
        for obj, placement in zip(model.geometryObjects, geometry_data.oMg, strict=True):
            transforms[self.viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)] = placement.homogeneous
        transforms["target"] = tf.translation_matrix(_to_3d(target, self.sim.state.rows))
        hidden = tf.scale_matrix(1e-6)
        for index, (link, obstacle) in enumerate(self.pairs):
            base = f"critical/{index:03d}_{link}_{obstacle}"
            for part in ("point", "normal", "force"):
                transforms[f"{base}/{part}"] = hidden
        for k, pair in enumerate(query.pair_index.tolist()):
            link, obstacle = self.pairs[pair]
            base = f"critical/{pair:03d}_{link}_{obstacle}"
            p = query.p_robot[k]
            transforms[f"{base}/point"] = tf.translation_matrix(p)
            transforms[f"{base}/normal"] = _arrow(p, self.normal_length * query.normals[k])
            if len(forces) > k:
                transforms[f"{base}/force"] = _arrow(p, self.force_scale * forces[k])
        return transforms

    def _instant(self, q: np.ndarray, t: float) -> tuple[np.ndarray, DistanceQuery, np.ndarray]:
        state = self._state.update(q, np.zeros(self.robot.nv))
        query = self.sim.distances.compute(state.data)
        target = self.sim.path(t)
        forces = self.sim.controller.strategy.compute(state, query, target).forces
        return target[0], query, forces

    def show(self, q: np.ndarray, t: float = 0.0) -> None:
        """Draw the scene at configuration ``q`` and time ``t`` [s] (critical points and forces recomputed); only
        the transforms that changed since the last call are sent."""
        target, query, forces = self._instant(q, t)
        for path, transform in self._frame(q, target, query, forces).items():
            last = self._shown.get(path)
            if last is None or not np.array_equal(last, transform):
                self.viewer[path].set_transform(transform)
                self._shown[path] = transform

    def record(self, result: Result, fps: float = 20.0) -> meshcat.animation.Animation:
        """The run as a meshcat animation.

        One frame every 1/``fps`` simulated seconds (plus the last step): 181 frames for the 9 s of ``paper-fig2``
        at the default 20 fps. A node gets a keyframe only where its transform changes (and the frame before,
        so nothing is interpolated across a switch), which keeps hidden critical points and forces from costing a
        keyframe per frame.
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
        frames = [self._frame(result.q[k], *self._instant(result.q[k], float(t[k]))) for k in steps]
        last = len(frames) - 1
        for path in frames[0]:
            track = [f[path] for f in frames]
            for i, transform in enumerate(track):
                keep = i in (0, last) or not np.array_equal(transform, track[i - 1]) or not np.array_equal(
                    transform, track[i + 1])  # fmt: skip
                if keep:
                    with animation.at_frame(self.viewer, i) as frame:
                        frame[path].set_transform(transform)
        return animation


def replay_html(sim: Simulation, result: Result, fps: float = 20.0) -> str:
    """A standalone meshcat page (no server, no network) animating ``result``, as HTML text."""
    viewer = SceneViewer(sim)
    animation = viewer.record(result, fps)
    viewer.viewer.set_animation(animation, play=True, repetitions=0)
    return viewer.viewer.static_html()


def write_replay(sim: Simulation, result: Result, path: str | Path, fps: float = 20.0) -> Path:
    """Write :func:`replay_html` to ``path`` (``replay.html``: open it by double-clicking)."""
    path = Path(path)
    path.write_text(replay_html(sim, result, fps))
    return path


def embed_replay(sim: Simulation, result: Result, height: int = 420, fps: float = 10.0) -> Any:
    """The replay inside a Jupyter cell (an ``<iframe srcdoc>``; ~1.5 MB in the notebook if its output is saved)."""
    import html
    import warnings

    from IPython.display import HTML

    page = html.escape(replay_html(sim, result, fps), quote=True)
    with warnings.catch_warnings():  # IPython suggests IFrame, which cannot carry a srcdoc
        warnings.simplefilter("ignore", UserWarning)
        return HTML(f'<iframe srcdoc="{page}" style="width: 100%; height: {height}px; border: none"></iframe>')


class _OfflineWindow:
    """A meshcat window without a server: it keeps the scene tree the way meshcat's server does and renders the
    same standalone HTML (meshcat's JavaScript inlined, every command embedded), so replays need no process."""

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

    def get_scene(self) -> str:
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

        commands = []
        for node in walk(self.tree):
            blobs = [node.object, *node.properties, node.transform, node.animation]
            commands += [create_command(blob) for blob in blobs if blob is not None]
        script = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        return _PAGE.format(script=script, commands="".join(commands))


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>pinavoid replay</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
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
