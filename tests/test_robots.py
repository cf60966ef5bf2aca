"""Real 3-D arms from example-robot-data: loading offline, SRDF, locking, collision shapes, self-collision pairs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from pinavoid.errors import ConfigError
from pinavoid.model import (
    COLLISION_MODELS,
    EXAMPLE_ROBOTS,
    Robot,
    example_robot_names,
    fit_capsule,
    get_example_robot,
    load_convex_mesh,
    load_example_robot,
    mesh_vertices,
    resolve_urdf,
)

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@pytest.fixture(scope="module")
def load() -> Callable[..., Robot]:
    """Load an example robot once per (name, collision) in this module."""
    cache: dict[tuple[str, str], Robot] = {}

    def get(name: str, collision: str = "convex") -> Robot:
        if (name, collision) not in cache:
            cache[(name, collision)] = load_example_robot(name, collision=collision)
        return cache[(name, collision)]

    return get


def distance(shape1, placement1: pin.SE3, shape2, placement2: pin.SE3, tolerance: float | None = None) -> float:
    """Signed distance [m] between two coal shapes placed in the world (GJK/EPA to ``tolerance`` [m] if given)."""
    request = coal.DistanceRequest()
    if tolerance is not None:  # coal's default GJK/EPA tolerance leaves ~1e-6 m of error in penetration depths
        request.gjk_tolerance = request.epa_tolerance = tolerance
    return float(coal.distance(shape1, placement1, shape2, placement2, request, coal.DistanceResult()))


def pair_distances(robot: Robot, q: np.ndarray) -> dict[tuple[int, int], float]:
    data = robot.model.createData()
    geometry_data = robot.collision_model.createData()
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, geometry_data, q)
    geoms = robot.collision_model.geometryObjects
    return {
        (a, b): distance(geoms[a].geometry, geometry_data.oMg[a], geoms[b].geometry, geometry_data.oMg[b])
        for a, b in robot.self_collision_pairs()
    }


def link_pairs(robot: Robot) -> set[frozenset[str]]:
    return {frozenset((robot.geometry_link(a), robot.geometry_link(b))) for a, b in robot.self_collision_pairs()}


# --- loading ------------------------------------------------------------------------------------------------------


def test_listed_robots_are_the_registry_and_include_xarm7_and_ur5():
    names = example_robot_names()
    assert {"panda", "xarm7", "ur5"} <= set(names)
    assert set(names) <= set(EXAMPLE_ROBOTS)


def test_panda_loads_offline_with_meshes_and_locked_fingers(load):
    panda = load("panda")
    assert panda.name == "panda"
    assert panda.nv == 7
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert not set(PANDA_FINGERS) & set(panda.joint_names)
    assert panda.visual_model.ngeoms > 0
    for geom in panda.visual_model.geometryObjects:
        assert Path(geom.meshPath).is_file(), geom.meshPath  # package:// resolved to the installed share folder
    assert panda.srdf_path is not None and panda.srdf_path.is_file()
    assert panda.lower.shape == panda.upper.shape == panda.velocity_limit.shape == panda.effort_limit.shape == (7,)
    assert np.all(panda.lower < panda.upper)
    assert panda.effort_limit == pytest.approx([87, 87, 87, 87, 12, 12, 12])
    assert panda.frame_id("panda_hand_tcp") == panda.frame_id(get_example_robot("panda").task_frame)


@pytest.mark.parametrize("name", example_robot_names())
def test_every_listed_robot_loads_with_a_regular_default_configuration(load, name):
    entry = get_example_robot(name)
    robot = load(name)
    q0 = robot.check_configuration(entry.default_q0(robot))
    assert all(robot.model.joints[j].nv == 1 for j in range(1, robot.model.njoints))
    assert not set(entry.locked_joints) & set(robot.joint_names)
    # the default task frame exists and q0 is not a singular position of it
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q0)
    pin.updateFramePlacements(robot.model, data)
    J = pin.getFrameJacobian(robot.model, data, robot.frame_id(entry.task_frame), pin.LOCAL_WORLD_ALIGNED)[:3]
    assert np.linalg.svd(J, compute_uv=False).min() > 0.05  # [m]
    # and the arm is clear of itself there
    distances = pair_distances(robot, q0)
    assert distances and min(distances.values()) > 0.0


def test_srdf_default_configuration_is_reduced_and_within_limits(load):
    panda = load("panda")
    assert set(panda.reference_configurations) == {"default"}
    default = panda.reference_configurations["default"]
    assert default.shape == (7,)
    assert default == pytest.approx([0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398])
    assert panda.check_configuration(default) == pytest.approx(default)


def test_locked_joints_are_held_at_q_lock(load):
    full = load("panda")
    reduced = load_example_robot("panda", locked_joints=[*PANDA_FINGERS, "panda_joint7"], collision="capsules")
    assert reduced.nv == 6
    reduced_q = reduced.check_configuration(full.reference_configurations["default"][:6])
    # locked at the SRDF "default" value of joint 7 (0.785398), the TCP is where the 7-DoF arm puts it
    poses = []
    for robot, q in ((full, full.reference_configurations["default"]), (reduced, reduced_q)):
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        poses.append(data.oMf[robot.frame_id("panda_hand_tcp")])
    assert poses[0].isApprox(poses[1], 1e-12)


def test_planar_arm_is_unchanged_by_the_new_options():
    planar = Robot(resolve_urdf("planar10"))
    assert planar.srdf_path is None and planar.disabled_pairs == set() and planar.reference_configurations == {}
    assert planar.joint_names == [f"joint{i}" for i in range(1, 11)]
    assert all(isinstance(g.geometry, coal.Capsule) for g in planar.collision_model.geometryObjects)
    assert len(planar.self_collision_pairs()) == 10 * 9 // 2 - 9  # every pair but the 9 adjacent ones


# --- collision shapes ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_convex_hulls_contain_their_mesh(load, name):
    mesh, convex = load(name, "mesh"), load(name, "convex")
    checked = 0
    for geom_mesh, geom_hull in zip(
        mesh.collision_model.geometryObjects, convex.collision_model.geometryObjects, strict=True
    ):
        if not isinstance(geom_mesh.geometry, coal.BVHModelBase):
            assert type(geom_hull.geometry) is type(geom_mesh.geometry)  # primitives are kept
            continue
        hull = geom_hull.geometry
        assert isinstance(hull, coal.ConvexBase)
        assert geom_hull.placement.isApprox(geom_mesh.placement)
        vertices = mesh_vertices(geom_mesh.geometry)
        # every vertex on the inner side of every hull face: n·v + offset <= 0 (coal's convention)
        assert np.max(vertices @ np.array(hull.normals()).T + np.array(hull.offsets())) < 1e-9
        checked += 1
    assert checked >= 7


def test_convex_hull_contains_vertices_by_coal_distance(load):
    """A tiny sphere at each vertex of a non-convex mesh touches or penetrates its hull."""
    mesh, convex = load("xarm7", "mesh"), load("xarm7", "convex")
    index = next(i for i, g in enumerate(mesh.collision_model.geometryObjects) if g.name == "link1_0")
    vertices = mesh_vertices(mesh.collision_model.geometryObjects[index].geometry)
    hull = convex.collision_model.geometryObjects[index].geometry
    assert hull.num_points < vertices.shape[0]  # the mesh is not convex: Qhull dropped inner vertices
    probe, radius = coal.Sphere(1e-6), 1e-6
    worst = max(distance(probe, pin.SE3(np.eye(3), v), hull, pin.SE3.Identity(), 1e-12) for v in vertices)
    assert worst <= -radius + 1e-9


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5"])
def test_fitted_capsules_contain_their_mesh_and_are_tight(load, name):
    """Every mesh (and, for a link of several polytopes such as the Panda's four-box fingers, every box corner) lies
    inside its link's capsule, and the capsule is no wider than the geometry it bounds."""
    mesh, capsules = load(name, "mesh"), load(name, "capsules")
    checked = 0
    for geom_capsule in capsules.collision_model.geometryObjects:
        capsule = geom_capsule.geometry
        sources = [g for g in mesh.collision_model.geometryObjects if g.parentFrame == geom_capsule.parentFrame]
        if not any(isinstance(g.geometry, coal.BVHModelBase) for g in sources) and len(sources) < 2:
            continue  # a primitive kept as it is
        assert isinstance(capsule, coal.Capsule)
        points = []
        for g in sources:  # vertices in the joint frame
            if isinstance(g.geometry, coal.Box):
                h = np.asarray(g.geometry.halfSide)
                local = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
            else:
                local = mesh_vertices(g.geometry)
            points.append(local @ g.placement.rotation.T + g.placement.translation)
        in_joint = np.vstack(points)
        local = (in_joint - geom_capsule.placement.translation) @ geom_capsule.placement.rotation  # capsule frame
        half = float(capsule.halfLength)
        gap = np.hypot(np.hypot(local[:, 0], local[:, 1]), local[:, 2] - np.clip(local[:, 2], -half, half))
        assert np.all(gap <= capsule.radius), f"{geom_capsule.name}: {np.max(gap - capsule.radius)}"
        spread = np.linalg.norm(in_joint - in_joint.mean(axis=0), axis=1).max()
        assert capsule.radius <= spread
        assert 2 * half <= np.ptp(local[:, 2]) + 1e-12  # the segment never sticks out beyond the vertices
        checked += 1
    assert checked >= 6
    if name == "panda":  # one capsule per finger instead of four boxes: 11 geometries, 20 self pairs
        assert capsules.collision_model.ngeoms == 11 and len(capsules.self_collision_pairs()) == 20


def test_capsule_fit_recovers_a_capsule_from_its_surface():
    rng = np.random.default_rng(7)
    radius, length = 0.1, 0.5
    # points on the surface of a z-capsule: the cylinder, both caps, plus the cap poles
    phi = rng.uniform(0, 2 * np.pi, 400)
    body = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), rng.uniform(-length / 2, length / 2, 400)])
    unit = rng.normal(size=(400, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    caps = radius * unit + np.where(unit[:, 2:] > 0, length / 2, -length / 2) * np.array([0, 0, 1.0])
    poles = np.array([[0, 0, length / 2 + radius], [0, 0, -length / 2 - radius]])
    pose = pin.SE3(pin.exp3(np.array([0.3, -1.1, 0.7])), np.array([0.4, -0.2, 1.0]))
    points = np.vstack([body, caps, poles]) @ pose.rotation.T + pose.translation
    fitted_radius, fitted_length, placement = fit_capsule(points)
    assert fitted_radius == pytest.approx(radius, abs=2e-3)
    assert fitted_length == pytest.approx(length, abs=5e-3)
    assert placement.translation == pytest.approx(pose.translation, abs=2e-3)
    assert abs(placement.rotation[:, 2] @ pose.rotation[:, 2]) == pytest.approx(1.0, abs=1e-4)


def test_capsule_fit_of_a_single_point_is_a_sphere_of_radius_zero():
    radius, length, placement = fit_capsule(np.array([[1.0, 2.0, 3.0]]))
    assert radius == pytest.approx(0.0, abs=1e-12)
    assert length == 0.0
    assert placement.translation == pytest.approx([1.0, 2.0, 3.0])


# --- distances ----------------------------------------------------------------------------------------------------


def test_self_pair_distances_at_the_default_pose_are_positive(load):
    panda = load("panda")
    distances = pair_distances(panda, panda.reference_configurations["default"])
    values = np.array(list(distances.values()))
    assert len(values) == 44
    assert np.all(np.isfinite(values)) and np.all(values > 0.0)


def test_hulls_never_read_farther_than_the_meshes(load):
    mesh, convex = load("xarm7", "mesh"), load("xarm7", "convex")
    q0 = get_example_robot("xarm7").default_q0(mesh)
    d_mesh, d_hull = pair_distances(mesh, q0), pair_distances(convex, q0)
    assert d_mesh.keys() == d_hull.keys()
    assert all(d_hull[pair] <= d_mesh[pair] + 1e-6 for pair in d_mesh)
    assert any(d_hull[pair] < d_mesh[pair] - 1e-3 for pair in d_mesh)  # the hull fills the concavities


def test_self_collision_pairs_follow_the_srdf_and_adjacency(load):
    panda = load("panda")
    assert len(panda.disabled_pairs) == 35
    pairs = link_pairs(panda)
    assert len(panda.self_collision_pairs()) == 44
    assert frozenset(("panda_link3", "panda_link7")) not in pairs  # SRDF: "Never"
    assert frozenset(("panda_link0", "panda_link1")) not in pairs  # SRDF: "Adjacent"
    assert frozenset(("panda_link1", "panda_hand")) in pairs  # far apart in the chain
    assert frozenset(("panda_link5", "panda_leftfinger")) in pairs
    assert all(a < b for a, b in panda.self_collision_pairs())
    # the UR5's SRDF leaves wrist_2-ee_link enabled, but they are adjacent bodies (ee_link is fixed to wrist 3)
    ur5 = load("ur5")
    assert frozenset(("wrist_2_link", "ee_link")) not in ur5.disabled_pairs
    assert frozenset(("wrist_2_link", "ee_link")) not in link_pairs(ur5)
    assert frozenset(("base_link", "forearm_link")) in link_pairs(ur5)


def test_same_body_geometries_are_never_paired(load):
    panda = load("panda")
    geoms = panda.collision_model.geometryObjects
    assert all(geoms[a].parentJoint != geoms[b].parentJoint for a, b in panda.self_collision_pairs())
    # hand and fingers ride on joint 7 once the fingers are locked
    assert {panda.model.names[g.parentJoint] for g in geoms if "finger" in g.name} == {"panda_joint7"}


@pytest.mark.parametrize("height", [0.5, 0.05, -0.08])
def test_sphere_and_capsule_against_a_halfspace(height):
    floor = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.1)  # solid below z = 0.1
    sphere = coal.Sphere(0.1)
    at = pin.SE3(np.eye(3), np.array([0.3, -0.2, height]))
    assert distance(sphere, at, floor, pin.SE3.Identity()) == pytest.approx(height - 0.1 - 0.1, abs=1e-9)
    # a capsule of radius 0.05, full length 0.4, tilted by 30 degrees: its lowest point is 0.2 cos 30° below centre
    capsule = coal.Capsule(0.05, 0.4)
    tilted = pin.SE3(pin.exp3(np.array([np.pi / 6, 0.0, 0.0])), at.translation)
    expected = height - 0.2 * np.cos(np.pi / 6) - 0.05 - 0.1
    assert distance(capsule, tilted, floor, pin.SE3.Identity()) == pytest.approx(expected, abs=1e-9)


def write_box_stl(path: Path, half: tuple[float, float, float]) -> np.ndarray:
    """Write an ASCII STL box centred at the origin; return its 8 corners, shape (8, 3)."""
    hx, hy, hz = half
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = ["solid box"]
    for a, b, c, d in faces:
        for tri in ((a, b, c), (a, c, d)):
            lines.append("facet normal 0 0 0\nouter loop")
            lines += [f"vertex {x:.9f} {y:.9f} {z:.9f}" for x, y, z in corners[list(tri)]]
            lines.append("endloop\nendfacet")
    lines.append("endsolid box")
    path.write_text("\n".join(lines) + "\n")
    return corners


@pytest.mark.parametrize("height", [0.6, -0.05])
def test_convex_mesh_obstacle_against_a_halfspace(tmp_path, height):
    corners = write_box_stl(tmp_path / "box.stl", (0.1, 0.2, 0.3))
    scale = np.array([2.0, 1.0, 0.5])
    box = load_convex_mesh(tmp_path / "box.stl", scale)
    assert isinstance(box, coal.ConvexBase) and box.num_points == 8
    vertices = mesh_vertices(box)  # the file's corners, scaled (Assimp reads single precision)
    assert np.sort(vertices, axis=0) == pytest.approx(np.sort(corners * scale, axis=0), abs=1e-7)
    pose = pin.SE3(pin.exp3(np.array([0.4, 0.9, -0.2])), np.array([0.0, 0.1, height]))
    normal, offset = np.array([0.0, 0.0, 1.0]), 0.0
    # distance of a convex polytope to the half-space n·x <= offset: its lowest vertex along n
    expected = float(np.min(vertices @ pose.rotation.T @ normal + pose.translation @ normal)) - offset
    got = distance(box, pose, coal.Halfspace(normal, offset), pin.SE3.Identity())
    assert got == pytest.approx(expected, abs=1e-9)


# --- errors -------------------------------------------------------------------------------------------------------


def test_unknown_model_lists_the_robots():
    with pytest.raises(ConfigError, match=r"robot\.model: unknown robot 'kuka'; allowed: .*panda") as info:
        load_example_robot("kuka")
    assert info.value.field == "robot.model"


def test_unknown_locked_joint_lists_the_joints():
    with pytest.raises(ConfigError, match=r"unknown joint 'wrist'.*panda_joint1") as info:
        load_example_robot("panda", locked_joints=["wrist"])
    assert info.value.field == "robot.locked_joints"


def test_bad_collision_model_lists_the_choices():
    with pytest.raises(ConfigError, match="convex, capsules, mesh") as info:
        load_example_robot("panda", collision="spheres")
    assert info.value.field == "robot.collision"
    assert COLLISION_MODELS == ("convex", "capsules", "mesh")


def test_configuration_outside_the_limits_names_the_joint(load):
    panda = load("panda")
    q = panda.reference_configurations["default"].copy()
    q[3] = 0.5  # joint 4's upper limit is -0.0698 rad
    with pytest.raises(ConfigError, match=r"robot\.q0: joint 'panda_joint4' = 0\.5 \[rad\].*\[-3\.0718, -0\.0698\]"):
        panda.check_configuration(q)
    with pytest.raises(ConfigError, match=r"scenario\.start: expected 7 joint positions"):
        panda.check_configuration(q[:6], field="scenario.start")


def test_missing_mesh_file_is_named(tmp_path):
    missing = tmp_path / "nowhere.stl"
    with pytest.raises(ConfigError, match=r"nowhere\.stl") as info:
        load_convex_mesh(missing)
    assert info.value.field == "obstacles.mesh"
