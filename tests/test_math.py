"""Property tests of the mathematics, each derivative against central finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state, task_terms
from pinavoid.control import consistent_inverse, consistent_inverse_rate
from pinavoid.distance import point_jacobians
from pinavoid.linalg import ClampedCubic, small_inverse
from pinavoid.state import read_kinematic_hessian
from pinavoid.tasks import Manipulability, PositionTask

EPS = 1e-6


def test_null_space_annihilates_task(robot, rng):
    for _ in range(5):
        s, t, _, _ = random_state(robot, rng)
        J_bar, _ = consistent_inverse(t.J, s.H_inv)
        N_bar = np.eye(robot.nv) - J_bar @ t.J
        assert np.abs(t.J @ N_bar).max() < 1e-10
        assert np.abs(t.J @ J_bar - np.eye(2)).max() < 1e-10
        tau = rng.normal(size=robot.nv) * 100
        # dynamic consistency: N̄ᵀτ gives no task-space acceleration
        assert np.abs(t.J @ s.H_inv @ N_bar.T @ tau).max() < 1e-8 * np.abs(tau).max()
        assert np.abs(N_bar @ N_bar - N_bar).max() < 1e-10


def test_dJ_and_dH_match_finite_differences(robot, rng):
    s, t, q, dq = random_state(robot, rng, "xyz")
    plus, tp = task_terms(robot, q + EPS * dq, dq, "xyz")
    minus, tm = task_terms(robot, q - EPS * dq, dq, "xyz")
    np.testing.assert_allclose(t.dJ, (tp.J - tm.J) / (2 * EPS), atol=1e-7)
    np.testing.assert_allclose(s.dH, (plus.H - minus.H) / (2 * EPS), atol=1e-6)
    # J̇q̇ is the classical acceleration of the task frame at q̈ = 0
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, dq, np.zeros(robot.nv))
    acc = pin.getFrameClassicalAcceleration(robot.model, data, robot.frame_id("tip"), pin.LOCAL_WORLD_ALIGNED).linear
    np.testing.assert_allclose(t.dJ @ dq, acc, atol=1e-10)


def test_task_position_and_jacobian(robot, rng):
    _, t, q, _ = random_state(robot, rng)
    for k in range(robot.nv):
        e = np.zeros(robot.nv)
        e[k] = EPS
        xp = task_terms(robot, q + e, e)[1].x
        xm = task_terms(robot, q - e, e)[1].x
        np.testing.assert_allclose(t.J[:, k], (xp - xm) / (2 * EPS), atol=1e-8)


def test_kinematic_hessian_layout(robot, rng):
    s, _, q, _ = random_state(robot, rng)
    pin.computeJointKinematicHessians(robot.model, s.data)
    hess = read_kinematic_hessian(
        pin.getFrameKinematicHessian(robot.model, s.data, robot.frame_id("tip"), pin.LOCAL_WORLD_ALIGNED)
    )
    for k in range(robot.nv):
        e = np.zeros(robot.nv)
        e[k] = EPS
        Jp = task_terms(robot, q + e, e, "xyz")[1].J
        Jm = task_terms(robot, q - e, e, "xyz")[1].J
        np.testing.assert_allclose(hess[:3, :, k], (Jp - Jm) / (2 * EPS), atol=1e-7)


def test_consistent_inverse_rate(robot, rng):
    s, t, q, dq = random_state(robot, rng)

    def jbar(qq):
        state, terms = task_terms(robot, qq, dq)
        return consistent_inverse(terms.J, state.H_inv)[0]

    _, Lam = consistent_inverse(t.J, s.H_inv)
    analytic = consistent_inverse_rate(t.J, t.dJ, s.H_inv, s.dH, Lam)
    numeric = (jbar(q + EPS * dq) - jbar(q - EPS * dq)) / (2 * EPS)
    np.testing.assert_allclose(analytic, numeric, atol=1e-6 * np.abs(numeric).max())


def test_manipulability_gradient_and_rate(robot, rng):
    s, t, q, dq = random_state(robot, rng)
    crit = Manipulability(PositionTask(robot, "tip", "xy", 1.0, 1.0), Km=0.1)
    p, grad, rate = crit.gradient_and_rate(t.J6, t.dJ6, dq)  # closed form
    assert p == pytest.approx(0.1 * np.sqrt(np.linalg.det(t.J @ t.J.T)))
    numeric = np.array([(crit.at(q + EPS * e)[0] - crit.at(q - EPS * e)[0]) / (2 * EPS) for e in np.eye(robot.nv)])
    np.testing.assert_allclose(grad, numeric, atol=1e-7)
    np.testing.assert_allclose(grad, crit.value_and_gradient(t.J, s.data)[1], atol=1e-12)  # Pinocchio's Hessian
    # d∇p/dt = ∇²p q̇ against a central difference of ∇p along the motion
    h = 1e-5
    central = (crit.at(q + h * dq)[1] - crit.at(q - h * dq)[1]) / (2 * h)
    np.testing.assert_allclose(rate, central, rtol=1e-6, atol=1e-8)
    rest = task_terms(robot, q, np.zeros(robot.nv))[1]
    at_rest = crit.gradient_and_rate(rest.J6, rest.dJ6, np.zeros(robot.nv))
    assert np.all(at_rest[2] == 0.0)


def test_point_jacobian_matches_motion_of_a_body_point(robot, rng):
    s, _, q, dq = random_state(robot, rng)
    model, data = robot.model, s.data
    joint = 7
    local = np.array([0.3, 0.04, 0.0])  # a point fixed to link 7
    p_world = data.oMi[joint].act(local)
    J = point_jacobians(data.J, p_world[None], robot.support_mask(joint)[None].astype(float))[0]
    d2 = model.createData()

    def world(qq):
        pin.forwardKinematics(model, d2, qq)
        return d2.oMi[joint].act(local)

    numeric = (world(q + EPS * dq) - world(q - EPS * dq)) / (2 * EPS)
    np.testing.assert_allclose(J @ dq, numeric, atol=1e-8)
    assert np.all(J[:, 7:] == 0.0)  # joints 8-10 do not move link 7


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_small_inverse(rng, m):
    A = rng.normal(size=(m, m)) + 3 * np.eye(m)
    inv, det = small_inverse(A)
    np.testing.assert_allclose(inv, np.linalg.inv(A), atol=1e-12)
    assert det == pytest.approx(np.linalg.det(A))
    with pytest.raises(np.linalg.LinAlgError):
        small_inverse(np.zeros((m, m)))


@pytest.mark.parametrize("points", [2, 3, 4, 9])
@pytest.mark.parametrize("shape", [(), (3,)])
def test_clamped_cubic_is_scipys_clamped_spline(rng, points, shape):
    """ClampedCubic (the paths' and waypoints' splines, so a run need not import SciPy's interpolate) against SciPy's
    CubicSpline(bc_type="clamped"): coefficients, each derivative inside, at the knots and extended beyond the ends,
    and the output shapes of a scalar and an array time; zero slope at both ends, C² at the inner knots."""
    from scipy.interpolate import CubicSpline

    knots = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 2.0, points - 1))])
    values = rng.normal(size=(points, *shape))
    ours, theirs = ClampedCubic(knots, values), CubicSpline(knots, values, bc_type="clamped", axis=0)
    scale = float(np.max(np.abs(theirs.c)))
    np.testing.assert_allclose(ours.c, theirs.c, rtol=1e-10, atol=1e-12 * scale)
    t = np.concatenate([np.linspace(-0.3, knots[-1] + 0.3, 41), knots])
    for nu in range(4):
        np.testing.assert_allclose(ours(t, nu), theirs(t, nu), rtol=1e-10, atol=1e-10 * scale)
        assert np.shape(ours(0.7, nu)) == np.shape(theirs(0.7, nu)) == shape
        assert ours(t, nu).shape == theirs(t, nu).shape
    np.testing.assert_allclose(ours(knots), values, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(ours(knots[[0, -1]], 1), 0.0, atol=1e-12 * scale)
    if points > 2:
        inner, eps = knots[1:-1], 1e-7
        for nu in (0, 1, 2):
            np.testing.assert_allclose(ours(inner - eps, nu), ours(inner + eps, nu), rtol=0, atol=1e-5 * scale)
    with pytest.raises(ValueError, match="increasing knots"):
        ClampedCubic([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="derivative order"):
        ours(0.5, 4)
