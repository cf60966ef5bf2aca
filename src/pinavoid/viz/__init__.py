"""The browser viewer: a loopback-only meshcat server (:class:`MeshcatServer`), the scene drawn from a simulation
(:class:`SceneViewer`: robot geometry from the URDF, obstacles, path, target, critical points, normals, forces),
live updates during a run, and offline ``replay.html`` files (:func:`write_replay`). The simulator never imports
this package; the viewer follows or replays a trajectory."""

from .scene import LiveView, SceneViewer, embed_replay, replay_html, write_replay
from .server import MeshcatServer, ViewerError
from .snapshot import CHROMIUM_FLAGS, snapshot

__all__ = [
    "CHROMIUM_FLAGS",
    "LiveView",
    "MeshcatServer",
    "SceneViewer",
    "ViewerError",
    "embed_replay",
    "replay_html",
    "snapshot",
    "write_replay",
]
