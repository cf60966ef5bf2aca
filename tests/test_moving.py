"""Moving obstacles: their kinematics, the distances and point velocities the controller sees, the strategies'
use of the obstacle's velocity in closed loop, the viewer's animation, and bad motion input."""

import copy
import tomllib

import numpy as np
import pinocchio as pin
import pytest

from conftest import context
from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.cli import main
from pinavoid.distance import Circle, Distances, Linear, Sphere, Waypoints
from pinavoid.errors import ConfigError
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.state import RobotState
from pinavoid.strategies import ArtificialForces

SCENE = (BUILTIN_DIR / "moving-obstacle.toml").read_text()


@pytest.mark.parametrize(
    "motion",
    [
        Linear([0.3, -0.2, 0.1], start=0.5, stop=2.0, angular_velocity=[0.0, 0.0, 1.0]),
        Circle([1.0, 0.0, 0.0], [0.0, 0.0, 2.0], 1.5, origin=np.array([2.0, 0.5, 0.0]), stop=3.0),
        Waypoints([[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [1.5, -0.5, 0.2]], [0.0, 1.0, 2.5], origin=np.zeros(3), start=0.3),
    ],
    ids=["linear", "circle", "waypoints"],
)
def test_motion_velocity_is_the_rate_of_the_pose(motion):
    position, rotation = np.array([2.0, 0.5, 0.0]), pin.rpy.rpyToMatrix(0.1, 0.2, 0.3)
    h = 1e-6
    for t in (0.1, 0.7, 1.3, 1.9, 2.6, 3.5):
        state = motion.state(t, position, rotation)
        plus, minus = motion.state(t + h, position, rotation), motion.state(t - h, position, rotation)
        np.testing.assert_allclose(state.velocity, (plus.position - minus.position) / (2 * h), atol=1e-6)
        omega = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)
        np.testing.assert_allclose(state.angular_velocity, omega, atol=1e-6)
    before, after = motion.state(-1.0, position, rotation), motion.state(100.0, position, rotation)
    np.testing.assert_allclose(before.position, position)  # at rest before the start
    assert not before.velocity.any() and not after.velocity.any()  # and after the stop (or the last point)


def test_circle_and_waypoints_go_where_they_say():
    origin = np.array([2.0, 0.5, 0.0])
    circle = Circle([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], np.pi, origin=origin)
    half = circle.state(1.0, origin, np.eye(3)).position  # half a turn about (1, 0) in the x-y plane
    np.testing.assert_allclose(half, [0.0, -0.5, 0.0], atol=1e-12)
    path = Waypoints([[2.0, 0.5, 0.0], [3.0, 0.5, 0.0], [3.0, 2.5, 0.0]], [0.0, 1.0, 3.0], origin=origin)
    np.testing.assert_allclose(path.state(1.0, origin, np.eye(3)).position, [3.0, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(path.state(3.0, origin, np.eye(3)).position, [3.0, 2.5, 0.0], atol=1e-12)
    with pytest.raises(ConfigError, match=r"motion\.points: the first point is where the obstacle starts"):
        Waypoints([[5.0, 5.0, 5.0], [6.0, 5.0, 5.0]], [0.0, 1.0], origin=origin)  # not where the obstacle is


def test_distances_follow_the_obstacle_and_give_its_point_velocity(robot):
    moving = Sphere("ball", (0.5, 0.6, 0.0), radius=0.2, motion=Linear([0.0, -0.5, 0.0], angular_velocity=[0, 0, 2.0]))
    field = Distances(robot, [moving], Kprox=0.3)
    state = RobotState(robot).update(np.zeros(robot.nv), np.zeros(robot.nv))
    for t in (0.0, 0.3, 0.6):
        prox = field.compute(state.data, t)
        static = Distances(robot, [Sphere("ball", tuple(moving.state(t).position), radius=0.2)], Kprox=0.3)
        np.testing.assert_allclose(prox.distances, static.compute(state.data).distances, atol=1e-12)
        s = moving.state(t)
        expected = s.velocity + np.cross(s.angular_velocity, prox.p_other - s.position)
        np.testing.assert_allclose(prox.other_velocities, expected, atol=1e-12)
    assert field.moving and prox.n_points > 0


def test_approach_damping_pushes_only_while_the_gap_closes(robot):
    q, zero = np.zeros(robot.nv), np.zeros(robot.nv)
    for speed, pushes in ((-0.5, True), (0.5, False)):  # the ball coming down onto link 1, or going away
        ball = Sphere("ball", (0.5, 0.4, 0.0), radius=0.2, motion=Linear([0.0, speed, 0.0]))
        ctx = context(robot, q, zero, [ball], Kprox=0.3)
        ctx = ctx._replace(proximity=Distances(robot, [ball], 0.3).compute(ctx.state.data, 0.0))
        plain = ArtificialForces(1000.0).compute(ctx)
        damped = ArtificialForces(1000.0, Kd=200.0).compute(ctx)
        extra = damped.forces - plain.forces
        n = ctx.proximity.normals
        if pushes:  # along −n (away from the ball), K_d |ḋ| with ḋ = nᵀ v_obs (the arm at rest)
            np.testing.assert_allclose(
                extra, 200.0 * (n @ [0.0, speed, 0.0])[:, None] * n * (ctx.proximity.point_distances < 0.3)[:, None]
            )
            assert np.all(np.einsum("ki,ki->k", extra, n) <= 0.0) and np.abs(extra).max() > 0.0
        else:
            assert not extra.any()


@pytest.fixture(scope="module")
def sweep_runs():
    document = tomllib.loads(SCENE)
    runs = {}
    for label, override in (("with", {}), ("without", {"Kd_o": 0.0, "obstacle_velocity": False})):
        scene = copy.deepcopy(document)
        scene["control"].update(override)
        scenario = scenario_from_dict(scene)
        for strategy in ("force", "velocity-mk", "velocity-pinv", "none"):
            runs[label, strategy] = build_simulation(scenario, strategy).run().metrics()
    return runs


@pytest.mark.parametrize("strategy", ["force", "velocity-mk", "velocity-pinv"])
def test_the_obstacle_velocity_keeps_the_arm_clear(sweep_runs, strategy):
    """The ball sweeps down across the arm at 1.2 m/s: with its velocity in the strategy the arm keeps clear, with
    the distance-only laws (the paper's Eq. 9; ẋ_o of distance alone) it is hit."""
    with_velocity, without = sweep_runs["with", strategy], sweep_runs["without", strategy]
    assert with_velocity["status"] == without["status"] == "ok"
    assert with_velocity["min_clearance_m"] > 0.0 and with_velocity["contact_steps"] == 0
    assert without["min_clearance_m"] < -0.01 and without["contact_steps"] > 0
    assert with_velocity["max_tracking_error_m"] < 1e-3
    assert sweep_runs["with", "none"]["min_clearance_m"] < -0.2  # the ball goes through the arm


def test_moving_obstacles_animate_in_the_replay(tmp_path):
    from pinavoid.viz import SceneViewer

    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.replace("duration = 4.0", "duration = 1.0"))
    sim = build_simulation(load_scenario(scene))
    viewer = SceneViewer(sim)
    early = viewer._frame(*viewer._instant(sim.q0, 0.0))["obstacles/ball"]
    late = viewer._frame(*viewer._instant(sim.q0, 1.0))["obstacles/ball"]
    np.testing.assert_allclose(late[:3, 3] - early[:3, 3], [0.0, -1.2 * 0.8, 0.0], atol=1e-12)
    animation = viewer.record(sim.run(), fps=10.0)
    tracks = {path.lower(): clip for path, clip in animation.clips.items()}
    ball = next(clip for path, clip in tracks.items() if path.endswith("obstacles/ball"))
    positions = np.array(ball.tracks["position"].values).reshape(-1, 3)
    assert np.ptp(positions[:, 1]) > 0.5  # keyframed as it moves down


BAD = [
    ("unknown kind", 'kind = "linear"', 'kind = "spiral"',
     "obstacles[0].motion.kind: unknown value 'spiral'; allowed: linear, circle, waypoints"),
    ("missing field", "velocity = [0.0, -1.2, 0.0]", "", "obstacles[0].motion.velocity: required for motion 'linear'"),
    ("times not increasing", 'kind = "linear"\nvelocity = [0.0, -1.2, 0.0]',
     'kind = "waypoints"\npoints = [[2.6, 4.6, 0.0], [2.6, 3.0, 0.0], [2.6, 2.0, 0.0]]\ntimes = [0.0, 2.0, 1.0]',
     "obstacles[0].motion.times: must start at 0 and increase [s], got [0.0, 2.0, 1.0]"),
    ("times length", 'kind = "linear"\nvelocity = [0.0, -1.2, 0.0]',
     'kind = "waypoints"\npoints = [[2.6, 4.6, 0.0], [2.6, 3.0, 0.0]]\ntimes = [0.0, 1.0, 2.0]',
     "obstacles[0].motion.times: expected one time per point (2), got 3"),
    ("field of another kind", "velocity = [0.0, -1.2, 0.0]", "velocity = [0.0, -1.2, 0.0]\naxis = [0.0, 0.0, 1.0]",
     "obstacles[0].motion.axis: not used by motion 'linear'"),
    ("stop before start", "stop = 2.7", "stop = 0.1",
     "obstacles[0].motion.stop: must be after start (0.2 s), got 0.1 s"),
    ("negative damping", "Kd_o = 1000.0", "Kd_o = -1.0", "control.Kd_o: must be >= 0"),
]  # fmt: skip


@pytest.mark.parametrize("label, old, new, message", BAD, ids=[b[0] for b in BAD])
def test_bad_motion_exits_2_with_one_line(tmp_path, capsys, label, old, new, message):
    assert old in SCENE
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.replace(old, new, 1).replace("duration = 4.0", "duration = 0.01"))
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()
