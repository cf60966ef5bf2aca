"""The browser viewer: a loopback-only meshcat server (:class:`MeshcatServer`), the scene drawn from a simulation
(:class:`SceneViewer`: the robot's visual meshes from the URDF, obstacles, path, target with its desired
orientation, robot–obstacle and robot–robot critical points, normals, forces; the camera framed on the workspace),
live updates during a run, and offline ``replay.html`` files (:func:`write_replay`). The simulator never imports
this package; the viewer follows or replays a trajectory."""

from .scene import LiveView, SceneViewer, bounded_points, embed_replay, grid_cell, replay_html, write_replay
from .server import MeshcatServer, ViewerError
from .snapshot import CHROMIUM_FLAGS, SCENE_READY, snapshot

__all__ = [
    "CHROMIUM_FLAGS",
    "SCENE_READY",
    "LiveView",
    "MeshcatServer",
    "SceneViewer",
    "ViewerError",
    "bounded_points",
    "embed_replay",
    "grid_cell",
    "replay_html",
    "snapshot",
    "write_replay",
]
