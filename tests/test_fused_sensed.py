"""Sensed obstacles (rate, latency, noise) on the compiled loop (pinavoid.sim.fused.SensedLoop): the controller's
distances among the obstacles as the sensor measures them, the log's among the true ones, as the per-step loop's."""

from __future__ import annotations

import numpy as np
import pytest

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.distance import compiled as compiled_tables
from pinavoid.sim.fused import SensedLoop, fused_loop
from test_fused import _compare, _diverge_both, _noop

#: the sensors of the tests: each of rate [Hz], latency [s] and noise [m] alone, then all three
SENSORS = {
    "rate": {"rate": 50.0},
    "latency": {"latency": 0.03},
    "noise": {"noise": 0.005, "seed": 4},
    "all": {"rate": 40.0, "latency": 0.02, "noise": 0.004, "seed": 9},
}
#: a ball coming down on links 4-5 from the start and a rock resting beside link 7 of the 10-R arm holding its tip
#: (`moving-obstacle`'s), both within K_prox at once
OBSTACLES = [
    {"name": "ball", "shape": "sphere", "position": [2.6, 3.42, 0.0], "radius": 0.25,
     "motion": {"kind": "linear", "velocity": [0.0, -1.2, 0.0], "start": 0.0, "stop": 2.0}},
    {"name": "rock", "shape": "sphere", "position": [5.25, 1.34, 0.0], "radius": 0.25},
]  # fmt: skip


def _scenario(sensor: dict, obstacles: list[dict] | None = None, duration: float = 0.3, dynamics: str = "compiled"):
    base = load_scenario("moving-obstacle")
    document = {**base.config, "obstacles": OBSTACLES if obstacles is None else obstacles, "sensor": sensor,
                "sim": {**base.config["sim"], "dynamics": dynamics, "duration": duration}}  # fmt: skip
    return scenario_from_dict(document, base_dir=base.base_dir)


def _differs(result) -> bool:
    """Whether the log's true clearance differs from the controller's sensed one at some step (by > 1 µm)."""
    return bool(np.nanmax(np.abs(result.arrays["clearance"] - result.arrays["sensed_clearance"])) > 1e-6)


@pytest.mark.parametrize("strategy", ["force", "velocity-mk"])
@pytest.mark.parametrize("sensing", list(SENSORS))
def test_sensed_runs_compiled_as_the_per_step_loop(sensing, strategy):
    """Each sensor (rate, latency, noise, all three) with a moving ball and a static rock, the force strategy damped
    on the approach speed (K_d,o > 0) and velocity-mk with the obstacles' velocity: the compiled loop's every logged
    array and metric as the per-step loop's (the same simulation, every step in Python), the joints to 1e-11 rad;
    the log's clearance is the true world's, not the controller's."""
    scenario = _scenario(SENSORS[sensing])
    assert scenario.config["control"]["Kd_o"] > 0.0 and scenario.config["control"]["obstacle_velocity"]
    sim = build_simulation(scenario, strategy)
    loop, why = fused_loop(sim)
    assert isinstance(loop, SensedLoop) and why == ""
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert fused.meta["loop_reason"] == ""
    _compare(fused, per_step)
    # the points came within K_prox of both obstacles, the ball's and the rock's
    for name in ("ball", "rock"):
        pairs = [i for i, (_, other) in enumerate(fused.meta["pairs"]) if other == name]
        assert np.isin(fused.arrays["critical_pairs"], pairs).any(), name
    # the controller's view is not the true world (latency and rate: the moving ball; noise: the rock too)
    assert _differs(fused)
    if sensing == "rate":  # a 50 Hz sample is the true state at the sample times: the clearances agree there
        at_samples = np.arange(0, fused.arrays["t"].size, 20)
        np.testing.assert_allclose(fused.arrays["sensed_clearance"][at_samples], fused.arrays["clearance"][at_samples],
                                   rtol=0.0, atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("strategy", ["force", "velocity-mk"])
def test_noise_on_static_obstacles_moves_them_for_the_controller_only(strategy):
    """Static obstacles alone, sensed with noise: their sensed poses jump at each sample (the controller's clearance
    differs from the true one at every step), the log's true clearance is that of the obstacles at rest; as the
    per-step loop."""
    rock = [OBSTACLES[1], {"name": "ball", "shape": "sphere", "position": [2.6, 3.25, 0.0], "radius": 0.25}]
    sim = build_simulation(_scenario(SENSORS["noise"], rock), strategy)
    fused, per_step = sim.run(), sim.run(observe=_noop)
    _compare(fused, per_step)
    gap = np.abs(fused.arrays["clearance"] - fused.arrays["sensed_clearance"])
    assert np.all(gap > 0.0) and gap.max() > 1e-3
    clean = build_simulation(_scenario({}, rock), strategy).run()  # a perfect sensor: the true clearance seen
    assert np.abs(clean.arrays["q"] - fused.arrays["q"]).max() > 1e-6  # the noise reached the controller


def test_sensed_compiled_run_is_the_pinocchio_run():
    """All three sensor effects, the force strategy: the compiled loop on the compiled dynamics against the reference
    path (`sim.dynamics = "pinocchio"`, the per-step loop): joints within 1e-9 rad, the same critical pairs, the
    metrics to round-off."""
    from tolerance import differences

    fast = build_simulation(_scenario(SENSORS["all"])).run()
    reference = build_simulation(_scenario(SENSORS["all"], dynamics="pinocchio")).run()
    assert fast.meta["loop"] == "compiled" and reference.meta["loop"] == "per-step"
    assert float(np.abs(fast.arrays["q"] - reference.arrays["q"]).max()) < 1e-9
    np.testing.assert_array_equal(fast.arrays["critical_pairs"], reference.arrays["critical_pairs"])
    assert differences(fast.metrics(), reference.metrics()) == []


def test_a_sensed_run_in_many_blocks_is_one_block():
    """Blocks ending every 7 steps (the progress callback), a streamed and decimated log of a small buffer: the same
    rows and metrics as one block, and as the per-step loop, the progress at the same steps."""
    sim = build_simulation(_scenario(SENSORS["all"]))
    one = sim.run()
    calls: dict[str, list] = {"fused": [], "per-step": []}
    many = sim.run(progress=lambda k, n: calls["fused"].append(k), progress_every=7)
    per_step = sim.run(progress=lambda k, n: calls["per-step"].append(k), progress_every=7, observe=_noop)
    assert calls["fused"] == calls["per-step"] and len(calls["fused"]) > 40
    for name, a in one.arrays.items():
        np.testing.assert_array_equal(a, many.arrays[name], err_msg=name)
    _compare(many, per_step)


def test_more_true_critical_points_than_columns_widen_the_log_as_the_per_step_loop():
    """Eleven spheres beside the ten links, sensed late and noisy: more critical points than the log's first eight
    columns, true and sensed; the log widens where the per-step loop's does (its true points), the run goes on."""
    base = load_scenario()
    angles = np.cumsum(base.config["robot"]["q0"])
    joints = np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.cos(angles), np.sin(angles)], axis=0)])
    obstacles = []
    for i, angle in enumerate(angles):
        centre = joints[i] + 0.5 * np.array([np.cos(angle), np.sin(angle)])
        centre += 0.3 * np.array([-np.sin(angle), np.cos(angle)])
        obstacles.append({"name": f"s{i}", "shape": "sphere", "radius": 0.1, "position": [*centre.tolist(), 0.0],
                          "motion": {"kind": "linear", "velocity": [0.0, -0.2, 0.0]}})  # fmt: skip
    sim = build_simulation(_scenario({"latency": 0.01, "noise": 0.01, "seed": 2}, obstacles, duration=0.1))
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert fused.arrays["critical_pairs"].shape[1] > 8
    _compare(fused, per_step)


def test_sensed_pairs_only_coal_measures_go_to_coal_in_both_worlds(monkeypatch):
    """A sensed box beside the arm (its pairs coal's, between two kernel calls, in the controller's world and in the
    true one): the critical pairs step for step, the joints to GJK's tolerance."""
    monkeypatch.setattr(compiled_tables, "COAL_PAIRS_LIMIT", 10_000)
    crate = {"name": "crate", "shape": "box", "position": [5.2, 1.3, 0.0], "size": [0.3, 0.3, 0.3],
             "motion": {"kind": "linear", "velocity": [-0.3, 0.0, 0.0]}}  # fmt: skip
    sim = build_simulation(_scenario(SENSORS["all"], [OBSTACLES[0], crate], duration=0.2))
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert fused.meta["loop"] == "compiled"
    pairs = [i for i, (_, other) in enumerate(fused.meta["pairs"]) if other == "crate"]
    assert np.isin(fused.arrays["critical_pairs"], pairs).any()
    np.testing.assert_array_equal(fused.arrays["critical_pairs"], per_step.arrays["critical_pairs"])
    assert np.abs(fused.arrays["q"] - per_step.arrays["q"]).max() < 5e-8
    assert np.nanmax(np.abs(fused.arrays["clearance"] - per_step.arrays["clearance"])) < 1e-7


def test_a_sensed_point_cloud_still_runs_per_step(tmp_path):
    """Point clouds stay on the per-step loop, sensed or not, and say so."""
    np.save(tmp_path / "cloud.npy", np.random.default_rng(1).uniform(-0.1, 0.1, (40, 3)))
    cloud = {"name": "cloud", "shape": "points", "file": str(tmp_path / "cloud.npy"), "position": [5.25, 1.34, 0.0],
             "radius": 0.01}  # fmt: skip
    sim = build_simulation(_scenario({"noise": 0.001}, [OBSTACLES[0], cloud], duration=0.005))
    loop, why = fused_loop(sim)
    assert loop is None and "point cloud" in why
    result = sim.run()
    assert result.meta["loop"] == "per-step" and result.meta["loop_reason"] == why


def test_a_sensed_panda_with_a_table_and_self_collision_runs_as_the_per_step_loop():
    """The Panda as capsules, a pose task, self-collision, a ball, a bar and a table top (a half-space: its plane
    moved by the noise, turned by nothing), all three sensor effects: as the per-step loop."""
    base = load_scenario("panda-pose-ball")
    extra = [{"name": "bar", "shape": "capsule", "position": [0.3, 0.0, 0.75], "rpy": [1.5708, 0.0, 0.0],
              "radius": 0.03, "length": 0.8},
             {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.05}]  # fmt: skip
    document = {**base.config, "obstacles": [*base.config["obstacles"], *extra], "sensor": SENSORS["all"],
                "robot": {**base.config["robot"], "collision": "capsules", "self_collision": True},
                "control": {**base.config["control"], "Kprox_self": 0.1},
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 0.2}}  # fmt: skip
    sim = build_simulation(scenario_from_dict(document, base_dir=base.base_dir))
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert np.nanmax(fused.arrays["n_self_critical"]) > 0 and np.nanmax(fused.arrays["n_critical"]) > 0
    for name in ("bar", "table"):
        pairs = [i for i, (_, other) in enumerate(fused.meta["pairs"]) if other == name]
        assert np.isin(fused.arrays["critical_pairs"], pairs).any(), name
    assert _differs(fused)
    _compare(fused, per_step)


def test_a_sensed_run_that_diverges_stops_both_loops_alike():
    """A kinetic-energy bound the arm exceeds some 30 steps in: the same error at the same step, the same completed
    rows (their true world included) on both loops."""
    scenario = _scenario(SENSORS["all"]).with_overrides(sim={"max_kinetic_energy": 15.3})
    errors = _diverge_both(build_simulation(scenario))
    assert str(errors[0]) == str(errors[1]) and errors[0].step == errors[1].step > 20
    _compare(errors[0].result, errors[1].result)
