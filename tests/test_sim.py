"""The plant's integrator, divergence handling and the closed-loop runs on the default scene."""

import numpy as np
import pytest

from pinavoid import SimulationDiverged, build_simulation, load_scenario
from pinavoid.model import Robot, resolve_urdf
from pinavoid.sim import Plant


def energy_drift(plant, dt, duration=1.0):
    q, dq = np.array([1.2] + [-0.3] * 9), np.zeros(10)
    e0 = plant.energy(q, dq)
    worst = 0.0
    for _ in range(round(duration / dt)):
        q, dq = plant.step(q, dq, np.zeros(10), dt)
        worst = max(worst, abs(plant.energy(q, dq) - e0))
    return worst


def test_rk4_conserves_energy_with_fourth_order_convergence():
    robot = Robot(resolve_urdf("planar10"), gravity=[0.0, -9.81, 0.0])
    plant = Plant(robot, friction=0.0, integrator="rk4")
    coarse, fine = energy_drift(plant, 2e-3), energy_drift(plant, 1e-3)
    assert fine < 1e-3  # [J], over a free fall of the whole arm (hundreds of J exchanged)
    assert coarse / fine > 10.0  # 2^4 = 16 for a fourth-order method
    euler = energy_drift(Plant(robot, friction=0.0, integrator="semi-implicit-euler"), 1e-3)
    assert euler > 10 * fine


def test_friction_dissipates():
    robot = Robot(resolve_urdf("planar10"), gravity=[0.0, -9.81, 0.0])
    plant = Plant(robot, friction=0.5)
    q, dq = np.array([1.2] + [-0.3] * 9), np.zeros(10)
    e0 = plant.energy(q, dq)
    for _ in range(500):
        q, dq = plant.step(q, dq, np.zeros(10), 1e-3)
    assert plant.energy(q, dq) < e0 - 1.0


def test_divergence_stops_with_partial_result():
    scenario = load_scenario().with_overrides(control={"dt": 0.05}, sim={"duration": 5.0})
    with pytest.raises(SimulationDiverged) as info:
        build_simulation(scenario).run()
    partial = info.value.result
    assert partial is not None and partial.meta["status"] == "diverged"
    assert 0 < partial.steps < 100
    assert np.all(np.isfinite(partial.q)) and np.all(np.isfinite(partial.tau))
    assert partial.metrics()["steps"] == partial.steps


@pytest.mark.parametrize("strategy", ["force", "velocity-mk", "velocity-pinv"])
def test_every_strategy_avoids_and_tracks(paper_runs, strategy):
    result = paper_runs[strategy]
    m = result.metrics()
    assert m["status"] == "ok" and result.steps == 9000
    assert m["min_clearance_m"] > 0.0
    assert m["contact_steps"] == 0
    assert m["max_tracking_error_m"] < 0.03
    assert m["proximity_steps"] > 0  # the obstacles were met, not just missed
    if strategy == "force":
        assert np.abs(result.tau_obstacle).max() > 1.0
        assert np.all(np.isnan(result.min_singular_value))
    else:  # velocity strategies act through φ̇, never through τ_o
        assert np.all(result.tau_obstacle == 0.0)
        assert m["max_avoid_speed_m_s"] > 0.0 and m["min_singular_value"] > 0.0


def test_velocity_strategies_use_their_tuned_null_space_gain():
    scenario = load_scenario()
    assert build_simulation(scenario, "velocity-mk").controller.Kn[0] == 100.0
    assert build_simulation(scenario, "force").controller.Kn[0] == 30.0


def test_none_strategy_penetrates(paper_runs):
    m = paper_runs["none"].metrics()
    assert m["min_clearance_m"] < 0.0
    assert m["max_tracking_error_m"] < 0.03
    assert np.all(paper_runs["none"].tau_obstacle == 0.0)


def test_trajectory_rows_are_consistent(paper_runs):
    r = paper_runs["force"]
    a = r.arrays
    np.testing.assert_allclose(a["tau"], a["tau_task"] + a["tau_null"] + a["tau_obstacle"] + a["tau_bias"], atol=1e-8)
    np.testing.assert_allclose(np.diff(a["t"]), 1e-3)
    # every pair within K_prox is logged: below K_prox the clearance is the smallest logged critical distance
    logged = np.where(a["critical_pairs"] >= 0, a["critical_distances"], np.inf).min(axis=1)
    near = a["clearance"] < r.meta["Kprox_m"]
    assert near.any() and not near.all()
    np.testing.assert_array_equal(a["clearance"][near], logged[near])
    assert np.all(np.isinf(logged[~near])) and np.all(a["n_critical"] == (a["critical_pairs"] >= 0).sum(axis=1))
    assert a["xd"][0] == pytest.approx(a["x"][0])  # the path starts at the task frame at q0


def test_interrupted_run_keeps_completed_steps():
    sim = build_simulation(load_scenario().with_overrides(sim={"duration": 1.0}))

    def stop(done, total):
        if done >= 300:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sim.run(progress=stop, progress_every=100)
    partial = sim.partial_result
    assert partial is not None and partial.meta["status"] == "interrupted"
    assert partial.steps == 300  # progress(300) comes after step 299: rows 0..299 are complete, and kept
    assert np.all(np.isfinite(partial.tau))


def test_a_run_whose_log_cannot_fit_is_refused_up_front(tmp_path, capsys, monkeypatch):
    """sim.duration = 1e7 s at 1 ms: 1e10 steps, ~17 TiB of log in memory (Simulation.run) and ~11 TiB on disk
    (pinavoid run streams it): ConfigError / exit 2 and one line naming sim.duration, nothing allocated or written."""
    import shutil
    from types import SimpleNamespace

    from pinavoid import ConfigError
    from pinavoid.cli import main
    from pinavoid.scenarios.loader import BUILTIN_DIR

    text = (BUILTIN_DIR / "paper-fig2.toml").read_text()
    assert "duration = 9.0" in text
    scene = tmp_path / "long.toml"
    scene.write_text(text.replace("duration = 9.0", "duration = 1e7", 1))
    with pytest.raises(ConfigError, match="GiB of memory") as info:
        build_simulation(load_scenario(str(scene))).run()
    assert info.value.field == "sim.duration"
    monkeypatch.setattr(shutil, "disk_usage", lambda path: SimpleNamespace(total=2**40, used=0, free=2**40))
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sim.duration" in err[0] and "GiB of disk" in err[0], err
    assert not (tmp_path / "out").exists()
    sim = build_simulation(load_scenario("paper-fig2"))
    assert sim.log_bytes(1000) == 1000 * sim.log_bytes(1) and sim.log_bytes() == sim.steps * sim.log_bytes(1)
