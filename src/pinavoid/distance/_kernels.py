"""Compiled kernel of the critical points' Jacobians J_F; its NumPy oracle is
:func:`pinavoid.distance.point_jacobians`."""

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


@warms_up
def _warm() -> None:
    n = 3
    J6 = np.asfortranarray(np.vstack([np.eye(3), np.eye(3)]))  # data.J is Fortran-ordered
    points, masks = np.zeros((1, 3)), np.ones((1, n))
    point_jacobians(J6, points, points, masks, masks, np.zeros(1, dtype=np.bool_), np.zeros(1, dtype=np.int64))
