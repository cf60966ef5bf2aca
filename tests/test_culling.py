"""Culling far pairs is exact: the same critical points, clearances and trajectories as every pair computed.

`Distances.compute(..., q=q)` skips the pairs whose lower bound (the distance when last computed minus how far
their links can have moved since, `reach_matrix`) is not below K_prox; `Distances.reach = None` computes every pair,
the reference here.
"""

from __future__ import annotations

import types

import coal
import numpy as np
import pinocchio as pin
import pytest

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.distance import Distances, reach_matrix
from pinavoid.distance._kernels import (
    KEY,
    KPROX,
    LOWER,
    STILL_KEY,
    STILL_WAKE,
    THRESHOLD,
    WAKE,
    cull_commit,
    cull_select,
)
from pinavoid.distance.proximity import nearer_candidates
from pinavoid.model import load_example_robot
from pinavoid.state import RobotState

PROXIMITY_FIELDS = ("pair_index", "point_distances", "p_robot", "p_other", "normals", "jacobians", "kprox", "kinds")


def recorded(sim, cull: bool):
    """Run ``sim`` with the culling on or off; (result, every Proximity the controller saw, coal pairs computed)."""
    distances = sim.distances
    if not cull:
        distances.reach = None
    seen, computed = [], []
    compute = distances.compute

    def record(*args, **kwargs):
        proximity = compute(*args, **kwargs)
        seen.append(proximity)
        computed.append(distances.computed_pairs)
        return proximity

    distances.compute = record
    return sim.run(), seen, np.array(computed)


def assert_same_runs(scenario, strategy=None):
    """Both runs agree bit for bit; returns (coal pairs computed per step with culling, pairs, the Proximity list)."""
    culled, seen, computed = recorded(build_simulation(scenario, strategy), True)
    full, reference, _ = recorded(build_simulation(scenario, strategy), False)
    assert culled.metrics()["status"] == "ok" and len(seen) == len(reference) == culled.steps
    for name in ("q", "dq", "tau", "clearance", "self_clearance", "critical_pairs", "critical_distances"):
        np.testing.assert_array_equal(culled.arrays[name], full.arrays[name], err_msg=name)
    for a, b in zip(seen, reference, strict=True):
        assert a.clearance == b.clearance and a.self_clearance == b.self_clearance
        for name in PROXIMITY_FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        # a culled pair's entry is a lower bound of its distance, at least its K_prox
        culled_pairs = a.distances != b.distances
        assert np.all(a.distances[culled_pairs] < b.distances[culled_pairs])
        kprox = np.where(a.pair_kinds == 0, culled.meta["Kprox_m"], culled.meta["Kprox_self_m"])
        assert np.all(a.distances[culled_pairs] >= kprox[culled_pairs])
    return computed, len(reference[0].distances), reference


def entering_and_leaving(reference) -> int:
    """How many times a pair entered or left K_prox over the run."""
    critical = np.zeros((len(reference), len(reference[0].distances)), dtype=bool)
    for k, proximity in enumerate(reference):
        critical[k, proximity.pair_index] = True
    return int(np.count_nonzero(np.diff(critical.astype(int), axis=0)))


def test_culling_is_exact_on_the_paper_scene():
    computed, pairs, reference = assert_same_runs(load_scenario("paper-fig2"))
    assert entering_and_leaving(reference) >= 10  # pairs come within K_prox and go again
    assert computed[0] == pairs and computed[1:].mean() < 0.2 * pairs  # most pairs culled after the first step


def many_spheres(count: int, duration: float = 6.0):
    """paper-fig2 with ``count`` more spheres scattered over the arm's workspace (some overlap it): many pairs enter
    and leave K_prox."""
    base = load_scenario("paper-fig2")
    rng = np.random.default_rng(7)
    extra = []
    for i in range(count):
        angle, radius = rng.uniform(0.0, 2 * np.pi), rng.uniform(3.0, 12.0)
        extra.append({"name": f"s{i}", "shape": "sphere", "radius": float(rng.uniform(0.05, 0.3)),
                      "position": [radius * np.cos(angle), radius * np.sin(angle), 0.0]})  # fmt: skip
    document = {**base.config, "obstacles": list(base.config["obstacles"]) + extra,
                "sim": {**base.config["sim"], "duration": duration}}  # fmt: skip
    return scenario_from_dict(document, base_dir=base.base_dir)


@pytest.mark.parametrize("strategy", ["force", "velocity-mk"])
def test_culling_is_exact_among_many_obstacles(strategy):
    computed, pairs, reference = assert_same_runs(many_spheres(60), strategy)
    assert entering_and_leaving(reference) >= 15
    assert computed[1:].mean() < 0.1 * pairs


def test_culling_is_exact_for_convex_links_and_self_collision():
    """The Panda folding onto itself: convex hulls (GJK) and robot–robot pairs, whose bound sums both links."""
    computed, pairs, reference = assert_same_runs(load_scenario("panda-fold"))
    assert entering_and_leaving(reference) >= 4
    assert any(p.n_points - p.n_obstacle_points for p in reference)  # self pairs were critical
    assert computed[1:].mean() < 0.5 * pairs


def test_culling_is_exact_among_moving_and_spinning_obstacles():
    """A moving obstacle's pairs are culled too: its travel (‖Δp‖ + ‖ΔR‖_F ρ) adds to its pairs' bound."""
    computed, pairs, reference = assert_same_runs(load_scenario("moving-obstacle"))
    assert entering_and_leaving(reference) >= 4 and computed[1:].mean() < 0.5 * pairs
    base = load_scenario("paper-fig2")
    spinning = [{"name": "bar", "shape": "box", "size": [2.0, 0.2, 0.2], "position": [3.0, 3.5, 0.0],
                 "motion": {"kind": "circle", "center": [3.0, 2.5, 0.0], "axis": [0.0, 0.0, 1.0], "angular_speed": 0.8,
                            "angular_velocity": [0.0, 0.0, 1.5], "start": 0.0, "stop": 9.0}},
                {"name": "plate", "shape": "box", "size": [0.3, 0.3, 0.3], "position": [-2.0, 4.0, 0.0],
                 "motion": {"kind": "linear", "velocity": [0.6, -0.4, 0.0], "start": 0.5, "stop": 6.0}}]  # fmt: skip
    document = {**base.config, "obstacles": list(base.config["obstacles"]) + spinning,
                "sim": {**base.config["sim"], "duration": 6.0}}  # fmt: skip
    computed, pairs, reference = assert_same_runs(scenario_from_dict(document, base_dir=base.base_dir))
    assert entering_and_leaving(reference) >= 4 and computed[1:].mean() < 0.5 * pairs


def test_far_rows_stay_skipped_while_an_obstacle_keeps_moving():
    """The arm held at q0 among 60 spheres and one orbiting fast (12 m/s: 36 m in 3 s). A row of link × obstacle
    pairs is visited (its LOWER entries rewritten) only when the orbiter has gone far enough since to come within
    K_prox of that link, not at every step as when the rows' shift was the largest obstacle travel; the critical
    points and clearances stay those of every pair computed."""
    orbiter = {
        "name": "orbiter",
        "shape": "sphere",
        "radius": 0.25,
        "position": [0.0, 12.0, 0.0],
        "motion": {"kind": "circle", "center": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "angular_speed": 1.0},
    }
    base = many_spheres(60, duration=3.0)
    document = {**base.config, "obstacles": [*base.config["obstacles"], orbiter]}
    culled, full = (build_simulation(scenario_from_dict(document, base_dir=base.base_dir)) for _ in range(2))
    full.distances.reach = None
    q0, zero = culled.q0, np.zeros(culled.state.nv)
    distances = culled.distances
    rows, columns = distances._n_rows, len(distances.obstacles)
    lower, threshold = distances._table[2], distances._table[1]  # the LOWER and THRESHOLD rows (_kernels)
    visited, hot = [], []
    for sim in (culled, full):
        sim.state.update(q0, zero)
    for k in range(3000):
        lower[: rows * columns] = np.nan
        a = distances.compute(culled.state.data, k * 1e-3, q=q0)
        b = full.distances.compute(full.state.data, k * 1e-3, q=q0)
        assert a.clearance == b.clearance
        for name in PROXIMITY_FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        visited.append(np.count_nonzero(~np.isnan(lower[: rows * columns].reshape(rows, columns)).all(axis=1)))
        # a row holding a pair within its threshold (a sphere on the link) is needed at every step
        near = (b.distances < threshold)[: rows * columns].reshape(rows, columns)
        hot.append(np.count_nonzero(near.any(axis=1)))
    assert distances._shift > 30.0  # the orbiter's travel
    assert 0 < np.mean(hot) < 0.5 * rows
    assert np.mean(visited[1:]) < np.mean(hot) + 0.1 * rows, (np.mean(visited[1:]), np.mean(hot))


def culled_step(tables, d, q, bounded, reach, links, pairs, split):
    """One call of the culling as `Distances._coal_pairs` makes it (its kernels and `nearer_candidates`), on the true
    distances ``d``: (the pairs computed, the critical pairs, the two clearances)."""
    table, rows, travel, shift, q_last, need, sticky = tables
    q_last = np.zeros_like(q) if q_last is None else q_last  # (None until a configuration is given)
    index = cull_select(q, q_last, reach, travel, links, pairs, table, rows, shift[0], sticky, bounded, need)
    values = d[index].copy()
    commit = (values, index, bounded, travel, pairs, table, rows, shift[0], need)
    candidates, near, tables[6], clearance, self_clearance = cull_commit(*commit)
    if candidates.size:  # the culled pairs that may be nearer than the computed ones
        extra, found = nearer_candidates(candidates, index, values, table[LOWER], split, lambda i: d[i])
        index = np.concatenate((index, extra))
        values = np.concatenate((values, found))
        candidates, near, tables[6], clearance, self_clearance = cull_commit(values, index, *commit[2:])
        assert candidates.size == 0
    return index, near, clearance, self_clearance


@pytest.mark.parametrize("seed", range(60))
def test_culling_kernels_are_exact_under_random_motion(seed):
    """The kernels alone on made-up distances that shrink as fast as the bounds allow (adversarially): links moving
    at random speeds, obstacles that start and stop moving mid-run or never move, half-spaces that turn (bounds
    forgotten), robot–robot pairs, resets and calls without a configuration. Every step: no culled pair within
    K_prox, both clearances and the critical set exact."""
    rng = np.random.default_rng(seed)
    L, C, S = int(rng.integers(1, 5)), int(rng.integers(1, 6)), int(rng.integers(0, 3))
    links, P, split = np.arange(L, dtype=np.int64), L * C + S, L * C
    pairs = np.zeros((3, max(P, 2)), dtype=np.int64)
    pairs[0, :split], pairs[1, :split] = np.repeat(np.arange(L), C), np.tile(np.arange(L, L + C), L)
    pairs[:2, split:P] = rng.integers(0, L, (2, S))
    pairs[2, 0], pairs[2, 1] = C, split
    kprox = np.where(np.arange(P) < split, 0.3, 0.05)
    reach = np.zeros((L + C, L))
    reach[links, links] = 1.0  # link l moves by |Δq_l|

    def fresh():
        table = np.zeros((5, P))
        table[KEY], table[THRESHOLD], table[KPROX] = -np.inf, kprox + 1e-4, kprox
        return [table, np.full((4, L), -np.inf), np.zeros(L + C), [0.0], None, np.ones(P, dtype=np.bool_),
                np.zeros(0, dtype=np.int64)]  # fmt: skip

    tables, q = fresh(), np.zeros(L)
    base, offset, centre = rng.uniform(0.0, 3.0, P), np.zeros(P), rng.normal(size=(P, 2)) * 0.1
    start = rng.integers(0, 300, C)
    stop, never, halfspace = start + rng.integers(0, 300, C), rng.random(C) < 0.3, rng.random(C) < 0.3
    for t in range(300):
        if rng.random() < 0.01:
            tables = fresh()  # Distances.reset
        table, rows, travel, shift = tables[:4]
        q = q + rng.normal(size=L) * rng.choice([0.0, 1e-3, 1e-2, 0.1], size=L)
        for c in range(C):
            if never[c] or not start[c] <= t < stop[c]:
                continue
            column = np.flatnonzero(pairs[1, :split] == L + c)
            if halfspace[c] and rng.random() < 0.2:  # turned: its bounds forgotten, as Distances._place does
                table[KEY, column], rows[WAKE] = -np.inf, -np.inf
                offset[column] = rng.uniform(-1.0, 1.0, column.size)
                continue
            step = float(rng.choice([1e-4, 1e-3, 0.05, 0.5]) * rng.random())
            if step > 0.0 and travel[L + c] == 0.0:
                rows[STILL_WAKE], rows[STILL_KEY] = -np.inf, -np.inf
            travel[L + c] += step
            shift[0] += step
            offset[column] += step * rng.choice([-1.0, -1.0, -0.5, 1.0], column.size)  # mostly approaching
        d = base + offset - np.abs(q[pairs[0, :P]] - centre[:, 0])
        d[split:] -= np.abs(q[pairs[1, split:P]] - centre[split:, 1])
        bounded = rng.random() > 0.05
        if bounded and tables[4] is None:
            tables[4] = q.copy()
        index, near, clearance, self_clearance = culled_step(tables, d, q if bounded else np.zeros(L), bounded,
                                                             reach, links, pairs, split)  # fmt: skip
        culled = np.ones(P, dtype=bool)
        culled[index] = False
        assert not np.any(culled & (d < kprox)), (t, np.flatnonzero(culled & (d < kprox)))
        assert clearance == d[:split].min(initial=np.inf) and self_clearance == d[split:].min(initial=np.inf)
        assert near.tolist() == np.flatnonzero(d < kprox).tolist()


def test_culling_is_exact_with_contact_in_the_plant():
    """The plant's contact pairs (K_prox = 0) are culled at every RK4 stage too."""
    scenario = load_scenario("paper-fig2").with_overrides(sim={"contact": "compliant", "duration": 3.0})
    culled = build_simulation(scenario, "none").run()
    sim = build_simulation(scenario, "none")
    sim.plant.world.distances.reach = None
    sim.distances.reach = None
    full = sim.run()
    assert culled.metrics()["max_contact_force_N"] > 100.0
    for name in ("q", "tau", "contact_force", "penetration", "clearance"):
        np.testing.assert_array_equal(culled.arrays[name], full.arrays[name], err_msg=name)


def test_sensed_obstacles_are_never_culled_from_stale_bounds():
    """Obstacles seen by a sensor next to the arm (then put back where the scenario has them, far from it, on the
    other calls): their travel enters their pairs' bounds both ways, so the critical points are those of every pair."""
    sim = build_simulation(load_scenario("paper-fig2"))
    culled = sim.distances
    full = Distances(culled.robot, culled.obstacles, culled.Kprox)
    full.reach = None
    state = RobotState(culled.robot).update(sim.q0, np.zeros(sim.state.nv))
    joints = [state.data.oMi[j].translation for j in (3, 6, 9)]  # the sensed obstacles sit next to these joints
    shifted = [
        s._replace(position=p + [0.0, 0.35, 0.0]) for s, p in zip(culled.obstacle_states(0.0), joints, strict=True)
    ]
    sensed_critical = 0
    for k, q in enumerate(np.linspace(sim.q0, sim.q0 + 0.4, 40)):
        state.update(q, np.zeros(state.nv))
        sensed = shifted if k % 3 == 1 else None
        a = culled.compute(state.data, 0.0, sensed, q)
        b = full.compute(state.data, 0.0, sensed)
        assert a.clearance == b.clearance
        np.testing.assert_array_equal(a.pair_index, b.pair_index)
        np.testing.assert_array_equal(a.p_robot, b.p_robot)
        sensed_critical += b.n_points if sensed is not None else 0
    assert sensed_critical >= 10  # the sensed obstacles were within K_prox


def surface_points(geometry: coal.CollisionGeometry, rng: np.random.Generator, count: int = 40) -> np.ndarray:
    """Points of a link geometry in its frame: a capsule's or a sphere's surface, a box's corners, a convex hull's
    vertices."""
    if isinstance(geometry, (coal.Capsule, coal.Sphere)):
        axis = rng.uniform(-1.0, 1.0, count) * getattr(geometry, "halfLength", 0.0)
        directions = rng.standard_normal((count, 3))
        directions /= np.linalg.norm(directions, axis=1)[:, None]
        return np.c_[np.zeros((count, 2)), axis] + geometry.radius * directions
    if isinstance(geometry, coal.Box):
        return np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * geometry.halfSide
    return np.asarray(geometry.points(), dtype=float)


def geometry_placements(robot, q: np.ndarray) -> list[pin.SE3]:
    """World placement of every collision geometry of ``robot`` at ``q``."""
    gm, data = robot.collision_model, robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, gm, gd := pin.GeometryData(gm))
    return [gd.oMg[g].copy() for g in range(gm.ngeoms)]


@pytest.mark.parametrize("name", ["planar10", "panda", "ur5"])
def test_no_point_of_a_link_moves_farther_than_its_reach_bound(name, robot, rng):
    """|p(q) − p(q')| ≤ Σ_j ρ[g, j] |q_j − q'_j| for points of every link geometry, random configurations."""
    model_robot = robot if name == "planar10" else load_example_robot(name)
    gm = model_robot.collision_model
    reach = reach_matrix(model_robot, gm)
    assert reach is not None and reach.shape == (len(gm.geometryObjects), model_robot.nv)
    model = model_robot.model
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
    tight = 0.0
    for _ in range(25):
        q1, q2 = rng.uniform(lower, upper), rng.uniform(lower, upper)
        placements = [geometry_placements(model_robot, q) for q in (q1, q2)]
        for g, go in enumerate(gm.geometryObjects):
            if go.parentJoint == 0:
                continue
            points = surface_points(go.geometry, rng)
            moved = np.linalg.norm([placements[0][g].act(p) - placements[1][g].act(p) for p in points], axis=1)
            bound = reach[g] @ np.abs(q1 - q2)
            assert np.all(moved <= bound + 1e-12)
            tight = max(tight, float(moved.max() / bound))
    assert tight > 0.3  # the bound is not vacuous


def test_reach_is_none_for_joints_it_does_not_bound():
    """A spherical or free-flyer joint (or an unbounded prismatic one): every pair is computed."""
    for joint in (pin.JointModelSpherical(), pin.JointModelFreeFlyer(), pin.JointModelPX()):
        model = pin.Model()
        j = model.addJoint(0, joint, pin.SE3.Identity(), "j")
        if isinstance(joint, pin.JointModelPX):
            model.lowerPositionLimit[:] = -np.inf
            model.upperPositionLimit[:] = np.inf
        gm = pin.GeometryModel()
        gm.addGeometryObject(pin.GeometryObject("ball", j, j, pin.SE3.Identity(), coal.Sphere(0.1)))
        assert reach_matrix(types.SimpleNamespace(model=model), gm) is None


def test_the_log_does_not_grow_with_the_pairs():
    """The per-step log holds the critical points, not every pair's distance: 5 or 1000 obstacles, the same bytes."""
    few, many = build_simulation(many_spheres(2, 0.1)), build_simulation(many_spheres(100, 0.1))
    assert many.distances.n_pairs == 10 * 103 and few.log_bytes() == many.log_bytes()
    result = many.run()
    assert result.critical_pairs.shape == result.critical_distances.shape == (result.steps, 8)


SLIDER_URDF = """<robot name="slider">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.04 0.04"/></geometry></collision>
  </link>
  <link name="tip">
    <inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="turn" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="arm"/><child link="tip"/><origin xyz="0.2 0 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.5" effort="10" velocity="1"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    from pinavoid.model import Robot

    path = tmp_path_factory.mktemp("slider") / "slider.urdf"
    path.write_text(SLIDER_URDF)
    return Robot(path)


def test_a_prismatic_joint_within_and_beyond_its_limits(slider, rng):
    """The reach of a revolute joint includes a prismatic joint's extension within its limits (checked on random
    pairs of configurations within them); a configuration beyond them computes every pair, so nothing is missed."""
    from pinavoid.distance import Sphere

    gm = slider.collision_model
    reach = reach_matrix(slider, gm)
    assert reach is not None
    model = slider.model
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for _ in range(200):
        q1, q2 = rng.uniform(lower, upper), rng.uniform(lower, upper)
        first, second = (geometry_placements(slider, q) for q in (q1, q2))
        for g in range(gm.ngeoms):  # the sphere's centre, the box's centre (radius terms are in the bound too)
            moved = np.linalg.norm(first[g].translation - second[g].translation)
            assert moved <= reach[g] @ np.abs(q1 - q2) + 1e-12
    # the reviewer's sweep: the slider pushed to 1.9 m (beyond 0.5) while turning towards a ball at (0, 2, 0)
    obstacles = [Sphere("ahead", [0.0, 2.0, 0.0], radius=0.1), Sphere("hub", [0.0, 0.0, 0.0], radius=0.5)]
    obstacles += [Sphere(f"far{i}", [8.0 * np.cos(i), 8.0 * np.sin(i), 0.0], radius=0.2) for i in range(8)]
    culled, full = Distances(slider, obstacles, 0.3), Distances(slider, obstacles, 0.3, cull=False)
    state = RobotState(slider)
    for slide in (0.3, 1.9):  # within the limits, then beyond them
        for theta in np.linspace(0.0, np.pi / 2, 60):
            q = np.array([theta, slide])
            state.update(q, np.zeros(2))
            a, b = culled.compute(state.data, q=q), full.compute(state.data, q=q)
            assert a.clearance == b.clearance
            np.testing.assert_array_equal(a.pair_index, b.pair_index)
    assert b.n_points and b.clearance < 0.0  # the slider ends inside the ball ahead


def test_a_self_pair_given_twice_is_one_pair(robot):
    """(a, b) and (b, a) are the same robot–robot pair (coal keeps one): the pair set stays consistent."""
    d = Distances(robot, [], 0.2, [(1, 5), (5, 1), (2, 7)])
    assert d.n_self_pairs == 2 and len(d.pairs) == 2
    state = RobotState(robot).update(np.full(robot.nv, 0.3), np.zeros(robot.nv))
    proximity = d.compute(state.data, q=state.q)
    assert proximity.distances.shape == (2,) and np.isfinite(proximity.self_clearance)
