"""Compiled kernel of the joint-limit torque; its NumPy oracle is :func:`pinavoid.limits.joint_limit_torque`."""

from __future__ import annotations

import numpy as np
from numba import njit

from .._jit import warms_up


@njit(cache=True)
def joint_limit_torques(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, K: float, margin: float) -> np.ndarray:
    """τ_k = K (ρ − (q_k − q_min,k)) inside the lower margin, −K (ρ − (q_max,k − q_k)) inside the upper one, else 0."""
    n = q.shape[0]
    tau = np.zeros(n)
    for k in range(n):
        up = margin - (q[k] - lower[k])
        down = margin - (upper[k] - q[k])
        tau[k] = K * (max(up, 0.0) - max(down, 0.0))
    return tau


@warms_up
def _warm() -> None:
    z = np.zeros(3)
    joint_limit_torques(z, z - 1.0, z + 1.0, 1.0, 0.1)
