"""The safety filter (pinavoid.safety): each constraint alone, the QP against its KKT conditions, the strategy's torque
untouched where nothing binds, conflicts counted and survived, the barrier's derivatives against finite differences,
random 3-D scenes within their limits, and the [safety] table's bad input."""

import numpy as np
import pinocchio as pin
import pytest

from pinavoid.cli import main
from pinavoid.distance import Distances, make_obstacle
from pinavoid.errors import ConfigError
from pinavoid.safety import JointBounds, SafetyFilter, point_drifts
from pinavoid.safety.barriers import BarrierRows
from pinavoid.scenarios import build_simulation, load_scenario, scenario_from_dict

#: the Panda's hand at its SRDF q0 [m] (held by the task)
HAND = [0.307, 0.0, 0.487]


def panda(obstacles=(), safety=None, duration=1.0, strategy="none", **control):
    """A Panda holding its hand still (position task) among ``obstacles``, with ``[safety]`` = ``safety``."""
    return scenario_from_dict({
        "name": "safety-test", "robot": {"model": "panda", "task": "xyz"},
        "path": {"waypoints": [HAND], "duration": 1.0}, "obstacles": list(obstacles),
        "control": {"strategy": strategy, "Kp": 400.0, "Kv": 40.0, "Kn": 10.0, "Km": 0.0, "K_posture": 1.0,
                    "Kprox": 0.1, **control},
        "sim": {"duration": duration}, "safety": {"enabled": True} if safety is None else safety,
    })  # fmt: skip


def close(a, b, rel, floor):
    """|a − b| ≤ rel |b| + floor, elementwise (round-off differs between CPUs)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= rel * np.abs(b) + floor))


@pytest.fixture(scope="module")
def free_panda():
    """A Panda with the filter on and nothing around it."""
    return build_simulation(panda())


def drive(sim, q, dq, nominal, steps, filtered=True):
    """Step ``sim``'s plant from (q, dq) under the strategy-like torque H ``nominal(q, dq)`` + bias, through the
    filter or not: (positions (steps, nv), torques (steps, nv), outputs)."""
    state, plant, dt = sim.state, sim.plant, sim.dt
    qs, taus, outs = [], [], []
    for k in range(steps):
        st = state.update(q, dq)
        proximity = sim.distances.compute(st.data, k * dt, q=q)
        bias = st.nle.copy()
        tau = st.H @ nominal(q, dq) + bias
        if filtered:
            out = sim.safety.filter(st, tau, bias, proximity)
            tau = out.tau
            outs.append(out)
        q, dq = plant.step(q, dq, tau, dt, k * dt)
        qs.append(q)
        taus.append(np.array(tau))
    return np.array(qs), np.array(taus), outs


def test_a_joint_at_full_speed_towards_its_limit_stops_inside_it(free_panda):
    sim = free_panda
    robot, safety = sim.state.robot, sim.safety
    q0 = sim.q0.copy()
    q0[0] = 2.0
    dq0 = np.zeros(robot.nv)
    dq0[0] = 0.95 * robot.velocity_limit[0]  # full (scaled) speed, 0.88 rad from the limit
    hold = q0.copy()

    def nominal(q, dq):  # joint 0 pushed on towards its upper limit, the others held
        a = -100.0 * (q - hold) - 20.0 * dq
        a[0] = 30.0
        return a

    qs, taus, outs = drive(sim, q0.copy(), dq0.copy(), nominal, 600)
    upper = safety.bounds.upper[0]  # the URDF's limit less the margin
    assert qs[:, 0].max() <= upper + 1e-4
    assert abs(qs[-1, 0] - upper) < 0.02 and sum(o.active_rows > 0 for o in outs) > 100  # it held at the limit
    assert np.all(np.abs(taus) <= safety.effort * (1 + 1e-12))
    unfiltered, _, _ = drive(sim, q0.copy(), dq0.copy(), nominal, 600, filtered=False)
    assert unfiltered[:, 0].max() > robot.upper[0] + 0.1  # the scene would break the limit without the filter


def test_the_torque_never_exceeds_the_effort_limits(free_panda):
    sim = free_panda
    rng = np.random.default_rng(3)
    pushes = rng.normal(scale=400.0, size=(4, sim.state.nv))
    for push in pushes:  # accelerations of 400 rad/s^2 asked for: several times what the motors give
        _, taus, outs = drive(sim, sim.q0.copy(), np.zeros(sim.state.nv), lambda q, dq, p=push: p - 20.0 * dq, 80)
        assert np.all(np.abs(taus) <= sim.safety.effort * (1 + 1e-12))
        assert np.abs(taus).max() > 0.9 * sim.safety.effort.min()  # the limits were reached, not avoided
        assert all(o.active_rows > 0 for o in outs)


BALL = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.45, 0.615], "radius": 0.05,
        "motion": {"kind": "linear", "velocity": [0.0, -1.0, 0.0], "stop": 0.4}}  # fmt: skip


def test_a_sphere_at_1_m_s_into_the_elbow_keeps_the_safety_distance():
    on = build_simulation(panda([BALL])).run()
    off = build_simulation(panda([BALL], {"enabled": False})).run(observe=lambda k, t, q: None)  # (per step)
    m = on.metrics()
    d_s = 0.01
    assert m["status"] == "ok" and m["min_clearance_m"] >= d_s - 1e-3
    assert off.metrics()["min_clearance_m"] < -0.05  # without the filter the ball goes through the elbow
    assert m["max_effort_ratio"] <= 0.95 + 1e-9 and m["safety_active_steps"] > 0
    assert on.tau_safety.shape == on.tau.shape and np.abs(on.tau_safety).max() == m["max_abs_safety_correction_Nm"]


def test_a_moving_obstacles_acceleration_is_fed_forward():
    # the ball swings on a circle of 0.25 m at 4 rad/s (1 m/s, 4 m/s^2 centripetal), down first: past the elbow
    # at 0.39 s
    swing = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.25, 0.85], "radius": 0.05,
             "motion": {"kind": "circle", "center": [-0.165, 0.0, 0.85], "axis": [1.0, 0.0, 0.0],
                        "angular_speed": -4.0}}  # fmt: skip
    sim = build_simulation(panda([swing], duration=0.8))
    t = 0.25
    state = sim.state.update(sim.q0, np.zeros(sim.state.nv))
    wide = sim.distances.compute(state.data, t, q=sim.q0).within_range
    k = int(np.argmin(wide.point_distances))
    obstacle = sim.distances.obstacles[0].state(t, True)
    expected = -16.0 * (obstacle.position - np.array([-0.165, 0.0, 0.85]))  # ω × (ω × r) = −ω² r; no spin
    assert close(wide.other_accelerations[k], expected, 1e-9, 1e-9)
    rows = sim.safety.barriers(state, sim.distances.compute(state.data, t, q=sim.q0))
    plain = sim.safety.barriers(state, sim.distances.compute(state.data, t, q=sim.q0)._replace(
        within_range=wide._replace(other_accelerations=np.zeros_like(wide.other_accelerations))))  # fmt: skip
    n = wide.normals[k]
    row = int(np.flatnonzero(rows.pairs == wide.pair_index[k])[0])
    assert close(rows.b[row] - plain.b[row], -n @ expected, 1e-9, 1e-9)  # b holds −nᵀ a_o
    m = sim.run().metrics()
    assert m["status"] == "ok" and m["min_clearance_m"] >= 0.01 - 1e-3


def test_the_qp_solution_meets_its_kkt_conditions(free_panda):
    sim = free_panda
    rng = np.random.default_rng(7)
    state = sim.state.update(sim.q0 + rng.normal(scale=0.3, size=sim.state.nv), rng.normal(size=sim.state.nv))
    nv = state.nv
    A = rng.normal(scale=0.3, size=(5, nv))
    rows = BarrierRows(A, rng.normal(scale=30.0, size=5), np.full(5, 0.05), np.zeros(5), np.arange(5))
    lo, hi = sim.safety.bounds.acceleration_bounds(state.q, state.dq)
    bias = state.nle
    ddq_nom = rng.normal(scale=200.0, size=nv)
    solution = sim.safety.solve(state.H, bias, ddq_nom, rows, lo, hi)
    x, lam = solution.x, solution.multipliers
    C = np.vstack((np.eye(x.size), solution.A))
    scale = np.abs(solution.P @ x).max() + np.abs(solution.f).max()
    assert close(solution.P @ x + solution.f + C.T @ lam, 0.0, 0.0, 1e-9 * scale)  # stationarity
    Cx = C @ x
    assert np.all(Cx >= solution.lower - 1e-6) and np.all(Cx <= solution.upper + 1e-6)  # primal feasibility
    assert np.all(lam[Cx < solution.upper - 1e-6] <= 0.0) and np.all(lam[Cx > solution.lower + 1e-6] >= 0.0)
    assert np.count_nonzero(lam) > 0  # the nominal broke rows: some bind
    tau = state.H @ x[:nv] + bias
    assert np.all(np.abs(tau) <= sim.safety.effort + 1e-6)


def test_far_from_every_limit_and_obstacle_the_torque_is_the_strategys_bit_for_bit():
    # panda-pole's first second: the pole within the range (barrier rows), none binding
    # (the per-step path on both: a filtered run of the compiled step is the per-step loop's to round-off,
    # tests/test_safety_compiled.py)
    scene = load_scenario("panda-pole").with_overrides(sim={"duration": 0.6, "dynamics": "pinocchio"})
    on = build_simulation(scene.with_overrides(safety={"enabled": True}))
    result = on.run()
    off = build_simulation(scene).run(observe=lambda k, t, q: None)  # the per-step loop, as the filter's run
    m = result.metrics()
    assert m["safety_active_steps"] == 0 and m["safety_infeasible_steps"] == 0
    assert m["max_abs_safety_correction_Nm"] == 0.0 and result.meta["loop"] == "per-step"
    assert np.array_equal(result.tau, off.tau) and np.array_equal(result.q, off.q)
    assert result.clearance.min() < on.safety.range  # the barrier's pairs were there


def test_the_range_keeps_pairs_without_changing_the_strategys_points():
    scene = load_scenario("panda-pole")
    sim = build_simulation(scene)
    robot, obstacles = sim.state.robot, sim.distances.obstacles
    plain = Distances(robot, obstacles, 0.02)
    wide = Distances(robot, obstacles, 0.02, safety_range=0.3)
    rng = np.random.default_rng(0)
    for q in [sim.q0] + [sim.q0 + rng.normal(scale=0.2, size=robot.nv) for _ in range(5)]:
        data = robot.model.createData()
        pin.computeJointJacobians(robot.model, data, q)
        a, b = plain.compute(data, 0.0, q=q), wide.compute(data, 0.0, q=q)
        assert np.array_equal(a.pair_index, b.pair_index) and np.array_equal(a.jacobians, b.jacobians)
        assert a.clearance == b.clearance and a.within_range is None
        assert np.all(b.within_range.point_distances < 0.3)
        exact = Distances(robot, obstacles, 0.3, cull=False).compute(data, 0.0)  # every pair closer than 0.3 m
        assert np.array_equal(np.sort(b.within_range.pair_index), np.sort(exact.pair_index))


def test_a_scene_that_starts_inside_an_obstacle_is_counted_and_gets_out():
    inside = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.08, 0.615], "radius": 0.07}
    result = build_simulation(panda([inside], {"enabled": True, "scale": 0.3})).run()
    m = result.metrics()
    assert result.clearance[0] < -0.05 and m["status"] == "ok"
    assert m["safety_infeasible_steps"] > 0  # efforts at 30 % cannot push out at the barrier's rate: relaxed
    assert result.clearance[-1] >= 0.01 - 1e-3 and m["max_effort_ratio"] <= 0.3 + 1e-9
    assert np.all(np.isfinite(result.tau))


def test_no_chatter_where_a_barrier_switches_on_and_off():
    # a ball 6 cm from the elbow comes 8 cm closer and goes back, slowly: the barrier binds, then lets go
    p0 = [-0.165, 0.22, 0.615]
    motion = {"kind": "waypoints", "points": [p0, [-0.165, 0.14, 0.615], p0], "times": [0.0, 0.6, 1.2]}
    ball = {"name": "ball", "shape": "sphere", "position": p0, "radius": 0.05, "motion": motion}
    result = build_simulation(panda([ball], duration=1.5)).run()
    active = result.safety_rows > 0
    switches = int(np.count_nonzero(np.diff(active.astype(int))))
    jumps = np.abs(np.diff(result.tau, axis=0)).max(axis=1)
    at_switch = jumps[np.flatnonzero(np.diff(active.astype(int)))].max(initial=0.0)
    print(f"largest torque jump in a step: {jumps.max():.3g} N m (as a row binds or lets go: {at_switch:.3g} N m); "
          f"the rows switched {switches} times")  # fmt: skip
    assert 2 <= switches <= 6 and result.clearance.min() >= 0.01 - 1e-3  # on once, off once (not on and off a lot)
    assert jumps.max() < 0.5  # [N m] in a 1 ms step; the limits are 12–87 N m


def _point_in_link(robot, data, joint, p_world):
    return data.oMi[joint].actInv(p_world)


def test_barrier_derivatives_against_central_finite_differences():
    sim = build_simulation(panda([{"name": "ball", "shape": "sphere", "position": [-0.165, 0.12, 0.615],
                                   "radius": 0.05}]))  # fmt: skip
    robot, model = sim.state.robot, sim.state.robot.model
    rng = np.random.default_rng(11)
    q = sim.q0 + rng.normal(scale=0.05, size=robot.nv)
    dq = rng.normal(size=robot.nv)
    state = sim.state.update(q, dq)
    wide = sim.distances.compute(state.data, 0.0, q=q).within_range
    assert wide.n_points > 0
    masks, _, _ = sim.distances.pair_masks(wide.pair_index)
    joints = wide.pair_joints[wide.pair_index, 0]
    drifts = point_drifts(state.data.J, state.data.dJ, dq, wide.p_robot, masks)
    eps = 1e-6
    for k, joint in enumerate(joints.tolist()):
        local = _point_in_link(robot, state.data, joint, wide.p_robot[k])

        def point(qq, local=local, joint=joint):
            data = model.createData()
            pin.forwardKinematics(model, data, qq)
            return data.oMi[joint].act(local)

        def jacobian(qq, local=local, joint=joint):
            return np.array([(point(qq + eps * e) - point(qq - eps * e)) / (2 * eps) for e in np.eye(robot.nv)]).T

        J_fd = jacobian(q)
        assert close(wide.jacobians[k], J_fd, 1e-6, 1e-8)  # J_F
        h = 1e-5
        drift_fd = (jacobian(q + h * dq) - jacobian(q - h * dq)) @ dq / (2 * h)  # d/dt (J_F) q̇ along q̇
        assert close(drifts[k], drift_fd, 1e-4, 1e-6)  # J̇_F q̇
    # ḋ = nᵀ(v_o − J_F q̇): the rate of the barrier rows against the distance's own central difference
    rows = sim.safety.barriers(state, sim.distances.compute(state.data, 0.0, q=q))
    h = 1e-6

    def distance(qq):
        data = model.createData()
        pin.computeJointJacobians(model, data, qq)
        return Distances(robot, sim.distances.obstacles, 0.3, cull=False).compute(data, 0.0).distances

    rate_fd = (distance(q + h * dq) - distance(q - h * dq)) / (2 * h)
    assert close(rows.rate, rate_fd[rows.pairs], 1e-5, 1e-7)


def test_robot_robot_drifts_against_finite_differences():
    sim = build_simulation(panda())
    robot, model = sim.state.robot, sim.state.robot.model
    rng = np.random.default_rng(5)
    q, dq = sim.q0 + rng.normal(scale=0.1, size=robot.nv), rng.normal(size=robot.nv)
    state = sim.state.update(q, dq)
    a, b = model.njoints - 1, 2  # the hand's joint and the shoulder's
    p_a, p_b = state.data.oMi[a].translation + [0.05, 0.0, 0.0], state.data.oMi[b].translation + [0.0, 0.03, 0.0]
    masks = np.array([robot.support_mask(a), robot.support_mask(b)], dtype=float)
    drifts = point_drifts(state.data.J, state.data.dJ, dq, np.array([p_a, p_b]), masks)
    la, lb = state.data.oMi[a].actInv(p_a), state.data.oMi[b].actInv(p_b)

    def relative_velocity(qq):
        data = model.createData()
        pin.forwardKinematics(model, data, qq, dq)
        v = []
        for joint, local in ((a, la), (b, lb)):
            frame_v = data.oMi[joint].act(data.v[joint])  # spatial velocity at the world origin
            v.append(frame_v.linear + np.cross(frame_v.angular, data.oMi[joint].act(local)))
        return v[0] - v[1]

    h = 1e-6
    fd = (relative_velocity(q + h * dq) - relative_velocity(q - h * dq)) / (2 * h)
    assert close(drifts[0] - drifts[1], fd, 1e-5, 1e-7)


def test_the_avoidance_controller_filters_its_step():
    from pinavoid.control import AvoidanceController

    inside = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.08, 0.615], "radius": 0.07}
    controller = AvoidanceController.from_scenario(panda([inside]))
    assert controller.compiled, controller.compiled_reason  # (tests/test_safety_compiled.py: as the per-step path)
    sim = build_simulation(panda([inside]))
    tau = controller.step(0.0, sim.q0, np.zeros(sim.state.nv))
    assert controller.last_safety is not None and controller.last_safety.active_rows > 0
    assert np.array_equal(tau, controller.last.tau) and np.all(np.abs(tau) <= sim.safety.effort * (1 + 1e-12))


BAD = [
    ({"scale": 1.5}, "safety.scale: must be <= 1"),
    ({"gain": 0.0}, "safety.gain: must be > 0"),
    ({"distance": "far"}, "safety.distance: expected a number"),
    ({"margins": 0.1}, "safety.margins: unknown key; allowed here: enabled, distance"),
    ({"range": 0.005}, "safety.range: must be above safety.distance"),
    ({"braking": [10.0, 10.0]}, "safety.braking: expected a number or 7 numbers"),
    ({"enabled": 1}, "safety.enabled: expected true or false"),
]  # fmt: skip


@pytest.mark.parametrize("values, message", BAD, ids=[m.split(":")[0] + " " + str(v) for v, m in BAD])
def test_bad_safety_values_name_the_field(values, message):
    with pytest.raises(ConfigError) as info:
        build_simulation(panda(safety={"enabled": True, **values}))
    assert message in str(info.value)


def test_a_wrong_braking_is_refused_with_the_filter_off_too():
    """A scenario file is checked whole: a run without the filter (or `--no-safety`) still names the field."""
    with pytest.raises(ConfigError, match=r"safety\.braking: expected a number or 7 numbers"):
        build_simulation(panda(safety={"enabled": False, "braking": [10.0, 10.0]}))


@pytest.mark.parametrize("enabled", ["true", "false"])
@pytest.mark.parametrize("key", ["joint_limits", "efforts"])
def test_limits_asked_for_on_a_planar_arm_exit_2_with_one_line(tmp_path, capsys, key, enabled):
    text = (load_scenario("paper-fig2").source.read_text().replace("duration = 9.0", "duration = 0.05")
            + f"\n[safety]\nenabled = {enabled}\n{key} = true\n")  # fmt: skip
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"safety.{key}: " in err[0] and "placeholders" in err[0] and "allowed false" in err[0]


def test_a_planar_arm_runs_the_filter_with_barriers_only(tmp_path, capsys):
    scene = load_scenario("paper-fig2").with_overrides(sim={"duration": 0.2}, safety={"enabled": True})
    sim = build_simulation(scene)
    assert sim.safety.bounds is None and not sim.safety.effort_rows.size and sim.safety.distances is not None
    text = load_scenario("paper-fig2").source.read_text().replace("duration = 9.0", "duration = 0.1")
    path = tmp_path / "scene.toml"
    path.write_text(text)
    assert main(["run", str(path), "--safety", "--no-plots", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr()
    assert "safety filter: " in out.out and "warning" not in (out.out + out.err).lower()
    assert main(["run", str(path), "--no-safety", "--no-plots", "--out", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "safety filter: " not in out and "warning" not in out  # (|tau|/tau_max 8.9: placeholder limits)


def test_a_run_that_leaves_the_limits_without_the_filter_says_so(tmp_path, capsys):
    # far and fast with a stiff task: it asks for more than the motors give
    path = tmp_path / "scene.toml"
    path.write_text(f"""name = "too-fast"
[robot]
model = "panda"
task = "xyz"
[path]
waypoints = [[{HAND[0] + 0.3}, {HAND[1] + 0.3}, {HAND[2]}]]
duration = 0.2
[control]
strategy = "none"
Kp = 1500.0
[sim]
duration = 0.3
""")
    assert main(["run", str(path), "--no-plots", "--out", str(tmp_path / "o")]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "warning" in line]
    assert len(lines) == 1 and "x its effort limit at t = " in lines[0] and "--safety" in lines[0]
    assert "panda_joint" in lines[0]
    assert main(["run", str(path), "--safety", "--no-plots", "--out", str(tmp_path / "p")]) == 0
    assert "warning" not in capsys.readouterr().out


def test_joint_bounds_reject_a_braking_that_is_not_positive():
    with pytest.raises(ConfigError, match=r"safety\.braking"):
        JointBounds(np.array([-1.0]), np.array([1.0]), np.array([1.0]), np.array([0.0]), 0.001)


def test_a_filter_without_rows_is_empty():
    f = SafetyFilter(2, dt=0.001)
    assert f.empty
    obstacle = make_obstacle({"name": "b", "shape": "sphere", "position": [0, 0, 0], "radius": 0.1}, ".", "o")
    assert obstacle.state(0.0, True).acceleration is not None
