"""The compiled GJK distance (``pinavoid.distance._gjk``) against coal, shape pair by shape pair.

Oracles: coal's distance with its default request (gjk_tolerance 1e-6, relative: its distance is that much above the
true one at worst on curved shapes), coal's with gjk_tolerance 1e-9 (its nearest points and normal; tighter, coal's
own points leave the shapes by up to 1e-7 m, measured), and the optimality certificate of the answer from NumPy
support functions written here: the nearest points lie on their shapes' supporting planes of normal n, and are d n
apart (then nothing of the two shapes lies between the planes, and d is the distance).

Measured (seed 7, 160 placements a pair): polytopes, spheres and capsules agree with coal to 2e-15 m (distance and
points) and 2e-14 (normal); a cylinder or cone to 2.5e-6 m with coal's default (coal's tolerance), 2e-9 m with coal's
1e-9, the points to 2e-5 m and the normals to 1e-4 of coal's 1e-9 (its own error: the certificate holds to 1e-9).
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pytest

from pinavoid.distance import _gjk as G  # noqa: N812 (the kernel module, short)

EMPTY = np.zeros((0, 3))
SHAPES = ["sphere", "capsule", "box", "cylinder", "cone", "convex"]
PAIRS = [(a, b) for i, a in enumerate(SHAPES) for b in SHAPES[i:]]
CURVED = {"cylinder", "cone"}
#: placements a shape pair
COUNT = 160


def hull(points: np.ndarray) -> coal.ConvexBase:
    vertices = coal.StdVec_Vec3s()
    vertices.extend(list(points))
    return coal.Convex.convexHull(vertices, False, None)


def random_shape(name: str, rng: np.random.Generator) -> tuple[coal.CollisionGeometry, int, np.ndarray, np.ndarray]:
    """(coal's shape, the kernel's kind, params, verts) of random sizes."""
    if name == "sphere":
        r = rng.uniform(0.05, 0.3)
        return coal.Sphere(r), G.POINT, np.array([0.0, 0.0, 0.0, r]), EMPTY
    if name == "capsule":
        r, h = rng.uniform(0.05, 0.3), rng.uniform(0.1, 0.5)
        return coal.Capsule(r, 2.0 * h), G.SEGMENT, np.array([h, 0.0, 0.0, r]), EMPTY
    if name == "box":
        s = rng.uniform(0.05, 0.5, 3)
        return coal.Box(*(2.0 * s)), G.BOX, np.array([*s, 0.0]), EMPTY
    if name in CURVED:
        r, h = rng.uniform(0.05, 0.4), rng.uniform(0.05, 0.5)
        shape = coal.Cylinder(r, 2.0 * h) if name == "cylinder" else coal.Cone(r, 2.0 * h)
        return shape, G.CYLINDER if name == "cylinder" else G.CONE, np.array([r, h, 0.0, 0.0]), EMPTY
    shape = hull(rng.normal(size=(40, 3)) * rng.uniform(0.05, 0.4, 3))
    return shape, G.CONVEX, np.zeros(4), np.ascontiguousarray(np.array(shape.points()))


def rotation(rng: np.random.Generator) -> np.ndarray:
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])  # fmt: skip


def support(kind: int, params: np.ndarray, verts: np.ndarray, R: np.ndarray, t: np.ndarray, n: np.ndarray) -> float:
    """max n·x over the whole shape (swept radius included), in NumPy: the oracle of the certificate."""
    l = R.T @ n
    radial = np.hypot(l[0], l[1])
    if kind == G.POINT:
        x = np.zeros(3)
    elif kind == G.SEGMENT:
        x = np.array([0.0, 0.0, np.copysign(params[0], l[2])])
    elif kind == G.BOX:
        x = np.copysign(params[:3], l)
    elif kind == G.CYLINDER:
        x = np.array([*(params[0] * l[:2] / radial), np.copysign(params[1], l[2])])
    elif kind == G.CONE:
        base = np.array([*(params[0] * l[:2] / radial), -params[1]])
        x = max(base, np.array([0.0, 0.0, params[1]]), key=lambda p: p @ l)
    else:
        x = verts[np.argmax(verts @ l)]
    return float((R @ x + t) @ n + params[G.SWEPT] * np.linalg.norm(n))


def coal_distance(s1, R1, t1, s2, R2, t2, tolerance: float = 1e-6) -> tuple[float, coal.DistanceResult]:
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.gjk_tolerance, request.gjk_max_iterations = tolerance, 1000
    return coal.distance(s1, coal.Transform3s(R1, t1), s2, coal.Transform3s(R2, t2), request, result), result


def gjk(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2) -> tuple[float, np.ndarray]:
    out = np.zeros((3, 3))
    return G.gjk_distance(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2, out), out


def check_certificate(d: float, out: np.ndarray, first: tuple, second: tuple, tol: float = 1e-9) -> None:
    """The points d n apart on the supporting planes of normal n of each shape: d is their distance."""
    p1, p2, n = out
    assert abs(np.linalg.norm(n) - 1.0) < 1e-12
    np.testing.assert_allclose(p2 - p1, d * n, atol=tol)
    assert support(*first, n) == pytest.approx(p1 @ n, abs=tol)
    assert support(*second, -n) == pytest.approx(-p2 @ n, abs=tol)


@pytest.mark.parametrize(("name1", "name2"), PAIRS)
def test_random_placements_against_coal(name1, name2):
    rng = np.random.default_rng(7)
    curved = bool({name1, name2} & CURVED)
    checked = flagged = 0
    worst, worst_default = np.zeros(4), 0.0
    while checked < COUNT:
        s1, k1, p1, v1 = random_shape(name1, rng)
        s2, k2, p2, v2 = random_shape(name2, rng)
        R1, R2, t1, t2 = rotation(rng), rotation(rng), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        d, out = gjk(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2)
        default, _ = coal_distance(s1, R1, t1, s2, R2, t2)
        if default <= 1e-6:  # intersecting (or nearly): the flag, for the caller to ask coal
            if default < -1e-6:
                assert np.isnan(d) and np.isnan(out).all()
                flagged += 1
            continue
        checked += 1
        assert np.isfinite(d)
        # coal's default: its relative tolerance 1e-6 (it errs by up to 1.05e-6 (1 + d), measured), above the true
        # distance (GJK's ‖v‖ bounds the distance above: ours is not above coal's)
        assert abs(d - default) <= 2e-6 * (1.0 + default)
        assert d <= default + 1e-12
        worst_default = max(worst_default, abs(d - default) / (1.0 + default))
        tight, result = coal_distance(s1, R1, t1, s2, R2, t2, 1e-9)
        point_tol, normal_tol = (1e-4, 2e-4) if curved else (1e-9, 1e-9)  # coal's errors (curved)
        worst = np.maximum(worst, [abs(d - tight), *(np.abs(out[r] - x).max() for r, x in enumerate(
            (result.getNearestPoint1(), result.getNearestPoint2(), result.normal)))])  # fmt: skip
        check_certificate(d, out, (k1, p1, v1, R1, t1), (k2, p2, v2, R2, t2))
    print(
        f"{name1}-{name2}: |d - coal's| / (1 + d) {worst_default:.1e}; against coal's 1e-9: distance {worst[0]:.1e}, "
        f"points {worst[1]:.1e} {worst[2]:.1e}, normal {worst[3]:.1e}"
    )
    assert worst[0] < (1e-8 if curved else 1e-12), worst
    assert worst[1] < point_tol and worst[2] < point_tol, worst
    assert worst[3] < normal_tol, worst
    assert flagged >= 3  # intersecting pairs were met, and flagged


def test_a_convex_hull_of_a_robot_mesh():
    """The hull of a Panda link (152 vertices, pinavoid.model's loader) against a box and a capsule."""
    example_robot_data = pytest.importorskip("example_robot_data")
    sub = "panda_description/meshes/collision/link4.stl"
    path = Path(example_robot_data.getModelPath(sub)) / sub
    if not path.exists():
        pytest.skip("no Panda meshes")
    from pinavoid.model import load_convex_mesh

    shape = load_convex_mesh(path)
    verts = np.ascontiguousarray(np.array(shape.points()))
    rng = np.random.default_rng(3)
    for name in ("box", "capsule", "convex"):
        done = 0
        while done < 60:
            s2, k2, p2, v2 = random_shape(name, rng)
            R1, R2, t1, t2 = rotation(rng), rotation(rng), rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
            tight, result = coal_distance(shape, R1, t1, s2, R2, t2, 1e-9)
            d, out = gjk(G.CONVEX, np.zeros(4), verts, R1, t1, k2, p2, v2, R2, t2)
            if tight <= 1e-6:
                continue
            done += 1
            assert d == pytest.approx(tight, abs=1e-12)
            np.testing.assert_allclose(out, [result.getNearestPoint1(), result.getNearestPoint2(), result.normal],
                                       atol=1e-9)  # fmt: skip


def test_the_allocation_free_call_is_the_same():
    rng = np.random.default_rng(11)
    S, out = G.workspace(), np.zeros((3, 3))
    for _ in range(50):
        _, k1, p1, v1 = random_shape("convex", rng)
        _, k2, p2, v2 = random_shape("cone", rng)
        R1, R2, t1, t2 = rotation(rng), rotation(rng), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        d, reference = gjk(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2)
        into = G.gjk_distance_into(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2, out, S)
        assert (np.isnan(d) and np.isnan(into)) or d == into
        np.testing.assert_array_equal(out, reference)


# --- degenerate cases ---------------------------------------------------------------------------------------------

I3, ORIGIN = np.eye(3), np.zeros(3)


def rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("turn", [0.0, 0.3, np.pi / 2])
def test_parallel_faces_of_two_boxes(turn):
    """Faces parallel (x = 0.5 and x = 0.8, the second turned about x): no unique nearest points; the distance, the
    normal and the points on the faces."""
    h1, h2 = np.array([0.5, 0.4, 0.3, 0.0]), np.array([0.2, 0.25, 0.1, 0.0])
    c, s = np.cos(turn), np.sin(turn)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    t2 = np.array([1.0, 0.05, -0.02])
    d, out = gjk(G.BOX, h1, EMPTY, I3, ORIGIN, G.BOX, h2, EMPTY, Rx, t2)
    assert d == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_allclose(out[2], [1.0, 0.0, 0.0], atol=1e-12)
    assert out[0, 0] == pytest.approx(0.5, abs=1e-12) and out[1, 0] == pytest.approx(0.8, abs=1e-12)
    assert np.all(np.abs(out[0, 1:]) <= h1[1:3] + 1e-12)
    reference, _ = coal_distance(coal.Box(1.0, 0.8, 0.6), I3, ORIGIN, coal.Box(0.4, 0.5, 0.2), Rx, t2)
    assert d == pytest.approx(reference, abs=1e-9)


def test_a_capsule_parallel_to_a_box_face():
    """A capsule's axis parallel to the face z = 0.3, 0.2 above it (r = 0.05): the distance 0.15 along z."""
    box, capsule = np.array([0.5, 0.4, 0.3, 0.0]), np.array([0.2, 0.0, 0.0, 0.05])
    Ry = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # the capsule's z along x
    for R in (Ry, rz(0.7) @ Ry):
        t2 = np.array([0.1, -0.1, 0.5])
        d, out = gjk(G.BOX, box, EMPTY, I3, ORIGIN, G.SEGMENT, capsule, EMPTY, R, t2)
        assert d == pytest.approx(0.15, abs=1e-12)
        np.testing.assert_allclose(out[2], [0.0, 0.0, 1.0], atol=1e-12)
        assert out[0, 2] == pytest.approx(0.3, abs=1e-12) and out[1, 2] == pytest.approx(0.45, abs=1e-12)
        np.testing.assert_allclose(out[0, :2], out[1, :2], atol=1e-12)
        reference, _ = coal_distance(coal.Box(1.0, 0.8, 0.6), I3, ORIGIN, coal.Capsule(0.05, 0.4), R, t2)
        assert d == pytest.approx(reference, abs=1e-9)


@pytest.mark.parametrize("direction", [[1.0, 1.0, 1.0], [1.0, 2.0, 3.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
def test_a_sphere_in_a_vertex_region_or_on_its_boundary(direction):
    """A sphere centred on a ray from a box's corner (0.5, 0.4, 0.3) along ``direction``: inside the corner's region
    ((1, 1, 1), (1, 2, 3)), on its boundary with an edge's ((1, 1, 0)), with an edge's and a face's ((0, 0, 1)): the
    nearest point is the corner, exactly."""
    half = np.array([0.5, 0.4, 0.3])
    u = np.asarray(direction) / np.linalg.norm(direction)
    corner = half
    centre = corner + 0.7 * u
    d, out = gjk(G.BOX, np.array([*half, 0.0]), EMPTY, I3, ORIGIN, G.POINT, np.array([0.0, 0.0, 0.0, 0.2]), EMPTY,
                 I3, centre)  # fmt: skip
    assert d == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(out[0], corner, atol=1e-12)
    np.testing.assert_allclose(out[2], u, atol=1e-12)
    np.testing.assert_allclose(out[1], centre - 0.2 * u, atol=1e-12)


def test_a_cylinder_cap_on_a_box_face_and_a_cone_apex():
    """Parallel cap and face: a whole disk is nearest (the distance and normal are unique); a cone's apex above."""
    box = np.array([0.5, 0.5, 0.5, 0.0])
    t2 = np.array([0.1, 0.0, 1.0])
    d, out = gjk(G.BOX, box, EMPTY, I3, ORIGIN, G.CYLINDER, np.array([0.2, 0.3, 0.0, 0.0]), EMPTY, I3, t2)
    assert d == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(out[2], [0.0, 0.0, 1.0], atol=1e-12)
    flipped = np.diag([1.0, -1.0, -1.0])  # the cone's apex (+z in its frame) down, at z = 1 − 0.3
    d, out = gjk(G.BOX, box, EMPTY, I3, ORIGIN, G.CONE, np.array([0.2, 0.3, 0.0, 0.0]), EMPTY, flipped, t2)
    assert d == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(out[1], [0.1, 0.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(out[2], [0.0, 0.0, 1.0], atol=1e-12)


def test_touching_overlapping_and_coincident_shapes_ask_coal():
    box, sphere = np.array([0.5, 0.5, 0.5, 0.0]), np.array([0.0, 0.0, 0.0, 0.25])
    cases = [
        (G.BOX, box, I3, np.array([1.0, 0.0, 0.0])),  # faces touching: distance 0
        (G.BOX, box, rz(0.4), np.array([0.7, 0.2, 0.1])),  # overlapping cores
        (G.POINT, sphere, I3, np.array([0.0, 0.0, 0.7])),  # the swept radius overlaps (cores 0.2 apart)
        (G.POINT, sphere, I3, np.array([0.0, 0.0, 0.75])),  # the sphere touches the face
        (G.BOX, box, I3, ORIGIN),  # the same place
        (G.CONE, np.array([0.2, 0.3, 0.0, 0.0]), I3, ORIGIN),  # inside
    ]
    for kind, params, R, t in cases:
        d, out = gjk(G.BOX, box, EMPTY, I3, ORIGIN, kind, params, EMPTY, R, t)
        assert np.isnan(d) and np.isnan(out).all(), (kind, t)
