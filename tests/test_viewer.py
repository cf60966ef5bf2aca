"""The browser viewer, as a person uses it: a loopback meshcat server, the scene drawn in headless Chromium, the
offline replay opened from file://, and no server left behind."""

import os
import re
import shutil
import socket
import subprocess
import sys
import time

import meshcat
import numpy as np
import psutil
import pytest

from pinavoid import build_simulation, load_scenario
from pinavoid.viz import CHROMIUM_FLAGS, MeshcatServer, SceneViewer, write_replay
from test_cli import short, write_scene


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
