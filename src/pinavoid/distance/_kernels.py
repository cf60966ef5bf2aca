"""Compiled kernels of the critical points' Jacobians J_F (its NumPy oracle is
:func:`pinavoid.distance.point_jacobians`), of a segment's nearest point in a clustered point cloud (its oracle
is a brute force over every point, tests/test_points.py) and of the pair culling's lower bounds (its oracle is
every pair computed, tests/test_culling.py)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import warms_up


@njit(cache=True)
def point_jacobians(
    J_world: np.ndarray,
    points: np.ndarray,
    others: np.ndarray,
    masks: np.ndarray,
    other_masks: np.ndarray,
    relative: np.ndarray,
    pairs: np.ndarray,
) -> np.ndarray:
    """J_F[i] = m₁ ⊙ (J_v − skew(p₁) J_ω) − m₂ ⊙ (J_v − skew(p₂) J_ω) from the WORLD joint Jacobians (6, n).

    The second term is there only for robot–robot pairs (``relative[pair]``): the relative velocity of the point
    p₁ = ``points[i]`` on the first link and p₂ = ``others[i]`` on the second. ``masks``/``other_masks`` (n_pairs, n)
    select the joints that move each pair's first and second link. Returns (k, 3, n).
    """
    k, n = points.shape[0], J_world.shape[1]
    out = np.empty((k, 3, n))
    for i in range(k):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        row = pairs[i]
        for c in range(n):
            m = masks[row, c]
            wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
            # v + ω × p
            out[i, 0, c] = m * (J_world[0, c] + wy * pz - wz * py)
            out[i, 1, c] = m * (J_world[1, c] + wz * px - wx * pz)
            out[i, 2, c] = m * (J_world[2, c] + wx * py - wy * px)
        if relative[row]:
            qx, qy, qz = others[i, 0], others[i, 1], others[i, 2]
            for c in range(n):
                m = other_masks[row, c]
                if m != 0.0:
                    wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
                    out[i, 0, c] -= m * (J_world[0, c] + wy * qz - wz * qy)
                    out[i, 1, c] -= m * (J_world[1, c] + wz * qx - wx * qz)
                    out[i, 2, c] -= m * (J_world[2, c] + wx * qy - wy * qx)
    return out


#: rows of the culling's per-pair float table (``table``, shape (5, P)) and per-row table (``rows``, shape (4, R))
KEY, THRESHOLD, LOWER, KPROX, DISTANCE = 0, 1, 2, 3, 4
WAKE, ROW_KEY, STILL_WAKE, STILL_KEY = 0, 1, 2, 3


@njit(cache=True)
def _row_term(value: float, other: float, shift: float) -> float:
    """A row's entry for a pair whose obstacle has travelled ``other`` [m] (see :func:`cull_select`): ``value`` (KEY,
    or KEY − THRESHOLD) for an obstacle that never moved (the STILL rows), else value − other + ``shift``."""
    return value if other == 0.0 else value - other + shift


@njit(cache=True)
def cull_select(
    q: np.ndarray,
    q_last: np.ndarray,
    reach: np.ndarray,
    travel: np.ndarray,
    links: np.ndarray,
    pairs: np.ndarray,
    table: np.ndarray,
    rows: np.ndarray,
    shift: float,
    sticky: np.ndarray,
    bounded: bool,
    need: np.ndarray,
) -> np.ndarray:
    """The pairs to compute at ``q`` (``need``, and their indices), from lower bounds of their distances [m].

    No point of geometry g moves by more than Σ_j ``reach[g, j]`` |q_j − q'_j| between two configurations
    (``reach`` (G, n)). ``travel[g]`` [m] sums that bound over the configurations of every call, from ``q_last`` to
    ``q`` in this one, for the robot's geometries ``links`` (both updated here; an obstacle geometry's travel is its
    own motion's bound, their sum ``shift``: no obstacle's travel grew by more than ``shift`` did). A pair
    (``pairs[:, i]``: its two geometries) computed as d' when their travels summed to T' is at least d' − (T − T')
    now: its KEY is d' + T' (−inf: never computed), and

        LOWER = KEY − travel[first] − travel[second].

    A pair is needed where LOWER < THRESHOLD (K_prox plus a margin; +inf: always), and the pairs in ``sticky``;
    every pair when not ``bounded`` (no configuration given). The robot–obstacle pairs are the first R × C (R =
    ``rows.shape[1]``, C = ``pairs[2, 0]``), a row of C obstacles per link geometry. Over the row's obstacles that
    never moved (travel 0), its STILL_WAKE is at most min(KEY − THRESHOLD); over the others its WAKE is at most
    min(KEY − THRESHOLD − travel[second] + shift), each term as of when it was written (an obstacle's travel since
    grew by at most what ``shift`` did). No pair of a row whose link's travel is below its STILL_WAKE and, plus
    ``shift`` now, below its WAKE can be needed: such a row is not visited (its LOWER entries are then stale) and the
    others are, both made exact. A row so wakes when its link, or a moving obstacle, has gone as far as its margin,
    never at every step because an obstacle moves somewhere. An obstacle's first motion clears every STILL_WAKE and
    STILL_KEY (``Distances._place``): its terms then move to WAKE and ROW_KEY.
    """
    count, columns = table.shape[1], pairs[2, 0]
    key, threshold, lower = table[KEY], table[THRESHOLD], table[LOWER]
    first, second = pairs[0], pairs[1]
    for i in range(count):  # explicit loops throughout: slice assignments cost seconds of compilation
        need[i] = not bounded
    if bounded:
        for g in links:
            step = 0.0
            for j in range(q.shape[0]):
                if reach[g, j] != 0.0:
                    step += reach[g, j] * abs(q[j] - q_last[j])
            travel[g] += step
        for j in range(q.shape[0]):
            q_last[j] = q[j]
        wakes, stills = rows[WAKE], rows[STILL_WAKE]
        for r in range(wakes.shape[0]):
            lo = r * columns
            moved = travel[first[lo]]
            if moved + shift < wakes[r] and moved < stills[r]:
                continue
            wake, still = np.inf, np.inf
            for i in range(lo, lo + columns):
                other = travel[second[i]]
                bound = key[i] - moved - other
                lower[i] = bound
                need[i] = bound < threshold[i]
                term = _row_term(key[i] - threshold[i], other, shift)
                if other == 0.0:  # an obstacle that never moved
                    still = min(still, term)
                else:
                    wake = min(wake, term)
            wakes[r], stills[r] = wake, still
        for i in range(wakes.shape[0] * columns, count):
            bound = key[i] - travel[first[i]] - travel[second[i]]
            lower[i] = bound
            need[i] = bound < threshold[i]
    for i in sticky:
        need[i] = True
    size = 0
    for i in range(count):
        size += need[i]
    index = np.empty(size, dtype=np.int64)
    size = 0
    for i in range(count):
        if need[i]:
            index[size] = i
            size += 1
    return index


@njit(cache=True)
def cull_commit(
    values: np.ndarray,
    index: np.ndarray,
    bounded: bool,
    travel: np.ndarray,
    pairs: np.ndarray,
    table: np.ndarray,
    rows: np.ndarray,
    shift: float,
    need: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """After the computed pairs ``index`` gave ``values`` [m]: remember them with their geometries' travel (KEY, when
    ``bounded``; see :func:`cull_select`) and fill the DISTANCE row (the computed values, THRESHOLD elsewhere: a
    lower bound of a culled pair's distance).

    Returns (the culled pairs that may be nearer than every computed one of their kind (kind split at
    ``pairs[2, 1]``; their lower bounds written to the LOWER row): computing them in increasing lower bound until
    the next bound is not below the smallest distance found, and committing them too, makes each kind's minimum
    exact — when not empty, the rest is to be ignored; the critical pairs (closer than their KPROX), increasing;
    each kind's nearest pair, computed again at the next call; the smallest robot–obstacle and robot–robot
    distances [m], inf for a kind without pairs).
    """
    key, threshold, kprox, distances = table[KEY], table[THRESHOLD], table[KPROX], table[DISTANCE]
    lower = table[LOWER]
    first, second, columns, split = pairs[0], pairs[1], pairs[2, 0], pairs[2, 1]
    wakes, row_keys, stills, still_keys = rows[WAKE], rows[ROW_KEY], rows[STILL_WAKE], rows[STILL_KEY]
    count = key.shape[0]
    nearest = np.empty(2, dtype=np.int64)
    nearest[0], nearest[1] = -1, -1
    best = np.empty(2)
    best[0], best[1] = np.inf, np.inf
    critical = 0
    for k in range(index.shape[0]):
        i, v = index[k], values[k]
        need[i] = True
        if v < kprox[i]:
            critical += 1
        kind = 0 if i < split else 1
        if v < best[kind] or nearest[kind] < 0:
            best[kind], nearest[kind] = v, i
    empty = np.empty(0, dtype=np.int64)
    if bounded:  # the culled pairs whose bound is below their kind's smallest computed distance: count, then list
        found = 0
        for sweep in range(2):
            candidates = np.empty(found, dtype=np.int64)
            found = 0
            for r in range(row_keys.shape[0]):
                lo = r * columns
                moved = travel[first[lo]]
                if row_keys[r] - moved - shift >= best[0] and still_keys[r] - moved >= best[0]:
                    continue
                smallest, smallest_still = np.inf, np.inf
                for i in range(lo, lo + columns):
                    other = travel[second[i]]
                    term = _row_term(key[i], other, shift)
                    if other == 0.0:
                        smallest_still = min(smallest_still, term)
                    else:
                        smallest = min(smallest, term)
                    bound = key[i] - moved - other
                    if not need[i] and bound < best[0]:
                        if sweep:
                            candidates[found], lower[i] = i, bound
                        found += 1
                row_keys[r], still_keys[r] = smallest, smallest_still
            for i in range(row_keys.shape[0] * columns, count):
                bound = key[i] - travel[first[i]] - travel[second[i]]
                if not need[i] and bound < best[1]:
                    if sweep:
                        candidates[found], lower[i] = i, bound
                    found += 1
            if found == 0:
                break
        if found:
            return candidates, empty, empty, np.inf, np.inf
    for i in range(count):
        distances[i] = threshold[i]
    for k in range(index.shape[0]):
        i = index[k]
        distances[i] = values[k]
        if bounded:
            key[i] = values[k] + travel[first[i]] + travel[second[i]]
            if i < split:
                r, other = i // columns, travel[second[i]]
                keys, wake_row = (still_keys, stills) if other == 0.0 else (row_keys, wakes)
                keys[r] = min(keys[r], _row_term(key[i], other, shift))
                wake_row[r] = min(wake_row[r], _row_term(key[i] - threshold[i], other, shift))
    near = np.empty(critical, dtype=np.int64)
    critical = 0
    for k in range(index.shape[0]):
        if values[k] < kprox[index[k]]:
            i = critical  # insertion in increasing order (``index`` is nearly sorted already; no numba sort to compile)
            while i > 0 and near[i - 1] > index[k]:
                near[i] = near[i - 1]
                i -= 1
            near[i] = index[k]
            critical += 1
    sticky = np.empty(int(nearest[0] >= 0) + int(nearest[1] >= 0), dtype=np.int64)
    size = 0
    for kind in range(2):
        if nearest[kind] >= 0:
            sticky[size] = nearest[kind]
            size += 1
    return empty, near, sticky, best[0], best[1]


@njit(cache=True)
def rigid_point_velocities(
    v: np.ndarray, w: np.ndarray, c: np.ndarray, points: np.ndarray, rows: np.ndarray, out: np.ndarray
) -> None:
    """out[k] = v + w × (points[k] − c) for k in ``rows``: the velocity of points fixed to a body moving with the
    twist (v, w) of its point c [m/s] (the oracle: :meth:`pinavoid.distance.ObstacleState.point_velocity`)."""
    for k in rows:
        dx, dy, dz = points[k, 0] - c[0], points[k, 1] - c[1], points[k, 2] - c[2]
        out[k, 0] = v[0] + (w[1] * dz - w[2] * dy)
        out[k, 1] = v[1] + (w[2] * dx - w[0] * dz)
        out[k, 2] = v[2] + (w[0] * dy - w[1] * dx)


@njit(cache=True, inline="always")
def _segment_gap(a: np.ndarray, ab: np.ndarray, inverse: float, p: np.ndarray) -> tuple[float, float]:
    """Distance [m] from the point ``p`` to the segment a + s ab, s ∈ [0, 1] (``inverse`` = 1/|ab|², 0 for a point),
    and its s."""
    d0, d1, d2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    s = min(max((d0 * ab[0] + d1 * ab[1] + d2 * ab[2]) * inverse, 0.0), 1.0)
    e0, e1, e2 = d0 - s * ab[0], d1 - s * ab[1], d2 - s * ab[2]
    return np.sqrt(e0 * e0 + e1 * e1 + e2 * e2), s


@njit(cache=True)
def segments_cloud_nearest(
    A: np.ndarray,
    B: np.ndarray,
    points: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    group_first: np.ndarray,
    group_last: np.ndarray,
    group_centres: np.ndarray,
    group_radii: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point of a cloud nearest each segment A[i]–B[i] (shape (L, 3) each; A[i] = B[i]: a point), exactly:
    (distances [m] (L,), indices in ``points`` (L,), the parameters s ∈ [0, 1] of the segments' nearest points
    A + s (B − A) (L,)).

    The cloud is clustered twice (:func:`pinavoid.distance.proximity.cluster_points`): cluster c holds
    ``points[starts[c]:ends[c]]`` within ``radii[c]`` of ``centres[c]``; group g holds the clusters
    ``group_first[g]:group_last[g]``, within ``group_radii[g]`` of ``group_centres[g]``. A group's or a cluster's
    lower bound is its centre's distance to the segment minus its radius: the group of the smallest bound is searched
    first, then every other group whose bound is below the nearest distance found so far, and within a group every
    cluster whose bound is (no point of the others can be nearer).
    """
    count, n_groups = A.shape[0], group_first.shape[0]
    gaps, indices, params = np.empty(count), np.empty(count, dtype=np.int64), np.empty(count)
    lower = np.empty(n_groups)
    for i in range(count):
        a = A[i]
        ab = B[i] - a
        length2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
        inverse = 1.0 / length2 if length2 > 0.0 else 0.0
        first = 0
        for g in range(n_groups):
            lower[g] = _segment_gap(a, ab, inverse, group_centres[g])[0] - group_radii[g]
            if lower[g] < lower[first]:
                first = g
        best, best_index, best_s = np.inf, -1, 0.0
        for visit in range(n_groups + 1):
            g = first if visit == 0 else visit - 1
            if (visit > 0 and g == first) or lower[g] >= best:
                continue
            for c in range(group_first[g], group_last[g]):
                if _segment_gap(a, ab, inverse, centres[c])[0] - radii[c] >= best:
                    continue
                for k in range(starts[c], ends[c]):
                    gap, s = _segment_gap(a, ab, inverse, points[k])
                    if gap < best:
                        best, best_index, best_s = gap, k, s
        gaps[i], indices[i], params[i] = best, best_index, best_s
    return gaps, indices, params


@njit(cache=True)
def segments_cloud_points(A: np.ndarray, B: np.ndarray, R: np.ndarray, p: np.ndarray, radii: np.ndarray, r: float,
                          cloud: tuple, out: np.ndarray) -> np.ndarray:  # fmt: skip
    """The distance [m] of each sphere or capsule (its axis segment A[i]–B[i], world frame (L, 3) each, radius
    ``radii[i]``) to its nearest ball of a cloud (``cloud``: its points in its own frame at (``R``, ``p``) and their
    clusters, as :func:`~pinavoid.distance.proximity.cluster_points` gives them; each ball of radius ``r``), and into
    ``out`` (L, 3, 3) the nearest point on the link, the one on the ball and the unit normal from the link to the
    point, world frame. The point nearest each segment is :func:`segments_cloud_nearest`'s (exact at any distance);
    a point on the axis takes a direction across it (the axis × the world axis least along it; [1, 0, 0] for a
    sphere). Both loops call this (the per-step ``Distances`` and the compiled
    :func:`pinavoid.distance._pairs.cloud_distance`)."""
    count = A.shape[0]
    local_a, local_b = np.empty((count, 3)), np.empty((count, 3))
    for i in range(count):  # (x − p) R: the ends in the cloud's frame
        for c in range(3):
            local_a[i, c] = (A[i, 0] - p[0]) * R[0, c] + (A[i, 1] - p[1]) * R[1, c] + (A[i, 2] - p[2]) * R[2, c]
            local_b[i, c] = (B[i, 0] - p[0]) * R[0, c] + (B[i, 1] - p[1]) * R[1, c] + (B[i, 2] - p[2]) * R[2, c]
    points = cloud[0]
    gaps, index, s = segments_cloud_nearest(local_a, local_b, points, cloud[1], cloud[2], cloud[3], cloud[4], cloud[5],
                                            cloud[6], cloud[7], cloud[8])  # fmt: skip
    values = np.empty(count)
    closest, world, n, axis = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for i in range(count):
        gap, k = gaps[i], index[i]
        for c in range(3):
            closest[c] = A[i, c] + s[i] * (B[i, c] - A[i, c])
            world[c] = points[k, 0] * R[c, 0] + points[k, 1] * R[c, 1] + points[k, 2] * R[c, 2] + p[c]
            axis[c] = B[i, c] - A[i, c]
        if gap < 1e-12:  # a point on the axis: any direction across it
            if axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2] > 0.0:
                m = 0
                for c in range(1, 3):
                    if abs(axis[c]) < abs(axis[m]):
                        m = c
                e0, e1, e2 = 1.0 if m == 0 else 0.0, 1.0 if m == 1 else 0.0, 1.0 if m == 2 else 0.0
                n[0], n[1], n[2] = axis[1] * e2 - axis[2] * e1, axis[2] * e0 - axis[0] * e2, axis[0] * e1 - axis[1] * e0
                length = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
                for c in range(3):
                    n[c] /= length
            else:
                n[0], n[1], n[2] = 1.0, 0.0, 0.0
        else:
            for c in range(3):
                n[c] = (world[c] - closest[c]) / gap
        for c in range(3):
            out[i, 0, c] = closest[c] + radii[i] * n[c]
            out[i, 1, c] = world[c] - r * n[c]
            out[i, 2, c] = n[c]
        values[i] = gap - radii[i] - r
    return values


@warms_up
def _warm() -> None:
    n = 3
    J6 = np.asfortranarray(np.vstack([np.eye(3), np.eye(3)]))  # data.J is Fortran-ordered
    points, masks = np.zeros((1, 3)), np.ones((1, n))
    point_jacobians(J6, points, points, masks, masks, np.zeros(1, dtype=np.bool_), np.zeros(1, dtype=np.int64))
    flags, index = np.zeros(2, dtype=np.bool_), np.arange(2, dtype=np.int64)
    pairs, table, rows = np.array([[0, 0], [1, 2], [1, 1]], dtype=np.int64), np.zeros((5, 2)), np.zeros((4, 1))
    cull_select(np.zeros(n), np.zeros(n), np.zeros((3, n)), np.zeros(3), index[:1], pairs, table, rows, 0.0, index[:1],
                True, flags)  # fmt: skip
    cull_commit(np.zeros(2), index, True, np.zeros(3), pairs, table, rows, 0.0, flags)
    rigid_point_velocities(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((1, 3)), index[:1], np.zeros((1, 3)))


def warm_cloud_search() -> None:
    """Load (or compile) :func:`segments_cloud_nearest` and :func:`segments_cloud_points`: only scenes with a point
    cloud need them, so they are not in the warm-up registry (their compilation is ~1.4 s of a cold start)."""
    cloud, one = np.zeros((2, 3)), np.zeros(1, dtype=np.int64)
    clustered = (cloud, one, one + 2, cloud[:1], np.zeros(1), one, one + 1, cloud[:1], np.zeros(1))
    segments_cloud_nearest(np.zeros((1, 3)), np.ones((1, 3)), *clustered)
    segments_cloud_points(np.zeros((1, 3)), np.ones((1, 3)), np.eye(3), np.zeros(3), np.ones(1), 0.01, clustered,
                          np.empty((1, 3, 3)))  # fmt: skip
