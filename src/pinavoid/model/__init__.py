"""Robot models: URDF loading through Pinocchio and generators of URDF robots.

A robot is always a URDF parsed by Pinocchio (``Model`` + collision/visual ``GeometryModel``); nothing in pinavoid
builds a model by hand. The paper's n-R planar arms come from :func:`planar_urdf`.
"""

from .planar import planar_urdf, write_planar_urdf
from .robot import TASK_AXES, Robot, parse_task, resolve_urdf, shipped_urdfs, urdf_dir

__all__ = [
    "TASK_AXES",
    "Robot",
    "parse_task",
    "planar_urdf",
    "resolve_urdf",
    "shipped_urdfs",
    "urdf_dir",
    "write_planar_urdf",
]
