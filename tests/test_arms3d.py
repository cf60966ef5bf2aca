"""Real 3-D arms end to end: the built-in 3-D scenes in closed loop, the pose task and its orientation path, the
robot–robot pairs' relative Jacobian, the joint-space terms, and bad 3-D input (exit 2, one line)."""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pinavoid import PinavoidError, SimulationDiverged, build_simulation, load_scenario, scenario_from_dict
from pinavoid.cli import main
from pinavoid.distance import SELF, Distances
from pinavoid.errors import ConfigError
from pinavoid.limits import JointLimitTorque
from pinavoid.model import load_example_robot
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.state import RobotState
from pinavoid.tasks import OrientationPath, PoseTask, Posture, Target
from pinavoid.terms import StepContext

SCENES_3D = ("panda-pole", "panda-pose-ball", "panda-fold", "xarm7-table-wall")
EPS = 1e-6


@pytest.fixture(scope="module")
def scene_runs():
    runs = {}
    for name in SCENES_3D:
        scenario = load_scenario(name)
        for strategy in ("none", "force", "velocity-mk", "velocity-pinv"):
            try:
                runs[name, strategy] = build_simulation(scenario, strategy).run()
            except SimulationDiverged as exc:  # reported by the assertions below
                runs[name, strategy] = exc.result
    return runs


def worst_clearance(metrics):
    values = [metrics[k] for k in ("min_clearance_m", "min_self_clearance_m") if metrics[k] is not None]
    return min(values)


@pytest.mark.parametrize("name", SCENES_3D)
def test_none_penetrates_and_force_keeps_clear_within_limits(scene_runs, name):
    none, force = scene_runs[name, "none"].metrics(), scene_runs[name, "force"].metrics()
    assert none["status"] == force["status"] == "ok"
    assert worst_clearance(none) < -0.01  # without avoidance a link goes into an obstacle or into the robot
    assert worst_clearance(force) > 0.0
    assert force["max_joint_limit_violation_rad"] == 0.0 and force["min_joint_limit_margin_rad"] > 0.0
    assert force["max_effort_ratio"] <= 1.0 and force["saturated_steps"] == 0
    assert force["max_tracking_error_m"] < 1e-3  # the avoidance stays in the null space
    if load_scenario(name).task == "pose":
        assert force["max_orientation_error_deg"] < 0.1
        assert none["rms_orientation_error_deg"] is not None


@pytest.mark.parametrize("name", SCENES_3D)
def test_velocity_strategies_run_in_3d(scene_runs, name):
    for strategy in ("velocity-mk", "velocity-pinv"):
        result = scene_runs[name, strategy]
        metrics = result.metrics()
        assert metrics["status"] == "ok" and result.steps == round(load_scenario(name).config["sim"]["duration"] / 1e-3)
        assert np.all(np.isfinite(result.q)) and metrics["max_avoid_speed_m_s"] > 0.0
        # the velocity terms act only where a point is critical, and the task is still tracked
        assert metrics["max_tracking_error_m"] < 5e-3
        if name == "xarm7-table-wall":
            # folded back against the wall, J_F N loses rank and the damped pseudoinverse gives up the avoidance
            # direction: the velocity strategies go a few mm into the wall (README, "Real 3-D arms")
            assert -0.03 < metrics["min_clearance_m"] < 0.0 and metrics["min_singular_value"] < 1e-3
        else:
            assert worst_clearance(metrics) > 0.0 and metrics["max_joint_limit_violation_rad"] == 0.0


def test_each_term_is_reported(scene_runs):
    result = scene_runs["panda-fold", "force"]
    assert set(result.meta["terms"]) == {"manipulability", "posture", "joint_limits", "obstacle_forces",
                                         "self_collision_forces"}  # fmt: skip
    forces = result.arrays["tau_o_self_collision_forces"]
    assert np.abs(forces).max() > 0.0 and np.all(np.isfinite(forces))
    metrics = result.metrics()
    assert metrics["max_norm_tau_o_self_collision_forces_Nm"] == pytest.approx(np.linalg.norm(forces, axis=1).max())
    assert metrics["min_self_clearance_m"] == pytest.approx(np.min(result.self_clearance))


def test_self_collision_pairs_follow_the_srdf():
    sim = build_simulation(load_scenario("panda-fold"))
    d = sim.distances
    assert d.n_self_pairs == 44
    assert ("panda_link0_0", "panda_link1_0") not in d.pairs  # adjacent
    assert ("panda_link2_0", "panda_hand_0") in d.pairs


def test_pose_task_error_jacobian_and_acceleration_bias(rng):
    panda = load_example_robot("panda")
    task = PoseTask(panda, "panda_hand_tcp", 100.0, 20.0)
    q = pin.randomConfiguration(panda.model)
    dq = rng.uniform(-1, 1, panda.nv)
    here = task.placement(q)
    target = Target(here.translation + 0.05, np.zeros(6), np.zeros(6), pin.exp3(np.array([0.3, -0.2, 0.4])) @
                    here.rotation)  # fmt: skip
    state = RobotState(panda)

    def error(qq):
        return task.update(state.update(qq, dq), target).e

    numeric = np.column_stack([(error(q + EPS * e) - error(q - EPS * e)) / (2 * EPS) for e in np.eye(panda.nv)])
    np.testing.assert_allclose(task.error_jacobian(q, target), numeric, atol=1e-7)
    # the orientation error is world-frame: exp(e_o) R = R_d
    terms = task.update(state.update(q, dq), target)
    np.testing.assert_allclose(pin.exp3(terms.e[3:]) @ task.placement(q).rotation, target.R, atol=1e-12)
    # J̇q̇ is the classical acceleration (linear and angular) of the task frame at q̈ = 0
    data = panda.model.createData()
    pin.forwardKinematics(panda.model, data, q, dq, np.zeros(panda.nv))
    acc = pin.getFrameClassicalAcceleration(panda.model, data, task.frame_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(terms.dJ @ dq, np.concatenate([acc.linear, acc.angular]), atol=1e-10)
    # and J̇ is the time derivative of J along q̇
    Jp = task.update(state.update(q + EPS * dq, dq), target).J
    Jm = task.update(state.update(q - EPS * dq, dq), target).J
    np.testing.assert_allclose(terms.dJ, (Jp - Jm) / (2 * EPS), atol=1e-7)


def test_orientation_path_rates_are_consistent():
    start = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0)
    rotations = np.array([pin.rpy.rpyToMatrix(np.pi, 0.2, 0.5), pin.rpy.rpyToMatrix(2.5, -0.3, 1.6)])
    path = OrientationPath(start, rotations, duration=3.0)
    R, w, _ = path.evaluate(np.array([0.0, 1.5, 3.0, 4.0]))
    np.testing.assert_allclose(R[1], rotations[0], atol=1e-12)  # through each waypoint at its knot
    np.testing.assert_allclose(R[2], rotations[1], atol=1e-12)
    np.testing.assert_allclose(R[3], rotations[1], atol=1e-12)  # held after the end
    assert np.abs(w[[0, 2, 3]]).max() < 1e-12  # starts and ends at rest
    h = 1e-5
    for t in (0.4, 1.1, 1.7, 2.2):  # between knots (the third derivative jumps at a knot)
        (Rm, Rp), (wm, wp) = path.evaluate(np.array([t - h, t + h]))[:2]
        _, w_t, dw_t = path.evaluate(np.array([t]))
        np.testing.assert_allclose(w_t[0], pin.log3(Rp @ Rm.T) / (2 * h), atol=1e-7)  # world-frame ω
        np.testing.assert_allclose(dw_t[0], (wp - wm) / (2 * h), atol=1e-6)


def test_orientation_path_at_one_time_is_the_stacked_evaluation():
    """A controller's step evaluates one time (`at`: the power basis by hand, floats, math's functions); a run's
    buffer many (NumPy, scipy's spline): the same target to round-off, near θ = 0 (the series), across 0.1 rad and
    beyond, before the start, at the knots and held after the end."""
    start = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0)
    rotations = np.array([pin.rpy.rpyToMatrix(np.pi, 0.05, 0.02), pin.rpy.rpyToMatrix(2.5, -0.3, 1.6)])
    path = OrientationPath(start, rotations, duration=3.0)
    times = np.concatenate([np.linspace(-0.1, 3.2, 67), path.knots])  # (before the start, at each knot, held)
    stacked = path.evaluate(times)
    for i, t in enumerate(times):
        for one, at, many in zip(path.evaluate(np.array([t])), path.at(float(t)), stacked, strict=True):
            np.testing.assert_allclose(one[0], many[i], rtol=1e-13, atol=1e-14)
            # the power basis by hand (PoseTrajectory's call): the spline's to round-off at its own scale
            np.testing.assert_allclose(at, many[i], rtol=1e-12, atol=1e-13)


def test_relative_jacobian_matches_the_signed_distance_rate(rng):
    panda = load_example_robot("panda", collision="capsules")
    geoms = panda.collision_model.geometryObjects
    # capsule–capsule distances are closed-form; GJK's (the finger boxes) carry ~1e-6 m of tolerance noise
    pairs = [(a, b) for a, b in panda.self_collision_pairs() if all(type(geoms[i].geometry).__name__ == "Capsule"
                                                                    for i in (a, b))]  # fmt: skip
    field = Distances(panda, [], Kprox=0.1, self_pairs=pairs, Kprox_self=10.0)  # every pair critical
    state = RobotState(panda)
    checked = 0
    for _ in range(5):
        q = pin.randomConfiguration(panda.model)
        dq = rng.uniform(-1, 1, panda.nv)
        prox = field.compute(state.update(q, dq).data)
        plus = field.compute(RobotState(panda).update(q + EPS * dq, dq).data).distances
        minus = field.compute(RobotState(panda).update(q - EPS * dq, dq).data).distances
        for k, pair in enumerate(prox.pair_index):
            if prox.point_distances[k] < 0.01:
                continue  # at and through contact the nearest points are not unique
            rate = -prox.normals[k] @ prox.jacobians[k] @ dq  # ḋ = −nᵀ J_F q̇, J_F = J(p₁) − J(p₂)
            assert rate == pytest.approx((plus[pair] - minus[pair]) / (2 * EPS), abs=1e-6)
            checked += 1
        assert np.all(prox.kinds == SELF)
    assert checked > 50


def test_joint_limit_torque_and_posture_are_gradients(rng):
    panda = load_example_robot("panda")
    lower, upper = panda.lower, panda.upper
    term = JointLimitTorque(lower, upper, K=50.0, margin=0.3)
    q = 0.5 * (lower + upper)  # mid-range, then
    q[3], q[5] = lower[3] + 0.1, upper[5] - 0.2  # two joints inside their margins

    def potential(qq):  # U = ½ K Σ max(ρ − d, 0)²: the torque is −∇U
        return 0.5 * 50.0 * np.sum(np.maximum(0.3 - (qq - lower), 0) ** 2 + np.maximum(0.3 - (upper - qq), 0) ** 2)

    state = RobotState(panda).update(q, np.zeros(panda.nv))
    ctx = StepContext(0.0, state, None, None, None)  # type: ignore[arg-type]
    tau = term.compute(ctx).value
    numeric = -np.array([(potential(q + EPS * e) - potential(q - EPS * e)) / (2 * EPS) for e in np.eye(panda.nv)])
    np.testing.assert_allclose(tau, numeric, atol=1e-6)
    assert tau[3] > 0.0 and tau[5] < 0.0 and np.count_nonzero(tau) == 2
    # posture: φ̇ = −K ∇(½‖q − q_ref‖²) and φ̈ = dφ̇/dt along q̇
    q_ref, dq = q + 0.1, rng.uniform(-1, 1, panda.nv)
    posture = Posture(q_ref, 3.0)
    out = posture.compute(StepContext(0.0, RobotState(panda).update(q, dq), None, None, None))  # type: ignore[arg-type]
    grad = np.array([(0.5 * np.sum((q + EPS * e - q_ref) ** 2) - 0.5 * np.sum((q - EPS * e - q_ref) ** 2)) / (2 * EPS)
                     for e in np.eye(panda.nv)])  # fmt: skip
    np.testing.assert_allclose(out.value, -3.0 * grad, atol=1e-8)
    later = posture.compute(StepContext(0.0, RobotState(panda).update(q + EPS * dq, dq), None, None, None))  # type: ignore[arg-type]
    np.testing.assert_allclose(out.rate, (later.value - out.value) / EPS, atol=1e-6)


def scene_text(name="panda-pose-ball"):
    return (BUILTIN_DIR / f"{name}.toml").read_text().replace("duration = 5.0", "duration = 0.05")


BAD_3D = [
    ("unknown model", lambda t: t.replace('model = "panda"', 'model = "iiwa"'),
     "robot.model: unknown robot 'iiwa'; allowed: panda, "),
    ("unknown locked joint", lambda t: t.replace('task = "pose"', 'task = "pose"\nlocked_joints = ["wrist"]'),
     "robot.locked_joints: unknown joint 'wrist'; joints of panda: panda_joint1"),
    ("unknown SRDF configuration", lambda t: t.replace('task = "pose"', 'task = "pose"\nq0 = "sleep"'),
     "robot.q0: unknown reference configuration 'sleep'; the SRDF defines: default"),
    ("q0 outside the limits",
     lambda t: t.replace('task = "pose"', 'task = "pose"\nq0 = [0, -0.8, 0, 0.5, 0, 1.6, 0.8]'),
     "robot.q0: joint 'panda_joint4' = 0.5 [rad] is outside its limits [-3.0718, -0.0698]"),
    ("missing mesh",
     lambda t: t + '\n[[obstacles]]\nname = "part"\nshape = "mesh"\nfile = "part.stl"\nposition = [0.5, 0, 0]\n',
     "obstacles[1].file: mesh file"),
    ("orientations length", lambda t: t.replace("orientations = [[3.14159265, 0.0, 0.0], [3.14159265, 0.0, 0.8]]",
                                                "orientations = [[3.14159265, 0.0, 0.0]]"),
     "path.orientations: needs one [roll, pitch, yaw] per waypoint: 2 waypoints, 1 orientations"),
    ("orientations without pose", lambda t: t.replace('task = "pose"', 'task = "xyz"'),
     "path.orientations: only for task = 'pose'"),
    ("pose on five joints", lambda t: t.replace('task = "pose"', 'task = "pose"\nlocked_joints = ["panda_joint7", '
                                                '"panda_joint6", "panda_finger_joint1", "panda_finger_joint2"]'),
     "robot.task: 'pose' needs at least 6 joints, panda has 5 left"),
    ("urdf and model", lambda t: t.replace('model = "panda"', 'model = "panda"\nurdf = "planar10"'),
     "robot: give exactly one of robot.urdf"),
    ("collision", lambda t: t.replace('task = "pose"', 'task = "pose"\ncollision = "boxes"'),
     "robot.collision: unknown value 'boxes'; allowed: convex, capsules, mesh"),
]  # fmt: skip


@pytest.mark.parametrize("label, edit, message", BAD_3D, ids=[b[0] for b in BAD_3D])
def test_bad_3d_input_exits_2_with_one_line(tmp_path, capsys, label, edit, message):
    scene = tmp_path / "scene.toml"
    scene.write_text(edit(scene_text()))
    out = tmp_path / "out"
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pinavoid: error: "), err
    assert message in err[0]
    assert not out.exists()


def test_halfspace_and_mesh_obstacles_in_a_scenario(tmp_path):
    # a 0.2 m cube as an OBJ file, scaled to 0.2 x 0.4 x 0.2, beside the Panda's hand; a floor under the arm
    corners = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    faces = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
    text += "".join(f"f {a} {b} {c}\nf {a} {c} {d}\n" for a, b, c, d in faces)
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "cube.obj").write_text(text)
    document = tomllib.loads(scene_text("panda-pole"))
    document["obstacles"] = [
        {"name": "floor", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": -0.1},
        {"name": "cube", "shape": "mesh", "file": "meshes/cube.obj", "scale": [0.2, 0.4, 0.2],
         "position": [0.6, 0.0, 0.5]},
    ]  # fmt: skip
    sim = build_simulation(scenario_from_dict(copy.deepcopy(document), base_dir=tmp_path))
    state = RobotState(sim.state.robot).update(sim.q0, np.zeros(sim.state.nv))
    prox = sim.distances.compute(state.data)
    data = state.data
    # each pair's distance against a direct coal query of the same shapes
    import coal

    for (link, other), d in zip(sim.distances.pairs, prox.distances, strict=True):
        geom = next(g for g in sim.state.robot.collision_model.geometryObjects if g.name == link)
        placement = data.oMi[geom.parentJoint] * geom.placement
        obstacle = next(o for o in sim.distances.obstacles if o.name == other)
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        expected = coal.distance(geom.geometry, coal.Transform3s(placement.rotation, placement.translation),
                                 obstacle.geometry(), coal.Transform3s(obstacle.placement().rotation,
                                 obstacle.placement().translation), request, result)  # fmt: skip
        assert d == pytest.approx(expected, abs=1e-6)
    # the hull of the scaled cube is the box of the same size: the same distances as a Box obstacle
    assert sim.distances.obstacles[1].local_points().max(axis=0) == pytest.approx([0.1, 0.2, 0.1])
    boxed = copy.deepcopy(document)
    boxed["obstacles"][1] = {"name": "cube", "shape": "box", "size": [0.2, 0.4, 0.2], "position": [0.6, 0.0, 0.5]}
    box_sim = build_simulation(scenario_from_dict(boxed, base_dir=tmp_path))
    np.testing.assert_allclose(box_sim.distances.compute(state.data).distances, prox.distances, atol=1e-6)
    result = sim.run()
    assert result.metrics()["status"] == "ok"


def test_urdf_by_path_with_package_dirs_and_srdf(tmp_path):
    """example-robot-data's Panda given as a URDF path: package:// meshes resolve through robot.package_dirs."""
    from example_robot_data import robots_loader

    robots = robots_loader.getModelPath("panda_description/urdf/panda.urdf")
    share = str(Path(robots).parent.parent)
    document = tomllib.loads(scene_text("panda-pole"))
    document["robot"] = {
        "urdf": f"{robots}/panda_description/urdf/panda.urdf", "srdf": f"{robots}/panda_description/srdf/panda.srdf",
        "package_dirs": [share], "task_frame": "panda_hand_tcp", "task": "xyz", "q0": "default",
        "locked_joints": ["panda_finger_joint1", "panda_finger_joint2"], "self_collision": True,
    }  # fmt: skip
    sim = build_simulation(scenario_from_dict(document, base_dir=tmp_path))
    assert sim.state.nv == 7 and sim.distances.n_self_pairs == 44
    assert sim.plant.effort_limit is None  # saturation is on by default for robot.model only
    missing = copy.deepcopy(document)
    missing["robot"]["package_dirs"] = [str(tmp_path)]
    with pytest.raises(Exception, match=r"robot\.urdf: cannot parse URDF") as info:
        build_simulation(scenario_from_dict(missing, base_dir=tmp_path))
    assert isinstance(info.value, PinavoidError)


def test_out_of_reach_task_keeps_running_and_reports_its_error():
    """The planar arm asked to reach 11 m (its length is 10 m): the damped task-space inertia keeps the run going;
    the arm stretches toward the target and the error it leaves is in the metrics."""
    document = tomllib.loads((BUILTIN_DIR / "paper-fig2.toml").read_text())
    document["path"] = {"waypoints": [[11.0, 0.0]], "duration": 2.0}
    document["sim"]["duration"] = 3.0
    document["obstacles"] = []
    result = build_simulation(scenario_from_dict(document), "none").run()
    m = result.metrics()
    assert m["status"] == "ok" and m["task_damped_steps"] > 0
    assert 0.99 < m["final_tracking_error_m"] < 1.2  # the arm reaches ~10 m of the 11 m asked
    assert np.all(np.isfinite(result.tau))
    with pytest.raises(SimulationDiverged, match="kinetic energy"):  # the exact law: the run cannot go on
        build_simulation(scenario_from_dict(document).with_overrides(control={"task_singular": 0.0}), "none").run()
    # a Panda pose task whose hand is sent 1.4 m up, out of reach: the same
    pose = tomllib.loads((BUILTIN_DIR / "panda-pose-ball.toml").read_text())
    pose["path"]["waypoints"] = [[0.3, 0.0, 1.0], [0.0, 0.0, 1.4]]
    pose["obstacles"] = []
    m = build_simulation(scenario_from_dict(pose), "none").run().metrics()
    assert m["status"] == "ok" and m["task_damped_steps"] > 1000 and m["saturated_steps"] == 0
    assert 0.1 < m["final_tracking_error_m"] < 0.2 and m["max_joint_speed_rad_s"] < 10.0


def test_effort_limits_saturate_the_plant_and_are_counted():
    sim = build_simulation(load_scenario("panda-pole"))
    plant = sim.plant
    tau = plant.effort_limit * np.array([2.0, -3.0, 0.5, 0.0, 1.0, -1.0, 0.9])
    np.testing.assert_allclose(plant.applied(tau), plant.effort_limit * np.array([1, -1, 0.5, 0, 1, -1, 0.9]))
    # one step with a torque over the limit moves the arm as the saturated torque does
    q, dq = sim.q0, np.zeros(7)
    np.testing.assert_array_equal(plant.step(q, dq, tau, 1e-3)[1], plant.step(q, dq, plant.applied(tau), 1e-3)[1])
    arrays = {"q": np.tile(q, (3, 1)), "dq": np.zeros((3, 7)), "tau": np.array([tau * 0.1, tau, tau * 0.2])}
    from pinavoid.sim.result import _limit_metrics

    limits = _limit_metrics(arrays, sim.meta)
    assert limits["saturated_steps"] == 1 and limits["max_effort_ratio"] == pytest.approx(3.0)
    assert limits["max_joint_limit_violation_rad"] == 0.0
    margin = np.minimum(q - np.array(sim.meta["lower"]), np.array(sim.meta["upper"]) - q)
    assert limits["min_joint_limit_margin_rad"] == pytest.approx(margin.min())


def test_a_simulation_run_twice_gives_the_same_result():
    """A run does not depend on the queries before it (no GJK warm start, no culling bound carried over)."""
    document = tomllib.loads(scene_text("panda-fold").replace("duration = 0.05", "duration = 0.5"))
    sim = build_simulation(scenario_from_dict(document))
    first = sim.run()
    state = RobotState(sim.state.robot).update(sim.q0 + 0.3, np.zeros(7))
    sim.distances.compute(state.data, q=state.q)  # other queries between
    second = sim.run()
    for name in ("q", "tau", "critical_pairs", "critical_distances", "self_clearance"):
        np.testing.assert_array_equal(first.arrays[name], second.arrays[name])


@pytest.mark.parametrize("model, task", [("panda", "pose"), ("panda", "xyz"), ("xarm7", "pose"), ("xarm7", "xyz"),
                                         ("ur5", "xyz"), ("z1", "xyz")])  # fmt: skip
def test_example_robots_run_their_tasks(model, task):
    """Each arm tracks a 10 cm move of its tool (position, or pose with a 0.3 rad turn) from its default q0."""
    from pinavoid.model import get_example_robot

    robot = load_example_robot(model)
    q0 = get_example_robot(model).default_q0(robot)
    start = PoseTask(robot, get_example_robot(model).task_frame, 1.0, 1.0).placement(q0)
    goal = (start.translation + [0.05, -0.05, 0.05]).tolist()
    document = {
        "name": f"{model}-{task}", "robot": {"model": model, "task": task, "self_collision": True},
        "path": {"waypoints": [goal], "duration": 1.0}, "sim": {"duration": 1.3},
        "control": {"Kp": 400.0, "Kv": 40.0, "Kn": 10.0, "Km": 0.0, "K_posture": 1.0, "K_limits": 20.0},
    }  # fmt: skip
    if task == "pose":
        rpy = pin.rpy.matrixToRpy(pin.exp3(np.array([0.0, 0.0, 0.3])) @ start.rotation)
        document["path"]["orientations"] = [rpy.tolist()]
    m = build_simulation(scenario_from_dict(document)).run().metrics()
    assert m["status"] == "ok" and m["final_tracking_error_m"] < 1e-3 and m["max_tracking_error_m"] < 0.01
    assert m["max_joint_limit_violation_rad"] == 0.0 and m["saturated_steps"] == 0
    if task == "pose":
        assert m["final_orientation_error_deg"] < 0.1


def test_orientation_path_turns_beyond_half_a_turn():
    """Waypoints at yaw 0, 2, 4, 6 rad: each reached from the previous one the short way, a monotone 6 rad turn."""
    R = [pin.rpy.rpyToMatrix(0.0, 0.0, y) for y in (0.0, 2.0, 4.0, 6.0)]
    path = OrientationPath(R[0], np.array(R[1:]), duration=3.0)
    times = np.linspace(0.0, 3.0, 61)
    rotations, omega, _ = path.evaluate(times)
    assert np.all(omega[1:-1, 2] > 0.0) and np.abs(omega[:, :2]).max() < 1e-9
    np.testing.assert_allclose(rotations[-1], R[-1], atol=1e-12)
    turned = np.sum(omega[:-1, 2] * np.diff(times))  # ∫ω dt ≈ 6 rad (left Riemann sum)
    assert turned == pytest.approx(6.0, rel=0.05)


def test_locked_joints_are_held_at_the_full_q0():
    document = tomllib.loads(scene_text("panda-pole"))
    document["robot"]["locked_joints"] = ["panda_joint7", "panda_finger_joint1", "panda_finger_joint2"]
    document["robot"]["q0"] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.5, 0.02, 0.02]  # every joint of the URDF
    sim = build_simulation(scenario_from_dict(document))
    assert sim.state.nv == 6 and sim.q0.tolist() == [0.0, -0.785, 0.0, -2.356, 0.0, 1.571]
    assert sim.state.robot.q_lock[6:].tolist() == [0.5, 0.02, 0.02]
    document["robot"]["q0"] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 3.5, 0.02, 0.02]  # joint 7 beyond its limit
    with pytest.raises(ConfigError, match=r"robot\.q0: .*panda_joint7"):
        build_simulation(scenario_from_dict(document))


def test_robots_command_lists_the_arms_that_work(capsys):
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split(":")[0] for line in lines]
    assert {"panda", "xarm7", "ur5"} <= set(names)
    assert "panda: 7 joints, locked panda_finger_joint1, panda_finger_joint2; task frame panda_hand_tcp" in lines[
        names.index("panda")]  # fmt: skip


def test_compare_on_a_3d_scene(tmp_path):
    from pinavoid.experiments.compare import run_strategies, write_comparison

    scenario = scenario_from_dict(tomllib.loads(scene_text("panda-fold").replace("duration = 0.05", "duration = 0.3")))
    runs = run_strategies(scenario, ["force", "none"])
    write_comparison(runs, tmp_path / "cmp", scenario)
    table = (tmp_path / "cmp" / "comparison.md").read_text()
    for header in ("min self-clearance [m]", "min joint margin [rad]", "saturated steps"):
        assert header in table
    assert "max orient. err." not in table  # a position task
    for png in ("configurations", "clearance", "self_clearance", "tracking_error"):
        assert (tmp_path / "cmp" / f"{png}.png").stat().st_size > 10_000


def test_run_prints_the_figures_that_apply(tmp_path, capsys):
    """panda-fold has no obstacle, only robot–robot pairs: the summary says self-clearance, the plots are written."""
    scene = tmp_path / "fold.toml"
    scene.write_text(scene_text("panda-fold").replace("duration = 0.05", "duration = 0.2"))
    assert main(["run", str(scene), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "min self-clearance +" in printed and "min clearance" not in printed
    assert "steps saturated at the effort limits" in printed
    for png in ("configurations", "clearance", "self_clearance", "joint_limits", "tracking_error", "torques"):
        assert (tmp_path / "out" / f"{png}.png").is_file()
