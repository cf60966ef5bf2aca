"""Oracle tests: each compiled kernel of the control loop against a plain NumPy / Pinocchio reference."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state
from pinavoid import _kernels as kernels
from pinavoid.control import (
    PriorityController,
    consistent_inverse,
    consistent_inverse_rate,
    null_space_projector,
)
from pinavoid.distance import Obstacle, ObstacleDistances, point_jacobians
from pinavoid.model import Robot
from pinavoid.sim import Plant
from pinavoid.state import RobotState, read_kinematic_hessian
from pinavoid.strategies import ForceStrategy, artificial_force
from pinavoid.tasks import Manipulability, TaskSpacePD


@pytest.fixture(scope="session")
def panda() -> Robot:
    """A 3-D tree with revolute and prismatic joints, from the installed example-robot-data files (no download)."""
    import example_robot_data.robots_loader as loader

    robots = Path(loader.getModelPath("panda_description")).resolve()
    return Robot(robots / "panda_description" / "urdf" / "panda.urdf", package_dirs=[str(robots.parent.parent)],
                 gravity=[0.0, 0.0, -9.81])  # fmt: skip


def panda_state(panda, rng, frame="panda_hand", task="xyz"):
    state = RobotState(panda, frame, task)
    q = pin.randomConfiguration(panda.model)
    return state.update(q, rng.uniform(-1.0, 1.0, panda.nv)), q


@pytest.mark.parametrize("which", ["planar", "panda"])
def test_closed_form_hessian_matches_pinocchio(robot, panda, rng, which):
    for _ in range(3):
        if which == "planar":
            s, _, _ = random_state(robot, rng)
        else:
            s, _ = panda_state(panda, rng)
        crit = Manipulability(s, 0.1)
        pin.computeJointKinematicHessians(s.model, s.data)
        frame_hessian = pin.getFrameKinematicHessian(s.model, s.data, s.frame_id, pin.LOCAL_WORLD_ALIGNED)
        reference = read_kinematic_hessian(frame_hessian)
        np.testing.assert_allclose(kernels.frame_jacobian_hessian(s.J6, crit._before), reference, atol=1e-12)


def test_manipulability_rate_on_a_3d_tree(panda, rng):
    s, q = panda_state(panda, rng)
    crit = Manipulability(s, 0.1)
    _, grad, rate = crit.gradient_and_rate(s)
    np.testing.assert_allclose(grad, crit.value_and_gradient(s.J, s.data)[1], atol=1e-13)
    h = 1e-5
    central = (crit.at(q + h * s.dq)[1] - crit.at(q - h * s.dq)[1]) / (2 * h)
    np.testing.assert_allclose(rate, central, rtol=1e-6, atol=1e-9)


def reference_control(state, Kp, Kv, Kn, friction, target, phi_dot, phi_ddot, tau_o):
    """Eq. 12, 13, 15 written with the NumPy formulas of pinavoid.control.consistent."""
    J, dq = state.J, state.dq
    J_bar, Lam = consistent_inverse(J, state.H_inv)
    N_bar = null_space_projector(J, J_bar)
    dJ_bar = consistent_inverse_rate(J, state.dJ, state.H_inv, state.dH, Lam)
    dx = J @ dq
    xc = TaskSpacePD(Kp, Kv).acceleration(state.x, dx, *target)
    phi = phi_ddot + Kn * (N_bar @ (phi_dot - dq))
    tau_task = state.H @ J_bar @ (xc - state.dJ_dq)
    tau_null = state.H @ N_bar @ (phi + dJ_bar @ dx)
    tau_obstacle = N_bar.T @ tau_o
    tau_bias = state.nle + friction * dq
    en_dot = N_bar @ (phi_dot - dq)
    return tau_task + tau_null + tau_obstacle + tau_bias, tau_task, tau_null, tau_obstacle, tau_bias, en_dot, xc


@pytest.mark.parametrize("which", ["planar", "panda"])
def test_priority_torques_match_the_numpy_reference(robot, panda, rng, which):
    if which == "planar":
        s, _, _ = random_state(robot, rng)
    else:
        s, _ = panda_state(panda, rng)
    n, m = s.nv, s.m
    Kp, Kv = rng.uniform(100, 1000, m), rng.uniform(10, 80, m)
    Kn, friction = rng.uniform(1, 50, n), rng.uniform(0, 1, n)
    target = (s.x + rng.normal(size=m) * 0.01, rng.normal(size=m), rng.normal(size=m))
    phi_dot, phi_ddot, tau_o = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n) * 10
    terms, xc = np.empty((6, n)), np.empty(m)
    ok = kernels.priority_torques(s.H, s.H_inv, s.J, s.dJ, s.C, s.nle, s.dq, s.x, *target, Kp, Kv, Kn, friction,
                            phi_dot, phi_ddot, tau_o, terms, xc)  # fmt: skip
    assert ok
    expected = reference_control(s, Kp, Kv, Kn, friction, target, phi_dot, phi_ddot, tau_o)
    for got, want in zip((*terms, xc), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))


def test_singular_task_is_reported(robot):
    s = RobotState(robot, "tip", "xy").update(np.zeros(robot.nv), np.zeros(robot.nv))  # stretched: J rank 1
    terms, xc = np.empty((6, robot.nv)), np.empty(2)
    z = np.zeros(robot.nv)
    ok = kernels.priority_torques(s.H, s.H_inv, s.J, s.dJ, s.C, s.nle, s.dq, s.x, s.x, np.zeros(2), np.zeros(2),
                            np.ones(2), np.ones(2), z, z, z, z, z, terms, xc)  # fmt: skip
    assert not ok
    ctrl = PriorityController(s, TaskSpacePD(1.0, 1.0), ForceStrategy(1.0, 0.2), Kn=1.0, Km=0.1)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        ctrl.compute(s, (s.x, np.zeros(2), np.zeros(2)), ObstacleDistances(robot, [], 0.2).compute(s.data))


def test_point_jacobians_and_forces_match_the_references(robot, rng):
    s, _, _ = random_state(robot, rng)
    obstacles = [
        Obstacle(f"s{i}", "sphere", (rng.uniform(0, 4), rng.uniform(-2, 2), 0.0), radius=0.3) for i in range(6)
    ]
    field = ObstacleDistances(robot, obstacles, Kprox=3.0)  # large K_prox: many critical points
    query = field.compute(s.data)
    assert query.n_points > 5
    masks = field._masks[query.pair_index]
    np.testing.assert_allclose(query.jacobians, point_jacobians(s.data.J, query.p_robot, masks), atol=1e-13)
    out = ForceStrategy(Ks=500.0, Kprox=3.0, p=1.5).compute(s, query)
    forces = artificial_force(query.point_distances, query.normals, 500.0, 3.0, 1.5)
    np.testing.assert_allclose(out.forces, forces, atol=1e-10)
    np.testing.assert_allclose(out.tau_o, np.einsum("kin,ki->n", query.jacobians, forces), atol=1e-9)
    assert out.max_force == pytest.approx(np.linalg.norm(forces, axis=1).max())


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


def test_core_runs_a_3d_arm(panda):
    """Nothing in the core is planar: the Panda tracks a 3-D path past a sphere with the force strategy."""
    from pinavoid.sim import Simulation
    from pinavoid.tasks import SplinePath

    q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8, 0.02, 0.02])
    state = RobotState(panda, "panda_hand", "xyz")
    start = state.update(q0, np.zeros(panda.nv)).x.copy()
    obstacle = Obstacle("ball", "sphere", tuple(start + np.array([0.0, 0.25, -0.25])), radius=0.08)
    distances = ObstacleDistances(panda, [obstacle], Kprox=0.15)
    controller = PriorityController(state, TaskSpacePD(400.0, 40.0), ForceStrategy(Ks=300.0, Kprox=0.15), Kn=10.0,
                                    Km=0.05, friction=0.1)  # fmt: skip
    path = SplinePath(start, start + np.array([[0.0, 0.2, 0.0], [0.1, 0.3, -0.1]]), duration=1.0)
    sim = Simulation(state, distances, controller, Plant(panda, friction=0.1), path, q0, dt=1e-3, duration=1.2)
    result = sim.run()
    m = result.metrics()
    assert m["status"] == "ok" and result.steps == 1200
    assert m["max_tracking_error_m"] < 0.01
    assert np.isfinite(m["min_clearance_m"])
    assert result.x.shape == (1200, 3)
