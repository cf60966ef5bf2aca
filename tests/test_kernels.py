"""Oracle tests: each compiled kernel of the control loop against a plain NumPy / Pinocchio reference."""

import numpy as np
import pinocchio as pin
import pytest

from conftest import context, random_state, task_terms
from pinavoid.control import (
    PriorityController,
    consistent_inverse,
    consistent_inverse_rate,
    null_space_projector,
)
from pinavoid.control._kernels import priority_torques
from pinavoid.distance import Distances, Sphere, point_jacobians
from pinavoid.model import Robot, load_example_robot
from pinavoid.sim import Plant
from pinavoid.sim._kernels import saturate
from pinavoid.state import RobotState, read_kinematic_hessian
from pinavoid.strategies import ArtificialForces, artificial_force
from pinavoid.tasks import JointRange, Manipulability, PositionTask, Posture, Target, ancestry
from pinavoid.tasks._kernels import frame_jacobian_hessian, manipulability_measure


@pytest.fixture(scope="session")
def panda() -> Robot:
    """A 3-D tree with revolute and prismatic joints (fingers not locked), from the installed example-robot-data."""
    return load_example_robot("panda", locked_joints=[], gravity=[0.0, 0.0, -9.81])


def panda_state(panda, rng, frame="panda_hand", task="xyz"):
    q = pin.randomConfiguration(panda.model)
    state, terms = task_terms(panda, q, rng.uniform(-1.0, 1.0, panda.nv), task, frame)
    return state, terms, q


@pytest.mark.parametrize("which", ["planar", "panda"])
def test_closed_form_hessian_matches_pinocchio(robot, panda, rng, which):
    for _ in range(3):
        if which == "planar":
            s, t, _, _ = random_state(robot, rng)
            frame = robot.frame_id("tip")
        else:
            s, t, _ = panda_state(panda, rng)
            frame = panda.frame_id("panda_hand")
        pin.computeJointKinematicHessians(s.model, s.data)
        frame_hessian = pin.getFrameKinematicHessian(s.model, s.data, frame, pin.LOCAL_WORLD_ALIGNED)
        reference = read_kinematic_hessian(frame_hessian)
        np.testing.assert_allclose(frame_jacobian_hessian(t.J6, ancestry(s.model)), reference, atol=1e-12)


@pytest.mark.parametrize("task", ["xyz", "pose"])
def test_manipulability_rate_on_a_3d_tree(panda, rng, task):
    s, t, q = panda_state(panda, rng)
    rows = "xyz" if task == "xyz" else None
    # undamped (singular = 0): random configurations may come near a singularity, where the criterion is damped
    crit = Manipulability(PositionTask(panda, "panda_hand", "xyz", 1.0, 1.0), 0.1, 0.0) if rows else None
    if crit is None:
        from pinavoid.tasks import PoseTask

        crit = Manipulability(PoseTask(panda, "panda_hand", 1.0, 1.0), 0.1, 0.0)
    J = t.J6[crit.rows]
    _, grad, rate = crit.gradient_and_rate(t.J6, t.dJ6, s.dq)
    np.testing.assert_allclose(grad, crit.value_and_gradient(J, s.data)[1], atol=1e-13)
    h = 1e-5
    central = (crit.at(q + h * s.dq)[1] - crit.at(q - h * s.dq)[1]) / (2 * h)
    np.testing.assert_allclose(rate, central, rtol=1e-6, atol=1e-9)


def reference_control(state, terms, task, Kn, friction, target, phi_dot, phi_ddot, tau_o):
    """Eq. 12, 13, 15 written with the NumPy formulas of pinavoid.control.consistent."""
    J, dq = terms.J, state.dq
    J_bar, Lam = consistent_inverse(J, state.H_inv)
    N_bar = null_space_projector(J, J_bar)
    dJ_bar = consistent_inverse_rate(J, terms.dJ, state.H_inv, state.dH, Lam)
    dx = J @ dq
    xc = task.acceleration(terms.e, dx, target)
    phi = phi_ddot + Kn * (N_bar @ (phi_dot - dq))
    tau_task = state.H @ J_bar @ (xc - terms.dJ @ dq)
    tau_null = state.H @ N_bar @ (phi + dJ_bar @ dx)
    tau_obstacle = N_bar.T @ tau_o
    tau_bias = state.nle + friction * dq
    en_dot = N_bar @ (phi_dot - dq)
    return tau_task + tau_null + tau_obstacle + tau_bias, tau_task, tau_null, tau_obstacle, tau_bias, en_dot, xc


@pytest.mark.parametrize("which", ["planar", "panda", "panda-pose"])
def test_priority_torques_match_the_numpy_reference(robot, panda, rng, which):
    from pinavoid.tasks import PoseTask

    if which == "planar":
        model, q, frame = robot, rng.uniform(-1.2, 1.2, robot.nv), "tip"
    else:
        model, q, frame = panda, pin.randomConfiguration(panda.model), "panda_hand"
    n = model.nv
    m = 6 if which == "panda-pose" else 2
    Kp, Kv = rng.uniform(100, 1000, m), rng.uniform(10, 80, m)
    task = PoseTask(model, frame, Kp, Kv) if m == 6 else PositionTask(model, frame, "xy", Kp, Kv)
    state = RobotState(model).update(q, rng.uniform(-1, 1, n))
    here = task.placement(q)
    R = pin.exp3(rng.normal(size=3) * 0.1) @ here.rotation if m == 6 else None
    target = Target(here.translation[task.position_rows] + rng.normal(size=task.p) * 0.01, rng.normal(size=m),
                    rng.normal(size=m), R)  # fmt: skip
    terms = task.update(state, target)
    np.testing.assert_allclose(terms.xc, task.acceleration(terms.e, terms.J @ state.dq, target), rtol=1e-12,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(terms.a, terms.xc - terms.dJ @ state.dq, rtol=1e-12, atol=1e-12)
    Kn, friction = rng.uniform(1, 50, n), rng.uniform(0, 1, n)
    phi_dot, phi_ddot, tau_o = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n) * 10
    out = np.empty((6, n))
    status = priority_torques(state.H, state.H_inv, terms.J, terms.dJ, state.C, state.nle, state.dq, terms.dx,
                              terms.a, Kn, friction, phi_dot, phi_ddot, tau_o, out, 0.0, task.p)  # fmt: skip
    assert status == 1
    expected = reference_control(state, terms, task, Kn, friction, target, phi_dot, phi_ddot, tau_o)
    for got, want in zip((*out, terms.xc), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))


def test_singular_task_is_damped_not_fatal(robot):
    """The stretched planar arm (J of rank 1): the damped task-space inertia keeps the torque finite; with the
    damping off the kernel reports the singularity and the controller raises."""
    zero = np.zeros(robot.nv)
    target = Target(np.array([10.5, 0.3]), np.zeros(2), np.zeros(2))  # out of reach, the x row singular
    ctx = context(robot, zero, zero, target=target)
    task = PositionTask(robot, "tip", "xy", 1.0, 1.0)
    damped = PriorityController(task, Kn=1.0)
    out = damped.compute(0.0, ctx.state, ctx.proximity, target)
    assert out.diagnostics["task_damped"] == 1.0
    assert np.all(np.isfinite(out.tau)) and np.abs(out.tau_task).max() > 0.0
    exact = PriorityController(task, Kn=1.0, singular=0.0)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        exact.compute(0.0, ctx.state, ctx.proximity, target)
    # away from the singularity the damped and exact laws are the same to the last bit
    q = np.array([1.5707963] + [-0.4] * 9)
    ctx = context(robot, q, zero)
    a = damped.compute(0.0, ctx.state, ctx.proximity, ctx.target).tau
    b = exact.compute(0.0, ctx.state, ctx.proximity, ctx.target).tau
    assert np.array_equal(a, b)


def test_point_jacobians_and_forces_match_the_references(robot, rng):
    _, _, q, dq = random_state(robot, rng)
    obstacles = [Sphere(f"s{i}", (rng.uniform(0, 4), rng.uniform(-2, 2), 0.0), radius=0.3) for i in range(6)]
    ctx = context(robot, q, dq, obstacles, Kprox=3.0)  # large K_prox: many critical points
    query = ctx.proximity
    assert query.n_points > 5
    field = Distances(robot, obstacles, Kprox=3.0)
    masks = field._masks[query.pair_index]
    np.testing.assert_allclose(query.jacobians, point_jacobians(ctx.state.data.J, query.p_robot, masks), atol=1e-13)
    out = ArtificialForces(Ks=500.0, p=1.5).compute(ctx)
    forces = artificial_force(query.point_distances, query.normals, 500.0, 3.0, 1.5)
    np.testing.assert_allclose(out.forces, forces, atol=1e-10)
    np.testing.assert_allclose(out.value, np.einsum("kin,ki->n", query.jacobians, forces), atol=1e-9)
    assert out.diagnostics["max_force"] == pytest.approx(np.linalg.norm(forces, axis=1).max())


def test_rk4_kernels_match_a_numpy_rk4(robot, rng):
    plant = Plant(robot, friction=rng.uniform(0, 1, robot.nv))
    q, dq, tau = rng.uniform(-1, 1, robot.nv), rng.uniform(-1, 1, robot.nv), rng.normal(size=robot.nv) * 50
    h = 1e-3
    f = plant.acceleration
    a1 = f(q, dq, tau)
    a2 = f(q + h / 2 * dq, dq + h / 2 * a1, tau)
    a3 = f(q + h / 2 * (dq + h / 2 * a1), dq + h / 2 * a2, tau)
    a4 = f(q + h * (dq + h / 2 * a2), dq + h * a3, tau)
    v2, v3, v4 = dq + h / 2 * a1, dq + h / 2 * a2, dq + h * a3
    q_ref = q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4)
    dq_ref = dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    q_new, dq_new = plant.step(q, dq, tau, h)
    np.testing.assert_allclose(q_new, q_ref, atol=1e-14)
    np.testing.assert_allclose(dq_new, dq_ref, atol=1e-11)


def test_smallest_eigenvalue_matches_lapack(rng):
    """The Jacobi eigenvalue of the singularity measure against np.linalg.eigvalsh: well- and ill-conditioned,
    rank-deficient and 1×1 symmetric matrices up to 6×6."""
    from pinavoid._jit import smallest_eigenvalue

    for m in range(1, 7):
        for trial in range(100):
            X = rng.standard_normal((m, m + trial % 3 - (trial % 5 == 0)))  # rank m − 1 now and then
            A = X @ X.T
            if trial % 4 == 1:
                A[:, 0] *= 1e-5
                A[0, :] *= 1e-5
            expected = np.linalg.eigvalsh(A)[0]
            assert smallest_eigenvalue(A) == pytest.approx(expected, abs=1e-13 * max(1.0, np.abs(A).max()))


def test_a_run_without_the_jit():
    """NUMBA_DISABLE_JIT=1 (to debug the kernels in Python) still runs: the warm-up reads no compile statistics."""
    import os
    import subprocess
    import sys

    code = ("from pinavoid import build_simulation, load_scenario\n"
            "scene = load_scenario('paper-fig2').with_overrides(sim={'duration': 0.003})\n"
            "m = build_simulation(scene).run().metrics()\n"
            "print(m['status'], m['steps'])")  # fmt: skip
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ok", "3"]


# the laws' NumPy versions, kept here as the oracles of the one kernel both paths call
def posture_reference(q, dq, q_ref, K):
    return K * (q_ref - q), -K * dq


def joint_range_reference(q, dq, lower, upper, K):
    middle, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    return -K * (q - middle) / half, -K * dq / half


def test_joint_space_criteria_are_their_numpy_laws(robot, rng):
    """Posture (scalar and per-joint gains, as they are at the call) and joint range, as the term objects compute
    them per step (through the kernels the compiled loop calls), against the laws in NumPy."""
    n = robot.nv
    lower, upper = -rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 3.0, n)
    posture, joint_range = Posture(rng.normal(size=n), 2.0), JointRange(lower, upper, 0.7)
    for _ in range(10):
        q, dq = rng.uniform(-3.0, 3.0, n), rng.normal(size=n)
        ctx = context(robot, q, dq)
        for K in (2.0, rng.uniform(0.0, 5.0, n)):
            posture.K = K
            out = posture.compute(ctx)
            for got, expected in zip((out.value, out.rate), posture_reference(q, dq, posture.q_ref, K), strict=True):
                np.testing.assert_allclose(got, expected, rtol=1e-15, atol=1e-15)
        out = joint_range.compute(ctx)
        for got, expected in zip((out.value, out.rate), joint_range_reference(q, dq, lower, upper, 0.7), strict=True):
            np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-15)


def test_saturation_and_the_manipulability_measure_are_their_numpy_laws(robot, rng):
    limit = rng.uniform(1.0, 10.0, 7)
    for _ in range(20):
        tau = rng.normal(scale=10.0, size=7)
        np.testing.assert_array_equal(saturate(tau, limit, np.empty(7)), np.clip(tau, -limit, limit))
    tau = np.array([np.nan, 20.0, -20.0, 0.5, np.inf, -np.inf, 0.0])
    got = saturate(tau, limit, np.empty(7))
    assert np.isnan(got[0])  # a NaN is reported, not saturated away
    np.testing.assert_array_equal(got[1:], np.clip(tau[1:], -limit[1:], limit[1:]))
    plant = Plant(robot, effort_limit=np.full(robot.nv, 3.0))
    np.testing.assert_array_equal(plant.applied(np.linspace(-9.0, 9.0, robot.nv)),
                                  np.clip(np.linspace(-9.0, 9.0, robot.nv), -3.0, 3.0))  # fmt: skip
    for _ in range(10):
        _, terms, _, _ = random_state(robot, rng)
        J = terms.J
        expected = np.sqrt(max(np.linalg.det(J @ J.T), 0.0))
        assert manipulability_measure(J) == pytest.approx(expected, rel=1e-12, abs=1e-12 * max(1.0, np.abs(J).max()))
    assert manipulability_measure(np.zeros((2, 4))) == 0.0  # at a singularity
