"""The velocity strategies (Eq. 3-8, 14): what Eq. 6 and Eq. 8 achieve, and what singular J_F N does to them."""

import numpy as np
import pytest

from conftest import context, random_state, task_terms
from pinavoid.control import ResolvedRateController
from pinavoid.distance import Sphere, point_jacobians
from pinavoid.strategies import (
    ArtificialForces,
    AvoidanceVelocity,
    avoidance_speed,
    dls_pinv,
    generalized_inverse,
    mk_null_velocity,
    pinv_null_velocity,
)


def body_point_jacobian(robot, state, joint, local):
    p = state.data.oMi[joint].act(np.asarray(local, dtype=float))
    return point_jacobians(state.data.J, p[None], robot.support_mask(joint)[None].astype(float))[0]


@pytest.mark.parametrize("inverse", ["pinv", "consistent"])
def test_eq6_achieves_both_velocities(robot, rng, inverse):
    for _ in range(5):
        s, t, _, _ = random_state(robot, rng)
        J_F = body_point_jacobian(robot, s, 6, [0.5, 0.05, 0.0])
        J_inv = generalized_inverse(t.J, s.H_inv, inverse)
        N = np.eye(robot.nv) - J_inv @ t.J
        xe = rng.normal(size=2)
        xo = np.array([*rng.normal(size=2), 0.0])  # the planar arm moves its points in the plane only
        phi, sigma = mk_null_velocity(J_F, N, J_inv, xe, xo, damping=0.0)
        assert sigma > 0.05  # well-conditioned J_F N (8 redundant joints for a 2-D point task)
        dq = J_inv @ xe + N @ phi  # Eq. 3 with Eq. 5 = Eq. 6
        np.testing.assert_allclose(t.J @ dq, xe, atol=1e-10)
        np.testing.assert_allclose(J_F @ dq, xo, atol=1e-9)


def test_eq8_keeps_the_task_but_not_the_point_velocity(robot, rng):
    misses = []
    for _ in range(5):
        s, t, _, _ = random_state(robot, rng)
        J_F = body_point_jacobian(robot, s, 6, [0.5, 0.05, 0.0])
        J_inv = generalized_inverse(t.J, s.H_inv, "pinv")
        N = np.eye(robot.nv) - J_inv @ t.J
        xe = rng.normal(size=2)
        xo = np.array([*rng.normal(size=2), 0.0])
        phi, _ = pinv_null_velocity(J_F, xo, damping=0.0)
        dq = J_inv @ xe + N @ phi  # Eq. 8
        np.testing.assert_allclose(t.J @ dq, xe, atol=1e-10)
        misses.append(np.linalg.norm(J_F @ dq - xo) / np.linalg.norm(xo))
    assert min(misses) > 1e-3  # J_F N J_F# ẋ_o ≠ ẋ_o in general


def stretched_state(robot, eps):
    """Joints 2 and 3 at eps: links 1-3 nearly in line, the end of link 3 cannot move along their axis."""
    q = np.array([0.3, eps, eps, 0.8, -0.9, 0.7, -0.5, 0.6, -0.4, 0.5])
    return task_terms(robot, q, np.zeros(robot.nv))


def test_undamped_eq6_grows_without_bound_near_a_singular_sub_chain(robot):
    speeds, damped, sigmas, torques = [], [], [], []
    lam = 0.05
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):
        s, t = stretched_state(robot, eps)
        J_F = body_point_jacobian(robot, s, 3, [1.0, 0.0, 0.0])
        axis = s.data.oMi[3].rotation[:, 0]  # along the stretched sub-chain
        J_inv = generalized_inverse(t.J, s.H_inv, "consistent")
        N = np.eye(robot.nv) - J_inv @ t.J
        xo = 0.5 * axis  # [m/s]
        phi, sigma = mk_null_velocity(J_F, N, J_inv, np.zeros(2), xo, damping=0.0)
        phi_d, _ = mk_null_velocity(J_F, N, J_inv, np.zeros(2), xo, damping=lam)
        speeds.append(np.abs(N @ phi).max())
        damped.append(np.abs(N @ phi_d).max())
        sigmas.append(sigma)
        assert np.linalg.norm(phi_d) <= np.linalg.norm(xo) / (2 * lam) + 1e-9  # ‖(AᵀA + λ²I)⁻¹Aᵀ‖ ≤ 1/(2λ)
        assert damped[-1] <= np.linalg.norm(N, 2) * np.linalg.norm(xo) / (2 * lam)
        # the force strategy only needs J_Fᵀ: τ_o is bounded by ‖J_F‖ ‖F‖ whatever σ
        force = -1000.0 * 0.2 * axis  # Eq. 9 at contact, K_s = 1000, K_prox = 0.2
        torques.append(np.linalg.norm(J_F.T @ force))
        assert torques[-1] <= np.linalg.norm(J_F, 2) * np.linalg.norm(force) + 1e-9
    assert sigmas[-1] < 2e-3 * sigmas[0]  # σ_min(J_F N) ∝ the angles of the stretched joints
    assert speeds[-1] > 100 * speeds[0]  # ∝ 1/σ: unbounded as the sub-chain stretches
    assert damped[-1] < damped[0]  # damped: bounded, and the singular direction is filtered out
    assert max(torques) <= torques[0]  # no growth as σ → 0


def test_dls_pinv_bound_and_structural_zeros(rng):
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 0.0]])
    inv, sigma = dls_pinv(A, 0.0)
    assert sigma == pytest.approx(1e-6)  # exact zeros are structural, 1e-6 is not
    assert np.abs(inv).max() == pytest.approx(1e6)
    inv_d, _ = dls_pinv(A, 0.1)
    assert np.linalg.norm(inv_d, 2) <= 1 / (2 * 0.1) + 1e-12
    B = rng.normal(size=(3, 5))
    np.testing.assert_allclose(dls_pinv(B, 0.0)[0], np.linalg.pinv(B), atol=1e-12)  # λ = 0: Moore–Penrose


def test_avoidance_speed_profile():
    speed, alpha = avoidance_speed(np.array([0.3, 0.2, 0.1, 0.0, -0.05]), Kprox=0.2, v_max=1.0)
    np.testing.assert_allclose(speed, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(alpha, [0.0, 0.0, 0.5, 1.0, 1.0])


def test_velocity_strategy_sums_points_and_moves_away(robot):
    q = np.array([1.5707963] + [-0.4] * 9)
    ctx = context(robot, q, np.zeros(robot.nv), [Sphere("s", (0.12, 0.6, 0.0), radius=0.1)], Kprox=0.2)
    query = ctx.proximity
    assert query.n_points >= 1
    for method in ("mk", "pinv"):
        term = AvoidanceVelocity(method, v_max=1.0, damping=0.01)
        out = term.compute(ctx)
        assert out.diagnostics["max_avoid_speed"] > 0.0 and np.isfinite(out.diagnostics["min_singular_value"])
        per_point, _, _ = term.null_velocities(query, ctx.task.J, ctx.state.H_inv, np.zeros(2))
        np.testing.assert_allclose(out.value, per_point.sum(axis=0))  # Eq. 14
        # the resolved-rate step moves every critical point away from its obstacle
        from pinavoid.tasks import PositionTask

        rr = ResolvedRateController(PositionTask(robot, "tip", "xy", 1.0, 1.0), [term], Kp=0.0)
        dq, _ = rr.velocity(0.0, ctx.state, query, ctx.target)
        np.testing.assert_allclose(ctx.task.J @ dq, 0.0, atol=1e-10)
        assert np.all(np.einsum("kin,n,ki->k", query.jacobians, dq, query.normals) < 0.0)
    force = ArtificialForces(1000.0).compute(ctx)
    assert force.rate is None and np.abs(force.value).max() > 0.0


@pytest.mark.parametrize("method", ["mk", "pinv"])
def test_resolved_rate_loop_on_its_own(method):
    """Eq. 3 as a kinematic controller: integrate q̇ on the default scene without the criterion's help."""
    from pinavoid import build_simulation, load_scenario
    from pinavoid.tasks import Manipulability

    sim = build_simulation(load_scenario(), "none")  # reuse the scene's robot, obstacles and path
    state, field, path, task = sim.state, sim.distances, sim.path, sim.task
    terms = [Manipulability(task, 0.1), AvoidanceVelocity(method, v_max=1.0, damping=0.05, inverse="pinv")]
    controller = ResolvedRateController(task, terms, Kp=20.0)
    q, dt = sim.q0.copy(), 1e-3
    clearance, error = [], []
    for k in range(9000):
        state.update(q, np.zeros(state.nv))
        query = field.compute(state.data)
        target = path(k * dt)
        dq, _ = controller.velocity(k * dt, state, query, target)
        clearance.append(query.clearance)
        error.append(np.linalg.norm(target.x - task.update(state, target).x))
        q = q + dt * dq
    assert 0.0 < min(clearance) < 0.2  # the criterion drives the arm into K_prox; the strategy keeps it off
    assert max(error) < 0.03


def test_resolved_rate_takes_the_strategy_inverse(robot):
    from pinavoid.errors import ConfigError
    from pinavoid.tasks import PositionTask

    task = PositionTask(robot, "tip", "xy", 1.0, 1.0)
    term = AvoidanceVelocity("mk", v_max=1.0, damping=0.0, inverse="consistent")
    assert ResolvedRateController(task, [term]).inverse == "consistent"
    with pytest.raises(ConfigError, match=r"Eq\. 6 needs the same J#"):
        ResolvedRateController(task, [term], inverse="pinv")


def test_control_overrides_apply_to_every_strategy():
    from pinavoid import build_simulation, load_scenario

    scenario = load_scenario().with_overrides(control={"Kn": 10.0})
    assert build_simulation(scenario, "velocity-mk").controller.Kn[0] == 10.0  # [tuning.velocity-mk] Kn dropped
    assert build_simulation(load_scenario(), "velocity-mk").controller.Kn[0] == 100.0
