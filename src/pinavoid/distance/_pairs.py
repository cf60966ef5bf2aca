"""Compiled distances of the robot's pairs, one control step at a time: the sphere, capsule and half-space pairs in
closed form (coal's, tests/test_fused.py), pairs of two polytopes (convex hulls, boxes) by the compiled GJK
(:mod:`._gjk`), a capsule or sphere link against a point cloud by the compiled nearest-point search (the kernel
the per-step ``Distances`` calls, :func:`cloud_distance`), the other pairs listed for coal (the caller's, between
two calls), the critical points with their
Jacobians J_F and their obstacles' velocities v₂. The compiled loop
(:mod:`pinavoid.sim._loop`) and the compiled controller step of one's own loop
(:class:`~pinavoid.control.AvoidanceController`) call :func:`critical_points` after :func:`place`; the tables come
from :class:`pinavoid.distance.compiled.CompiledPairs`.

Tables (built by :class:`~pinavoid.distance.compiled.CompiledPairs`):

* ``G`` (geometries, 23): the parent joint (0: the world), the placement in its frame (rotation 1:10 row-major,
  translation 10:13), the half-length of the segment (13; 0 for a sphere), the radius (14), the kind (15:
  :data:`SEGMENT` for a sphere or capsule; :data:`HALFSPACE` for a half-space fixed to the world, whose world normal
  n is in 1:4, a point of its plane's origin in 10:13 and its offset d in 13: the solid is (x − t)·n ≤ d;
  :data:`COAL` for a shape only coal computes, whose 13 and 14 are those of a capsule holding it, centred at 16:19
  along 20:23 in its frame), and a sphere holding it (centre 16:19 in its frame, radius 19).
  A point cloud is a row of its own (15: :data:`CLOUD`, fixed to the world, its pose in 1:13 placed as any
  obstacle's); its points are in the shapes' cloud table (:func:`cloud_distance`).
* ``pairs`` (pairs, 3): the geometries of every pair (robot–obstacle pairs first, then robot–robot), the first one
  the robot's link (the normal points from it to the second, as coal's), and how it is computed (:data:`SEGMENT`:
  closed form; :data:`COAL`: the compiled GJK or coal; :data:`CLOUD`: a capsule or sphere link against a point
  cloud, its nearest point by :func:`pinavoid.distance._kernels.segments_cloud_nearest`, every step, as
  :class:`~pinavoid.distance.Distances` computes it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._gjk import gjk_distance_into
from ._gjk import takes as gjk_takes
from ._gjk import workspace as gjk_workspace
from ._kernels import point_jacobians, rigid_point_velocities, segments_cloud_points

#: critical_points' statuses: the points are in; pairs for coal (``need``): to be resumed once their results are in;
#: more critical points than the log's columns
POINTS, COAL_PAIRS, WIDEN = 0, 6, 5
#: columns of the geometry table G, and its kinds: a sphere or capsule, a half-space, a shape only coal computes
JOINT, ROTATION, TRANSLATION, HALF, RADIUS, KIND, CENTRE, BOUND, AXIS = 0, 1, 10, 13, 14, 15, 16, 19, 20
SEGMENT, HALFSPACE, COAL, CLOUD = 0, 1, 2, 3
#: the cloud table's columns of each cloud's ranges (:func:`cloud_distance`): its points, clusters and groups
POINTS_FROM, POINTS_TO, CLUSTERS_FROM, CLUSTERS_TO, GROUPS_FROM, GROUPS_TO = 0, 1, 2, 3, 4, 5
#: a capsule whose axis is within this of the plane of a half-space [-] (|n·z|) touches it with its centre (coal's
#: support function: Eigen's dummy precision)
_PARALLEL = 1e-12
#: nearest points of two segments closer than this [m] give no direction but round-off's: the pair goes to coal
_COINCIDENT = 1e-12


@njit(cache=True, error_model="numpy")
def place(G: np.ndarray, oR: np.ndarray, op: np.ndarray, ends: np.ndarray, poses: np.ndarray) -> None:
    """The world pose of every geometry but the half-spaces into ``poses`` (g, 4, 3: rotation, then translation) and
    the world segment of every sphere or capsule (its axis is its local z, as coal's) into ``ends`` (g, 2, 3): its
    start p = c − d/2 and its direction d = 2 h z (a sphere: d = 0), coal's parametrization; for a :data:`COAL`
    shape, the segment of the capsule holding it."""
    for g in range(G.shape[0]):
        if G[g, KIND] == HALFSPACE:
            continue
        j = int(G[g, JOINT])
        for a in range(3):
            c = op[j, a]
            for b in range(3):
                c += oR[j, a, b] * G[g, TRANSLATION + b]
                r = 0.0
                for k in range(3):
                    r += oR[j, a, k] * G[g, ROTATION + 3 * k + b]
                poses[g, a, b] = r
            poses[g, 3, a] = c
        half = G[g, HALF]
        if G[g, KIND] == SEGMENT:
            for a in range(3):
                d = 2.0 * half * poses[g, a, 2]
                ends[g, 0, a] = poses[g, 3, a] - d / 2.0
                ends[g, 1, a] = d
        else:  # the capsule holding it: the bound of its pairs
            for a in range(3):
                c, z = poses[g, 3, a], 0.0
                for b in range(3):
                    c += poses[g, a, b] * G[g, CENTRE + b]
                    z += poses[g, a, b] * G[g, AXIS + b]
                ends[g, 0, a] = c - half * z
                ends[g, 1, a] = 2.0 * half * z


@njit(cache=True, error_model="numpy")
def _place_obstacle(G: np.ndarray, poses: np.ndarray, g: int, plane: np.ndarray, pose: np.ndarray) -> None:
    """Geometry ``g`` (fixed to the world) at ``pose`` (12,: rotation row-major, position); a half-space
    (``plane[3]``) gets its world normal R n (n = ``plane[:3]``, its own frame's) and its pose for coal."""
    if plane[3] != 0.0:
        for a in range(3):
            G[g, ROTATION + a] = pose[3 * a] * plane[0] + pose[3 * a + 1] * plane[1] + pose[3 * a + 2] * plane[2]
            for b in range(3):
                poses[g, a, b] = pose[3 * a + b]
            poses[g, 3, a] = pose[9 + a]
    else:
        for a in range(9):
            G[g, ROTATION + a] = pose[a]
    for a in range(3):
        G[g, TRANSLATION + a] = pose[9 + a]


@njit(cache=True, error_model="numpy", inline="always")
def _clamped(num: float, den: float) -> float:
    """num / den clamped to [0, 1] (den ≥ 0)."""
    if num <= 0.0:
        return 0.0
    if num >= den:
        return 1.0
    return num / den


@njit(cache=True, error_model="numpy")
def segments_nearest(ends: np.ndarray, first: int, second: int, w: np.ndarray) -> None:
    """The nearest points of two segments (Ericson, Real-Time Collision Detection §5.1.9, with coal's treatment of
    degenerate and parallel segments: the same points where the nearest pair is not unique) into ``w`` (2, 3)."""
    eps = 100.0 * 2.220446049250313e-16
    d1, d2 = ends[first, 1], ends[second, 1]
    p1, p2 = ends[first, 0], ends[second, 0]
    r0, r1, r2 = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d1[0] * r0 + d1[1] * r1 + d1[2] * r2
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r0 + d2[1] * r1 + d2[2] * r2
    s, t = 0.0, 0.0  # parameters along d1 and d2, in [0, 1]
    if a <= eps:
        if e > eps:
            t = _clamped(f, e)
    elif e <= eps:
        s = _clamped(-c, a)
    else:
        denom = max(a * e - b * b, 0.0)  # 0 for parallel segments
        if denom > eps:
            s = _clamped(b * f - c * e, denom)
            u = b * s + f
        else:
            u = f
        if u <= 0.0:
            s, t = _clamped(-c, a), 0.0
        elif u >= e:
            s, t = _clamped(b - c, a), 1.0
        else:
            t = u / e
    for k in range(3):
        w[0, k] = p1[k] + s * d1[k] if s != 1.0 else p1[k] + d1[k]
        w[1, k] = p2[k] + t * d2[k] if t != 1.0 else p2[k] + d2[k]


@njit(cache=True, error_model="numpy")
def pair_distance(ends: np.ndarray, G: np.ndarray, first: int, second: int, out: np.ndarray) -> float:
    """Signed distance [m] of two geometries (spheres, capsules; the second may be a half-space), and into ``out``
    (3, 3) the nearest point on the first, on the second and the unit normal from the first to the second (coal's:
    inside each other the points are where each surface is deepest in the other). Segments whose nearest points
    coincide (a sphere centred on a capsule's axis, crossing axes, concentric spheres) have no normal but
    round-off's: it is NaN then, for the caller to ask coal."""
    r1 = G[first, RADIUS]
    if G[second, KIND] == HALFSPACE:  # the first's support point against the plane (its centre if parallel)
        n0, n1, n2 = G[second, ROTATION], G[second, ROTATION + 1], G[second, ROTATION + 2]
        p, d = ends[first, 0], ends[first, 1]
        half = G[first, HALF]
        along = -(n0 * d[0] + n1 * d[1] + n2 * d[2]) / (2.0 * half) if half > 0.0 else 0.0  # −n·z, as coal: its
        s = 1.0 if along > _PARALLEL else (0.0 if along < -_PARALLEL else 0.5)  # support's end, or centre if ⟂ n
        x0, x1, x2 = p[0] + s * d[0] - r1 * n0, p[1] + s * d[1] - r1 * n1, p[2] + s * d[2] - r1 * n2
        gap = ((x0 - G[second, TRANSLATION]) * n0 + (x1 - G[second, TRANSLATION + 1]) * n1
               + (x2 - G[second, TRANSLATION + 2]) * n2) - G[second, HALF]  # fmt: skip
        out[0, 0], out[0, 1], out[0, 2] = x0, x1, x2
        out[1, 0], out[1, 1], out[1, 2] = x0 - gap * n0, x1 - gap * n1, x2 - gap * n2
        out[2, 0], out[2, 1], out[2, 2] = -n0, -n1, -n2
        return gap
    segments_nearest(ends, first, second, out)  # the segments' nearest points into rows 0 and 1 first
    dx, dy, dz = out[1, 0] - out[0, 0], out[1, 1] - out[0, 1], out[1, 2] - out[0, 2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not length > _COINCIDENT:  # no direction but round-off's: NaN normal (the caller asks coal)
        out[2, 0], out[2, 1], out[2, 2] = np.nan, np.nan, np.nan
        return length - (r1 + G[second, RADIUS])
    dx, dy, dz = dx / length, dy / length, dz / length
    r2 = G[second, RADIUS]
    out[0, 0], out[0, 1], out[0, 2] = out[0, 0] + r1 * dx, out[0, 1] + r1 * dy, out[0, 2] + r1 * dz
    out[1, 0], out[1, 1], out[1, 2] = out[1, 0] - r2 * dx, out[1, 1] - r2 * dy, out[1, 2] - r2 * dz
    out[2, 0], out[2, 1], out[2, 2] = dx, dy, dz
    return length - (r1 + r2)


@njit(cache=True, error_model="numpy", inline="always")
def _centre(poses: np.ndarray, G: np.ndarray, g: int, a: int) -> float:
    """World coordinate ``a`` of geometry ``g``'s bounding-sphere centre."""
    return (poses[g, 3, a] + poses[g, a, 0] * G[g, CENTRE] + poses[g, a, 1] * G[g, CENTRE + 1]
            + poses[g, a, 2] * G[g, CENTRE + 2])  # fmt: skip


@njit(cache=True, error_model="numpy")
def _lower_bound(poses: np.ndarray, G: np.ndarray, first: int, second: int) -> float:
    """A lower bound of the pair's distance [m] from each geometry's bounding sphere (a half-space's plane)."""
    f0, f1, f2 = _centre(poses, G, first, 0), _centre(poses, G, first, 1), _centre(poses, G, first, 2)
    if G[second, KIND] == HALFSPACE:
        bound = ((f0 - G[second, TRANSLATION]) * G[second, ROTATION] + (f1 - G[second, TRANSLATION + 1])
                 * G[second, ROTATION + 1] + (f2 - G[second, TRANSLATION + 2]) * G[second, ROTATION + 2]
                 - G[second, HALF] - G[first, BOUND])  # fmt: skip
    else:
        g0 = f0 - _centre(poses, G, second, 0)
        g1 = f1 - _centre(poses, G, second, 1)
        g2 = f2 - _centre(poses, G, second, 2)
        bound = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2) - G[first, BOUND] - G[second, BOUND]
    return bound - 1e-9 * (1.0 + abs(bound))  # below the distance whatever the rounding


@njit(cache=True, error_model="numpy")
def _nearest(values: np.ndarray, split: int) -> tuple[float, float]:
    """The smallest computed (not NaN) robot–obstacle (pairs before ``split``) and robot–robot distances [m]."""
    best_o, best_s = np.inf, np.inf
    for i in range(values.shape[0]):
        if values[i] == values[i]:
            if i < split:
                best_o = min(best_o, values[i])
            else:
                best_s = min(best_s, values[i])
    return best_o, best_s


@njit(cache=True, error_model="numpy")
def support_distance(shapes: tuple, G: np.ndarray, poses: np.ndarray, first: int, second: int, out: np.ndarray,
                     simplex: np.ndarray) -> float:  # fmt: skip
    """The distance [m] of a pair by the compiled GJK (:mod:`._gjk`) at the geometries' ``poses``, and its nearest
    points and normal into ``out`` (as :func:`pair_distance`), or NaN, for coal: a pair the compiled GJK does not
    take as coal measures it (:func:`pinavoid.distance._gjk.takes`: a sphere or capsule against a cylinder or cone;
    a hull against a half-space, which coal's distance puts ~1e-9 m off its support point; the two loops are to
    agree to round-off), or the pair touching or overlapping.

    ``shapes``: (each geometry's GJK kind (−1: none), first vertex and vertex count, (g, 3); its parameters (g, 4);
    every hull's vertices, in its frame (V, 3); the point clouds' table, :func:`cloud_distance`'s)."""
    kinds, params, vertices = shapes[0], shapes[1], shapes[2]
    k1, k2 = kinds[first, 0], kinds[second, 0]
    if not gjk_takes(k1, k2):  # (a sphere or capsule against a cylinder or cone: coal's, to its tolerance)
        return np.nan
    if G[second, KIND] == HALFSPACE:  # (coal's distance of a hull to a half-space is off its support point by ~1e-9 m)
        return np.nan
    v1 = vertices[kinds[first, 1] : kinds[first, 1] + kinds[first, 2]]
    R1, t1 = poses[first, :3], poses[first, 3]
    v2 = vertices[kinds[second, 1] : kinds[second, 1] + kinds[second, 2]]
    return gjk_distance_into(k1, params[first], v1, R1, t1, k2, params[second], v2, poses[second, :3],
                             poses[second, 3], out, simplex)  # fmt: skip


@njit(cache=True, error_model="numpy")
def cloud_distance(ends: np.ndarray, poses: np.ndarray, G: np.ndarray, clouds: tuple, first: int, second: int,
                   out: np.ndarray) -> float:  # fmt: skip
    """The distance [m] of sphere or capsule ``first`` to its nearest ball of cloud ``second`` (a :data:`CLOUD`
    row, placed in ``poses``), its nearest points and the normal from the link to the point into ``out`` (3, 3), by
    :func:`~pinavoid.distance._kernels.segments_cloud_points`, the kernel :class:`~pinavoid.distance.Distances`
    calls (its axis segment c ∓ h z, as Pinocchio places its ends; exact at any distance).

    ``clouds``: (each geometry's cloud (−1: none) (g,), each cloud's ranges (C, 6: :data:`POINTS_FROM` …), each
    cloud's points' radius [m] (C,), then the clouds' clustered arrays one after the other: the points in their
    cloud's frame (N, 3), the clusters' starts and ends (each cloud's own point indices), centres, radii, the groups'
    first and last clusters (each cloud's own cluster indices), centres and radii)."""
    c = clouds[0][second]
    rng = clouds[1][c]
    p0, p1, c0, c1, g0, g1 = rng[0], rng[1], rng[2], rng[3], rng[4], rng[5]
    A, B, radii = np.empty((1, 3)), np.empty((1, 3)), np.empty(1)
    half = G[first, HALF]
    for k in range(3):  # Pinocchio's placement.act((0, 0, ∓h)): R (0, 0, ∓h) + t
        A[0, k] = poses[first, k, 2] * -half + poses[first, 3, k]
        B[0, k] = poses[first, k, 2] * half + poses[first, 3, k]
    radii[0] = G[first, RADIUS]
    cloud = (clouds[3][p0:p1], clouds[4][c0:c1], clouds[5][c0:c1], clouds[6][c0:c1], clouds[7][c0:c1],
             clouds[8][g0:g1], clouds[9][g0:g1], clouds[10][g0:g1], clouds[11][g0:g1])  # fmt: skip
    found = np.empty((1, 3, 3))
    value = segments_cloud_points(A, B, poses[second, :3], poses[second, 3], radii, clouds[2][c], cloud, found)[0]
    for a in range(3):
        for b in range(3):
            out[a, b] = found[0, a, b]
    return value


@njit(cache=True, error_model="numpy")
def place_all(G: np.ndarray, oR: np.ndarray, op: np.ndarray, ends: np.ndarray, poses: np.ndarray,
              movers: tuple, j: int) -> None:  # fmt: skip
    """Every geometry at step ``j``: the moving obstacles where ``movers``' motion row ``j`` puts them, then
    :func:`place`."""
    moving, planes, motion = movers[0], movers[1], movers[2]
    for i in range(moving.shape[0]):
        _place_obstacle(G, poses, moving[i], planes[i], motion[j, i])
    place(G, oR, op, ends, poses)


@njit(cache=True, error_model="numpy")
def _no_points(k: int, n: int) -> tuple:
    """:func:`critical_points`' points when it returns before them (coal's pairs, a wider log): their count ``k`` and
    no arrays (n joints)."""
    return (k, 0, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, n)), np.zeros(0), np.zeros((0, 3)))


@njit(cache=True, error_model="numpy")
def critical_points(geometry: tuple, work: tuple, movers: tuple, S: np.ndarray, j: int, resumed: bool,
                    width: int) -> tuple:  # fmt: skip
    """The step's critical points, the geometries placed (:func:`place_all`): (status, the nearest robot–obstacle
    and robot–robot distances [m], the points (their count k, the robot–obstacle ones among them, d, n, J_F, K_prox,
    v₂), their pairs (k,)). Status :data:`COAL_PAIRS`: the pairs only coal computes (or whose nearest points
    coincide) that may be within their K_prox or nearer than their kind's nearest are listed in ``need`` (their
    count in ``need[-1]``): the caller writes their ``values`` and ``nearest`` (coal's) and calls again with
    ``resumed``; :data:`WIDEN`: more than ``width`` points (k is their count).

    ``geometry``: (G, ``pairs``, each pair's K_prox, the joints moving each pair's robot point and its other point
    (masks), whether a pair is robot–robot, the number of robot–obstacle pairs, the geometries' shapes for the
    compiled GJK (:func:`support_distance`)). ``work``: (ends, poses, every
    pair's distance (NaN: not computed), its nearest points and normal, ``need``). ``movers``: (the moving
    obstacles' geometries, their planes, their motion rows, each pair's index among them, −1: none). ``S``: the
    joints' world motion subspaces (rows 1…n: the world Jacobian's columns)."""
    G, pairs, kprox, masks, other_masks, relative, n_obstacle_pairs, shapes = geometry
    ends, poses, values, nearest, need = work
    moving, motion, pair_moving = movers[0], movers[2], movers[3]
    n = S.shape[0] - 1
    count = pairs.shape[0]
    near = np.empty(count, dtype=np.int64)
    J_world = np.empty((6, n))
    # every pair within its K_prox, then each kind's nearest: a pair whose bound is not below both is not computed
    wanted = 0  # the pairs for coal
    if not resumed:
        for i in range(count):
            values[i] = np.nan
            if pairs[i, 2] == CLOUD:  # a link and a point cloud: every step, exact (as Distances computes them)
                values[i] = cloud_distance(ends, poses, G, shapes[3], pairs[i, 0], pairs[i, 1], nearest[i])
        for sweep in range(2):  # the closed-form pairs: those within K_prox, then those below their kind's nearest
            best_o, best_s = _nearest(values, n_obstacle_pairs)
            for i in range(count):
                if pairs[i, 2] != SEGMENT or (sweep == 1 and values[i] == values[i]):
                    continue
                bound = _lower_bound(poses, G, pairs[i, 0], pairs[i, 1])
                best = best_o if i < n_obstacle_pairs else best_s
                if bound >= kprox[i] and (sweep == 0 or bound >= best):
                    continue
                d = pair_distance(ends, G, pairs[i, 0], pairs[i, 1], nearest[i])
                if math.isnan(nearest[i, 2, 0]):  # coincident nearest points: coal's own choice
                    need[wanted] = i
                    wanted += 1
                    values[i] = -np.inf  # (a placeholder below any bound; coal's value replaces it)
                    continue
                values[i] = d
                if i < n_obstacle_pairs:
                    best_o = min(best_o, d)
                else:
                    best_s = min(best_s, d)
    # the pairs without a closed form, in the order of their bounds (the capsules holding them): each computed while
    # its bound is below its K_prox (the first call of the step) or its kind's nearest so far; by the compiled GJK
    # where it takes them (two polytopes: :func:`support_distance`), else listed for coal, whose results come back
    # with `resumed`. A kind with no distance yet lists its pair of least bound only (its nearest is then known on
    # the next call), not every pair that its unknown nearest cannot exclude
    best_o, best_s = _nearest(values, n_obstacle_pairs)
    candidates = 0
    for i in range(count):
        if pairs[i, 2] == COAL and values[i] != values[i]:
            near[candidates] = i
            candidates += 1
    if candidates:
        bounds, scratch, simplex = np.empty(candidates), np.empty((3, 3)), gjk_workspace()
        for c in range(candidates):
            i = near[c]
            bound = pair_distance(ends, G, pairs[i, 0], pairs[i, 1], scratch)  # of the capsules holding them
            bounds[c] = bound - 1e-9 * (1.0 + abs(bound))
        order = np.argsort(bounds)
        listed = near[:candidates].copy()
        pending = np.zeros(2, dtype=np.bool_)  # a kind whose nearest is unknown has a pair listed for coal
        for o in range(candidates):
            i, bound = listed[order[o]], bounds[order[o]]
            obstacle = i < n_obstacle_pairs
            kind = 0 if obstacle else 1
            within = not resumed and bound < kprox[i]
            best = best_o if obstacle else best_s
            if not (within or (bound < best and not (pending[kind] and best == np.inf))):
                continue
            d = support_distance(shapes, G, poses, pairs[i, 0], pairs[i, 1], nearest[i], simplex)
            if d != d:  # none, touching or overlapping: coal's
                need[wanted] = i
                wanted += 1
                pending[kind] = True
                continue
            values[i] = d
            if obstacle:
                best_o = min(best_o, d)
            else:
                best_s = min(best_s, d)
    if wanted:
        need[need.shape[0] - 1] = wanted
        none: int = np.int64(0)  # type: ignore[assignment]  # (an int64, as below: not a literal's own compile)
        return COAL_PAIRS, best_o, best_s, _no_points(none, n), near[:0]
    best_o, best_s = _nearest(values, n_obstacle_pairs)
    k = 0
    for i in range(count):
        if values[i] < kprox[i]:
            near[k] = i
            k += 1
    if k > width:
        return WIDEN, best_o, best_s, _no_points(k, n), near[:0]  # (k: the columns the log needs)
    critical = near[:k]
    n_obs = 0
    for c in range(k):
        if critical[c] < n_obstacle_pairs:
            n_obs += 1
    p_robot, p_other = np.empty((k, 3)), np.empty((k, 3))
    normals, distances, kp = np.empty((k, 3)), np.empty(k), np.empty(k)
    for c in range(k):
        i = critical[c]
        for r in range(3):
            p_robot[c, r] = nearest[i, 0, r]
            p_other[c, r] = nearest[i, 1, r]
            normals[c, r] = nearest[i, 2, r]
        distances[c], kp[c] = values[i], kprox[i]
    for c in range(n):
        for r in range(6):
            J_world[r, c] = S[c + 1, r]
    jacobians = point_jacobians(J_world, p_robot, p_other, masks, other_masks, relative, critical)
    # v₂: each point's velocity on its obstacle, from the twist of each moving one (as Distances gives it)
    others = np.zeros((k, 3))
    for mi in range(moving.shape[0]):
        rows_of = np.flatnonzero(pair_moving[critical] == mi)
        if rows_of.size:
            twist = motion[j, mi]
            rigid_point_velocities(twist[12:15], twist[15:18], twist[9:12], p_other, rows_of, others)
    return POINTS, best_o, best_s, (k, n_obs, distances, normals, jacobians, kp, others), critical


def no_clouds(geometries: int) -> tuple:
    """The cloud table of ``geometries`` geometries without a point cloud (:func:`cloud_distance`'s layout)."""
    index, ranges = np.full(geometries, -1, dtype=np.int64), np.zeros((0, 6), dtype=np.int64)
    ints, reals, points = np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3))
    return (index, ranges, reals, points, ints, ints, points, reals, ints, ints, points, reals)


def warm() -> None:
    """Load (or compile) the pieces :func:`critical_points` calls, with the argument types it calls them with
    (C-contiguous float64 and int64 arrays, int64 indices), so its own compilation finds them ready (the warm-up
    runs this beside the process compiling the dynamics' kernels)."""
    G, poses, ends = np.zeros((2, 23)), np.zeros((2, 4, 3)), np.zeros((2, 2, 3))
    G[1, JOINT], G[:, ROTATION], G[:, ROTATION + 4], G[:, ROTATION + 8], G[:, RADIUS] = 1.0, 1.0, 1.0, 1.0, 0.1
    oR, op = np.zeros((2, 3, 3)), np.zeros((2, 3))
    oR[:, 0, 0] = oR[:, 1, 1] = oR[:, 2, 2] = 1.0
    out, pose = np.zeros((3, 3)), np.zeros(12)
    one, two = 0, 1  # (int64, as the table entries run_steps passes)
    place(G, oR, op, ends, poses)
    _place_obstacle(G, poses, two, np.zeros(4), pose)
    segments_nearest(ends, one, two, out)
    pair_distance(ends, G, one, two, out)
    _lower_bound(poses, G, one, two)
    _nearest(np.zeros(2), one)
    # the step's two calls, with the tables' types (CompiledPairs'): a sphere on joint 1 and a static sphere
    pairs = np.array([[1, 0, SEGMENT]], dtype=np.int64)
    shapes = (np.full((2, 3), -1, dtype=np.int64), np.zeros((2, 4)), np.zeros((0, 3)), no_clouds(2))
    geometry = (G, pairs, np.full(1, 0.2), np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1, dtype=np.bool_), 1, shapes)
    movers = (np.zeros(0, dtype=np.int64), np.zeros((0, 4)), np.zeros((1, 0, 18)), np.full(1, -1, dtype=np.int64))
    work = (ends, poses, np.full(1, np.nan), np.zeros((1, 3, 3)), np.zeros(2, dtype=np.int64))
    S = np.zeros((2, 6))
    S[1, 5] = 1.0
    place_all(G, oR, op, ends, poses, movers, 0)
    critical_points(geometry, work, movers, S, 0, False, 1)
