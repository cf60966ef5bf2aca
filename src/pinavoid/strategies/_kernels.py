"""Compiled kernel of the force strategy (Eq. 9 and 16); its NumPy oracle is
:func:`pinavoid.strategies.artificial_force` summed through the Jacobians."""

from __future__ import annotations

import numpy as np
from numba import njit

from .._jit import warms_up


@njit(cache=True)
def force_torques(
    distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Ks: float, Kprox: np.ndarray, p: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Eq. 9 and 16: F_i = −K_s (K_prox,i − d_i)^p n_i (0 beyond K_prox,i), τ_o = Σ J_F,iᵀ F_i, and max ‖F_i‖.

    ``Kprox`` holds each point's critical distance [m] (the pair set's, by pair kind), shape (k,).
    """
    k, n = jacobians.shape[0], jacobians.shape[2]
    forces = np.zeros((k, 3))
    tau = np.zeros(n)
    largest = 0.0
    for i in range(k):
        gap = Kprox[i] - distances[i]
        if gap <= 0.0:
            continue
        magnitude = Ks * gap**p
        largest = max(largest, magnitude)
        for r in range(3):
            f = -magnitude * normals[i, r]
            forces[i, r] = f
            for c in range(n):
                tau[c] += jacobians[i, r, c] * f
    return tau, forces, largest


@warms_up
def _warm() -> None:
    force_torques(np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3, 3)), 1.0, np.full(1, 0.2), 1.0)
