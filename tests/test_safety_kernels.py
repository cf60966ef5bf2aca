"""Oracle tests of the safety filter's compiled kernels (pinavoid.safety._kernels): the barrier rows, the viable joint
bounds, the test of q̈_nom, the QPs' assembly and the whole filter against their NumPy versions (the barrier rows'
and the bounds' functions, SafetyFilter.problem, and the filter as it was written in NumPy); the two-step solve
against the QP with a slack per row; and the warm-up compiling every signature a filtered run uses."""

import daqp
import numpy as np
import pytest

from pinavoid.safety import JointBounds, SafetyFilter, barrier_rows
from pinavoid.safety import _kernels as kernels
from pinavoid.safety.barriers import BarrierRows
from pinavoid.safety.filter import SLACK_TOLERANCE
from pinavoid.scenarios import build_simulation, load_scenario, scenario_from_dict

#: the Panda's hand at its SRDF q0 [m] (held by the task)
HAND = [0.307, 0.0, 0.487]
#: four balls about the Panda at q0 (16 pairs within the default range) and one at 1 m/s into its elbow
BALLS = [{"name": f"ball{i}", "shape": "sphere", "position": p, "radius": 0.05}
         for i, p in enumerate([[-0.165, 0.2, 0.615], [0.3, 0.19, 0.55], [0.2, -0.15, 0.8],
                                [0.05, 0.2, 0.3]])]  # fmt: skip
FAST = {"name": "fast", "shape": "sphere", "position": [-0.165, 0.3, 0.615], "radius": 0.05,
        "motion": {"kind": "circle", "center": [-0.165, 0.2, 0.615], "axis": [0.0, 0.0, 1.0],
                   "angular_speed": 8.0}}  # fmt: skip


def close(a, b, rel=1e-12, floor=1e-12):
    """|a − b| ≤ rel |b| + floor elementwise, infinities where b has them (round-off differs between CPUs)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore"):  # inf − inf: compared as equal above
        same = (a == b) | (np.abs(a - b) <= rel * np.abs(b) + floor)
    return bool(np.all(same))


def panda(obstacles=(), safety=None):
    return scenario_from_dict({
        "name": "safety-kernels", "robot": {"model": "panda", "task": "xyz"},
        "path": {"waypoints": [HAND], "duration": 1.0}, "obstacles": list(obstacles),
        "control": {"strategy": "force", "Kp": 400.0, "Kv": 40.0, "Kprox": 0.1},
        "sim": {"duration": 0.5}, "safety": {"enabled": True} if safety is None else safety,
    })  # fmt: skip


@pytest.fixture(scope="module")
def balls():
    """A Panda with the filter on among the four balls and one circling its elbow."""
    return build_simulation(panda([*BALLS, FAST]))


def random_points(rng, nv, k, n_pairs=12):
    """Random inputs of the barrier rows: WORLD Jacobians, their rates, q̇ and k points' fields over n_pairs pairs
    (some robot–robot), the pairs' masks."""
    J, dJ = np.asfortranarray(rng.normal(size=(6, nv))), np.asfortranarray(rng.normal(size=(6, nv)))
    dq = rng.normal(size=nv)
    masks = (rng.uniform(size=(n_pairs, nv)) < 0.7).astype(float)
    other_masks = (rng.uniform(size=(n_pairs, nv)) < 0.5).astype(float)
    relative = rng.uniform(size=n_pairs) < 0.4
    pair_index = np.sort(rng.choice(n_pairs, size=k, replace=False)).astype(np.int64)
    normals = rng.normal(size=(k, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    fields = (rng.uniform(-0.02, 0.25, size=k), rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), normals,
              rng.normal(size=(k, 3, nv)), rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), pair_index)  # fmt: skip
    return J, dJ, dq, fields, masks, other_masks, relative


@pytest.mark.parametrize("nv", [3, 7])
def test_the_barrier_rows_kernel_against_numpy(nv):
    rng = np.random.default_rng(nv)
    params = np.array([0.15, 0.01, 20.0, 0.001])
    for _ in range(20):
        k = int(rng.integers(0, 12))
        J, dJ, dq, fields, masks, other_masks, relative = random_points(rng, nv, k)
        d, p_robot, p_other, normals, jacobians, v_other, a_other, pair_index = fields
        A, b, dist, rate, pairs = np.zeros((k, nv)), np.zeros(k), np.zeros(k), np.zeros(k), np.zeros(k, np.int64)
        n = kernels.barrier_rows_into(J, dJ, dq, *fields, masks, other_masks, relative, params, A, b, dist, rate,
                                      pairs)  # fmt: skip
        keep = d < params[0]
        points = (pair_index[keep], d[keep], p_robot[keep], p_other[keep], normals[keep], jacobians[keep],
                  v_other[keep], a_other[keep], masks[pair_index[keep]], other_masks[pair_index[keep]],
                  relative[pair_index[keep]])  # fmt: skip
        expected = barrier_rows(J, dJ, dq, points, params[1], params[2])
        assert n == int(keep.sum())
        assert np.array_equal(pairs[:n], expected.pairs) and np.array_equal(dist[:n], expected.distance)
        assert close(A[:n], expected.A) and close(rate[:n], expected.rate, 1e-12, 1e-12)
        assert close(b[:n], expected.b, 1e-11, 1e-9)  # [m/s²]: λ² (d − d_s) and 2λḋ at 20 1/s


def test_the_joint_bounds_kernel_against_numpy():
    rng = np.random.default_rng(2)
    nv, dt = 7, 0.001
    lower, upper = rng.uniform(-3.0, -0.5, nv), rng.uniform(0.5, 3.0, nv)
    lower[5], upper[6] = -np.inf, np.inf  # one-sided ranges: no position bounds on those joints
    velocity = rng.uniform(1.0, 3.0, nv)
    velocity[1] = np.inf
    bounds = JointBounds(lower, upper, velocity, rng.uniform(5.0, 50.0, nv), dt)
    limits = np.vstack((bounds.lower, bounds.upper, bounds.velocity, bounds.braking, np.full(nv, np.inf)))
    lo, hi = np.zeros(nv), np.zeros(nv)
    crossed = 0
    for _ in range(200):
        q = rng.uniform(-3.5, 3.5, nv)  # some beyond their range
        dq = rng.normal(scale=3.0, size=nv)  # some beyond their speed, or too fast to stop
        kernels.joint_bounds_into(q, dq, limits, dt, lo, hi)
        lo_np, hi_np = bounds.acceleration_bounds(q, dq)
        assert close(lo, lo_np, 1e-12, 1e-9) and close(hi, hi_np, 1e-12, 1e-9)  # [rad/s²], ~1e6 near a limit
        crossed += int(np.any(lo_np > hi_np))
    assert crossed > 0  # the states where no acceleration keeps every bound were there


def numpy_filter(safety, state, tau, tau_bias, proximity):
    """The filter as it was written in NumPy (the oracle): the rows of the points closer than the range, the bounds,
    the test of q̈_nom, the QP with a slack per row by DAQP. Returns (τ, active rows, barrier slack, joint slack,
    q̈, rows)."""
    wide = proximity.within_range if proximity.within_range is not None else proximity
    keep = np.flatnonzero(wide.point_distances < safety.range)
    pairs = wide.pair_index[keep]
    masks, other_masks, relative = safety.distances.pair_masks(pairs)
    points = (pairs, wide.point_distances[keep], wide.p_robot[keep], wide.p_other[keep], wide.normals[keep],
              wide.jacobians[keep], wide.other_velocities[keep], wide.other_accelerations[keep], masks, other_masks,
              relative)  # fmt: skip
    rows = barrier_rows(state.data.J, state.data.dJ, state.dq, points, safety.distance, safety.gain)
    H, nv = state.H, state.nv
    ddq_nom = state.H_inv @ (tau - tau_bias)
    lo, hi = safety.bounds.acceleration_bounds(state.q, state.dq) if safety.joint_rows.size else (None, None)
    e, j = safety.effort_rows, safety.joint_rows
    feasible = bool(np.all(np.abs(tau[e]) <= safety.effort[e]))
    if feasible and lo is not None:
        feasible = bool(np.all(ddq_nom[j] >= lo[j]) and np.all(ddq_nom[j] <= hi[j]))
    if feasible and rows.b.size:
        feasible = bool(np.all(rows.A @ ddq_nom >= rows.b))
    if feasible:
        return tau, 0, 0.0, 0.0, ddq_nom, rows
    P, f, A, lower, upper = safety.problem(H, tau_bias, ddq_nom, rows, lo, hi)
    x, _, status, info = daqp.solve(P, f, A, upper, lower)
    assert status >= 1
    k = rows.b.size
    out = H @ x[:nv] + tau_bias
    out[e] = np.clip(out[e], -safety.effort[e], safety.effort[e])
    s_b, s_j = float(x[nv : nv + k].max(initial=0.0)), float(x[nv + k :].max(initial=0.0))
    return out, max(int(np.count_nonzero(info["lam"][x.size :])), 1), s_b, s_j, x[:nv], rows


def test_the_filter_against_its_numpy_version(balls):
    """Random steps of a Panda among five balls (one circling: velocities and accelerations fed forward), nominal
    torques that pass, that bind rows, and that no torque within the efforts can meet (relaxed)."""
    sim, safety = balls, balls.safety
    rng = np.random.default_rng(4)
    seen = {"passed": 0, "bound": 0, "relaxed": 0}
    for i in range(60):
        q = sim.q0 + rng.normal(scale=0.03, size=sim.state.nv)
        dq = rng.normal(scale=0.3 if i % 3 else 1.5, size=sim.state.nv)
        state = sim.state.update(q, dq)
        proximity = sim.distances.compute(state.data, 0.01 * i, q=q)
        bias = state.nle.copy()
        push = [0.0, 30.0, 3000.0][i % 3]
        tau = bias + state.H @ rng.normal(scale=push, size=state.nv) if push else bias.copy()
        got = safety.filter(state, tau, bias, proximity)
        tau_np, active, s_b, s_j, ddq, rows = numpy_filter(safety, state, tau, bias, proximity)
        assert np.array_equal(got.barriers.pairs, rows.pairs)
        assert close(got.barriers.A, rows.A) and close(got.barriers.b, rows.b, 1e-11, 1e-9)
        if active == 0:
            assert got.active_rows == 0 and got.tau is tau  # bit for bit: the strategy's own array
            seen["passed"] += 1
            continue
        scale = np.abs(tau_np).max() + 1.0
        assert close(got.tau, tau_np, 1e-7, 1e-7 * scale) and close(got.ddq, ddq, 1e-6, 1e-6)  # the solver's tolerance
        assert got.active_rows == active
        assert (got.barrier_slack > 0.0) == (s_b > SLACK_TOLERANCE)
        assert (got.joint_slack > 0.0) == (s_j > SLACK_TOLERANCE)
        assert close(got.barrier_slack, s_b if s_b > SLACK_TOLERANCE else 0.0, 1e-6, 1e-7)
        seen["relaxed" if got.relaxed else "bound"] += 1
    assert all(count > 0 for count in seen.values()), seen


def test_the_range_feeds_each_obstacles_acceleration_forward():
    """Proximity.within_range's accelerations, one call an obstacle: a + ω × (ω × r) of each point for a spinning box
    on a circle, the centre's alone for a ball on a circle without a spin, zero for the static balls."""
    box = {"name": "box", "shape": "box", "position": [-0.165, 0.25, 0.615], "size": [0.06, 0.06, 0.06],
           "motion": {"kind": "circle", "center": [-0.165, 0.2, 0.615], "axis": [0.0, 0.0, 1.0], "angular_speed": 4.0,
                      "angular_velocity": [0.0, 1.0, 3.0]}}  # fmt: skip
    sim = build_simulation(panda([*BALLS, FAST, box]))
    state = sim.state.update(sim.q0, np.zeros(sim.state.nv))
    distances = sim.distances
    seen = set()
    for t in (0.0, 0.1, 0.2, 0.3):
        wide = distances.compute(state.data, t, q=sim.q0).within_range
        states = distances.query_states(t)
        for k, pair in enumerate(wide.pair_index.tolist()):
            j = distances._obstacle_of[pair]
            expected = states[j].point_acceleration(wide.p_other[k][None])[0] if j in states else np.zeros(3)
            assert close(wide.other_accelerations[k], expected, 1e-12, 1e-12)
            seen.add(distances.obstacles[j].name if j in states else "static")
    assert seen == {"fast", "box", "static"}, seen


def test_the_qp_assembly_against_numpy(balls):
    sim, safety = balls, balls.safety
    rng = np.random.default_rng(8)
    state = sim.state.update(sim.q0, rng.normal(scale=0.5, size=sim.state.nv))
    proximity = sim.distances.compute(state.data, 0.0, q=sim.q0)
    bias = state.nle.copy()
    tau = bias + state.H @ np.full(state.nv, 300.0)
    k, feasible = safety._prepare(state, tau, bias, proximity)
    assert not feasible and k > 0
    rows, ws, nv, e = safety._rows(k), safety._workspace, state.nv, safety.effort_rows
    lo, hi = safety.bounds.acceleration_bounds(state.q, state.dq)
    ddq_nom = state.H_inv @ (tau - bias)
    assert close(ws.vectors[kernels.DDQ_NOM], ddq_nom) and close(ws.vectors[kernels.LO], lo, 1e-12, 1e-9)
    # the QP without slacks in DAQP's layout: the box, the effort rows, the barriers
    m = nv + e.size + k
    assert np.array_equal(ws.P, state.H) and close(ws.vectors[kernels.F], -(state.H @ ddq_nom))
    assert np.array_equal(ws.A[: e.size], state.H[e]) and np.array_equal(ws.A[e.size : e.size + k], rows.A)
    upper = np.concatenate((hi, safety.effort[e] - bias[e], np.full(k, np.inf)))
    lower = np.concatenate((lo, -safety.effort[e] - bias[e], rows.b))
    assert close(ws.bounds[0, :m], upper, 1e-12, 1e-9) and close(ws.bounds[1, :m], lower, 1e-12, 1e-9)
    # the QP with a slack per row: the kernel against SafetyFilter.problem
    weights = safety._weights
    for joints in (safety.joint_rows, np.zeros(0, dtype=np.int64)):
        got = kernels.penalty_problem(state.H, bias, ddq_nom, rows.A, rows.b, lo, hi, safety.effort, e, joints,
                                      weights)  # fmt: skip
        expected = safety.problem(state.H, bias, ddq_nom, rows, lo if joints.size else None, hi)
        for a, b in zip(got, expected, strict=True):
            assert a.shape == b.shape and close(a, b, 1e-12, 1e-12)


def test_the_two_step_solve_is_the_optimum_of_the_qp_with_slacks(balls):
    """Without slacks where that problem is feasible and its multipliers are below the penalties, else with them:
    the same optimum as the QP with a slack per row solved directly, in each case."""
    sim, safety = balls, balls.safety
    rng = np.random.default_rng(9)
    paths = {"hard": 0, "slacks": 0}
    for i in range(40):
        state = sim.state.update(sim.q0 + rng.normal(scale=0.2, size=sim.state.nv), rng.normal(size=sim.state.nv))
        nv, k = state.nv, 6
        A = rng.normal(scale=0.3, size=(k, nv))
        safe = rng.normal(scale=2.0, size=nv)
        b = A @ safe - np.abs(rng.normal(size=k))
        if i % 4 == 3:
            b[1], A[1] = 3.0 - b[0], -A[0]  # two rows no acceleration keeps
        rows = BarrierRows(A, b, np.full(k, 0.05), np.zeros(k), np.arange(k))
        lo, hi = safety.bounds.acceleration_bounds(state.q, state.dq)
        ddq_nom = safe + rng.normal(scale=50.0, size=nv)
        solution = safety.solve(state.H, state.nle, ddq_nom, rows, lo, hi)
        P, f, Am, lower, upper = safety.problem(state.H, state.nle, ddq_nom, rows, lo, hi)
        x, _, status, _ = daqp.solve(P, f, Am, upper, lower)
        assert status >= 1
        paths["hard" if solution.x.size == nv else "slacks"] += 1
        assert close(solution.x[:nv], x[:nv], 1e-7, 1e-7 * (np.abs(x[:nv]).max() + 1.0))
    assert paths["hard"] > 0 and paths["slacks"] > 0, paths


def test_a_multiplier_above_its_penalty_takes_the_qp_with_slacks(balls):
    """A feasible hard problem whose barrier multiplier is above the penalty: the slack gives way (as in the QP with a
    slack per row), so the solution without slacks is not taken."""
    sim = balls
    state = sim.state.update(sim.q0, np.zeros(sim.state.nv))
    safety = SafetyFilter(state.nv, dt=sim.dt, bounds=sim.safety.bounds, effort=sim.safety.effort,
                          distances=sim.distances)  # fmt: skip
    safety._weights = np.array([1.0, 1e-3, 1e6, 1e10])  # a barrier penalty far below the pull of the nominal
    nv = state.nv
    A = np.zeros((1, nv))
    A[0, 3] = 1.0
    rows = BarrierRows(A, np.array([1.0]), np.full(1, 0.05), np.zeros(1), np.arange(1))
    lo, hi = safety.bounds.acceleration_bounds(state.q, state.dq)
    solution = safety.solve(state.H, state.nle, np.zeros(nv), rows, lo, hi)
    assert solution.x.size > nv and solution.x[nv] > 0.0  # the slack took it
    P, f, Am, lower, upper = safety.problem(state.H, state.nle, np.zeros(nv), rows, lo, hi)
    scale = float(np.trace(state.H)) / nv
    f[nv] = 1e-3 * scale
    P[nv, nv] = 1.0 * scale
    x = daqp.solve(P, f, Am, upper, lower)[0]
    assert close(solution.x, x, 1e-7, 1e-9)


def test_the_warm_up_compiles_every_signature_a_filtered_run_uses(balls):
    """After the safety kernels' warm-up, filtered steps on the Panda (rows passing, binding, relaxed), a planar arm
    with barriers only and the controller's own copy of the filter compile nothing more."""
    kernels.warm()
    names = ("prepare", "barrier_rows_into", "joint_bounds_into", "hard_problem_into", "penalty_problem", "exact",
             "finish")  # fmt: skip
    dispatchers = [getattr(kernels, name) for name in names]
    before = [list(d.signatures) for d in dispatchers]
    sim = balls
    state = sim.state.update(sim.q0, np.zeros(sim.state.nv))
    proximity = sim.distances.compute(state.data, 0.0, q=sim.q0)
    bias = state.nle.copy()
    for push in (0.0, 300.0, 1e5):
        sim.safety.filter(state, bias + state.H @ np.full(state.nv, push), bias, proximity)
    planar = build_simulation(load_scenario("paper-fig2").with_overrides(sim={"duration": 0.02},
                                                                          safety={"enabled": True}))  # fmt: skip
    planar.run()
    from pinavoid.control import AvoidanceController

    controller = AvoidanceController.from_scenario(panda([*BALLS, FAST]))
    controller.step(0.0, sim.q0, np.zeros(sim.state.nv))
    assert [list(d.signatures) for d in dispatchers] == before


def test_pinavoid_warm_up_makes_a_filter():
    """The kernels are not in the warm-up registry (only a run with the filter needs them): ``pinavoid warm-up``
    runs a scene with the filter on, whose filter loads or compiles them."""
    from pinavoid.experiments.warm import SCENES

    assert any(load_scenario(name).config["safety"]["enabled"] for name, _ in SCENES)
    # (the compiled controller step is warmed on the last scene: a controller with a filter steps per step)
    assert not load_scenario(SCENES[-1][0]).config["safety"]["enabled"]
