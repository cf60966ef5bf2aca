"""Second-order distance barriers: each pair within the safety range keeps

    d̈ + 2λḋ + λ²(d − d_s) ≥ 0,

a critically damped approach to the safety distance d_s [m] at the rate λ [1/s]: with the barrier held with
equality from d > d_s, d(t) − d_s decays as (c₀ + c₁t)e^{−λt} and never crosses zero when it starts moving away or
slowly enough (ḋ > −λ(d − d_s)).

With n the unit normal from the robot's body to the other one, J_F the Jacobian of the robot's nearest point
relative to the other's (:mod:`pinavoid.distance.proximity`) and v_o, a_o the velocity and acceleration of the
other body's nearest point that its motion gives (zero for a robot–robot pair, whose motion is in J_F):

    ḋ = nᵀ(v_o − J_F q̇),        d̈ = nᵀ(a_o − J_F q̈ − J̇_F q̇)   (ṅ left out),

so the barrier is one row linear in q̈,

    (−nᵀ J_F) q̈ ≥ −nᵀ a_o + nᵀ J̇_F q̇ − 2λḋ − λ²(d − d_s).

d̈ leaves out ṅᵀ(v_o − J_F q̇), the turning of the normal (a curvature term, second order in the relative speed)
and the sliding of the nearest points over the surfaces; on convex hulls the normal jumps at vertices and edges,
where d is not twice differentiable. J̇_F q̇ is the acceleration each nearest point would have at q̈ = 0, held fixed
to its link: with (v_O, ω) = J q̇ and (a_O, α) = J̇ q̇ the link's spatial velocity and its rate at the world origin
(Pinocchio's WORLD Jacobians and their time variation), a point p moves at v_p = v_O + ω × p and

    J̇ q̇ |_p = a_O + α × p + ω × v_p.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class BarrierRows(NamedTuple):
    """The barrier constraints A q̈ ≥ b of one step.

    Attributes:
        A: −nᵀ J_F of each pair [m], shape (k, nv).
        b: the right-hand side [m/s²], shape (k,).
        distance: each pair's signed distance d [m], shape (k,).
        rate: each pair's ḋ [m/s], shape (k,).
        pairs: each row's pair (index in :attr:`pinavoid.distance.Distances.pairs`), shape (k,).
    """

    A: np.ndarray
    b: np.ndarray
    distance: np.ndarray
    rate: np.ndarray
    pairs: np.ndarray


def point_drifts(J: np.ndarray, dJ: np.ndarray, dq: np.ndarray, points: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """J̇ q̇ of world points fixed to links [m/s²], shape (k, 3): each point's acceleration at q̈ = 0.

    Args:
        J: WORLD joint Jacobians (``data.J``), shape (6, nv).
        dJ: their time variation (``data.dJ`` after ``computeJointJacobiansTimeVariation``), shape (6, nv).
        dq: joint velocities [rad/s], shape (nv,).
        points: world positions [m], shape (k, 3).
        masks: which joints move each point's link (0/1), shape (k, nv).
    """
    moving = masks * dq  # (k, nv)
    twist = moving @ J.T  # (k, 6): v_O, ω
    rate = moving @ dJ.T  # (k, 6): a_O, α
    omega = twist[:, 3:]
    v_point = twist[:, :3] + _cross(omega, points)
    return rate[:, :3] + _cross(rate[:, 3:], points) + _cross(omega, v_point)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (k, 3) arrays (np.cross costs ~10 µs a call at these sizes)."""
    out = np.empty_like(b)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def barrier_rows(J: np.ndarray, dJ: np.ndarray, dq: np.ndarray, points: tuple, distance: float,
                 gain: float) -> BarrierRows:  # fmt: skip
    """The rows A q̈ ≥ b of the pairs ``points``.

    Args:
        J: WORLD joint Jacobians (``data.J``), shape (6, nv).
        dJ: their time variation (``data.dJ``), shape (6, nv).
        dq: joint velocities [rad/s], shape (nv,).
        points: (pair index (k,), d [m] (k,), p_robot [m] (k, 3), p_other [m] (k, 3), n (k, 3), J_F (k, 3, nv),
            v_o [m/s] (k, 3), a_o [m/s²] (k, 3), the first link's joint mask (k, nv), the second's (k, nv), whether
            the pair is robot–robot (k,)).
        distance: the safety distance d_s [m].
        gain: λ [1/s].
    """
    pairs, d, p_robot, p_other, normals, jacobians, v_other, a_other, masks, other_masks, relative = points
    nJ = (normals[:, :, None] * jacobians).sum(axis=1)  # nᵀ J_F, (k, nv)
    drift = point_drifts(J, dJ, dq, p_robot, masks)
    if relative.any():
        drift[relative] -= point_drifts(J, dJ, dq, p_other[relative], other_masks[relative])
    rate = (normals * v_other).sum(axis=1) - nJ @ dq
    b = (normals * (drift - a_other)).sum(axis=1) - 2.0 * gain * rate - gain * gain * (d - distance)
    return BarrierRows(-nJ, b, d, rate, pairs)
