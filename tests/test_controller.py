"""Behaviour of the Eq. 15 controller and its terms."""

import numpy as np
import pytest

from conftest import context
from pinavoid.control import PriorityController
from pinavoid.distance import Sphere
from pinavoid.limits import JointLimitTorque
from pinavoid.strategies import ArtificialForces
from pinavoid.tasks import Manipulability, PositionTask, Posture, Target

SPHERE = [Sphere("s", (0.12, 0.6, 0.0), radius=0.1)]
BENT = np.array([1.5707963] + [-0.4] * 9)


def make(robot, Km=0.1, torque_terms=(), null_terms=()):
    task = PositionTask(robot, "tip", "xy", 1000.0, 80.0)
    criteria = [Manipulability(task, Km)] if Km > 0 else []
    return PriorityController(task, [*criteria, *null_terms], list(torque_terms), Kn=30.0, friction=0.5)


def test_zero_error_at_rest_gives_zero_task_torque(robot, rng):
    ctrl = make(robot, Km=0.0)
    ctx = context(robot, rng.uniform(-1, 1, robot.nv), np.zeros(robot.nv))
    out = ctrl.compute(0.0, ctx.state, ctx.proximity, ctx.target)
    assert np.abs(out.tau_task).max() < 1e-9
    assert np.abs(out.tau_null).max() < 1e-9
    # then only gravity is left: τ = g(q)
    np.testing.assert_allclose(out.tau, ctx.state.nle, atol=1e-9)


def test_terms_sum_and_obstacle_term_is_task_neutral(robot):
    ctrl = make(robot, torque_terms=[ArtificialForces(Ks=1000.0)])
    dq = np.linspace(-0.3, 0.3, robot.nv)
    ctx = context(robot, BENT, dq, SPHERE, Kprox=0.2)
    assert ctx.proximity.n_points >= 1
    target = ctx.target._replace(x=ctx.task.x + 0.01)
    out = ctrl.compute(0.0, ctx.state, ctx.proximity, target)
    total = out.tau_task + out.tau_null + out.tau_obstacle + out.tau_bias
    np.testing.assert_allclose(out.tau, total, atol=1e-9)
    assert np.abs(out.tau_obstacle).max() > 1.0
    J, H_inv = out.task.J, ctx.state.H_inv
    # the obstacle term produces no task-space acceleration
    assert np.abs(J @ H_inv @ out.tau_obstacle).max() < 1e-9 * np.abs(out.tau_obstacle).max()
    # and the task acceleration of the plant equals ẍ_c: J q̈ + J̇q̇ with q̈ = H⁻¹(τ − h − B q̇)
    ddq = H_inv @ (out.tau - ctx.state.nle - 0.5 * dq)
    np.testing.assert_allclose(J @ ddq + out.task.dJ @ dq, out.xc_ddot, atol=1e-7)
    # each term is reported: its τ_o before the projection, the forces on the critical points
    np.testing.assert_allclose(out.terms["obstacle_forces"].value, np.einsum("kin,ki->n", ctx.proximity.jacobians,
                                                                             out.forces))  # fmt: skip


def test_no_torque_term_gives_no_obstacle_torque(robot):
    ctrl = make(robot)
    ctx = context(robot, BENT, np.zeros(robot.nv), SPHERE, Kprox=0.2)
    out = ctrl.compute(0.0, ctx.state, ctx.proximity, ctx.target)
    assert np.all(out.tau_obstacle == 0.0)
    assert list(out.terms) == ["manipulability"]


def test_manipulability_reported_unscaled(robot):
    for Km in (0.1, 0.0):
        ctrl = make(robot, Km=Km)
        ctx = context(robot, BENT, np.zeros(robot.nv))
        out = ctrl.compute(0.0, ctx.state, ctx.proximity, ctx.target)
        J = out.task.J
        assert out.diagnostics["manipulability"] == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)))


def test_null_space_terms_are_summed_and_each_reported(robot, rng):
    task = PositionTask(robot, "tip", "xy", 1000.0, 80.0)
    q_ref = BENT + 0.2
    terms = [Manipulability(task, 0.1), Posture(q_ref, 2.0)]
    ctrl = PriorityController(task, terms, Kn=30.0)
    dq = rng.uniform(-0.5, 0.5, robot.nv)
    ctx = context(robot, BENT, dq)
    out = ctrl.compute(0.0, ctx.state, ctx.proximity, ctx.target)
    np.testing.assert_allclose(out.terms["posture"].value, 2.0 * (q_ref - BENT))
    np.testing.assert_allclose(out.terms["posture"].rate, -2.0 * dq)
    np.testing.assert_allclose(out.phi_dot, out.terms["manipulability"].value + out.terms["posture"].value)


def test_joint_limit_torque_pushes_inside_through_the_null_space(robot):
    lower, upper = robot.lower.copy(), robot.upper.copy()
    lower[3], upper[5] = BENT[3] - 0.05, BENT[5] + 0.02  # joint 4 near its lower limit, joint 6 near its upper
    term = JointLimitTorque(lower, upper, K=200.0, margin=0.1)
    ctx = context(robot, BENT, np.zeros(robot.nv))
    tau = term.compute(ctx).value
    assert tau[3] == pytest.approx(200.0 * 0.05) and tau[5] == pytest.approx(-200.0 * 0.08)
    assert np.count_nonzero(tau) == 2
    out = make(robot, Km=0.0, torque_terms=[term]).compute(0.0, ctx.state, ctx.proximity, ctx.target)
    assert np.abs(out.task.J @ ctx.state.H_inv @ out.tau_obstacle).max() < 1e-9 * np.abs(tau).max()


def test_controller_without_a_target_reads_its_reference(robot):
    task = PositionTask(robot, "tip", "xy", 1000.0, 80.0)
    ctx = context(robot, BENT, np.zeros(robot.nv))
    goal = Target(ctx.task.x + 0.05, np.zeros(2), np.zeros(2))
    ctrl = PriorityController(task, Kn=30.0, reference=lambda t: goal)
    a = ctrl.compute(1.0, ctx.state, ctx.proximity).tau
    b = ctrl.compute(1.0, ctx.state, ctx.proximity, goal).tau
    assert np.array_equal(a, b)
