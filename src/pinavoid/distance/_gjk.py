"""A compiled GJK distance between two convex shapes: the pairs the control loop's closed forms do not cover (boxes,
cylinders, cones, convex hulls) without a call back into Python for coal.

The distance of two convex shapes A and B is that of the origin to their Minkowski difference A − B, which GJK
(Gilbert, Johnson & Keerthi 1988) approaches by simplices of support points w = s_A(−v) − s_B(v), v being the
simplex's point nearest the origin. The nearest point of a simplex (and the sub-simplex it lies on) is found by the
signed-volumes subalgorithm of Montanari, Petrinic & Barbieri (2017): barycentric coordinates as ratios of signed
volumes (areas, lengths) of the simplex projected where it is largest, so that a thin simplex keeps its accuracy.
The loop stops when the duality gap ‖v‖² − v·w (‖v‖ bounds the distance above, v·w/‖v‖ below) is below
:data:`TOLERANCE` ‖v‖² (the distance's relative error), when w is already a vertex of the simplex, or when ‖v‖ no
longer decreases (round-off's floor; accepted below :data:`LOOSE_TOLERANCE`).

Shapes (kinds, integer dispatch; each in its own frame, placed by a rotation R (3, 3) and translation t (3,): world
from shape frame, x_world = R x + t). ``params`` (≥ 4,) float64: the kind's sizes in 0:3 and a swept radius in
:data:`SWEPT` (3; every kind: the shape is its core dilated by a ball of that radius, coal's swept-sphere radius):

* :data:`POINT` — a sphere ``coal.Sphere(r)``: the origin, swept by r (params[3] = r).
* :data:`SEGMENT` — a capsule ``coal.Capsule(r, 2h)``: the segment from −h z to +h z (params[0] = h, the half
  length), swept by r.
* :data:`BOX` — ``coal.Box(2hx, 2hy, 2hz)``: the half sides (hx, hy, hz) in params[0:3] (coal takes full sides).
* :data:`CYLINDER` — ``coal.Cylinder(ρ, 2h)``: radius ρ (params[0]) and half length h (params[1]) along z (coal's
  ``Cylinder(radius, lz)`` takes the full length lz).
* :data:`CONE` — ``coal.Cone(ρ, 2h)``: the base disk of radius ρ (params[0]) at z = −h, the apex at z = +h
  (params[1] = h, half the full length lz of ``coal.Cone(radius, lz)``).
* :data:`CONVEX` — a convex hull (``coal.ConvexBase``): its vertices ``verts`` (V, 3) in its frame; the support is
  the vertex of largest dot product (every vertex, linear in V).

``verts`` is read only for :data:`CONVEX`; the other kinds take any (0, 3) float64 array (one compiled signature for
every kind). The swept radii are handled out of GJK (its cores are points, segments, polytopes; the radii are taken
off the cores' distance along the normal), so a sphere or capsule costs no more than its core.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: the shape kinds: a point or segment (a sphere or capsule with its radius), a box, a cylinder, a cone, a convex hull
POINT, SEGMENT, BOX, CYLINDER, CONE, CONVEX = 0, 1, 2, 3, 4, 5
#: the column of ``params`` that holds the swept radius [m] (every kind)
SWEPT = 3
#: GJK's tolerances on the distance of the cores, relative [-] and absolute [m]: it stops once the distance's upper
#: and lower bounds ‖v‖ and v·w/‖v‖ are within TOLERANCE ‖v‖ + ABSOLUTE (coal's gjk_tolerance is 1e-6, relative);
#: and its iteration cap (coal's gjk_max_iterations is 128)
TOLERANCE, ABSOLUTE, MAX_ITERATIONS = 1e-12, 1e-12, 128
#: the bounds' spread accepted when ‖v‖ stops decreasing before (round-off's floor), relative [-] and absolute [m]
LOOSE_TOLERANCE, LOOSE_ABSOLUTE = 1e-8, 1e-9
#: cores nearer than this times their support points' size [-] touch or overlap: no reliable normal (ask coal)
TOUCHING = 1e-10
#: the columns of the workspace (:func:`workspace`), one row a simplex vertex: w = a − b (0:3), a (3:6), b (6:9), its
#: λ (9), the subalgorithm's (10:13)
_W, _A, _B, _L = 0, 3, 6, 9


@njit(cache=True)
def takes(first: int, second: int) -> bool:
    """Whether :func:`gjk_distance_into` measures a pair of these kinds (−1: none, coal's) as coal does, to
    round-off: two polytopes (boxes, convex hulls), or a sphere or capsule against one (coal's distance of them
    carries its request's ``gjk_tolerance``, which :class:`~pinavoid.distance.Distances` sets to :data:`TOLERANCE`;
    tests/test_gjk.py). Cylinders and cones are given no kind (:func:`pinavoid.distance.compiled.support_shapes`):
    coal's distance of them is not that precise. Two spheres or capsules have a closed form."""
    if first < 0 or second < 0:
        return False
    if first >= BOX and second >= BOX:
        return True
    other = second if first < BOX else first
    if other == BOX:
        return True
    return other == CONVEX


@njit(cache=True, error_model="numpy")
def workspace() -> np.ndarray:
    """A workspace for :func:`gjk_distance_into` (4, 13): the simplex's vertices, one a row (w = a − b, a, b, λ, and the
    subalgorithm's λ)."""
    return np.zeros((4, 13))


@njit(cache=True, error_model="numpy")
def support(kind: int, params: np.ndarray, verts: np.ndarray, R: np.ndarray, t: np.ndarray, d0: float, d1: float,
            d2: float) -> tuple[float, float, float]:  # fmt: skip
    """The world support point [m] of a shape's core (without its swept radius) in the world direction d: a point
    x of the core maximizing d·x (any of them where several do; d need not be unit)."""
    # the direction in the shape's frame: Rᵀ d
    l0 = R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2
    l1 = R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
    l2 = R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
    x0, x1, x2 = 0.0, 0.0, 0.0
    if kind == SEGMENT:
        x2 = params[0] if l2 >= 0.0 else -params[0]
    elif kind == BOX:
        x0 = params[0] if l0 >= 0.0 else -params[0]
        x1 = params[1] if l1 >= 0.0 else -params[1]
        x2 = params[2] if l2 >= 0.0 else -params[2]
    elif kind == CYLINDER:
        radial = math.sqrt(l0 * l0 + l1 * l1)
        if radial > 0.0:
            x0, x1 = params[0] * l0 / radial, params[0] * l1 / radial
        x2 = params[1] if l2 >= 0.0 else -params[1]
    elif kind == CONE:
        radial = math.sqrt(l0 * l0 + l1 * l1)
        h = params[1]
        if params[0] * radial - h * l2 > h * l2:  # a point of the base's rim beats the apex
            x2 = -h
            if radial > 0.0:
                x0, x1 = params[0] * l0 / radial, params[0] * l1 / radial
        else:
            x2 = h
    elif kind == CONVEX:
        best, arg = -np.inf, 0
        for i in range(verts.shape[0]):
            dot = verts[i, 0] * l0 + verts[i, 1] * l1 + verts[i, 2] * l2
            if dot > best:
                best, arg = dot, i
        x0, x1, x2 = verts[arg, 0], verts[arg, 1], verts[arg, 2]
    return (R[0, 0] * x0 + R[0, 1] * x1 + R[0, 2] * x2 + t[0], R[1, 0] * x0 + R[1, 1] * x1 + R[1, 2] * x2 + t[1],
            R[2, 0] * x0 + R[2, 1] * x1 + R[2, 2] * x2 + t[2])  # fmt: skip


@njit(cache=True, error_model="numpy")
def _same_sign(a: float, b: float) -> bool:
    """Both positive or both negative (a zero matches nothing: the sub-simplices are tried)."""
    return (a > 0.0 and b > 0.0) or (a < 0.0 and b < 0.0)


@njit(cache=True, error_model="numpy")
def _norm2(S: np.ndarray, col: int) -> float:
    """‖Σ λ_s w_s‖² of the simplex's vertices, λ in column ``col``."""
    v0 = S[0, col] * S[0, 0] + S[1, col] * S[1, 0] + S[2, col] * S[2, 0] + S[3, col] * S[3, 0]
    v1 = S[0, col] * S[0, 1] + S[1, col] * S[1, 1] + S[2, col] * S[2, 1] + S[3, col] * S[3, 1]
    v2 = S[0, col] * S[0, 2] + S[1, col] * S[1, 2] + S[2, col] * S[2, 2] + S[3, col] * S[3, 2]
    return v0 * v0 + v1 * v1 + v2 * v2


@njit(cache=True, error_model="numpy")
def _s1d(S: np.ndarray, i: int, j: int, col: int) -> int:
    """The point of segment w_i w_j nearest the origin: its λ into column ``col``; returns the mask of the vertices
    it lies on."""
    for s in range(4):
        S[s, col] = 0.0
    t0, t1, t2 = S[j, 0] - S[i, 0], S[j, 1] - S[i, 1], S[j, 2] - S[i, 2]
    tt = t0 * t0 + t1 * t1 + t2 * t2
    # the origin's projection w_i + u t on the line (u: the ratio of the signed lengths along t)
    u = -(S[i, 0] * t0 + S[i, 1] * t1 + S[i, 2] * t2) / tt if tt > 0.0 else 0.0
    if u > 0.0 and u < 1.0:
        S[i, col], S[j, col] = 1.0 - u, u
        return (1 << i) | (1 << j)
    if u >= 1.0:
        S[j, col] = 1.0
        return 1 << j
    S[i, col] = 1.0
    return 1 << i


@njit(cache=True, error_model="numpy")
def _s2d(S: np.ndarray, i: int, j: int, k: int, col: int) -> int:
    """The point of triangle w_i w_j w_k nearest the origin: its λ into column ``col`` (``col + 1``: its edges');
    returns the mask of the vertices it lies on."""
    a0, a1, a2 = S[j, 0] - S[i, 0], S[j, 1] - S[i, 1], S[j, 2] - S[i, 2]
    b0, b1, b2 = S[k, 0] - S[i, 0], S[k, 1] - S[i, 1], S[k, 2] - S[i, 2]
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    nn = n0 * n0 + n1 * n1 + n2 * n2
    C1, C2, C3, mu = 0.0, 0.0, 0.0, 0.0  # a degenerate triangle: its edges only
    if nn > 0.0:
        s = (S[i, 0] * n0 + S[i, 1] * n1 + S[i, 2] * n2) / nn
        p0, p1, p2 = s * n0, s * n1, s * n2  # the origin's projection on the triangle's plane
        # the projection on the coordinate plane where the triangle is largest, (J, K) after I cyclically: its signed
        # area is n_I; those of the triangles with p in place of one vertex over n_I are the barycentric coordinates
        if abs(n0) >= abs(n1) and abs(n0) >= abs(n2):
            J, K, mu, pJ, pK = 1, 2, n0, p1, p2
        elif abs(n1) >= abs(n2):
            J, K, mu, pJ, pK = 2, 0, n1, p2, p0
        else:
            J, K, mu, pJ, pK = 0, 1, n2, p0, p1
        iJ, iK, jJ, jK, kJ, kK = S[i, J], S[i, K], S[j, J], S[j, K], S[k, J], S[k, K]
        C1 = (jJ - pJ) * (kK - pK) - (jK - pK) * (kJ - pJ)  # (p, w_j, w_k)
        C2 = (pJ - iJ) * (kK - iK) - (pK - iK) * (kJ - iJ)  # (w_i, p, w_k)
        C3 = (jJ - iJ) * (pK - iK) - (jK - iK) * (pJ - iJ)  # (w_i, w_j, p)
        if _same_sign(mu, C1) and _same_sign(mu, C2) and _same_sign(mu, C3):
            for r in range(4):
                S[r, col] = 0.0
            S[i, col], S[j, col], S[k, col] = C1 / mu, C2 / mu, C3 / mu
            return (1 << i) | (1 << j) | (1 << k)
    best, best_mask, sub = np.inf, 0, col + 1
    for e in range(3):  # the edges facing the origin's projection (every edge of a degenerate triangle)
        if _same_sign(mu, C1 if e == 0 else (C2 if e == 1 else C3)):
            continue
        mask = _s1d(S, j if e == 0 else i, j if e == 2 else k, sub)  # the edge opposite vertex e
        d = _norm2(S, sub)
        if d < best:
            best, best_mask = d, mask
            for r in range(4):
                S[r, col] = S[r, sub]
    return best_mask


@njit(cache=True, error_model="numpy")
def _volume(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, c0: float, c1: float, c2: float,
            d0: float, d1: float, d2: float) -> float:  # fmt: skip
    """The signed volume (× 6) of the tetrahedron a b c d: (b − a)·((c − a) × (d − a))."""
    e0, e1, e2 = b0 - a0, b1 - a1, b2 - a2
    f0, f1, f2 = c0 - a0, c1 - a1, c2 - a2
    g0, g1, g2 = d0 - a0, d1 - a1, d2 - a2
    return e0 * (f1 * g2 - f2 * g1) + e1 * (f2 * g0 - f0 * g2) + e2 * (f0 * g1 - f1 * g0)


@njit(cache=True, error_model="numpy")
def _s3d(S: np.ndarray, col: int) -> int:
    """The point of the tetrahedron w_0 .. w_3 nearest the origin: its λ into column ``col`` (``col + 1``,
    ``col + 2``: its faces' and edges'); returns the mask of the vertices it lies on (15: the origin is inside)."""
    x0, x1, x2 = S[0, 0], S[0, 1], S[0, 2]
    y0, y1, y2 = S[1, 0], S[1, 1], S[1, 2]
    z0, z1, z2 = S[2, 0], S[2, 1], S[2, 2]
    u0, u1, u2 = S[3, 0], S[3, 1], S[3, 2]
    mu = _volume(x0, x1, x2, y0, y1, y2, z0, z1, z2, u0, u1, u2)
    # the volumes with the origin in place of one vertex over μ are the barycentric coordinates
    C0 = _volume(0.0, 0.0, 0.0, y0, y1, y2, z0, z1, z2, u0, u1, u2)
    C1 = _volume(x0, x1, x2, 0.0, 0.0, 0.0, z0, z1, z2, u0, u1, u2)
    C2 = _volume(x0, x1, x2, y0, y1, y2, 0.0, 0.0, 0.0, u0, u1, u2)
    C3 = _volume(x0, x1, x2, y0, y1, y2, z0, z1, z2, 0.0, 0.0, 0.0)
    if _same_sign(mu, C0) and _same_sign(mu, C1) and _same_sign(mu, C2) and _same_sign(mu, C3):
        S[0, col], S[1, col], S[2, col], S[3, col] = C0 / mu, C1 / mu, C2 / mu, C3 / mu
        return 15
    best, best_mask, sub = np.inf, 0, col + 1
    for f in range(4):  # the faces the origin is beyond (every face of a flat tetrahedron)
        if _same_sign(mu, C0 if f == 0 else (C1 if f == 1 else (C2 if f == 2 else C3))):
            continue
        # the face opposite vertex f
        mask = _s2d(S, 1 if f == 0 else 0, 2 if f <= 1 else 1, 3 if f <= 2 else 2, sub)
        d = _norm2(S, sub)
        if d < best:
            best, best_mask = d, mask
            for r in range(4):
                S[r, col] = S[r, sub]
    return best_mask


@njit(cache=True, error_model="numpy")
def _subalgorithm(S: np.ndarray, mask: int, col: int) -> int:
    """The signed-volumes subalgorithm on the simplex of the vertices in ``mask`` (1 to 4 of them): the λ of its
    point nearest the origin into column ``col`` (``col + 1`` .. ``col + 2``: scratch); returns the mask of the
    vertices it lies on."""
    if mask == 15:
        return _s3d(S, col)
    i, j, k, count = mask, mask, mask, 0  # (not literals: a call with literal ints compiles once more)
    for s in range(4):
        if mask & (1 << s):
            if count == 0:
                i = s
            elif count == 1:
                j = s
            else:
                k = s
            count += 1
    if count == 3:
        return _s2d(S, i, j, k, col)
    if count == 2:
        return _s1d(S, i, j, col)
    for s in range(4):
        S[s, col] = 1.0 if s == i else 0.0
    return mask


@njit(cache=True, error_model="numpy")
def gjk_distance_into(kind1: int, params1: np.ndarray, verts1: np.ndarray, R1: np.ndarray, t1: np.ndarray,
                      kind2: int, params2: np.ndarray, verts2: np.ndarray, R2: np.ndarray, t2: np.ndarray,
                      out: np.ndarray, S: np.ndarray) -> float:  # fmt: skip
    """:func:`gjk_distance` with the caller's workspace ``S`` (:func:`workspace`, (4, 13)): no allocation."""
    # the first vertex: the support points along the line of the two origins
    d0, d1, d2 = t2[0] - t1[0], t2[1] - t1[1], t2[2] - t1[2]
    if d0 == 0.0 and d1 == 0.0 and d2 == 0.0:
        d0 = 1.0
    a0, a1, a2 = support(kind1, params1, verts1, R1, t1, d0, d1, d2)
    b0, b1, b2 = support(kind2, params2, verts2, R2, t2, -d0, -d1, -d2)
    S[0, 0], S[0, 1], S[0, 2] = a0 - b0, a1 - b1, a2 - b2
    S[0, 3], S[0, 4], S[0, 5] = a0, a1, a2
    S[0, 6], S[0, 7], S[0, 8] = b0, b1, b2
    lam, cand = _L, _L + 1  # the columns of the simplex's λ and of the subalgorithm's
    for s in range(4):
        S[s, lam] = 1.0 if s == 0 else 0.0
    mask = 1
    v0, v1, v2 = S[0, 0], S[0, 1], S[0, 2]
    vv = v0 * v0 + v1 * v1 + v2 * v2
    size = vv  # the largest ‖w‖² seen: the scale of the round-off
    converged = False
    for _ in range(MAX_ITERATIONS):
        if vv <= TOUCHING * TOUCHING * size:  # the cores touch or overlap
            break
        a0, a1, a2 = support(kind1, params1, verts1, R1, t1, -v0, -v1, -v2)
        b0, b1, b2 = support(kind2, params2, verts2, R2, t2, v0, v1, v2)
        w0, w1, w2 = a0 - b0, a1 - b1, a2 - b2
        ww = w0 * w0 + w1 * w1 + w2 * w2
        size = max(size, ww)
        gap = vv - (v0 * w0 + v1 * w1 + v2 * w2)  # ‖v‖ (‖v‖ − the distance's lower bound v·w/‖v‖)
        norm = math.sqrt(vv)
        if gap <= (TOLERANCE * norm + ABSOLUTE) * norm:
            converged = True
            break
        free, seen = -1, False
        for s in range(4):
            if mask & (1 << s):
                e0, e1, e2 = w0 - S[s, 0], w1 - S[s, 1], w2 - S[s, 2]
                if e0 * e0 + e1 * e1 + e2 * e2 <= 1e-30 * ww:
                    seen = True
            elif free < 0:
                free = s
        if seen or free < 0:  # w is a vertex already: no support point nearer the origin
            converged = gap <= (LOOSE_TOLERANCE * norm + LOOSE_ABSOLUTE) * norm
            break
        S[free, 0], S[free, 1], S[free, 2] = w0, w1, w2
        S[free, 3], S[free, 4], S[free, 5] = a0, a1, a2
        S[free, 6], S[free, 7], S[free, 8] = b0, b1, b2
        new_mask = _subalgorithm(S, mask | (1 << free), cand)
        if new_mask == 15:  # the origin is inside the tetrahedron: the cores overlap
            break
        n0 = S[0, cand] * S[0, 0] + S[1, cand] * S[1, 0] + S[2, cand] * S[2, 0] + S[3, cand] * S[3, 0]
        n1 = S[0, cand] * S[0, 1] + S[1, cand] * S[1, 1] + S[2, cand] * S[2, 1] + S[3, cand] * S[3, 1]
        n2 = S[0, cand] * S[0, 2] + S[1, cand] * S[1, 2] + S[2, cand] * S[2, 2] + S[3, cand] * S[3, 2]
        nv = n0 * n0 + n1 * n1 + n2 * n2
        if not nv < vv:  # no progress: round-off's floor (the previous simplex stays)
            converged = gap <= (LOOSE_TOLERANCE * norm + LOOSE_ABSOLUTE) * norm
            break
        mask, v0, v1, v2, vv = new_mask, n0, n1, n2, nv
        for s in range(4):
            S[s, lam] = S[s, cand]
    if not converged:
        for r in range(3):
            out[r, 0], out[r, 1], out[r, 2] = np.nan, np.nan, np.nan
        return np.nan
    p0, p1, p2, q0, q1, q2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for s in range(4):
        if mask & (1 << s):
            p0, p1, p2 = p0 + S[s, lam] * S[s, 3], p1 + S[s, lam] * S[s, 4], p2 + S[s, lam] * S[s, 5]
            q0, q1, q2 = q0 + S[s, lam] * S[s, 6], q1 + S[s, lam] * S[s, 7], q2 + S[s, lam] * S[s, 8]
    dist = math.sqrt(vv)
    n0, n1, n2 = -v0 / dist, -v1 / dist, -v2 / dist  # from the first to the second (v = a − b)
    r1, r2 = params1[SWEPT], params2[SWEPT]
    out[0, 0], out[0, 1], out[0, 2] = p0 + r1 * n0, p1 + r1 * n1, p2 + r1 * n2
    out[1, 0], out[1, 1], out[1, 2] = q0 - r2 * n0, q1 - r2 * n1, q2 - r2 * n2
    out[2, 0], out[2, 1], out[2, 2] = n0, n1, n2
    dist -= r1 + r2
    if not dist > 0.0:  # the swept radii overlap: coal's signed distance
        for r in range(3):
            out[r, 0], out[r, 1], out[r, 2] = np.nan, np.nan, np.nan
        return np.nan
    return dist


@njit(cache=True, error_model="numpy")
def gjk_distance(kind1: int, params1: np.ndarray, verts1: np.ndarray, R1: np.ndarray, t1: np.ndarray, kind2: int,
                 params2: np.ndarray, verts2: np.ndarray, R2: np.ndarray, t2: np.ndarray,
                 out: np.ndarray) -> float:  # fmt: skip
    """The distance [m] of two convex shapes apart, swept radii included (the surfaces' distance, coal's), and into
    ``out`` (3, 3) the nearest point on the first [m], on the second [m] and the unit normal from the first to the
    second (coal's ``getNearestPoint1()``, ``getNearestPoint2()``, ``normal``; the points on the swept surfaces).

    NaN (and ``out`` NaN) when the caller should ask coal: the shapes touch or overlap (their cores nearer than
    :data:`TOUCHING` times their size, or the swept radii meet: distance ≤ 0), or GJK did not converge in
    :data:`MAX_ITERATIONS`. Shapes: the module's kinds and ``params`` layout; each at (R, t), world from its frame.
    Allocates its (4, 13) workspace; :func:`gjk_distance_into` takes the caller's."""
    return gjk_distance_into(kind1, params1, verts1, R1, t1, kind2, params2, verts2, R2, t2, out, workspace())
