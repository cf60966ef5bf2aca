"""Distances between the robot and its world: robot–obstacle and robot–robot pairs, and the critical points A_F
with their Jacobians J_F.

Every strategy reads the same :class:`Proximity`: signed distances d [m] of all pairs and, for each pair closer
than its K_prox, a critical point (d, p₁, p₂, unit normal n, J_F). Obstacles are one class per shape
(:data:`SHAPES`).
"""

from .motion import MOTION_FIELDS, MOTIONS, Circle, Linear, Motion, ObstacleState, Waypoints, make_motion
from .proximity import OBSTACLE, PAIR_KINDS, SELF, CriticalPoint, Distances, Proximity, point_jacobians, reach_matrix
from .sensor import Sensor
from .shapes import (
    SHAPES,
    Box,
    Capsule,
    Cylinder,
    Halfspace,
    Mesh,
    Obstacle,
    Points,
    ShapeField,
    Sphere,
    load_points,
    make_obstacle,
)

__all__ = [
    "MOTIONS",
    "MOTION_FIELDS",
    "OBSTACLE",
    "PAIR_KINDS",
    "SELF",
    "SHAPES",
    "Box",
    "Capsule",
    "Circle",
    "CriticalPoint",
    "Cylinder",
    "Distances",
    "Halfspace",
    "Linear",
    "Mesh",
    "Motion",
    "Obstacle",
    "ObstacleState",
    "Points",
    "Proximity",
    "Sensor",
    "ShapeField",
    "Sphere",
    "Waypoints",
    "load_points",
    "make_motion",
    "make_obstacle",
    "point_jacobians",
    "reach_matrix",
]
