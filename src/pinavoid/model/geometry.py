"""Collision shapes from meshes: convex hulls, conservative bounding capsules, convex mesh obstacles.

coal's BVH meshes give no penetration depth (two overlapping meshes read distance 0) and are slow to query, so a
robot's link meshes are replaced at load time by their convex hull (:class:`coal.ConvexBase`, exact signed
distance through GJK/EPA) or by a bounding capsule (closed-form distances). Both enclose the mesh: a distance
reported to the replacement is never larger than the distance to the mesh.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError, RobotModelError

#: Relative inflation of a fitted capsule's radius that absorbs floating-point rounding, so the containment of every
#: vertex holds exactly in double precision [-].
_RADIUS_SLACK = 1e-12


def mesh_vertices(geometry: coal.CollisionGeometry) -> np.ndarray:
    """Vertices of a mesh or convex geometry in its own frame [m], shape (N, 3).

    Args:
        geometry: a coal BVH mesh (``coal.BVHModelBase``) or convex polytope (``coal.ConvexBase``); the mesh scale
            is already applied (Pinocchio and :func:`load_convex_mesh` scale vertices when loading).

    Raises:
        RobotModelError: ``geometry`` is neither a mesh nor a convex polytope, or has no vertex.
    """
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.array(geometry.vertices(), dtype=float) if geometry.num_vertices else np.zeros((0, 3))
    elif isinstance(geometry, coal.ConvexBase):
        vertices = np.array(geometry.points(), dtype=float) if geometry.num_points else np.zeros((0, 3))
    else:
        raise RobotModelError(f"{type(geometry).__name__} is not a mesh or convex polytope: it has no vertices")
    if vertices.shape[0] == 0:
        raise RobotModelError(f"{type(geometry).__name__} has no vertex")
    return vertices.reshape(-1, 3)


def convex_hull(mesh: coal.BVHModelBase, name: str = "mesh") -> coal.ConvexBase:
    """Convex hull of a BVH mesh, computed by coal with Qhull (``buildConvexHull(True, "Qt")``).

    ``buildConvexHull`` returns whether every vertex is a hull vertex (False for a non-convex mesh), not whether it
    succeeded; success is a hull of at least 4 points in ``mesh.convex``.

    Args:
        mesh: the mesh; its vertices [m] are in its own frame, so the hull is in the same frame.
        name: name used in error messages (the geometry object or the file).

    Raises:
        RobotModelError: Qhull cannot build the hull (e.g. all vertices coplanar).
    """
    vertices = mesh_vertices(mesh)
    centred = vertices - vertices.mean(axis=0)
    sigma = np.linalg.svd(centred, compute_uv=False) if vertices.shape[0] >= 4 else np.zeros(3)
    if sigma.size < 3 or not sigma[2] > 1e-9 * max(sigma[0], 1e-300):  # coal's Qhull call crashes on a flat mesh
        raise RobotModelError(f"{name}: cannot build the convex hull: the mesh is flat (its vertices span less than "
                              "3 dimensions), so it encloses no volume")  # fmt: skip
    try:
        mesh.buildConvexHull(True, "Qt")
    except Exception as exc:  # Qhull errors come back as RuntimeError with multi-line text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RobotModelError(f"{name}: cannot build the convex hull: {first}") from None
    hull = mesh.convex
    if hull is None or hull.num_points < 4:
        raise RobotModelError(f"{name}: cannot build the convex hull (degenerate mesh, e.g. flat)")
    return hull


def fit_capsule(vertices: np.ndarray) -> tuple[float, float, pin.SE3]:
    """Conservative bounding capsule of a point set: every vertex lies inside it.

    The axis is the principal direction of the vertices (PCA). It passes through the centre of the smallest circle
    enclosing the vertices projected on the plane normal to it, whose radius is the capsule radius (the largest
    distance of a vertex to the axis). The segment is the shortest one along the axis that keeps every vertex
    within that radius of it, so a vertex beyond the ends lies in a hemispherical cap.

    Args:
        vertices: points [m], shape (N, 3), in the mesh frame.

    Returns:
        ``(radius, length, placement)``: radius [m], FULL segment length [m] (what ``coal.Capsule(radius, length)``
        takes), and the capsule frame in the mesh frame (``pin.SE3``: origin at the segment midpoint, z along the
        segment, as coal's capsules are).

    Raises:
        RobotModelError: ``vertices`` is empty, not of shape (N, 3) or not finite.
    """
    points = np.asarray(vertices, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0 or not np.all(np.isfinite(points)):
        raise RobotModelError(f"capsule fit needs finite vertices of shape (N, 3), got shape {points.shape}")
    centroid = points.mean(axis=0)
    centred = points - centroid
    _, eigenvectors = np.linalg.eigh(centred.T @ centred)  # ascending eigenvalues: the last column is the main axis
    rotation = eigenvectors.copy()
    if np.linalg.det(rotation) < 0.0:
        rotation[:, 0] = -rotation[:, 0]
    local = centred @ rotation  # coordinates in the PCA frame, z along the main axis
    centre_xy = _enclosing_circle_centre(local[:, :2])
    rho2 = np.sum((local[:, :2] - centre_xy) ** 2, axis=1)  # squared distances to the axis [m^2]
    radius = float(np.sqrt(rho2.max()))
    reach = np.sqrt(np.maximum(radius**2 - rho2, 0.0))  # half-chord of the radius-sphere at each vertex [m]
    top = float(np.max(local[:, 2] - reach))  # the segment must reach at least here...
    bottom = float(np.min(local[:, 2] + reach))  # ...and start at most here
    if top < bottom:  # a sphere of that radius around any point of [top, bottom] holds every vertex
        top = bottom = 0.5 * (top + bottom)
    centre_local = np.array([centre_xy[0], centre_xy[1], 0.5 * (top + bottom)])
    placement = pin.SE3(rotation, centroid + rotation @ centre_local)
    # the extreme vertices sit on the surface: inflate a hair so rounding never leaves one outside
    radius += _RADIUS_SLACK * max(radius, float(np.abs(centred).max()), 1e-300)
    return radius, top - bottom, placement


def _enclosing_circle_centre(points: np.ndarray) -> np.ndarray:
    """Centre of the smallest circle enclosing 2-D points, shape (2,), by Welzl's randomised incremental method.

    Only the centre matters: the caller takes the radius as the exact largest distance to it, so rounding here
    can cost tightness but never containment. The points are first reduced to their 2-D convex hull.
    """
    candidates = points
    if points.shape[0] > 3:
        try:
            from scipy.spatial import ConvexHull, QhullError

            candidates = points[ConvexHull(points).vertices]
        except (QhullError, ValueError):  # collinear or coincident projections: keep every point
            candidates = points
    rng = np.random.default_rng(0)
    pts = candidates[rng.permutation(candidates.shape[0])]
    centre, r2 = pts[0].copy(), 0.0
    tol = 1e-12 * (1.0 + float(np.abs(pts).max()) ** 2)
    for i in range(1, pts.shape[0]):
        if np.sum((pts[i] - centre) ** 2) <= r2 + tol:
            continue
        centre, r2 = pts[i].copy(), 0.0
        for j in range(i):
            if np.sum((pts[j] - centre) ** 2) <= r2 + tol:
                continue
            centre = 0.5 * (pts[i] + pts[j])
            r2 = float(np.sum((pts[i] - centre) ** 2))
            for k in range(j):
                if np.sum((pts[k] - centre) ** 2) <= r2 + tol:
                    continue
                centre = _circumcentre(pts[i], pts[j], pts[k])
                r2 = float(np.sum((pts[i] - centre) ** 2))
    return centre


def _circumcentre(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Centre of the circle through three 2-D points; for (nearly) collinear ones, the midpoint of the farthest two."""
    ab, ac = b - a, c - a
    det = 2.0 * (ab[0] * ac[1] - ab[1] * ac[0])
    if abs(det) < 1e-14 * (1.0 + float(ab @ ab + ac @ ac)):
        pairs = ((a, b), (a, c), (b, c))
        p, q = max(pairs, key=lambda pq: float(np.sum((pq[0] - pq[1]) ** 2)))
        return 0.5 * (p + q)
    nab, nac = float(ab @ ab), float(ac @ ac)
    return a + np.array([ac[1] * nab - ab[1] * nac, ab[0] * nac - ac[0] * nab]) / det


def bounding_capsule(mesh: coal.CollisionGeometry) -> tuple[coal.Capsule, pin.SE3]:
    """Conservative bounding capsule of a mesh (see :func:`fit_capsule`) and its placement in the mesh frame."""
    radius, length, placement = fit_capsule(mesh_vertices(mesh))
    return coal.Capsule(radius, length), placement


def load_convex_mesh(
    path: str | Path, scale: Sequence[float] | np.ndarray = (1.0, 1.0, 1.0), *, field: str = "obstacles.mesh"
) -> coal.ConvexBase:
    """Load a mesh file (STL, OBJ, DAE, ... anything Assimp reads) as the convex hull of its vertices.

    Args:
        path: the mesh file.
        scale: scale factor per axis of the file's coordinates [-], shape (3,); vertices come out in [m].
        field: dotted scenario field named in errors.

    Returns:
        the convex hull (``coal.ConvexBase``) in the file's frame, scaled.

    Raises:
        ConfigError: the file does not exist or cannot be read, or ``scale`` is not 3 positive numbers.
    """
    file = Path(path).expanduser()
    if not file.is_file():
        raise ConfigError(field, f"mesh file {str(file)!r} not found")
    factors = np.asarray(scale, dtype=float).reshape(-1)
    if factors.shape != (3,) or not np.all(np.isfinite(factors)) or np.any(factors <= 0.0):
        raise ConfigError(field, f"mesh scale must be 3 positive numbers (x, y, z) [-], got {list(np.ravel(scale))}")
    try:
        mesh = coal.MeshLoader().load(str(file), factors)
    except Exception as exc:  # Assimp errors come back as RuntimeError/ValueError, their first line a source path
        lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
        messages = [line.removeprefix("message:").strip() for line in lines if line.startswith("message:")]
        reason = messages[0] if messages else (lines[-1] if lines else type(exc).__name__)
        raise ConfigError(field, f"Assimp cannot read mesh file {str(file)!r}: {reason}") from None
    if mesh is None or mesh.num_vertices < 4:
        raise ConfigError(field, f"mesh file {str(file)!r} has fewer than 4 vertices: not a solid")
    try:
        return convex_hull(mesh, str(file))
    except RobotModelError as exc:
        raise ConfigError(field, str(exc)) from None
