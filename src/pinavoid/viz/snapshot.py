"""Still images of the browser viewer, taken in headless Chromium (Debian's ``chromium``, driven by Playwright)."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..sim import Simulation
from .scene import SceneViewer
from .server import MeshcatServer, ViewerError

#: JavaScript predicate, true once a meshcat page shows the scene: every visual geometry of the robot holds its mesh
#: (DAE meshes are parsed in the browser, seconds for a Panda in software WebGL) and the path is drawn
SCENE_READY = """() => {
  if (typeof viewer === 'undefined') return false;
  const root = viewer.scene_tree.find(['meshcat']);
  if (!('robot' in root.children) || !('path' in root.children)) return false;
  const visuals = root.children['robot'].children['visuals'];
  if (visuals === undefined) return false;
  const names = Object.keys(visuals.children);
  return names.length > 0 && names.every(name => {
    const node = visuals.children[name].children['<object>'];
    return node !== undefined && node.object !== undefined && node.object.isMesh === true;
  });
}"""

#: Chromium flags for headless WebGL on machines without a GPU
CHROMIUM_FLAGS = (
    "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
    "--disable-component-update", "--no-first-run", "--disable-sync",
)  # fmt: skip


def snapshot(sim: Simulation, q: np.ndarray, t: float, path: str | Path, size: tuple[int, int] = (900, 650),
             barriers: np.ndarray | None = None) -> Path:  # fmt: skip
    """Draw the scene at (``q``, ``t``) in a loopback meshcat server (the camera framed on the robot at q0 and at
    ``q``; the links whose barrier binds glowing: ``barriers``, the step's row of the run's ``safety_barriers``),
    photograph it in headless Chromium once the meshes are in (:data:`SCENE_READY`), stop both."""
    executable = shutil.which("chromium")
    if executable is None:
        raise ViewerError("snapshot needs Debian's chromium (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise ViewerError("snapshot needs playwright (pip install playwright; no browser download)") from None
    path = Path(path)
    with (
        MeshcatServer() as server,
        sync_playwright() as p,
        tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile,
    ):
        viewer = SceneViewer(sim, server.visualizer())
        viewer.frame_camera(np.vstack([sim.q0, q]))  # the robot where it is shown, too
        viewer.show(q, t, barriers=barriers)
        context = p.chromium.launch_persistent_context(
            profile, executable_path=executable, headless=True, args=list(CHROMIUM_FLAGS),
            viewport={"width": size[0], "height": size[1]},
        )  # fmt: skip
        try:
            page = context.new_page()
            page.goto(server.web_url)
            page.wait_for_function(SCENE_READY, timeout=60000)
            time.sleep(0.5)  # let the WebGL frame settle
            page.screenshot(path=str(path))
        finally:
            with contextlib.suppress(Exception):  # the browser is already gone (e.g. after Ctrl-C)
                context.close()
    return path
