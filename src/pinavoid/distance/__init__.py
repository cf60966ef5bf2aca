"""Distances between robot links and obstacles: the critical points A_F with their Jacobians J_F.

Every strategy reads the same :class:`DistanceQuery`: signed distances d [m] of all (link, obstacle) pairs and a
:class:`CriticalPoint` (d, p_robot, p_obstacle, unit normal n, J_F) for each pair with d < K_prox.
"""

from .critical_points import CriticalPoint, DistanceQuery, ObstacleDistances, point_jacobians
from .obstacles import SHAPE_FIELDS, Obstacle

__all__ = ["SHAPE_FIELDS", "CriticalPoint", "DistanceQuery", "Obstacle", "ObstacleDistances", "point_jacobians"]
