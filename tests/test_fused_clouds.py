"""Point clouds on the compiled loop and in the compiled controller step (issue 17, item 5): a capsule or sphere
link's nearest cloud point by the compiled search (:func:`pinavoid.distance._pairs.cloud_distance`, calling
``segments_cloud_nearest`` as :class:`~pinavoid.distance.Distances` does), as the per-step loop's; another link
shape against a cloud, or a cloud sensed with noise, stays per-step and says why."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.distance import Sensor
from pinavoid.distance import compiled as compiled_tables
from pinavoid.distance._pairs import CLOUD, cloud_distance
from pinavoid.errors import ConfigError
from pinavoid.sim.fused import FusedLoop, SensedLoop, fused_loop
from test_fused import _compare, _noop

#: the point-cloud scene's cloud (paper-fig2's first ball as 3657 points), within K_prox of the arm's links 3-4 at q0
CLOUD_NEAR = {"name": "o1", "shape": "points", "file": "clouds/ball.npy", "position": [1.5, 2.3, 0.0],
              "radius": 0.01}  # fmt: skip
#: the same cloud coming down on the arm and turning about z (a linear and an angular velocity)
CLOUD_MOVING = {**CLOUD_NEAR, "position": [1.5, 2.6, 0.0],
                "motion": {"kind": "linear", "velocity": [0.0, -1.0, 0.0], "angular_velocity": [0.0, 0.0, 1.5],
                           "start": 0.0, "stop": 2.0}}  # fmt: skip


def _scenario(cloud: dict, duration: float = 0.3, dynamics: str = "compiled", **sections):
    base = load_scenario("point-cloud")
    document = {**base.config, "obstacles": [cloud, *base.config["obstacles"][1:]],
                "sim": {**base.config["sim"], "dynamics": dynamics, "duration": duration}, **sections}  # fmt: skip
    return scenario_from_dict(document, base_dir=base.base_dir)


def _compare_to_sensitivity(sim, fused, per_step) -> None:
    """The two loops' logs as :func:`_compare` asks where they agree to 1e-11 rad; where they do not, every integer
    array the same step for step (the critical pairs, the counts) and every float array no farther from the per-step
    loop's than 10× what the per-step loop itself moves when q₀ moves by 1e-14 rad (or 1e-10 of its scale): the
    capsules slide over 1 cm balls with the gains of the scene, whose curvature amplifies round-off (a 0.26 m
    sphere in the same place keeps the per-step loop within 1e-13 rad of itself; the cloud, up to 1e-5 in 0.3 s)."""
    try:
        _compare(fused, per_step)
        return
    except AssertionError:
        pass
    q0 = sim.q0
    sim.q0 = q0 + 1e-14 * np.arange(1, q0.size + 1) / q0.size
    try:
        moved = sim.run(observe=_noop)
    finally:
        sim.q0 = q0
    assert (fused.meta["loop"], per_step.meta["loop"]) == ("compiled", "per-step")
    for name, a in fused.arrays.items():
        b, c = per_step.arrays[name], moved.arrays[name]
        if a.dtype.kind != "f":
            np.testing.assert_array_equal(a, b, err_msg=name)
            continue
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        finite = np.isfinite(b) & np.isfinite(c)
        if finite.any():
            scale = max(1.0, float(np.abs(b[finite]).max()))
            sensitivity = float(np.abs(c[finite] - b[finite]).max())
            assert float(np.abs(a[finite] - b[finite]).max()) <= max(1e-10 * scale, 10.0 * sensitivity), name
    m1, m2, m3 = fused.metrics(), per_step.metrics(), moved.metrics()
    for key, value in m2.items():
        if key in ("wall_time_s", "realtime_factor"):
            continue
        if isinstance(value, float) and np.isfinite(value):
            assert abs(m1[key] - value) <= max(1e-9 * abs(value), 1e-12, 10.0 * abs(m3[key] - value)), key
        elif not isinstance(value, float):
            assert m1[key] == value, key


def _cloud_pairs(result, name: str = "o1") -> list[int]:
    return [i for i, (_, other) in enumerate(result.meta["pairs"]) if other == name]


@pytest.mark.parametrize("strategy", ["force", "velocity-mk"])
def test_the_point_cloud_scene_runs_compiled_as_the_per_step_loop(strategy):
    """The built-in `point-cloud` scene (capsule links of the 10-R arm, a 3657-point cloud and two spheres), 0.3 s:
    compiled, and every logged array and metric the per-step loop's to round-off (the joints to 1e-11 rad); the
    cloud's pairs among the critical ones."""
    sim = build_simulation(load_scenario("point-cloud").with_overrides(sim={"dynamics": "compiled", "duration": 0.3}),
                           strategy)  # fmt: skip
    loop, why = fused_loop(sim)
    assert isinstance(loop, FusedLoop) and why == ""
    assert (loop.pairs[:, 2] == CLOUD).sum() == 10  # each link × the cloud
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert fused.meta["loop_reason"] == ""
    _compare(fused, per_step)


@pytest.mark.parametrize(("strategy", "cloud"), [("force", CLOUD_NEAR), ("velocity-pinv", CLOUD_NEAR),
                                                 ("force", CLOUD_MOVING), ("velocity-mk", CLOUD_MOVING)])  # fmt: skip
def test_a_cloud_within_kprox_static_or_moving_runs_compiled_as_the_per_step_loop(strategy, cloud):
    """The cloud within K_prox of several links from the start, at rest or coming down on the arm (the force
    strategy damped on its approach speed, K_d,o > 0; velocity-mk with its velocity): the compiled loop's log the
    per-step loop's (to round-off as the scene amplifies it: :func:`_compare_to_sensitivity`), the cloud's points
    critical."""
    control = {**load_scenario("point-cloud").config["control"], "Kd_o": 500.0, "obstacle_velocity": True}
    sim = build_simulation(_scenario(cloud, control=control), strategy)
    assert fused_loop(sim)[1] == ""
    fused, per_step = sim.run(), sim.run(observe=_noop)
    _compare_to_sensitivity(sim, fused, per_step)
    assert np.isin(fused.arrays["critical_pairs"], _cloud_pairs(fused)).sum() >= 20


@pytest.mark.parametrize("sensor", [{"rate": 50.0}, {"latency": 0.03}])
def test_a_cloud_sensed_at_a_rate_or_late_runs_compiled_as_the_per_step_loop(sensor):
    """A moving cloud sensed at 50 Hz or 30 ms late (its pose a rigid sample, as any obstacle's): the sensed
    compiled loop (:class:`SensedLoop`), the log the per-step loop's; the controller's clearance is not the true."""
    control = {**load_scenario("point-cloud").config["control"], "Kd_o": 500.0}
    sim = build_simulation(_scenario(CLOUD_MOVING, control=control, sensor=sensor), "force")
    loop, why = fused_loop(sim)
    assert isinstance(loop, SensedLoop) and why == ""
    fused, per_step = sim.run(), sim.run(observe=_noop)
    _compare_to_sensitivity(sim, fused, per_step)
    assert np.nanmax(np.abs(fused.arrays["clearance"] - fused.arrays["sensed_clearance"])) > 1e-6


def test_a_cloud_sensed_with_noise_is_named_for_the_per_step_loop():
    """Noise perturbs each point and the cloud is clustered anew at each sample: :func:`unsensed` names it (the
    gate sim/fused.fused_loop calls); without noise, or without a cloud, nothing is named."""
    sim = build_simulation(_scenario(CLOUD_NEAR, sensor={"noise": 0.002, "seed": 3}), "force")
    assert compiled_tables.unsensed(sim.distances, sim.sensor) == compiled_tables.SENSED_CLOUD == "a sensed point cloud"
    assert compiled_tables.unsensed(sim.distances, Sensor(sim.distances.obstacles, rate=50.0)) == ""
    assert compiled_tables.unsensed(sim.distances, None) == ""
    spheres = build_simulation(load_scenario("moving-obstacle"))
    assert compiled_tables.unsensed(spheres.distances, Sensor(spheres.distances.obstacles, noise=0.01)) == ""


def test_a_cloud_sensed_with_noise_runs_per_step():
    sim = build_simulation(_scenario(CLOUD_NEAR, sensor={"noise": 0.002, "seed": 3}, duration=0.01), "force")
    loop, why = fused_loop(sim)
    assert loop is None and why == "a sensed point cloud"


def test_a_hull_link_against_a_cloud_runs_per_step_and_says_why():
    """The Panda's convex-hull links against a cloud: the hulls' distances to the points are coal's (culled by a
    k-d tree), which the compiled loop has not: the per-step loop, with its reason; with capsule links it is
    compiled."""
    base = load_scenario("panda-pose-ball")
    cloud = {"name": "ball", "shape": "points", "file": str(load_scenario("point-cloud").base_dir / "clouds/ball.npy"),
             "position": [0.45, 0.2, 0.55], "radius": 0.01}  # fmt: skip
    document = {**base.config, "obstacles": [cloud], "sim": {**base.config["sim"], "dynamics": "compiled",
                                                             "duration": 0.01}}  # fmt: skip
    sim = build_simulation(scenario_from_dict(document, base_dir=base.base_dir))
    loop, why = fused_loop(sim)
    assert loop is None and why == compiled_tables.CLOUD_LINKS
    result = sim.run()
    assert result.meta["loop"] == "per-step" and result.meta["loop_reason"] == compiled_tables.CLOUD_LINKS
    document["robot"] = {**base.config["robot"], "collision": "capsules"}
    assert fused_loop(build_simulation(scenario_from_dict(document, base_dir=base.base_dir)))[1] == ""


def _same_cloud_pairs(tables, sim, proximity, R, p) -> int:
    """The kernel's cloud pairs (:func:`cloud_distance`, the geometries placed as coal's and the cloud at (R, p))
    against ``proximity``'s (the per-step path's): distance, both nearest points and the normal to 1e-12 m; the
    number of critical cloud points checked."""
    d = sim.distances
    poses, ends, row = tables.poses, tables.work[0], tables.cloud_rows[0]
    for g in range(len(d.geometry_model.geometryObjects)):
        M = d.geometry_data.oMg[g]
        poses[g, :3], poses[g, 3] = M.rotation, M.translation
    poses[row, :3], poses[row, 3] = R, p
    out, checked = np.zeros((3, 3)), 0
    for i in np.flatnonzero(tables.pairs[:, 2] == CLOUD):
        first, second = tables.pairs[i, 0], tables.pairs[i, 1]
        value = cloud_distance(ends, poses, tables.G, tables.geometry[7][3], first, second, out)
        assert value == pytest.approx(proximity.distances[i], rel=0.0, abs=1e-12)
        k = np.flatnonzero(proximity.pair_index == i)
        if k.size:
            checked += 1
            want = (proximity.p_robot[k[0]], proximity.p_other[k[0]], proximity.normals[k[0]])
            np.testing.assert_allclose(out, np.array(want), rtol=0.0, atol=1e-12)
    return checked


def test_cloud_distance_is_the_per_step_search():
    """The kernel against the per-step path (Distances' own, the 10-R arm's capsules at random configurations around
    a turned cloud, some through it; then the cloud as sensed points, :meth:`CompiledPairs.place_state`, and back):
    distance, both nearest points and the normal to 1e-12 m."""
    sim = build_simulation(_scenario(CLOUD_NEAR, duration=0.01))
    d = sim.distances
    rng = np.random.default_rng(11)
    tables = compiled_tables.CompiledPairs(d)
    cloud, others = d.obstacles[0], [o.state(0.0) for o in d.obstacles[1:]]
    own = [a.copy() for a in tables.geometry[7][3][3:]]
    checked = 0
    for trial in range(30):
        R, p = pin.exp3(rng.normal(0.0, 1.0, 3)), rng.normal(0.0, 0.3, 3) + np.array(CLOUD_NEAR["position"])
        sim.state.update(rng.uniform(-0.3, 0.3, sim.state.nv) + sim.q0, np.zeros(sim.state.nv))
        if trial % 3 == 2:  # as sensed: its points in the world frame, noisy
            world = cloud.points @ R.T + p + rng.normal(0.0, 0.002, cloud.points.shape)
            sensed = cloud.state(0.0)._replace(rotation=np.eye(3), position=np.zeros(3), points=world)
            tables.place_state(0, sensed)  # (its points: place_points)
            proximity = d.compute(sim.state.data, 0.0, [sensed, *others])
            checked += _same_cloud_pairs(tables, sim, proximity, np.eye(3), np.zeros(3))
            continue
        tables.place_state(0, cloud.state(0.0)._replace(rotation=R, position=p))  # (back to its own points)
        for a, b in zip(tables.geometry[7][3][3:], own, strict=True):
            np.testing.assert_array_equal(a, b)
        proximity = d.compute(sim.state.data, 0.0, [cloud.state(0.0)._replace(rotation=R, position=p), *others])
        checked += _same_cloud_pairs(tables, sim, proximity, R, p)
    assert checked >= 20
    with pytest.raises(ConfigError, match="obstacles"):
        tables.place_points(1, np.zeros((3, 3)))  # a sphere
    with pytest.raises(ConfigError, match="N×3"):
        tables.place_points(0, np.zeros((3, 2)))


def test_the_compiled_controller_step_with_a_cloud_is_the_per_step_one():
    """AvoidanceController.step on the compiled kernel with a moving cloud (where its motion puts it, obstacles=None;
    then as sensed: moved and turned, with a twist), the force strategy damped: the torques of the per-step path to
    round-off, the same critical pairs."""
    from pinavoid.control import AvoidanceController

    control = {**load_scenario("point-cloud").config["control"], "Kd_o": 300.0}
    scenario = _scenario(CLOUD_MOVING, control=control)
    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}))
    plain = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "pinocchio"}))
    assert fast.compiled and not plain.compiled
    rng = np.random.default_rng(3)
    q0 = build_simulation(scenario).q0
    counts = []
    for k in range(30):
        t = 0.01 * k
        q, dq = q0 + rng.normal(0.0, 0.1, q0.size), rng.normal(0.0, 0.5, q0.size)
        sensed = None
        if k % 2 == 1:
            sensed = [o.state(t) for o in fast.distances.obstacles]
            sensed[0] = sensed[0]._replace(position=sensed[0].position + rng.normal(0.0, 0.05, 3),
                                           rotation=pin.exp3(rng.normal(0.0, 0.3, 3)),
                                           velocity=rng.normal(0.0, 0.5, 3),
                                           angular_velocity=rng.normal(0.0, 2.0, 3))  # fmt: skip
        tau_fast, tau_plain = fast.step(t, q, dq, sensed), plain.step(t, q, dq, sensed)
        assert fast.n_critical == plain.n_critical
        counts.append(fast.n_critical)
        np.testing.assert_allclose(tau_fast, tau_plain, rtol=0, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))
    assert max(counts) >= 3


def _numpy_cloud_points(A, B, R, p, radii, r, clustered):
    """The NumPy oracle of :func:`segments_cloud_points` (the per-step path's arithmetic before the kernel)."""
    from pinavoid.distance._kernels import segments_cloud_nearest

    gaps, index, s = segments_cloud_nearest((A - p) @ R, (B - p) @ R, *clustered)
    closest = A + s[:, None] * (B - A)
    world = clustered[0][index] @ R.T + p
    n = (world - closest) / np.maximum(gaps, 1e-12)[:, None]
    for flat in np.flatnonzero(gaps < 1e-12).tolist():
        axis = B[flat] - A[flat]
        across = np.cross(axis, np.eye(3)[int(np.argmin(np.abs(axis)))]) if axis @ axis > 0.0 else None
        n[flat] = [1.0, 0.0, 0.0] if across is None else across / np.linalg.norm(across)
    return gaps - radii - r, closest + radii[:, None] * n, world - r * n, n


def test_segments_cloud_points_is_its_numpy_oracle():
    """Random capsules and spheres (zero-length segments) around a turned random cloud, some with an end on a
    point (a point on the axis: the direction across it): distance, nearest points and normal to 1e-12 m."""
    from pinavoid.distance._kernels import segments_cloud_points
    from pinavoid.distance.proximity import cluster_points

    rng = np.random.default_rng(2)
    cloud = rng.normal(0.0, 0.3, (700, 3))
    clustered = cluster_points(cloud)
    for trial in range(20):
        R, p = pin.exp3(rng.normal(0.0, 1.0, 3)), rng.normal(0.0, 0.5, 3)
        A = rng.normal(0.0, 0.8, (6, 3))
        B = A + rng.normal(0.0, 0.3, (6, 3))
        B[:2] = A[:2]  # spheres
        A[2] = clustered[0][trial] @ R.T + p  # an end on a point
        radii = rng.uniform(0.01, 0.1, 6)
        out = np.empty((6, 3, 3))
        values = segments_cloud_points(A, B, R, p, radii, 0.01, clustered, out)
        want = _numpy_cloud_points(A, B, R, p, radii, 0.01, clustered)
        np.testing.assert_allclose(values, want[0], rtol=0.0, atol=1e-12)
        for k in range(3):
            np.testing.assert_allclose(out[:, k], want[k + 1], rtol=0.0, atol=1e-12)
        assert np.all(np.abs(np.linalg.norm(out[:, 2], axis=1) - 1.0) < 1e-12)
