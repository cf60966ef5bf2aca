"""Behaviour of the Eq. 15 controller terms."""

import numpy as np
import pytest

from pinavoid.control import PriorityController
from pinavoid.distance import Obstacle, ObstacleDistances
from pinavoid.state import RobotState
from pinavoid.strategies import ForceStrategy, NoAvoidance
from pinavoid.tasks import TaskSpacePD


def make(robot, strategy, Km=0.1):
    state = RobotState(robot, "tip", "xy")
    ctrl = PriorityController(state, TaskSpacePD(1000.0, 80.0), strategy, Kn=30.0, Km=Km, friction=0.5)
    return state, ctrl


def test_zero_error_at_rest_gives_zero_task_torque(robot, rng):
    state, ctrl = make(robot, NoAvoidance(), Km=0.0)
    q = rng.uniform(-1, 1, robot.nv)
    state.update(q, np.zeros(robot.nv))
    empty = ObstacleDistances(robot, [], 0.2).compute(state.data)
    zero = np.zeros(2)
    out = ctrl.compute(state, (state.x.copy(), zero, zero), empty)
    assert np.abs(out.tau_task).max() < 1e-9
    assert np.abs(out.tau_null).max() < 1e-9
    # then only gravity is left: τ = g(q)
    np.testing.assert_allclose(out.tau, state.nle, atol=1e-9)


def test_terms_sum_and_obstacle_term_is_task_neutral(robot):
    state, ctrl = make(robot, ForceStrategy(Ks=1000.0, Kprox=0.2))
    q = np.array([1.5707963] + [-0.4] * 9)
    dq = np.linspace(-0.3, 0.3, robot.nv)
    state.update(q, dq)
    field = ObstacleDistances(robot, [Obstacle("s", "sphere", (0.12, 0.6, 0.0), radius=0.1)], Kprox=0.2)
    query = field.compute(state.data)
    assert query.n_points >= 1
    out = ctrl.compute(state, (state.x + 0.01, np.zeros(2), np.zeros(2)), query)
    total = out.tau_task + out.tau_null + out.tau_obstacle + out.tau_bias
    np.testing.assert_allclose(out.tau, total, atol=1e-9)
    assert np.abs(out.tau_obstacle).max() > 1.0
    # the obstacle term produces no task-space acceleration
    assert np.abs(state.J @ state.H_inv @ out.tau_obstacle).max() < 1e-9 * np.abs(out.tau_obstacle).max()
    # and the task acceleration of the plant equals ẍ_c: J q̈ + J̇q̇ with q̈ = H⁻¹(τ − h − B q̇)
    ddq = state.H_inv @ (out.tau - state.nle - 0.5 * dq)
    np.testing.assert_allclose(state.J @ ddq + state.dJ_dq, out.xc_ddot, atol=1e-7)


def test_none_strategy_has_no_obstacle_torque(robot):
    state, ctrl = make(robot, NoAvoidance())
    state.update(np.array([1.5707963] + [-0.4] * 9), np.zeros(robot.nv))
    field = ObstacleDistances(robot, [Obstacle("s", "sphere", (0.12, 0.6, 0.0), radius=0.1)], Kprox=0.2)
    out = ctrl.compute(state, (state.x, np.zeros(2), np.zeros(2)), field.compute(state.data))
    assert np.all(out.tau_obstacle == 0.0)


def test_manipulability_reported_unscaled(robot):
    state, ctrl = make(robot, NoAvoidance(), Km=0.1)
    state.update(np.array([1.5707963] + [-0.4] * 9), np.zeros(robot.nv))
    out = ctrl.compute(
        state, (state.x, np.zeros(2), np.zeros(2)), ObstacleDistances(robot, [], 0.2).compute(state.data)
    )
    assert out.manipulability == pytest.approx(np.sqrt(np.linalg.det(state.J @ state.J.T)))
