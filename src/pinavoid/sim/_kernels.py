"""Compiled kernels of the plant's classical Runge–Kutta step; the oracle is the same step written in NumPy."""

from __future__ import annotations

import numpy as np
from numba import njit

from .._jit import warms_up


@njit(cache=True)
def rk4_start(
    dq: np.ndarray, tau: np.ndarray, friction: np.ndarray, acc_q: np.ndarray, acc_v: np.ndarray, tau_s: np.ndarray
) -> None:
    """Clear the RK4 accumulators and write the first stage's torque τ − B_v q̇."""
    for k in range(dq.shape[0]):
        acc_q[k] = 0.0
        acc_v[k] = 0.0
        tau_s[k] = tau[k] - friction[k] * dq[k]


@njit(cache=True)
def rk4_stage(
    q: np.ndarray, dq: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray, c: float, tau: np.ndarray,
    friction: np.ndarray, weight: float, acc_q: np.ndarray, acc_v: np.ndarray, q_s: np.ndarray, v_s: np.ndarray,
    tau_s: np.ndarray,
) -> None:  # fmt: skip
    """One RK4 stage in place: adds ``weight`` × (v_prev, a_prev) to the accumulators (acc_q, acc_v) and writes the
    next stage's arguments q_s = q + c v_prev, v_s = q̇ + c a_prev, τ_s = τ − B_v v_s.

    With k₁…k₄ the stage derivatives, the step is q + h/6 Σ wᵢ vᵢ, q̇ + h/6 Σ wᵢ aᵢ with w = (1, 2, 2, 1).
    """
    for k in range(q.shape[0]):
        acc_q[k] += weight * v_prev[k]
        acc_v[k] += weight * a_prev[k]
        q_s[k] = q[k] + c * v_prev[k]
        v_s[k] = dq[k] + c * a_prev[k]
        tau_s[k] = tau[k] - friction[k] * v_s[k]


@njit(cache=True)
def rk4_finish(
    q: np.ndarray, dq: np.ndarray, v4: np.ndarray, a4: np.ndarray, acc_q: np.ndarray, acc_v: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """The RK4 update q + h/6 (acc_q + v₄), q̇ + h/6 (acc_v + a₄), with acc = Σ of the first three weighted stages."""
    n = q.shape[0]
    qn, vn = np.empty(n), np.empty(n)
    s = h / 6.0
    for k in range(n):
        qn[k] = q[k] + s * (acc_q[k] + v4[k])
        vn[k] = dq[k] + s * (acc_v[k] + a4[k])
    return qn, vn


@warms_up
def _warm() -> None:
    z = np.zeros(3)
    rk4_start(z, z, z, z.copy(), z.copy(), z.copy())
    rk4_stage(z, z, z, z, 0.1, z, z, 1.0, z.copy(), z.copy(), z.copy(), z.copy(), z.copy())
    rk4_finish(z, z, z, z, z, z, 0.1)
