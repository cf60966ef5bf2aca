"""Distances against analytic capsule/segment–sphere results, through contact."""

import itertools

import numpy as np
import pinocchio as pin
import pytest

from conftest import context
from pinavoid.distance import Box, Capsule, Cylinder, Distances, Halfspace, Sphere
from pinavoid.state import RobotState
from pinavoid.strategies import ArtificialForces


def segment_point_distance(a, b, p):
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(a + t * (b - a) - p)


def link_segments(robot, data):
    pin.updateFramePlacements(robot.model, data)
    pts = [data.oMi[j].translation for j in range(1, robot.model.njoints)]
    pts.append(data.oMf[robot.frame_id("tip")].translation)
    return list(itertools.pairwise(pts))


def test_capsule_sphere_distances_are_analytic(robot, rng):
    centre = np.array([2.0, 1.5, 0.0])
    field = Distances(robot, [Sphere("s", tuple(centre), radius=0.25)], Kprox=0.2)
    state = RobotState(robot)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, robot.nv)
        state.update(q, np.zeros(robot.nv))
        query = field.compute(state.data)
        expected = [segment_point_distance(a, b, centre) - 0.05 - 0.25 for a, b in link_segments(robot, state.data)]
        np.testing.assert_allclose(query.distances, expected, atol=1e-9)
        assert query.clearance == pytest.approx(min(expected))
        near = [i for i, d in enumerate(expected) if d < 0.2]
        assert list(query.pair_index) == near


def test_critical_points_through_contact(robot):
    # link 1 lies on the x axis from 0 to 1 m: put a sphere across it, then move it up through contact
    zero = np.zeros(robot.nv)
    for y, expected in [(0.5, 0.2), (0.31, 0.01), (0.30, 0.0), (0.2, -0.1), (0.0, -0.3)]:
        ctx = context(robot, zero, zero, [Sphere("s", (0.5, y, 0.0), radius=0.25)], Kprox=0.25)
        query = ctx.proximity
        assert query.distances[0] == pytest.approx(expected, abs=1e-9)
        if y > 0.0:  # normal from the link towards the obstacle, whatever the sign of the distance
            k = list(query.pair_index).index(0)
            np.testing.assert_allclose(query.normals[k], [0.0, 1.0, 0.0], atol=1e-9)
        assert np.all(np.isfinite(query.normals)) and np.all(np.isfinite(query.jacobians))
        forces = ArtificialForces(Ks=1000.0).compute(ctx)
        assert np.all(np.isfinite(forces.value))
        assert np.all(np.einsum("ki,ki->k", forces.forces, query.normals) < 0.0)  # pushes the link away


def test_points_beyond_Kprox_give_no_torque(robot):
    zero = np.zeros(robot.nv)
    ctx = context(robot, zero, zero, [Sphere("s", (0.5, 0.46, 0.0), radius=0.2)], Kprox=0.2)
    query = ctx.proximity
    assert query.distances.min() == pytest.approx(0.21)
    assert query.n_points == 0
    out = ArtificialForces(Ks=1000.0).compute(ctx)
    assert np.all(out.value == 0.0)


def test_force_law_eq9(robot):
    from pinavoid.strategies import artificial_force

    n = np.array([[0.0, 1.0, 0.0]])
    np.testing.assert_allclose(artificial_force(np.array([0.05]), n, 1000.0, 0.2, 1.0), [[0.0, -150.0, 0.0]])
    np.testing.assert_allclose(artificial_force(np.array([-0.1]), n, 1000.0, 0.2, 2.0), [[0.0, -90.0, 0.0]])
    np.testing.assert_allclose(artificial_force(np.array([0.2]), n, 1000.0, 0.2, 1.0), [[0.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    "obstacle, expected",
    [
        (Box("b", (0.5, 0.5, 0.0), size=(0.4, 0.2, 0.4)), 0.5 - 0.1 - 0.05),
        (Cylinder("c", (0.5, 0.5, 0.0), radius=0.1, length=1.0), 0.5 - 0.1 - 0.05),
        (Capsule("k", (0.5, 0.5, 0.0), rpy=(0.0, np.pi / 2, 0.0), radius=0.1, length=0.4), 0.35),
        # the stretched arm along x, 0.05 m thick, above a floor at y = -0.3 (normal +y) and beside a wall x <= -0.2
        (Halfspace("floor", normal=(0.0, 2.0, 0.0), offset=-0.3), 0.3 - 0.05),
        (Halfspace("wall", normal=(1.0, 0.0, 0.0), offset=-0.2), 0.2 - 0.05),
    ],
)
def test_other_obstacle_shapes(robot, obstacle, expected):
    state = RobotState(robot).update(np.zeros(robot.nv), np.zeros(robot.nv))
    query = Distances(robot, [obstacle], Kprox=0.2).compute(state.data)
    assert query.distances[0] == pytest.approx(expected, abs=1e-6)
