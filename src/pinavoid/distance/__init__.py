"""Distances between the robot and its world: robot–obstacle and robot–robot pairs, and the critical points A_F
with their Jacobians J_F.

Every strategy reads the same :class:`Proximity`: signed distances d [m] of all pairs and, for each pair closer
than its K_prox, a critical point (d, p₁, p₂, unit normal n, J_F). Obstacles are one class per shape
(:data:`SHAPES`).
"""

from .proximity import OBSTACLE, PAIR_KINDS, SELF, CriticalPoint, Distances, Proximity, point_jacobians
from .shapes import SHAPES, Box, Capsule, Cylinder, Halfspace, Mesh, Obstacle, ShapeField, Sphere, make_obstacle

__all__ = [
    "OBSTACLE",
    "PAIR_KINDS",
    "SELF",
    "SHAPES",
    "Box",
    "Capsule",
    "CriticalPoint",
    "Cylinder",
    "Distances",
    "Halfspace",
    "Mesh",
    "Obstacle",
    "Proximity",
    "ShapeField",
    "Sphere",
    "make_obstacle",
    "point_jacobians",
]
