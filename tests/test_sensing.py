"""What the controller senses (rate, latency, noise) and the controller in a loop of one's own."""

import numpy as np
import pinocchio as pin
import pytest

from pinavoid import build_simulation, load_scenario
from pinavoid.control import AvoidanceController
from pinavoid.distance import Linear, ObstacleState, Sensor, Sphere
from pinavoid.errors import ConfigError


def test_sensor_samples_late_and_noisy_but_reproducibly():
    ball = Sphere("ball", (0.0, 0.0, 0.0), radius=0.1, motion=Linear([1.0, 0.0, 0.0]))
    sensor = Sensor([ball], rate=50.0, latency=0.03)
    assert sensor.sample_time(0.0) == 0.0 and sensor.sample_time(0.05) == pytest.approx(0.02)
    assert sensor.sample_time(0.069) == pytest.approx(0.02) and sensor.sample_time(0.071) == pytest.approx(0.04)
    np.testing.assert_allclose(sensor.measure(0.071)[0].position, [0.04, 0.0, 0.0])  # where it was 31 ms ago
    noisy = Sensor([ball], noise=0.01, seed=3)
    a, b = noisy.measure(0.5)[0].position, Sensor([ball], noise=0.01, seed=3).measure(0.5)[0].position
    np.testing.assert_array_equal(a, b)  # the same seed, the same noise
    samples = np.array([noisy.measure(k * 1e-3)[0].position - [k * 1e-3, 0.0, 0.0] for k in range(2000)])
    assert samples.std() == pytest.approx(0.01, rel=0.1) and abs(samples.mean()) < 1e-3
    assert Sensor([ball]).perfect and not noisy.perfect


def test_clearance_degrades_with_latency():
    """The ball thrown across the arm: the controller sees where it was 0, 33 and 100 ms ago."""
    clearances = []
    for latency in (0.0, 0.033, 0.1):
        scenario = load_scenario("moving-obstacle").with_overrides(sensor={"latency": latency, "rate": 100.0})
        result = build_simulation(scenario).run()
        clearances.append(result.metrics()["min_clearance_m"])
        if latency:  # the logged clearance is the true one; the controller's view lags behind
            assert np.any(result.sensed_clearance != result.clearance)
    assert clearances[0] > clearances[1] > 0.0 > clearances[2]


def test_the_controller_in_a_loop_of_ones_own_is_the_simulators():
    scenario = load_scenario("moving-obstacle")
    sim = build_simulation(scenario)
    sim.steps = 1500
    reference = sim.run()
    controller = AvoidanceController.from_scenario(scenario)
    q, dq = sim.q0.copy(), np.zeros(sim.state.nv)
    for k in range(1500):  # what a user writes around a plant of their own (here pinavoid's)
        t = k * sim.dt
        np.testing.assert_allclose(q, reference.q[k], rtol=0.0, atol=1e-9)
        tau = controller.step(t, q, dq)
        np.testing.assert_allclose(tau, reference.tau[k], rtol=1e-9, atol=1e-6)
        q, dq = sim.plant.step(q, dq, tau, sim.dt, t)
    # the obstacles as sensed, as poses: a ball parked far away gives no obstacle torque
    far = pin.SE3(np.eye(3), np.array([0.0, 50.0, 0.0]))
    tau = controller.step(0.0, sim.q0, np.zeros(10), [far])
    assert controller.last is not None and controller.last.terms["obstacle_forces"].value.any() == np.False_
    state = ObstacleState(np.array([2.6, 3.3, 0.0]), np.eye(3), np.array([0.0, -1.2, 0.0]), np.zeros(3))
    controller.step(0.0, sim.q0, np.zeros(10), [state])
    assert np.abs(controller.last.terms["obstacle_forces"].value).max() > 0.0  # within K_prox of link 5
    with pytest.raises(ConfigError, match="expected 10 finite joint positions"):
        controller.step(0.0, sim.q0[:5], np.zeros(10))
    with pytest.raises(ConfigError, match="expected 1 obstacle states, got 2"):
        controller.step(0.0, sim.q0, np.zeros(10), [far, far])
    assert np.all(np.isfinite(tau))


def test_obstacles_sensed_once_do_not_stay_where_they_were_sensed():
    """A static obstacle given as sensed for one step is back where the scenario puts it on the next."""
    scenario = load_scenario("contact-start")
    sim = build_simulation(scenario)
    controller = AvoidanceController.from_scenario(scenario)
    zero = np.zeros(sim.state.nv)
    before = controller.step(0.0, sim.q0, zero).copy()
    controller.step(0.0, sim.q0, zero, [pin.SE3(np.eye(3), np.array([0.0, 50.0, 0.0]))])
    assert not controller.last.terms["obstacle_forces"].value.any()
    np.testing.assert_allclose(controller.step(0.0, sim.q0, zero), before, rtol=1e-12, atol=1e-12)
    assert controller.last.terms["obstacle_forces"].value.any()


def test_a_reset_controller_starts_again():
    """The tactile skin remembers its touches; after reset() the same inputs give the first run's torques."""
    scenario = load_scenario("contact-start")
    sim = build_simulation(scenario, "tactile")
    controller = AvoidanceController.from_scenario(scenario, "tactile")
    q, dq = sim.q0.copy(), np.zeros(sim.state.nv)
    first = [controller.step(k * sim.dt, q, dq).copy() for k in range(50)]
    assert not np.allclose(first[0], first[-1])  # the speed grew with the touch
    assert controller.step(50 * sim.dt, q, dq) is not None and controller.last is not None
    controller.reset()
    assert controller.last is None
    again = [controller.step(k * sim.dt, q, dq).copy() for k in range(50)]
    np.testing.assert_allclose(again, first, rtol=1e-12, atol=1e-12)
