"""Compiled kernels of the plant: its classical Runge–Kutta step and the effort saturation; the oracles are the same
written in NumPy."""

from __future__ import annotations

import numpy as np
from numba import njit

from .._jit import warms_up

#: rows of the RK4 work buffer (5, n): the accumulators and the next stage's arguments
ACC_Q, ACC_V, Q_S, V_S, TAU_S = 0, 1, 2, 3, 4


@njit(cache=True)
def rk4_start(dq: np.ndarray, tau: np.ndarray, friction: np.ndarray, work: np.ndarray) -> None:
    """Clear the RK4 accumulators (``work`` rows ACC_Q, ACC_V) and write the first stage's torque τ − B_v q̇
    (row TAU_S)."""
    for k in range(dq.shape[0]):
        work[ACC_Q, k] = 0.0
        work[ACC_V, k] = 0.0
        work[TAU_S, k] = tau[k] - friction[k] * dq[k]


@njit(cache=True)
def rk4_stage(
    q: np.ndarray, dq: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray, c: float, tau: np.ndarray,
    friction: np.ndarray, weight: float, work: np.ndarray,
) -> None:  # fmt: skip
    """One RK4 stage in place: adds ``weight`` × (v_prev, a_prev) to the accumulators and writes the next stage's
    arguments q_s = q + c v_prev, v_s = q̇ + c a_prev, τ_s = τ − B_v v_s (rows of ``work``; ``v_prev`` may be the
    V_S row itself: each element is read before it is overwritten).

    With k₁…k₄ the stage derivatives, the step is q + h/6 Σ wᵢ vᵢ, q̇ + h/6 Σ wᵢ aᵢ with w = (1, 2, 2, 1).
    """
    for k in range(q.shape[0]):
        v = v_prev[k]
        work[ACC_Q, k] += weight * v
        work[ACC_V, k] += weight * a_prev[k]
        work[Q_S, k] = q[k] + c * v
        vs = dq[k] + c * a_prev[k]
        work[V_S, k] = vs
        work[TAU_S, k] = tau[k] - friction[k] * vs


@njit(cache=True)
def rk4_finish(
    q: np.ndarray, dq: np.ndarray, v4: np.ndarray, a4: np.ndarray, work: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """The RK4 update q + h/6 (acc_q + v₄), q̇ + h/6 (acc_v + a₄), with acc = Σ of the first three weighted stages."""
    n = q.shape[0]
    qn, vn = np.empty(n), np.empty(n)
    s = h / 6.0
    for k in range(n):
        qn[k] = q[k] + s * (work[ACC_Q, k] + v4[k])
        vn[k] = dq[k] + s * (work[ACC_V, k] + a4[k])
    return qn, vn


@njit(cache=True)
def saturate(tau: np.ndarray, limit: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The torque that acts for a commanded ``tau`` [N m]: each joint's clipped to ±``limit`` (n,), into ``out``
    (returned); a NaN stays NaN (as ``np.clip``), for the simulator to report."""
    for c in range(tau.shape[0]):
        t = tau[c]
        if t > limit[c]:
            t = limit[c]
        elif t < -limit[c]:
            t = -limit[c]
        out[c] = t
    return out


@warms_up
def _warm() -> None:
    z, work = np.zeros(3), np.zeros((5, 3))
    rk4_start(z, z, z, work)
    rk4_stage(z, z, work[V_S], z, 0.1, z, z, 1.0, work)
    rk4_finish(z, z, work[V_S], z, work, 0.1)
    saturate(z, np.ones(3), np.empty(3))
