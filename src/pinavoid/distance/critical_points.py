"""Minimal distances between robot links and obstacles, and the critical points A_F they define.

For every (link, obstacle) pair coal computes the signed distance d [m] (negative when penetrating), the nearest
point on the link p_robot and on the obstacle p_obstacle (world frame), and the unit normal n from the link to
the obstacle. A pair with d < K_prox yields a :class:`CriticalPoint` whose Jacobian J_F maps joint velocities to
the world-frame velocity of the robot point: ẋ_F = J_F q̇.

Under penetration coal's nearest points swap sides (p_obstacle − p_robot points into the link), but the normal
stays from the link to the obstacle, so every direction here is taken from the normal and stays defined at
contact (d = 0) and beyond.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .._kernels import point_jacobians as _point_jacobians
from ..model import Robot
from .obstacles import Obstacle


class CriticalPoint(NamedTuple):
    """A robot point close to an obstacle (the paper's A_F).

    Attributes:
        distance: signed link–obstacle distance [m], negative when penetrating.
        p_robot: nearest point on the link, world frame [m], shape (3,).
        p_obstacle: nearest point on the obstacle, world frame [m], shape (3,).
        normal: unit vector from the link towards the obstacle, world frame, shape (3,).
        jacobian: J_F, linear velocity of ``p_robot`` (as a point fixed to the link) in the world frame per unit
            joint velocity, shape (3, nv).
        link: name of the link's collision geometry.
        obstacle: name of the obstacle.
        pair: index of the (link, obstacle) pair in :attr:`ObstacleDistances.pairs`.
    """

    distance: float
    p_robot: np.ndarray
    p_obstacle: np.ndarray
    normal: np.ndarray
    jacobian: np.ndarray
    link: str
    obstacle: str
    pair: int


class DistanceQuery(NamedTuple):
    """Result of one distance computation: every pair's distance and the k critical points, stacked.

    Attributes:
        distances: signed distance of every pair [m], shape (n_pairs,).
        clearance: the minimum of ``distances`` [m] (``inf`` with no obstacle).
        pair_index: pair of each critical point (the pairs with distance < K_prox), shape (k,).
        point_distances: signed distance of each critical point [m], shape (k,).
        p_robot: nearest points on the links, world frame [m], shape (k, 3).
        p_obstacle: nearest points on the obstacles, world frame [m], shape (k, 3).
        normals: unit normals from the link to the obstacle, world frame, shape (k, 3).
        jacobians: J_F of each robot point, shape (k, 3, nv).
        pairs: (link, obstacle) names of every pair.
    """

    distances: np.ndarray
    clearance: float
    pair_index: np.ndarray
    point_distances: np.ndarray
    p_robot: np.ndarray
    p_obstacle: np.ndarray
    normals: np.ndarray
    jacobians: np.ndarray
    pairs: tuple[tuple[str, str], ...] = ()

    @property
    def n_points(self) -> int:
        """Number k of critical points."""
        return int(self.pair_index.size)

    @property
    def points(self) -> tuple[CriticalPoint, ...]:
        """The critical points as :class:`CriticalPoint` values, in pair order."""
        return tuple(
            CriticalPoint(
                float(self.distances[i]),
                self.p_robot[k],
                self.p_obstacle[k],
                self.normals[k],
                self.jacobians[k],
                self.pairs[i][0],
                self.pairs[i][1],
                int(i),
            )
            for k, i in enumerate(self.pair_index)
        )


class ObstacleDistances:
    """Link–obstacle distances for a robot in a static scene, one batched coal call per update.

    The obstacles are added to a copy of the robot's collision model as geometries fixed to the world, with one
    collision pair per (link geometry, obstacle). Only pairs involving obstacles are evaluated (no self-collision).

    Args:
        robot: the robot.
        obstacles: the obstacles.
        Kprox: critical distance K_prox [m]: pairs closer than this give critical points.
    """

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle], Kprox: float) -> None:
        self.robot = robot
        self.obstacles = tuple(obstacles)
        self.Kprox = float(Kprox)
        gm = pin.GeometryModel()
        link_ids = []
        for geom in robot.collision_model.geometryObjects:
            link_ids.append(gm.addGeometryObject(pin.GeometryObject(geom)))
        obstacle_ids = []
        for obstacle in self.obstacles:
            go = pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement(), obstacle.geometry())
            obstacle_ids.append(gm.addGeometryObject(go))
        pairs = []
        for li in link_ids:
            for oi, obstacle in zip(obstacle_ids, self.obstacles, strict=True):
                gm.addCollisionPair(pin.CollisionPair(li, oi))
                pairs.append((gm.geometryObjects[li].name, obstacle.name))
        self.geometry_model = gm
        self.geometry_data = pin.GeometryData(gm)
        #: (link geometry name, obstacle name) of every pair, in evaluation order.
        self.pairs: tuple[tuple[str, str], ...] = tuple(pairs)
        self._results = list(self.geometry_data.distanceResults)
        n_obs = len(self.obstacles)
        parents = [gm.geometryObjects[li].parentJoint for li in link_ids]
        # per pair: support mask of the link's parent joint, shape (n_pairs, nv)
        masks = np.array([robot.support_mask(j) for j in parents for _ in range(n_obs)], dtype=float)
        self._masks = masks.reshape(len(pairs), robot.nv)
        self._empty = (np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                       np.zeros((0, 3, robot.nv)))  # fmt: skip

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    def compute(self, data: pin.Data) -> DistanceQuery:
        """Distances and critical points at the configuration whose kinematics ``data`` holds.

        ``data`` must hold the joint placements and the joint Jacobians in the WORLD convention (``data.J`` from
        ``computeJointJacobians`` or ``computeJointJacobiansTimeVariation``).
        """
        model = self.robot.model
        pin.updateGeometryPlacements(model, data, self.geometry_model, self.geometry_data)
        pin.computeDistances(self.geometry_model, self.geometry_data)
        results = self._results
        values = [res.min_distance for res in results]  # plain lists: cheaper than NumPy at these sizes
        d = np.array(values)
        clearance = min(values) if values else float("inf")
        kprox = self.Kprox
        near_list = [i for i, v in enumerate(values) if v < kprox]
        if not near_list:
            return DistanceQuery(d, clearance, *self._empty, self.pairs)
        near = np.array(near_list)
        picked = [results[i] for i in near_list]
        # one concatenation, laid out (3, k, 3) so each of the three blocks is contiguous
        flat = [res.getNearestPoint1() for res in picked]
        flat += [res.getNearestPoint2() for res in picked]
        flat += [res.normal for res in picked]
        p_robot, p_obstacle, normal = np.concatenate(flat).reshape(3, -1, 3)
        jacobians = _point_jacobians(data.J, p_robot, self._masks, near)
        return DistanceQuery(d, clearance, near, d[near], p_robot, p_obstacle, normal, jacobians, self.pairs)


# skew(p).ravel() = p @ _SKEW: the cross-product matrix of each point in one product
_SKEW = np.zeros((3, 9))
_SKEW[2, 1], _SKEW[1, 2], _SKEW[2, 3], _SKEW[0, 5], _SKEW[1, 6], _SKEW[0, 7] = -1, 1, 1, -1, -1, 1


def point_jacobians(J_world: np.ndarray, points: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(NumPy reference of the compiled :func:`pinavoid._kernels.point_jacobians` used in the loop.)

    Linear Jacobians of world points fixed to bodies, from the WORLD-convention joint Jacobians.

    A column of ``J_world`` is the spatial velocity (v at the world origin, ω) that a unit velocity of that joint
    gives; the point p moves with ``v + ω × p``. Columns that do not support the point's body are masked out.

    Args:
        J_world: ``data.J``, shape (6, nv).
        points: world positions [m], shape (k, 3).
        masks: which columns move each point's body, shape (k, nv), 0/1.

    Returns:
        Jacobians of shape (k, 3, nv).
    """
    skew = (points @ _SKEW).reshape(-1, 3, 3)  # skew(p) w = p × w
    return (J_world[:3] - skew @ J_world[3:]) * masks[:, None, :]
