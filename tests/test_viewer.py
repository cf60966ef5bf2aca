"""The browser viewer, as a person uses it: a loopback meshcat server, the scene drawn in headless Chromium, the
offline replay opened from file://, and no server left behind; for a planar arm and for a Panda with its meshes."""

import base64
import gzip
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time

import meshcat
import numpy as np
import pinocchio as pin
import psutil
import pytest
import umsgpack

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.viz import CHROMIUM_FLAGS, SCENE_READY, LiveView, MeshcatServer, SceneViewer, write_replay
from pinavoid.viz.scene import CAMERA_FOV_DEG, bounded_points
from test_cli import short, write_scene

#: a Panda pose task past a pole, self-collision on (K_prox,self widened so robot–robot critical points appear)
PANDA = {
    "name": "panda-view",
    "robot": {"model": "panda", "task": "pose", "self_collision": True},
    "path": {"waypoints": [[0.45, 0.25, 0.45], [0.45, -0.25, 0.45]], "duration": 4.0},
    "obstacles": [{"name": "pole", "shape": "cylinder", "position": [0.45, 0.0, 0.3], "radius": 0.04,
                   "length": 0.6}],
    "control": {"Kp": 400.0, "Kv": 40.0, "Kn": 10.0, "K_posture": 1.0, "Kprox_self": 0.15},
    "sim": {"duration": 1.0},
}  # fmt: skip


@pytest.fixture(scope="module")
def panda():
    """The Panda scene and a 1 s run of it."""
    sim = build_simulation(scenario_from_dict(PANDA))
    return sim, sim.run()


def scene_commands(viewer: SceneViewer) -> dict[str, list[dict]]:
    """An offline viewer's scene as meshcat commands by node path."""
    out: dict[str, list[dict]] = {}
    for blob in viewer.viewer.window.commands():
        command = umsgpack.unpackb(blob)
        out.setdefault(command.get("path", ""), []).append(command)
    return out


def replay_commands(text: str) -> list[dict]:
    """The meshcat commands a replay page embeds (gzip + base64 each), decoded."""
    blobs = json.loads(re.search(r"var pinavoid_commands = (\[.*?\]);", text, re.S).group(1))
    return [umsgpack.unpackb(gzip.decompress(base64.b64decode(b))) for b in blobs]


def transform(commands: list[dict]) -> np.ndarray:
    """The last transform set on a node (meshcat sends column-major matrices)."""
    matrix = [c for c in commands if c["type"] == "set_transform"][-1]["matrix"]
    return np.array(matrix, dtype=float).reshape(4, 4).T


def near_white(png: bytes) -> tuple[float, float]:
    """The Panda's white shell in a screenshot (the sky and the grid are bluer; the top rows hold meshcat's
    controls bar): the fraction of the pixels it covers and the fraction of the height it spans."""
    import io

    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)[30:]
    white = (rgb.min(axis=2) > 190) & (rgb.max(axis=2) - rgb.min(axis=2) < 30)
    rows = np.flatnonzero(white.any(axis=1))
    return float(white.mean()), float(np.ptp(rows) / white.shape[0]) if rows.size else 0.0


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """Debian's chromium driven by Playwright (never `playwright install`); missing in CI is a failure."""
    executable = shutil.which("chromium")
    if executable is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed: the README test command installs it")
        pytest.skip("chromium not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=executable, headless=True,
            args=list(CHROMIUM_FLAGS), viewport={"width": 800, "height": 600},
        )  # fmt: skip
        yield context
        context.close()


def red_pixels(png: bytes) -> int:
    """Pixels of the obstacles' colour (0xC0392B under meshcat's lights)."""
    import io

    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.count_nonzero((r > 110) & (r - g > 60) & (r - b > 50)))


def listening(pid: int) -> list[str]:
    return [c.laddr.ip for c in psutil.Process(pid).net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]


def test_server_listens_on_loopback_only_and_stops():
    server = MeshcatServer().start()
    pid = server.pid
    addresses = listening(pid)
    assert len(addresses) >= 2 and set(addresses) == {"127.0.0.1"}  # ZeroMQ and the web file server
    assert server.web_url.startswith("http://127.0.0.1:")
    server.stop()
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


def test_busy_port_moves_to_a_free_one():
    with MeshcatServer() as first, MeshcatServer() as second:
        assert first.web_url != second.web_url and first.zmq_url != second.zmq_url


def test_live_viewer_draws_robot_obstacles_and_path(browser):
    sim = build_simulation(load_scenario())
    with MeshcatServer() as server:
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        viewer = SceneViewer(sim, vis)
        viewer.show(sim.q0, 0.0)
        page = browser.new_page()
        page.goto(server.web_url)
        page.wait_for_function(
            "() => typeof viewer !== 'undefined' && ['robot', 'obstacles', 'path', 'target'].every("
            "k => k in viewer.scene_tree.find(['meshcat']).children)", timeout=30000,
        )  # fmt: skip
        names = page.evaluate("() => Object.keys(viewer.scene_tree.find(['meshcat', 'obstacles']).children)")
        assert sorted(names) == ["o1", "o2", "o3"]
        time.sleep(0.5)
        with_robot = page.screenshot()
        assert red_pixels(with_robot) > 200  # the three obstacles are really drawn
        vis["robot"].delete()
        time.sleep(0.5)
        without_robot = page.screenshot()
        assert with_robot != without_robot
        page.close()


def test_replay_opens_offline_and_moves(browser, tmp_path):
    scenario = load_scenario().with_overrides(sim={"duration": 3.0})
    sim = build_simulation(scenario)
    result = sim.run()
    path = write_replay(sim, result, tmp_path / "replay.html")
    assert path.stat().st_size < 3e6
    text = path.read_text()
    assert not re.search(r"(src|href)=[\"']https?://", text)  # nothing to fetch from a network
    page = browser.new_page()
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(path.as_uri())
    page.wait_for_function("() => typeof viewer !== 'undefined' && viewer.animator.clock !== undefined", timeout=30000)
    page.wait_for_function("() => 'robot' in viewer.scene_tree.find(['meshcat']).children", timeout=30000)
    shots = []
    for t in (0.0, 2.5):
        page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({t}); viewer.set_dirty(); }}")
        time.sleep(0.5)
        shots.append(page.screenshot())
    assert shots[0] != shots[1]  # the arm is in different poses
    assert red_pixels(shots[0]) > 200
    assert all(u.startswith(("file:", "data:")) for u in requests), requests
    page.close()


def test_cli_view_leaves_no_server(tmp_path):
    scene = write_scene(tmp_path, short(duration=0.5))
    proc = subprocess.run(
        [sys.executable, "-m", "pinavoid", "run", str(scene), "--view", "--fast", "--quiet", "--no-plots",
         "--replay", "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    url = re.search(r"viewer: http://127\.0\.0\.1:(\d+)/static/", proc.stderr)
    assert url, proc.stderr
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", int(url.group(1))), timeout=2):
        pass
    leftovers = [
        p for p in psutil.process_iter(["cmdline"]) if "pinavoid.viz.server" in " ".join(p.info["cmdline"] or [])
    ]
    assert not leftovers
    assert (tmp_path / "out" / "replay.html").stat().st_size > 100_000


def test_missing_mesh_names_the_file(tmp_path, capsys):
    from pinavoid.cli import main
    from pinavoid.model import planar_urdf

    urdf = tmp_path / "meshy.urdf"
    source = planar_urdf(10).replace('<geometry><cylinder radius="0.05" length="1.0"/></geometry>',
                                    '<geometry><mesh filename="meshes/link.stl"/></geometry>', 1)  # fmt: skip
    urdf.write_text(source)
    scene = write_scene(tmp_path, short().replace('urdf = "planar10"', 'urdf = "meshy.urdf"'))
    assert main(["run", str(scene), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "meshes/link.stl" in err and "could not be found" in err
    assert not (tmp_path / "o").exists()


def test_snapshot_command(browser, tmp_path):
    out = tmp_path / "viewer.png"
    scene = write_scene(tmp_path, short(duration=0.5))

    def snap(*extra):  # a process of its own: Playwright's sync API runs once per thread
        command = [sys.executable, "-m", "pinavoid", "snapshot", str(scene), "-o", str(out), *extra]
        return subprocess.run(command, capture_output=True, text=True, timeout=120)

    done = snap("--time", "0.2")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(out)  # only the file name: meshcat's own URL print is silenced
    assert red_pixels(out.read_bytes()) > 200
    bad = snap("--time", "9")
    assert bad.returncode == 2 and "--time: must be within the run" in bad.stderr


def tetrahedron_stl(path):
    """A valid binary STL (a 0.1 m tetrahedron)."""
    import struct

    v = [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = b"\0" * 80 + struct.pack("<I", len(faces))
    for f in faces:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v[i]) for i in f) + b"\0\0"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def test_mesh_relative_to_the_urdf_loads(tmp_path):
    import coal

    from pinavoid.model import Robot, planar_urdf

    tetrahedron_stl(tmp_path / "meshes" / "link.stl")
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(planar_urdf(3).replace('<geometry><cylinder radius="0.05" length="1.0"/></geometry>',
                                           '<geometry><mesh filename="meshes/link.stl"/></geometry>', 1))  # fmt: skip
    robot = Robot(urdf)
    assert isinstance(robot.visual_model.geometryObjects[0].geometry, coal.BVHModelBase)


def run_view_and_signal(tmp_path, signum):
    scene = write_scene(tmp_path, short(duration=6.0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "pinavoid", "run", str(scene), "--view", "--quiet", "--no-plots",
         "--out", str(tmp_path / "out")], stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    port = None
    deadline = time.monotonic() + 60
    while port is None and time.monotonic() < deadline:
        line = proc.stderr.readline()
        match = re.search(r"viewer: http://127\.0\.0\.1:(\d+)/static/", line)
        port = int(match.group(1)) if match else None
    assert port is not None
    time.sleep(3.0)  # real-time pacing: the run is under way (the kernels are loaded within ~1 s)
    proc.send_signal(signum)
    proc.wait(timeout=30)
    time.sleep(1.0)
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2):
        pass
    assert not [
        p for p in psutil.process_iter(["cmdline"]) if "pinavoid.viz.server" in " ".join(p.info["cmdline"] or [])
    ]
    return proc.returncode


@pytest.mark.parametrize("signum", [2, 15, 1], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_interrupted_live_view_leaves_no_server(tmp_path, signum):
    code = run_view_and_signal(tmp_path, signum)  # the server checks inside: port closed, no process left
    # 130 / 128 + signum; a signal that lands while numba loads a kernel surfaces as an error instead (exit 1)
    assert code in ((130 if signum == 2 else 128 + signum), 1)
    if signum == 2:  # Ctrl-C keeps the steps done
        assert (tmp_path / "out" / "metrics.json").exists()


def test_server_exits_when_its_parent_is_killed(tmp_path):
    script = ("from pinavoid.viz import MeshcatServer; import time; s = MeshcatServer().start(); "
              "print(s.pid, flush=True); time.sleep(60)")  # fmt: skip
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    server_pid = int(parent.stdout.readline())
    assert psutil.pid_exists(server_pid)
    parent.kill()  # SIGKILL: no atexit, no finally
    parent.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and psutil.pid_exists(server_pid):
        if psutil.Process(server_pid).status() == psutil.STATUS_ZOMBIE:
            break
        time.sleep(0.2)
    assert not psutil.pid_exists(server_pid) or psutil.Process(server_pid).status() == psutil.STATUS_ZOMBIE


def test_panda_scene_tree_holds_the_visual_meshes(panda):
    sim, _ = panda
    viewer = SceneViewer(sim)
    commands = scene_commands(viewer)
    visuals = sim.state.robot.visual_model.geometryObjects
    assert len(visuals) == 11
    for obj in visuals:
        (loaded,) = [c for c in commands[f"/meshcat/robot/visuals/{obj.name}"] if c["type"] == "set_object"]
        mesh = loaded["object"]["object"]
        assert mesh["type"] == "_meshfile_object" and mesh["format"] == "dae"
        with open(obj.meshPath) as f:
            assert mesh["data"] == f.read()  # the DAE file itself, so its materials show


def test_panda_live_view_shows_meshes_and_fills_the_view(browser, panda):
    sim, _ = panda
    with MeshcatServer() as server:
        vis = server.visualizer()
        viewer = SceneViewer(sim, vis)
        viewer.show(sim.q0, 0.0)
        page = browser.new_page()
        page.goto(server.web_url)
        page.wait_for_function(SCENE_READY, timeout=60000)
        vertices = page.evaluate(
            "() => { const v = viewer.scene_tree.find(['meshcat', 'robot', 'visuals']).children; return Object"
            ".fromEntries(Object.keys(v).map(k => [k, v[k].children['<object>'].object.geometry.attributes.position"
            ".count])); }"
        )
        assert sorted(vertices) == sorted(obj.name for obj in sim.state.robot.visual_model.geometryObjects)
        assert min(vertices.values()) > 300  # the meshes, not placeholders
        time.sleep(0.5)
        with_robot = near_white(page.screenshot())
        vis["robot"].delete()
        time.sleep(0.5)
        without_robot = near_white(page.screenshot())
        page.close()
    assert with_robot[0] > 0.03 and without_robot[0] < 0.002  # the arm is drawn
    assert with_robot[1] > 0.5  # and fills the view


def test_panda_replay_embeds_the_meshes_and_animates_the_arm(browser, panda, tmp_path):
    sim, result = panda
    path = write_replay(sim, result, tmp_path / "replay.html")
    text = path.read_text()
    assert path.stat().st_size < 9e6  # 11 DAE files of 10.5 MB in all, compressed
    commands = replay_commands(text)
    objects = {c["path"]: c for c in commands if c["type"] == "set_object"}
    for obj in sim.state.robot.visual_model.geometryObjects:
        assert objects[f"/meshcat/robot/visuals/{obj.name}"]["object"]["object"]["format"] == "dae"
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    hand = clips["/meshcat/robot/visuals/panda_hand_0"]
    positions = {t["name"]: t for t in hand["tracks"]}[".position"]["keys"]
    assert len(positions) == 21  # 1 s at 20 fps, every frame: the hand moves all the time
    # critical points appear in the replay: their scale (meshcat's frames drop it) is animated
    scales = [t for clip in clips.values() for t in clip["tracks"] if t["name"] == ".scale"]
    assert any(max(k["value"][0] for k in t["keys"]) > 0.5 for t in scales)

    centre = -transform([c for c in commands if c["path"] == "/meshcat"])[:3, 3]
    page = browser.new_page()
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(path.as_uri())
    assert page.evaluate("() => pinavoid_loaded") == len(commands)
    page.wait_for_function(SCENE_READY, timeout=60000)
    model, data = sim.state.model, sim.state.model.createData()
    visual_data = pin.GeometryData(sim.state.robot.visual_model)
    hand_id = sim.state.robot.visual_model.getGeometryId("panda_hand_0")
    shots = []
    for t in (0.0, 0.9):
        drawn = page.evaluate(
            f"() => {{ viewer.animator.pause(); viewer.animator.seek({t}); viewer.set_dirty(); const p = "
            "viewer.scene_tree.find(['meshcat', 'robot', 'visuals', 'panda_hand_0']).object.position; "
            "return [p.x, p.y, p.z]; }"
        )
        pin.forwardKinematics(model, data, result.q[round(t / sim.dt)])
        pin.updateGeometryPlacements(model, data, sim.state.robot.visual_model, visual_data)
        np.testing.assert_allclose(drawn, visual_data.oMg[hand_id].translation, atol=1e-5)  # world frame
        time.sleep(0.5)
        shots.append(page.screenshot())
    assert shots[0] != shots[1]
    assert near_white(shots[0])[0] > 0.03
    assert all(u.startswith(("file:", "data:")) for u in requests), requests
    page.close()
    np.testing.assert_allclose(centre, SceneViewer(sim).centre, atol=0.2)


def project(viewer: SceneViewer, points: np.ndarray, aspect: float = 900 / 650) -> np.ndarray:
    """Normalised device coordinates (−1..1 inside the view) of world points in the viewer's camera, (N, 2)."""
    eye = viewer.camera_position
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - viewer.centre - eye
    depth = rel @ forward
    assert np.all(depth > 0)  # everything in front of the camera
    tan_v = math.tan(math.radians(CAMERA_FOV_DEG) / 2)
    return np.stack([(rel @ right) / (depth * tan_v * aspect), (rel @ up) / (depth * tan_v)], axis=1)


def workspace_points(sim) -> np.ndarray:
    model = sim.state.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, sim.q0)
    points = [data.oMi[j].translation for j in range(model.njoints)]
    points += list(sim.path.sample(np.linspace(0, sim.path.duration, 50)) @ np.eye(3)[sim.task.position_rows])
    points += [p for o in sim.distances.obstacles if (b := bounded_points(o)) is not None for p in b]
    return np.array(points)


def test_camera_frames_the_workspace(panda):
    planar_sim = build_simulation(load_scenario())
    views = {"planar": SceneViewer(planar_sim), "panda": SceneViewer(panda[0])}
    for name, sim in (("planar", planar_sim), ("panda", panda[0])):
        viewer = views[name]
        ndc = project(viewer, workspace_points(sim))
        assert np.abs(ndc).max() <= 1.0, name  # all in view
        assert np.abs(ndc).max() > 0.7, name  # and filling it
        commands = scene_commands(viewer)
        (camera,) = commands["/Cameras/default/rotated/<object>"]
        x, y, z = viewer.camera_position
        assert camera["property"] == "position" and camera["value"] == pytest.approx([x, z, -y])
        np.testing.assert_allclose(transform(commands["/meshcat"])[:3, 3], -viewer.centre)  # orbit the workspace
    planar, arm = views["planar"], views["panda"]
    assert planar.planar and not arm.planar
    assert planar.camera_position[2] / np.linalg.norm(planar.camera_position) > 0.999  # from above
    elevation = math.degrees(math.asin(arm.camera_position[2] / np.linalg.norm(arm.camera_position)))
    assert 15 < elevation < 45  # obliquely
    distance = {k: float(np.linalg.norm(v.camera_position)) for k, v in views.items()}
    assert 3.0 < distance["planar"] / distance["panda"] < 10.0
    assert distance["planar"] / distance["panda"] == pytest.approx(planar.radius / arm.radius, rel=0.5)
    assert planar.grid_cell == 0.5 and arm.grid_cell == 0.1
    halfspace = dict(PANDA, obstacles=[*PANDA["obstacles"], {"name": "floor", "shape": "halfspace",
                                                             "normal": [0, 0, 1], "offset": -0.05}])  # fmt: skip
    floored = SceneViewer(build_simulation(scenario_from_dict(halfspace)))
    assert floored.radius == pytest.approx(arm.radius)  # a 4 m slab does not dominate the framing
    assert "/meshcat/obstacles/floor/part0" in scene_commands(floored)


def test_panda_critical_points_target_and_triad(panda):
    sim, result = panda
    viewer = SceneViewer(sim)
    k = result.steps - 1
    q, t = result.q[k], float(result.t[k])
    viewer.show(q, t, result.dq[k])
    commands = scene_commands(viewer)
    target = sim.path(t)
    pose = transform(commands["/meshcat/target"])
    np.testing.assert_allclose(pose[:3, :3], target.R, atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], target.x, atol=1e-12)
    for axis in "xyz":
        assert any(c["type"] == "set_object" for c in commands[f"/meshcat/target/triad/{axis}"])
    state = sim.state.update(q, result.dq[k])
    proximity = viewer.distances.compute(state.data)
    kinds = sim.distances.kinds[proximity.pair_index]
    assert {0, 1} <= set(kinds.tolist())  # both kinds of critical points at this instant
    colors = set()
    for i, pair in enumerate(proximity.pair_index.tolist()):
        # nearest points need not be unique (parallel faces): check the drawing's geometry, not coal's choice
        first, second = sim.distances.pairs[pair]
        base = f"/meshcat/critical/{pair:03d}_{first}_{second}"
        p = transform(commands[f"{base}/point"])[:3, 3]
        shaft = transform(commands[f"{base}/normal"])[:3, 1]
        n, d = shaft / np.linalg.norm(shaft), proximity.distances[pair]
        assert np.linalg.norm(shaft) == pytest.approx(viewer.normal_length)
        if kinds[i] == 1:  # robot–robot: the second link's point, d along the normal
            np.testing.assert_allclose(transform(commands[f"{base}/other"])[:3, 3] - p, d * n, atol=1e-4)
        else:  # robot–obstacle: d along the normal reaches the pole's surface
            x = p + d * n
            radial, height = np.hypot(x[0] - 0.45, x[1]), abs(x[2] - 0.3)
            assert abs(max(radial - 0.04, height - 0.3)) < 1e-4
        (point,) = [c for c in commands[f"{base}/point"] if c["type"] == "set_object"]
        colors.add((int(kinds[i]), point["object"]["materials"][0]["color"]))
    assert len(colors) == 2  # one colour per kind
    hidden = [p for p in range(len(sim.distances.pairs)) if p not in set(proximity.pair_index.tolist())]
    first, second = sim.distances.pairs[hidden[0]]
    assert np.abs(transform(commands[f"/meshcat/critical/{hidden[0]:03d}_{first}_{second}/point"])[:3]).max() < 1e-5


def test_live_view_does_not_change_the_run(monkeypatch):
    # fresh simulations: coal's warm start also carries over from one run of a Simulation to its next
    from pinavoid.distance import compiled

    monkeypatch.setattr(compiled, "COAL_PAIRS_LIMIT", 10_000)  # (the pole's pairs: coal's, the compiled loop still)
    scene = scenario_from_dict(dict(PANDA, sim={"duration": 0.5}))
    scene = scene.with_overrides(robot={"collision": "capsules"})  # (GJK's tolerance apart: the hulls and the pole)
    plain = build_simulation(scene).run()  # no viewer
    sim = build_simulation(scene)
    view = LiveView(SceneViewer(sim), fps=50.0, realtime=False)
    watched = sim.run(observe=view)
    assert view.frames == 25 and not view.failed
    # the frames end the compiled loop's blocks (a LiveView has a period): the same loop, the same bits
    assert watched.meta["loop"] == plain.meta["loop"] == "compiled"
    np.testing.assert_array_equal(watched.q, plain.q)  # the viewer's distance queries are its own
    every = build_simulation(scene).run(observe=lambda step, t, q: None)  # an observer of every step: per step
    assert every.meta["loop"] == "per-step" and "observe" in every.meta["loop_reason"]
    np.testing.assert_allclose(every.q, plain.q, rtol=0, atol=1e-9)


UNDRAWN_MATERIALS = (
    "() => { const v = viewer.scene_tree.find(['meshcat', 'robot', 'visuals']).children; return Object.keys(v)"
    ".filter(k => { const m = v[k].children['<object>'].object.material; return (Array.isArray(m) ? m : [m])"
    ".some(x => !x || Array.isArray(x)); }); }"
)


def test_multi_material_dae_meshes_are_drawn(browser, tmp_path):
    """The UR5's DAE links carry several materials each, which meshcat 0.3.2's loader leaves undrawable."""
    ur5 = {"name": "ur5", "robot": {"model": "ur5", "task": "xyz"}, "path": {"waypoints": [[0.3, 0.2, 0.4]],
           "duration": 1.0}, "sim": {"duration": 0.1}}  # fmt: skip
    sim = build_simulation(scenario_from_dict(ur5))  # no obstacles: SCENE_READY waits for the path instead
    page = browser.new_page()
    page.goto(write_replay(sim, sim.run(), tmp_path / "replay.html").as_uri())
    page.wait_for_function(SCENE_READY, timeout=60000)
    assert page.evaluate(UNDRAWN_MATERIALS) == []
    with MeshcatServer() as server:
        SceneViewer(sim, server.visualizer()).show(sim.q0, 0.0)
        page.goto(server.web_url)
        page.wait_for_function(SCENE_READY, timeout=60000)
        assert page.evaluate(UNDRAWN_MATERIALS) == []
    page.close()
