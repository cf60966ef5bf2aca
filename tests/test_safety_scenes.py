"""The safety filter where it matters, as a user meets it: the built-in scenes made for it (a pose task driven into a
joint limit, a ball faster than the null space, a fold at speed, a planar arm with real limits), each without and
with the filter; `pinavoid compare --safety` and its marks for the runs that left the robot's limits; the viewer's
glow on a link whose barrier binds; the barrier on a convex hull whose nearest feature is a vertex, then an edge."""

import csv
import math

import numpy as np
import pinocchio as pin

from pinavoid import SimulationDiverged, build_simulation, builtin_scenarios, load_scenario, scenario_from_dict
from pinavoid.cli import main
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.viz import SceneViewer
from pinavoid.viz.scene import BARRIER_COLOR
from test_viewer import scene_commands, transform

#: the scenes made for the filter
SCENES = ("xarm7-pose-limit", "panda-fast-ball", "panda-fold-fast", "planar-limits")
#: the safety distance d_s of these scenes [m] (the default) and the tolerance the barrier is held to [m]
D_S, TOLERANCE = 0.01, 1e-3
#: the filter's share of the speed and effort limits (safety.scale), to the plant's 0.1 % (the speed bound holds the
#: model's next step; the plant integrates the torque over it)
SCALE = 0.95 * 1.001

_RUNS: dict[tuple, object] = {}


def run(scene: str, strategy: str, safety: bool, **sim):
    """A built-in scene's run (``sim`` overrides), without or with the filter, once a module."""
    key = (scene, strategy, safety, tuple(sorted(sim.items())))
    if key not in _RUNS:
        scenario = load_scenario(scene).with_overrides(safety={"enabled": safety}, **({"sim": sim} if sim else {}))
        simulation = build_simulation(scenario, strategy)
        try:
            result = simulation.run()
        except SimulationDiverged as exc:  # (a failure of the test, with its message)
            result = exc.result
        _RUNS[key] = (simulation, result)
    return _RUNS[key]


def metrics(scene: str, strategy: str, safety: bool, **sim) -> dict:
    return run(scene, strategy, safety, **sim)[1].metrics()


def test_the_scenes_are_built_in_short_and_off_by_default():
    assert set(SCENES) <= set(builtin_scenarios())
    for name in SCENES:
        scenario = load_scenario(name)
        assert scenario.config["sim"]["duration"] <= 2.0  # short enough for a test
        assert not scenario.config["safety"]["enabled"]  # `run` shows the problem, `compare --safety` both
        assert "--safety" in (BUILTIN_DIR / f"{name}.toml").read_text()
    assert load_scenario("panda-fold-fast").config["robot"]["self_collision"]


def test_the_avoidance_drives_the_pose_task_into_a_joint_limit_and_the_filter_holds_it():
    force, none = metrics("xarm7-pose-limit", "force", False), metrics("xarm7-pose-limit", "none", False)
    assert none["min_clearance_m"] < -0.03 and none["max_joint_limit_violation_rad"] == 0.0  # hit, within limits
    assert force["min_clearance_m"] > 0.02 and force["max_joint_limit_violation_rad"] > 0.15  # clear, joint 6 out
    assert force["max_velocity_ratio"] > 2.0
    sim, result = run("xarm7-pose-limit", "force", True)
    on = result.metrics()
    assert on["max_joint_limit_violation_rad"] == 0.0 and on["min_joint_limit_margin_rad"] > 0.019  # the margin
    assert on["max_velocity_ratio"] <= SCALE and on["max_effort_ratio"] <= SCALE
    assert on["min_clearance_m"] >= D_S - TOLERANCE
    assert on["max_tracking_error_m"] > 0.01 and on["safety_infeasible_steps"] == 0  # the task yields
    joint6 = sim.meta["joint_names"].index("joint6")
    assert result.q[:, joint6].min() >= sim.safety.bounds.lower[joint6] - 1e-6


def test_a_ball_faster_than_the_null_space_the_task_yields():
    for strategy in ("force", "none"):
        off = metrics("panda-fast-ball", strategy, False)
        assert off["min_clearance_m"] < -0.01 and off["max_tracking_error_m"] < 1e-4, strategy  # hit, hand kept
    on = metrics("panda-fast-ball", "force", True)
    assert on["min_clearance_m"] >= D_S - TOLERANCE
    assert on["max_tracking_error_m"] > 0.05 and on["final_tracking_error_m"] < 1e-3  # yields, then comes back
    assert on["safety_infeasible_steps"] > 0  # at the effort limits the barrier gave way for some steps...
    assert on["max_effort_ratio"] <= SCALE  # ...and the efforts held


def test_a_fold_at_speed_keeps_its_self_clearance_and_its_speeds():
    none = metrics("panda-fold-fast", "none", False)
    assert none["min_self_clearance_m"] < 0.0 and none["self_contact_steps"] > 100
    assert metrics("panda-fold-fast", "velocity-mk", False)["max_velocity_ratio"] > 2.0
    on = metrics("panda-fold-fast", "none", True)
    assert on["min_self_clearance_m"] >= D_S - TOLERANCE and on["self_contact_steps"] == 0
    assert on["max_velocity_ratio"] <= SCALE and on["max_tracking_error_m"] < 0.05


def test_a_planar_arm_with_real_limits_gets_joint_and_effort_rows():
    sim, result = run("planar-limits", "force", True)
    assert sim.meta["real_limits"] and sim.meta["safety"]["joint_limits"] and sim.meta["safety"]["efforts"]
    np.testing.assert_allclose(sim.meta["safety"]["effort_limit"], 0.95 * 20.0)
    off = metrics("planar-limits", "force", False)
    assert off["max_joint_limit_violation_rad"] > 0.3  # clear of the ball, a joint out of its range
    on = result.metrics()
    assert on["max_joint_limit_violation_rad"] == 0.0 and on["max_velocity_ratio"] <= SCALE
    assert on["max_effort_ratio"] <= SCALE and on["min_clearance_m"] > 0.0
    # the shipped planar arms' limits are placeholders: no joint or effort rows there
    plain = build_simulation(load_scenario("moving-obstacle").with_overrides(safety={"enabled": True}))
    assert not plain.meta["real_limits"] and plain.safety.bounds is None and not plain.safety.effort_rows.size


def test_the_log_says_which_links_have_a_binding_barrier():
    sim, result = run("panda-fast-ball", "none", True, duration=0.6)
    flags = result.safety_barriers
    names = result.meta["geometries"]
    assert flags.shape == (result.steps, len(names)) and set(np.unique(flags).tolist()) <= {0.0, 1.0}
    forearm = names.index("panda_link5_0")
    assert flags[:, forearm].sum() > 50  # the ball is held off the forearm
    assert not flags[:200].any()  # the ball still far
    flagged = flags.any(axis=1)
    assert np.all(result.safety_rows[flagged] > 0)  # a binding barrier is a binding row
    assert np.all(result.clearance[flagged] < sim.safety.range)  # and a pair within the range


def test_compare_runs_each_strategy_without_and_with_the_filter(tmp_path, capsys):
    text = (BUILTIN_DIR / "panda-fast-ball.toml").read_text().replace("duration = 1.2 ", "duration = 0.3 ")
    scene = tmp_path / "ball.toml"
    scene.write_text(text)
    out = tmp_path / "cmp"
    assert main(["compare", str(scene), "--strategies", "force,none", "--safety", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    table = (out / "comparison.md").read_text()
    assert table in printed and "without and with the safety filter" in table
    runs = ["force", "force+safety", "none", "none+safety"]
    lines = [line for line in table.splitlines() if line.startswith("| ") and " | ok | " in line]
    assert [line.split(" | ")[0][2:] for line in lines] == runs
    for name in runs:
        assert (out / name / "metrics.json").is_file() and (out / name / "trajectory.npz").is_file()
    header = table.splitlines()[2].split(" | ")
    # the task error beside the clearance; the safety figures, filled in only where the filter ran
    assert header.index("max track. err. [mm]") - header.index("min clearance [m]") <= 2
    for column in ("limits left", "safety: active steps", "safety: relaxed steps",
                   "safety: max \\|τ − τ_nom\\| [N m]"):  # fmt: skip
        assert column in header, column
    rows = {r["run"]: r for r in csv.DictReader((out / "comparison.csv").read_text().splitlines())}
    assert list(rows) == runs and [rows[r]["strategy"] for r in runs] == ["force", "force", "none", "none"]
    assert [rows[r]["safety"] for r in runs] == ["False", "True", "False", "True"]
    assert [rows[r]["safety_active_steps"] == "" for r in runs] == [True, False, True, False]
    assert all(rows[r]["real_limits"] == "True" and rows[r]["limits_left"] == "" for r in runs)  # all kept here


def test_compare_marks_the_runs_that_left_the_limits(tmp_path):
    """The runs of xarm7-pose-limit (the scene test's): the force strategy leaves joint 6's range and joint 3's
    speed, with the filter it does not, without avoidance it does not either."""
    from pinavoid.experiments.compare import write_comparison

    runs = [(name, *run("xarm7-pose-limit", strategy, safety)) for name, strategy, safety in
            (("force", "force", False), ("force+safety", "force", True), ("none", "none", False))]  # fmt: skip
    write_comparison(runs, tmp_path / "cmp", load_scenario("xarm7-pose-limit"))
    table = (tmp_path / "cmp" / "comparison.md").read_text()
    rows = {r["run"]: r for r in csv.DictReader((tmp_path / "cmp" / "comparison.csv").read_text().splitlines())}
    assert rows["force"]["limits_left"] == "position;speed"
    assert rows["force+safety"]["limits_left"] == rows["none"]["limits_left"] == ""
    assert (
        "joint6 0.2" in rows["force"]["limit_excursions"]
        and "past its lower limit" in rows["force"]["limit_excursions"]
    )
    lines = {
        line.split(" | ")[0][2:]: line for line in table.splitlines() if line.startswith("| ") and " | ok | " in line
    }
    assert "| **position, speed** |" in lines["force"]
    assert "| none |" in lines["force+safety"] and "| none |" in lines["none"]
    notes = table[table.index("Runs that left the robot's limits") :]
    assert notes.count("\n- `") == 1 and "- `force`: joint6 0.2" in notes and "--safety" not in notes


def test_compare_without_the_flag_follows_the_scene_and_no_safety_turns_it_off(tmp_path):
    """On the paper's arm, whose limits are placeholders: nothing is marked and the limits' columns are not shown."""
    text = (BUILTIN_DIR / "paper-fig2.toml").read_text().replace("duration = 9.0", "duration = 0.05")
    scene = tmp_path / "paper.toml"
    scene.write_text(text + "\n[safety]\nenabled = true\n")
    for flag, runs in ((None, [("force", "True")]), ("--no-safety", [("force", "False")]),
                       ("--safety", [("force", "False"), ("force+safety", "True")])):  # fmt: skip
        out = tmp_path / str(flag)
        assert main(["compare", str(scene), "--strategies", "force", "--out", str(out), "--quiet",
                     *([flag] if flag else [])]) == 0  # fmt: skip
        rows = list(csv.DictReader((out / "comparison.csv").read_text().splitlines()))
        assert [(r["run"], r["safety"]) for r in rows] == runs
        assert all(r["real_limits"] == "False" and r["limits_left"] == "" for r in rows)
        table = (out / "comparison.md").read_text()
        assert ("safety: active steps" in table) == (flag != "--no-safety")
        assert "limits left" not in table and "τ_max" not in table


def test_the_viewer_colours_a_link_whose_barrier_binds():
    sim, result = run("panda-fast-ball", "none", True, duration=0.6)
    flags = result.safety_barriers
    forearm = result.meta["geometries"].index("panda_link5_0")
    k = int(np.flatnonzero(flags[:, forearm] > 0)[10])
    viewer = SceneViewer(sim)
    viewer.show(result.q[k], float(result.t[k]), result.dq[k], barriers=flags[k])
    commands = scene_commands(viewer)
    nodes = {path: c for path, c in commands.items() if path.startswith("/meshcat/barriers/")}
    assert len(nodes) == sim.distances.robot.collision_model.ngeoms - 1  # every paired geometry (not the base)
    glowing = f"/meshcat/barriers/{forearm:03d}_panda_link5_0"
    state = sim.state.update(result.q[k], result.dq[k])
    data = pin.GeometryData(sim.state.robot.collision_model)
    pin.updateGeometryPlacements(sim.state.robot.model, state.data, sim.state.robot.collision_model, data)
    np.testing.assert_allclose(transform(nodes[glowing]), data.oMg[forearm].homogeneous, atol=1e-12)
    (drawn,) = [c for c in nodes[glowing] if c["type"] == "set_object"]
    assert drawn["object"]["materials"][0]["color"] == BARRIER_COLOR
    for path, c in nodes.items():
        if path != glowing and not flags[k, int(path.rsplit("/", 1)[1][:3])]:
            assert np.abs(transform(c)[:3, :3]).max() < 1e-5, path  # hidden
    # without the log's row (a live view), nothing glows
    viewer.show(result.q[k], float(result.t[k]), result.dq[k])
    assert np.abs(transform(scene_commands(viewer)[glowing])[:3, :3]).max() < 1e-5
    # the replay: the forearm glows in the frames where its barrier bound since the frame before, only there
    animation = viewer.record(result, fps=50.0)
    clips = {path.lower(): clip for path, clip in animation.clips.items()}
    scale = next(clip for path, clip in clips.items() if path.endswith(glowing[len("/meshcat") :])).tracks["scale"]
    frames = dict(zip(scale.frames, (max(v) for v in scale.values), strict=True))
    every = round(1.0 / (50.0 * sim.dt))
    for frame, size in frames.items():
        window = flags[max(0, (frame - 1) * every + 1) : frame * every + 1, forearm] if frame else flags[:1, forearm]
        assert (size > 0.5) == bool(window.any()), frame
    assert any(size > 0.5 for size in frames.values()) and any(size < 1e-5 for size in frames.values())


# ---------------------------------------------------------------------------------------------------------------
# the barrier on a convex hull: its nearest feature a vertex, then an edge

#: half the diagonal of the octahedron [m]: its vertices at ±A on each axis
A = 0.06
VERTICES = np.array([(A, 0, 0), (-A, 0, 0), (0, A, 0), (0, -A, 0), (0, 0, A), (0, 0, -A)], dtype=float)
EDGES = [(i, j) for i in range(6) for j in range(i + 1, 6) if np.linalg.norm(VERTICES[i] - VERTICES[j]) < 1.5 * A]


def feature(p: np.ndarray) -> str:
    """The octahedron's feature a point of its surface (its frame) lies on: vertex, edge or face (to 0.1 mm)."""
    if np.linalg.norm(VERTICES - p, axis=1).min() < 1e-4:
        return "vertex"
    for i, j in EDGES:
        a, b = VERTICES[i], VERTICES[j]
        s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        if np.linalg.norm(a + s * (b - a) - p) < 1e-4:
            return "edge"
    return "face"


def test_the_barrier_holds_on_a_convex_hull_at_its_vertex_and_at_its_edge(tmp_path):
    """An octahedron (a mesh: its convex hull) comes at a Panda's forearm at 0.5 m/s with a vertex ahead, turning
    45° about the world x as it comes, so that an edge is ahead when it stops, 2 cm inside where the forearm was.
    With the filter alone (``strategy = "none"``), the clearance stays above d_s − 1 mm at both features."""
    faces = [(1, 3, 5), (3, 2, 5), (2, 4, 5), (4, 1, 5), (3, 1, 6), (2, 3, 6), (4, 2, 6), (1, 4, 6)]
    mesh = tmp_path / "octahedron.obj"
    mesh.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in VERTICES) + "".join(f"f {a} {b} {c}\n" for a, b, c in faces)
    )
    stop, speed = 0.5, 0.5
    document = {
        "name": "hull", "robot": {"model": "panda", "task": "xyz"},
        "path": {"waypoints": [[0.307, 0.0, 0.487]], "duration": 1.0},
        "obstacles": [{"name": "octahedron", "shape": "mesh", "file": str(mesh), "position": [0.03, 0.1 + speed * stop,
                       0.66], "motion": {"kind": "linear", "velocity": [0.0, -speed, 0.0], "stop": stop,
                       "angular_velocity": [-math.pi / 4 / stop, 0.0, 0.0]}}],
        "control": {"strategy": "none", "Kp": 400.0, "Kv": 40.0, "Kn": 10.0, "Km": 0.0, "K_posture": 1.0,
                    "Kprox": 0.1},
        "sim": {"duration": 1.0}, "safety": {"enabled": True},
    }  # fmt: skip
    for safety in (False, True):
        document["safety"]["enabled"] = safety
        sim = build_simulation(scenario_from_dict(document))
        result = sim.run()
        m = result.metrics()
        if not safety:
            assert m["min_clearance_m"] < -0.02  # it goes through the forearm without the filter
            continue
        assert m["min_clearance_m"] >= D_S - TOLERANCE and m["safety_infeasible_steps"] == 0
        # the obstacle's nearest point on its hull, every 5 steps within the safety range
        obstacle, seen = sim.distances.obstacles[0], {}
        for k in range(0, result.steps, 5):
            state = sim.state.update(result.q[k], result.dq[k])
            t = float(result.t[k])
            wide = sim.distances.compute(state.data, t, q=result.q[k]).within_range
            if wide is None or not wide.n_points:
                continue
            i = int(np.argmin(wide.point_distances))
            pose = obstacle.placement_at(t)
            kind = feature(pose.rotation.T @ (wide.p_other[i] - pose.translation))
            seen.setdefault(kind, []).append((k, float(wide.point_distances[i]), bool(result.safety_barriers[k].any())))
        assert {"vertex", "edge"} <= set(seen), seen
        assert seen["vertex"][0][0] < seen["edge"][0][0]  # a vertex ahead first, then the edge
        for kind in ("vertex", "edge"):  # the barrier binds at both, near d_s, and holds
            assert len(seen[kind]) >= 10 and any(binding for _, _, binding in seen[kind]), kind
            closest = min(d for _, d, _ in seen[kind])
            assert D_S - TOLERANCE <= closest < 0.02, (kind, closest)


def random_arm_scene(seed: int) -> dict:
    """A random 3-D scene of the kind issue 18 was found on: the Panda or the xArm7, a position or a pose task moved
    15–25 cm (and turned 0.4–0.8 rad) in 0.3 s by a stiff task, a ball at rest 20–25 cm from the arm's middle joint
    and one coming at that joint at 0.4–1.2 m/s from 0.5 m away, self-collision on, one of the five strategies; the
    filter on."""
    from pinavoid.model import get_example_robot, load_example_robot
    from pinavoid.tasks import PoseTask

    rng = np.random.default_rng(seed)
    model = ("panda", "xarm7")[seed % 2]
    task = ("xyz", "pose")[(seed // 2) % 2]
    strategy = ("force", "velocity-mk", "velocity-pinv", "none", "tactile")[seed % 5]
    example = get_example_robot(model)
    robot = load_example_robot(model)
    q0 = example.default_q0(robot)
    start = PoseTask(robot, example.task_frame, 1.0, 1.0).placement(q0)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q0)
    elbow = data.oMi[robot.model.njoints // 2].translation
    step = rng.normal(size=3)
    goal = start.translation + rng.uniform(0.15, 0.25) * step / np.linalg.norm(step)
    side = rng.normal(size=3)
    side /= np.linalg.norm(side)
    near = elbow + rng.uniform(0.2, 0.25) * side
    speed = rng.uniform(0.4, 1.2)
    document = {
        "name": f"random-{seed}", "robot": {"model": model, "task": task, "self_collision": True},
        "path": {"waypoints": [goal.tolist()], "duration": 0.3},
        "obstacles": [
            {"name": "near", "shape": "sphere", "position": near.tolist(), "radius": float(rng.uniform(0.03, 0.06))},
            {"name": "coming", "shape": "sphere", "position": (elbow - 0.5 * side).tolist(), "radius": 0.05,
             "motion": {"kind": "linear", "velocity": (speed * side).tolist(), "stop": 0.5}},
        ],
        "control": {"strategy": strategy, "Kp": 1500.0, "Kv": 80.0, "Kn": 10.0, "Km": 0.0, "K_posture": 1.0,
                    "Kprox": 0.1},
        "sim": {"duration": 0.6}, "safety": {"enabled": True},
    }  # fmt: skip
    if task == "pose":
        axis = rng.normal(size=3)
        turn = pin.exp3(rng.uniform(0.4, 0.8) * axis / np.linalg.norm(axis)) @ start.rotation
        document["path"]["orientations"] = [pin.rpy.matrixToRpy(turn).tolist()]
    return document


def test_random_arm_scenes_with_the_filter_keep_every_limit():
    """Issue 18's property, over eight random 3-D scenes (both arms, both tasks, every strategy, a ball at rest and
    one coming): every run that ends "ok" keeps each joint within 1e-3 rad of its range and each |τ| within τ_max
    (each speed within its limit, to the plant's 0.1 %). The scenes are hard enough that the filter acts in each and
    that, without it, most leave a limit (checked too: a property of easy scenes would prove nothing)."""

    def metrics_of(document: dict) -> dict:
        try:
            return build_simulation(scenario_from_dict(document)).run().metrics()
        except SimulationDiverged as exc:  # (a diverged run is not "ok": nothing to hold)
            return exc.result.metrics()

    broken, ended = 0, 0
    for seed in range(8):
        document = random_arm_scene(seed)
        m = metrics_of(document)
        label = f"seed {seed}: {document['robot']['model']}, {document['robot']['task']}, " \
                f"{document['control']['strategy']}"  # fmt: skip
        if m["status"] == "ok":
            ended += 1
            assert m["max_joint_limit_violation_rad"] <= 1e-3, label
            assert m["max_effort_ratio"] <= 1.0 + 1e-9, label
            assert m["max_velocity_ratio"] <= 1.0 + 1e-3, label
            assert m["safety_active_steps"] > 0, label
        document["safety"]["enabled"] = False
        bare = metrics_of(document)
        broken += (bare["max_joint_limit_violation_rad"] > 1e-3 or bare["max_effort_ratio"] > 1.0
                   or bare["max_velocity_ratio"] > 1.0 + 1e-3)  # fmt: skip
    assert ended >= 6 and broken >= 4, (ended, broken)
