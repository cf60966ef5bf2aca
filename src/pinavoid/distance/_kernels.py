"""Compiled kernels of the critical points' Jacobians J_F (its NumPy oracle is
:func:`pinavoid.distance.point_jacobians`) and of a segment's nearest point in a clustered point cloud (its oracle
is a brute force over every point, tests/test_points.py)."""

from __future__ import annotations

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


@warms_up
def _warm() -> None:
    n = 3
    J6 = np.asfortranarray(np.vstack([np.eye(3), np.eye(3)]))  # data.J is Fortran-ordered
    points, masks = np.zeros((1, 3)), np.ones((1, n))
    point_jacobians(J6, points, points, masks, masks, np.zeros(1, dtype=np.bool_), np.zeros(1, dtype=np.int64))
    cloud, one = np.zeros((2, 3)), np.zeros(1, dtype=np.int64)
    segments_cloud_nearest(np.zeros((1, 3)), np.ones((1, 3)), cloud, one, one + 2, cloud[:1], np.zeros(1), one,
                           one + 1, cloud[:1], np.zeros(1))  # fmt: skip
