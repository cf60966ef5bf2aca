"""Robot models: URDF loading through Pinocchio and generators of URDF robots.

A robot is always a URDF parsed by Pinocchio (``Model`` + collision/visual ``GeometryModel``); nothing in pinavoid
builds a model by hand. The paper's n-R planar arms come from :func:`planar_urdf`; real 3-D arms from
example-robot-data through :func:`load_example_robot` (with their SRDF, grippers locked, meshes replaced by convex
hulls or bounding capsules, see :data:`COLLISION_MODELS`).
"""

from .example_robots import EXAMPLE_ROBOTS, ExampleRobot, example_robot_names, get_example_robot, load_example_robot
from .geometry import bounding_capsule, convex_hull, fit_capsule, load_convex_mesh, mesh_vertices
from .planar import planar_urdf, write_planar_urdf
from .robot import COLLISION_MODELS, Robot, resolve_urdf, shipped_urdfs, urdf_dir

__all__ = [
    "COLLISION_MODELS",
    "EXAMPLE_ROBOTS",
    "ExampleRobot",
    "Robot",
    "bounding_capsule",
    "convex_hull",
    "example_robot_names",
    "fit_capsule",
    "get_example_robot",
    "load_convex_mesh",
    "load_example_robot",
    "mesh_vertices",
    "planar_urdf",
    "resolve_urdf",
    "shipped_urdfs",
    "urdf_dir",
    "write_planar_urdf",
]
