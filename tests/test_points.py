"""Sensed point clouds: their files, exact nearest-point distances against brute force, a moving cloud, the closed
loop, the viewer, and bad point files."""

import numpy as np
import pinocchio as pin
import pytest

from pinavoid import build_simulation, load_scenario
from pinavoid.cli import main
from pinavoid.distance import Distances, Linear, Points, load_points
from pinavoid.errors import ConfigError
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.state import RobotState

CLOUD = BUILTIN_DIR / "clouds" / "ball.npy"


def segment_distances(a, b, points):
    ab = b - a
    s = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0) if ab @ ab > 0.0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def test_point_files_npy_xyz_ply(tmp_path):
    points = np.random.default_rng(0).normal(size=(50, 3))
    np.save(tmp_path / "c.npy", points)
    np.savetxt(tmp_path / "c.xyz", np.hstack([points, np.ones((50, 1))]))  # extra columns are ignored
    header = (
        "ply\nformat ascii 1.0\nelement vertex 50\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    (tmp_path / "c.ply").write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points))
    for name in ("c.npy", "c.xyz", "c.ply"):
        np.testing.assert_allclose(load_points(tmp_path / name, "f"), points, atol=1e-12)
    # a PLY whose header and body disagree, or whose vertices do not begin with x y z, is refused, not truncated
    (tmp_path / "short.ply").write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points[:40]))
    (tmp_path / "order.ply").write_text(header.replace("float x\nproperty float y", "float y\nproperty float x")
                                        + "".join(f"{x} {y} {z}\n" for x, y, z in points))  # fmt: skip
    with pytest.raises(ConfigError, match=r"f: .*announces 50 vertices .* holds 40 lines"):
        load_points(tmp_path / "short.ply", "f")
    with pytest.raises(ConfigError, match=r"f: .*must begin with x y z, got y x z"):
        load_points(tmp_path / "order.ply", "f")


@pytest.mark.parametrize("moving", [False, True])
def test_cloud_distances_are_exact_within_Kprox(robot, rng, moving):
    """Each link's distance to the cloud, its nearest points and normal, against a brute force over every point."""
    motion = Linear([0.3, -0.2, 0.0]) if moving else None
    cloud = Points("cloud", position=(2.0, 1.5, 0.0), file=str(CLOUD), radius=0.01, motion=motion)
    field = Distances(robot, [cloud], Kprox=0.6)
    checked = 0
    for _ in range(8):
        q = rng.uniform(-1.2, 1.2, robot.nv)
        q[0] = rng.uniform(0.4, 1.2)
        state = RobotState(robot).update(q, np.zeros(robot.nv))
        t = rng.uniform(0.0, 1.0)
        prox = field.compute(state.data, t)
        pose = cloud.state(t)
        world = cloud.points @ pose.rotation.T + pose.position
        for k, pair in enumerate(prox.pair_index.tolist()):
            geom = field.geometry_model.geometryObjects[field._clouds.links[pair]]
            M = field.geometry_data.oMg[field._clouds.links[pair]]
            h, r = float(geom.geometry.halfLength), float(geom.geometry.radius)
            a, b = M.act(np.array([0.0, 0.0, -h])), M.act(np.array([0.0, 0.0, h]))
            expected = segment_distances(a, b, world).min() - r - 0.01
            assert prox.point_distances[k] == pytest.approx(expected, abs=1e-12)
            assert np.linalg.norm(prox.p_other[k] - prox.p_robot[k]) == pytest.approx(abs(expected), abs=1e-9)
            if moving:
                np.testing.assert_allclose(prox.other_velocities[k], [0.3, -0.2, 0.0], atol=1e-12)
            checked += 1
        far = prox.distances[np.setdiff1d(np.arange(field.n_pairs), prox.pair_index)]
        assert np.all(far >= 0.6)  # beyond K_prox (a lower bound is logged)
    assert checked > 10


def test_a_point_cloud_is_avoided_like_the_ball_it_samples():
    cloud, ball = (build_simulation(load_scenario(name)).run().metrics() for name in ("point-cloud", "paper-fig2"))
    assert cloud["status"] == "ok" and cloud["min_clearance_m"] > 0.0 and cloud["contact_steps"] == 0
    assert cloud["min_clearance_m"] == pytest.approx(ball["min_clearance_m"], abs=0.02)
    assert build_simulation(load_scenario("point-cloud"), "none").run().metrics()["min_clearance_m"] < -0.2


def test_the_viewer_draws_the_cloud():
    from pinavoid.viz import SceneViewer

    sim = build_simulation(load_scenario("point-cloud"))
    html = SceneViewer(sim).viewer.static_html()
    assert "pinavoid replay" in html and len(html) > 100_000


BAD = [
    ("missing", lambda d: None, "not found"),
    ("empty", lambda d: (d / "cloud.xyz").write_text(""), "holds no point"),
    ("not N x 3", lambda d: np.save(d / "cloud.npy", np.zeros((10, 2))), "must hold an N×3 array, got shape (10, 2)"),
    ("NaN", lambda d: np.save(d / "cloud.npy", np.array([[0.0, 1.0, np.nan]])), "holds NaN or infinite coordinates"),
]  # fmt: skip


@pytest.mark.parametrize("label, make, message", BAD, ids=[b[0] for b in BAD])
def test_bad_point_files_exit_2_with_one_line(tmp_path, capsys, label, make, message):
    name = "cloud.xyz" if label == "empty" else "cloud.npy"
    make(tmp_path)
    text = (BUILTIN_DIR / "point-cloud.toml").read_text().replace('file = "clouds/ball.npy"', f'file = "{name}"')
    (tmp_path / "scene.toml").write_text(text.replace("duration = 9.0", "duration = 0.01"))
    assert main(["run", str(tmp_path / "scene.toml"), "--quiet", "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pinavoid: error: obstacles[0].file: ") and message in err[0], err
    with pytest.raises(ConfigError):
        load_points(tmp_path / name, "obstacles[0].file")


def test_the_clustered_search_finds_the_brute_forces_nearest_point(rng):
    """segments_cloud_nearest against every point: segments near, inside and far from a cloud, and points (a = b)."""
    from pinavoid.distance._kernels import segments_cloud_nearest
    from pinavoid.distance.proximity import cluster_points

    cloud = np.vstack([rng.normal(size=(3000, 3)) * [0.5, 0.2, 0.1], rng.uniform(-1.0, 1.0, size=(1000, 3))])
    clustered = cluster_points(cloud)
    ordered, starts, ends, centres, radii = clustered[:5]
    assert sorted(map(tuple, ordered)) == sorted(map(tuple, cloud)) and ends[-1] == len(cloud)
    for lo, hi, c, r in zip(starts, ends, centres, radii, strict=True):  # each cluster within its radius
        assert np.linalg.norm(ordered[lo:hi] - c, axis=1).max() <= r
    A = rng.normal(size=(60, 3)) * rng.choice([0.1, 1.0, 5.0], size=(60, 1))
    B = A + rng.normal(size=(60, 3)) * 0.3
    B[::4] = A[::4]  # points
    gaps, index, s = segments_cloud_nearest(A, B, *clustered)
    for i in range(len(A)):
        expected = segment_distances(A[i], B[i], ordered)
        assert gaps[i] == pytest.approx(expected.min(), abs=1e-12)
        closest = A[i] + s[i] * (B[i] - A[i])
        assert np.linalg.norm(ordered[index[i]] - closest) == pytest.approx(gaps[i], abs=1e-12)


def test_a_convex_link_to_cloud_distance_is_exact_within_Kprox(tmp_path, rng):
    """The Panda's convex links (not capsules: culled with the k-d tree, then coal) against a brute force."""
    import coal

    panda = build_simulation(load_scenario("panda-pole")).distances.robot
    np.save(tmp_path / "c.npy", rng.uniform(-0.25, 0.25, size=(300, 3)))
    cloud = Points("cloud", position=(0.45, 0.0, 0.45), file=str(tmp_path / "c.npy"), radius=0.01)
    field = Distances(panda, [cloud], Kprox=0.15)
    checked = 0
    for _ in range(4):
        q = pin.randomConfiguration(panda.model)
        state = RobotState(panda).update(q, np.zeros(panda.nv))
        prox = field.compute(state.data, 0.0)
        world = cloud.points + cloud.state(0.0).position
        for k, pair in enumerate(prox.pair_index.tolist()):
            link = field._clouds.links[pair]
            M = field.geometry_data.oMg[link]
            shape = field.geometry_model.geometryObjects[link].geometry
            ball, request = coal.Sphere(0.01), coal.DistanceRequest()
            placement = coal.Transform3s(M.rotation, M.translation)
            brute = min(coal.distance(shape, placement, ball, coal.Transform3s(np.eye(3), p), request,
                                      coal.DistanceResult()) for p in world)  # fmt: skip
            assert prox.point_distances[k] == pytest.approx(brute, abs=1e-9)
            checked += 1
    assert checked > 0


def test_a_sensed_cloud_is_noisy_point_by_point_and_measured_as_sensed(robot, rng):
    """[sensor] noise on a cloud: one draw per point and sample, the pose untouched; the distances are those to the
    noisy points (brute force), and a cloud given to AvoidanceController.step as an N×3 array is used as given."""
    from pinavoid.control import AvoidanceController
    from pinavoid.distance import Sensor

    cloud = Points("cloud", position=(2.0, 1.5, 0.0), file=str(CLOUD), radius=0.01)
    sensed = Sensor([cloud], noise=0.01, seed=4).measure(0.2)[0]
    again = Sensor([cloud], noise=0.01, seed=4).measure(0.2)[0]
    np.testing.assert_array_equal(sensed.points, again.points)  # reproducible
    np.testing.assert_array_equal(sensed.position, cloud.state(0.2).position)  # the pose is not perturbed
    assert np.std(sensed.points - cloud.points) == pytest.approx(0.01, rel=0.05)
    field = Distances(robot, [cloud], Kprox=0.6)
    q = np.full(robot.nv, 0.3)
    q[0] = 0.8
    state = RobotState(robot).update(q, np.zeros(robot.nv))
    prox = field.compute(state.data, 0.2, [sensed])
    world = sensed.points + sensed.position
    assert prox.n_points > 0
    for k, pair in enumerate(prox.pair_index.tolist()):
        geom = field.geometry_model.geometryObjects[field._clouds.links[pair]]
        M = field.geometry_data.oMg[field._clouds.links[pair]]
        h, r = float(geom.geometry.halfLength), float(geom.geometry.radius)
        a, b = M.act(np.array([0.0, 0.0, -h])), M.act(np.array([0.0, 0.0, h]))
        assert prox.point_distances[k] == pytest.approx(segment_distances(a, b, world).min() - r - 0.01, abs=1e-12)
    exact = field.compute(state.data, 0.2)  # and without the sensed cloud: the true one again
    assert not np.allclose(exact.distances, prox.distances) and np.all(np.abs(exact.distances - prox.distances) < 0.05)
    # the controller in a loop of one's own: the true cloud as an N×3 world array gives the scenario's own torques
    scenario = load_scenario("point-cloud")
    controller = AvoidanceController.from_scenario(scenario)
    sim = build_simulation(scenario)
    zero = np.zeros(sim.state.nv)
    own = controller.step(0.0, sim.q0, zero).copy()
    true = [o.points @ o.state(0.0).rotation.T + o.state(0.0).position if isinstance(o, Points) else o.state(0.0)
            for o in controller.distances.obstacles]  # fmt: skip
    np.testing.assert_allclose(controller.step(0.0, sim.q0, zero, true), own, rtol=1e-10, atol=1e-10)
    with pytest.raises(ConfigError, match=r"obstacles\[0\]: .*for a point cloud, an N×3 array"):
        controller.step(0.0, sim.q0, zero, [np.zeros((5, 2))] + true[1:])
