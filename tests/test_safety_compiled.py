"""The safety filter after the compiled controller step (:class:`~pinavoid.control.AvoidanceController` with the
compiled step and a filter): its points within ``safety.range`` come from the compiled distances
(:meth:`pinavoid.control.compiled.CompiledStep.range_points`, :func:`pinavoid.safety._kernels.range_points`); its
barrier rows and the torques it commands are the per-step path's (``Distances.compute``'s ``within_range``,
:meth:`pinavoid.safety.SafetyFilter.apply`) to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from pinavoid.control import AvoidanceController
from pinavoid.distance import ObstacleState
from pinavoid.scenarios import build_simulation, load_scenario, scenario_from_dict
from test_fused import _compare

#: the Panda's hand at its SRDF q0 [m] (held by the task)
HAND = [0.307, 0.0, 0.487]
#: four balls about the Panda at q0: 16 pairs within the default range (0.15 m), none nearer than 3 cm
BALLS = [{"name": f"ball{i}", "shape": "sphere", "position": p, "radius": 0.05}
         for i, p in enumerate([[-0.165, 0.2, 0.615], [0.3, 0.19, 0.55], [0.2, -0.15, 0.8],
                                [0.05, 0.2, 0.3]])]  # fmt: skip
#: a ball thrown at the elbow, and a spinning box on a circle (its points' accelerations a + ω × (ω × r))
FAST = {"name": "fast", "shape": "sphere", "position": [-0.165, 0.45, 0.615], "radius": 0.05,
        "motion": {"kind": "linear", "velocity": [0.0, -1.0, 0.0], "stop": 0.4}}  # fmt: skip
BOX = {"name": "box", "shape": "box", "position": [-0.165, 0.25, 0.615], "size": [0.06, 0.06, 0.06],
       "motion": {"kind": "circle", "center": [-0.165, 0.2, 0.615], "axis": [0.0, 0.0, 1.0], "angular_speed": 4.0,
                  "angular_velocity": [0.0, 1.0, 3.0]}}  # fmt: skip


def panda(obstacles, self_collision=False, strategy="force"):
    return scenario_from_dict({
        "name": "safety-compiled", "robot": {"model": "panda", "task": "xyz", "self_collision": self_collision},
        "path": {"waypoints": [HAND], "duration": 1.0}, "obstacles": list(obstacles),
        "control": {"strategy": strategy, "Kp": 400.0, "Kv": 40.0, "Kprox": 0.1, "Kd_o": 30.0},
        "sim": {"duration": 1.0}, "safety": {"enabled": True},
    })  # fmt: skip


def both(scenario) -> tuple[AvoidanceController, AvoidanceController]:
    """The scenario's controller on the compiled step, and the same parts (another copy) on the per-step path."""
    compiled = AvoidanceController.from_scenario(scenario)
    assert compiled.compiled, compiled.compiled_reason
    other = AvoidanceController.from_scenario(scenario)
    per_step = AvoidanceController(other.controller, other.distances, other.state, safety=other.safety)
    assert not per_step.compiled
    return compiled, per_step


def close(a, b, rel, floor) -> bool:
    """|a − b| ≤ rel |b| + floor, elementwise (round-off differs between CPUs)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rel * np.abs(b) + floor))


def compare(compiled, per_step, steps, rng, q0, spread=0.05, speed=0.5, obstacles=None) -> dict[str, int]:
    """Both at the same random states near ``q0``; the filter's rows and torques agree. Counts of steps with and
    without a row binding."""
    seen = {"bound": 0, "free": 0}
    for k in range(steps):
        t = 0.002 * k
        q, dq = q0 + rng.normal(scale=spread, size=q0.size), rng.normal(scale=speed, size=q0.size)
        sensed = None if obstacles is None else obstacles(t)
        tau, expected = compiled.step(t, q, dq, sensed), per_step.step(t, q, dq, sensed)
        got, want = compiled.last_safety, per_step.last_safety
        np.testing.assert_array_equal(got.barriers.pairs, want.barriers.pairs)
        scale = 1.0 + np.abs(want.barriers.b).max(initial=0.0)
        # (GJK's stop: two hulls' distance of ~0.1 m differs by up to ~3e-12 m between coal's and the compiled one)
        assert close(got.barriers.A, want.barriers.A, 1e-9, 1e-10), k
        assert close(got.barriers.b, want.barriers.b, 1e-9, 1e-9 * scale), k
        assert close(got.barriers.distance, want.barriers.distance, 1e-9, 1e-10), k
        assert close(got.barriers.rate, want.barriers.rate, 1e-9, 1e-10), k
        assert (got.active_rows > 0) == (want.active_rows > 0), k
        assert close(tau, expected, 1e-8, 1e-8 * (1.0 + np.abs(expected).max())), k
        # `last`, computed on demand by the per-step path, holds what was commanded, as the per-step path's does
        assert close(compiled.last.tau, tau, 1e-8, 1e-8 * (1.0 + np.abs(expected).max())), k
        seen["bound" if want.active_rows else "free"] += 1
    return seen


@pytest.mark.parametrize("name", ["balls", "moving", "self-collision"])
def test_the_compiled_step_filters_as_the_per_step_path(name):
    """Balls about the Panda's hulls (sphere–hull pairs: the compiled GJK), a thrown ball and a spinning box on a
    circle (the obstacles' velocities and accelerations fed forward), the robot–robot pairs (relative J_F and J̇_F
    q̇): the same barrier rows and torques, steps that bind and steps that do not."""
    obstacles = {"balls": BALLS, "moving": [*BALLS[:2], FAST, BOX], "self-collision": BALLS[:2]}[name]
    scenario = panda(obstacles, self_collision=name == "self-collision")
    compiled, per_step = both(scenario)
    q0 = build_simulation(scenario).q0
    spread = 0.4 if name == "self-collision" else 0.05
    seen = compare(compiled, per_step, 120, np.random.default_rng(3), q0, spread=spread, speed=1.5)
    assert seen["bound"] >= 3 and seen["free"] >= 3, seen


def test_one_call_up_to_the_qp_is_the_three_calls():
    """`CompiledStep.filtered_step` (the step, the filter's points and its preparation in one compiled call,
    `control.step.control_filtered`) gives the separate calls' torques and rows (the step, `range_points`,
    `SafetyFilter.filter_points`), steps that bind and steps that do not."""
    scenario = panda([*BALLS[:2], FAST, BOX])
    fused, separate = AvoidanceController.from_scenario(scenario), AvoidanceController.from_scenario(scenario)
    q0, rng, seen = build_simulation(scenario).q0, np.random.default_rng(11), {True: 0, False: 0}
    for k in range(60):
        t = 0.002 * k
        q, dq = q0 + rng.normal(scale=0.05, size=q0.size), rng.normal(scale=1.5, size=q0.size)
        got = fused.step(t, q, dq)
        assert fused._fused._prepared is not None  # (the one call: no pair within the range needs coal)
        step, safety = separate._fused, separate.safety
        states = separate.distances.query_states(t, None, every=False)
        for j, state in states.items():
            step.pairs.place_state(j, state)
        tau = step.control_step(q, dq, separate.controller.reference(t), states, t=t)
        terms, points = step.range_points(safety.range, states)
        want = safety.filter_points(terms, tau, step.bias, points)
        scale = 1.0 + np.abs(want.tau).max()
        np.testing.assert_allclose(got, want.tau, rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_array_equal(fused.last_safety.barriers.pairs, want.barriers.pairs)
        np.testing.assert_allclose(fused.last_safety.barriers.A, want.barriers.A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fused.last_safety.barriers.b, want.barriers.b, rtol=1e-12, atol=1e-12 * scale)
        assert fused.last_safety.active_rows == want.active_rows
        seen[want.active_rows > 0] += 1
    assert seen[True] >= 3 and seen[False] >= 3, seen


def test_sensed_obstacles_with_their_accelerations():
    """Obstacles given to the step (a user's sensing): their twists and accelerations reach the barrier rows."""
    scenario = panda(BALLS[:3])
    compiled, per_step = both(scenario)
    q0 = build_simulation(scenario).q0
    static = [o.state(0.0) for o in compiled.distances.obstacles]

    def sensed(t):
        moved = list(static)
        moved[0] = ObstacleState(moved[0].position + [0.0, -0.3 * t, 0.0], np.eye(3), np.array([0.0, -0.3, 0.0]),
                                 np.array([0.5, 0.0, 2.0]), acceleration=np.array([0.1, -2.0, 0.3]))  # fmt: skip
        return moved

    seen = compare(compiled, per_step, 80, np.random.default_rng(5), q0, speed=1.5, obstacles=sensed)
    assert seen["bound"] >= 3, seen


def test_pairs_only_coal_measures_within_the_range_go_to_coal():
    """The planar arm's capsules and a cylinder (coal's pair): the pairs within the range but beyond K_prox that the
    step did not compute are coal's, between two calls of the range's kernel."""
    base = load_scenario("paper-fig2")
    cylinder = {"name": "post", "shape": "cylinder", "position": [0.35, 0.9, 0.0], "radius": 0.05, "length": 0.4}
    document = {**base.config, "obstacles": [*base.config["obstacles"], cylinder],
                "safety": {"enabled": True, "range": 0.3}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    compiled, per_step = both(scenario)
    q0 = build_simulation(scenario).q0
    fallback = []
    step = compiled._fused
    real = type(step).range_points

    def counted(self, *args, **kwargs):  # the filter's points from Python: coal's pairs within the range
        fallback.append(self._prepared is None)
        return real(self, *args, **kwargs)

    type(step).range_points = counted
    try:
        seen = compare(compiled, per_step, 60, np.random.default_rng(2), q0, spread=0.1, speed=2.0)
    finally:
        type(step).range_points = real
    assert any(fallback), "no step asked coal for a pair within the range"
    rows = compiled.last_safety.barriers.pairs
    names = [compiled.distances.pairs[i][1] for i in rows.tolist()]
    assert "post" in names, names
    assert seen["bound"] + seen["free"] == 60


@pytest.mark.parametrize(("scene", "strategy"), [("panda-fast-ball", "force"), ("xarm7-pose-limit", "force"),
                                                 ("planar-limits", "none")])  # fmt: skip
def test_a_filtered_run_steps_the_compiled_controller_as_the_per_step_loop(scene, strategy):
    """A run with the filter on: each step the compiled controller step, the filter on its points, the plant
    (loop_reason says so); the whole log and the metrics the per-step loop's (``sim.dynamics = "pinocchio"``)."""
    base = load_scenario(scene).with_overrides(safety={"enabled": True})
    duration = {"panda-fast-ball": 0.45, "xarm7-pose-limit": 0.5, "planar-limits": 0.5}[scene]
    runs = []
    for dynamics in ("compiled", "pinocchio"):
        sim = build_simulation(base.with_overrides(sim={"dynamics": dynamics, "duration": duration}), strategy)
        runs.append(sim.run())
    compiled, reference = runs
    assert "(each step the compiled controller step, then the filter)" in compiled.meta["loop_reason"]
    assert "compiled controller step" not in reference.meta["loop_reason"]
    assert compiled.metrics()["safety_active_steps"] > 0
    _compare(compiled, reference, q_tol=1e-9, loops=("per-step", "per-step"))
