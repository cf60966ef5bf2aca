"""Compiled kernels of the strategies, the one place their arithmetic lives (both loops call them): the force
strategy (Eq. 9 and 16) and its damping; the velocity strategies' φ̇ (Eq. 5, 7, 14) with their damped
pseudoinverses and J# (Eq. 1). Their NumPy oracles are in tests/test_kernels.py and tests/test_velocity.py."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import matmul, matmul_bt, matvec, spd_inverse, warms_up


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def force_damping(distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Kprox: np.ndarray,
                  dq: np.ndarray, other_velocities: np.ndarray, Kd: float, forces: np.ndarray,
                  tau: np.ndarray) -> float:  # fmt: skip
    """The force strategy's damping (K_d > 0), added in place to ``forces`` (k, 3) and ``tau`` (n,): F_d = K_d ḋ n
    on each point inside K_prox whose gap closes, ḋ = nᵀ(v₂ − J_F q̇) < 0 (v₂: ``other_velocities``, the
    obstacle's velocity at its nearest point, zeros where static). Returns the largest ‖F_i‖ after it [N]."""
    k, n = jacobians.shape[0], jacobians.shape[2]
    largest = 0.0
    for i in range(k):
        speed = 0.0
        for r in range(3):
            jq = 0.0
            for c in range(n):
                jq += jacobians[i, r, c] * dq[c]
            speed += normals[i, r] * (other_velocities[i, r] - jq)
        damp = Kd * speed if distances[i] < Kprox[i] and speed < 0.0 else 0.0
        norm = 0.0
        for r in range(3):
            f = damp * normals[i, r]
            forces[i, r] += f
            norm += forces[i, r] * forces[i, r]
            for c in range(n):
                tau[c] += jacobians[i, r, c] * f
        largest = max(largest, math.sqrt(norm))
    return largest


#: relative threshold below which a singular value is structural (e.g. the z row of a planar arm's J_F): neither
#: inverted nor reported
STRUCTURAL = 1e-9
#: the velocity strategies' methods: Eq. 5 (Maciejewski & Klein) and Eq. 7
MK, PINV = 0, 1


@njit(cache=True, error_model="numpy")
def dls_pinv(A: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Damped least-squares pseudoinverse A# = V diag(σ/(σ² + λ²)) Uᵀ of ``A`` (r, c), shape (c, r), and its
    smallest non-structural singular value (NaN when ``A`` is zero). λ = ``damping`` (0: Moore–Penrose)."""
    r, c = A.shape
    out = np.zeros((c, r))
    U, sigma, Vt = np.linalg.svd(np.ascontiguousarray(A), full_matrices=False)
    top = sigma[0] if sigma.size else 0.0
    if not top > 0.0:
        return out, np.nan
    smallest = np.inf
    for i in range(sigma.size):
        s = sigma[i]
        if not s > STRUCTURAL * top:
            continue
        smallest = min(smallest, s)
        w = s / (s * s + damping * damping)
        for a in range(c):
            va = Vt[i, a] * w
            for b in range(r):
                out[a, b] += va * U[b, i]
    return out, smallest


@njit(cache=True, error_model="numpy")
def generalized_inverse(J: np.ndarray, H_inv: np.ndarray, consistent: bool) -> tuple[np.ndarray, bool]:
    """J# of Eq. 1 (n, m): the dynamically consistent J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹ (``consistent``) or the Moore–Penrose
    J⁺ = Jᵀ(JJᵀ)⁻¹, and whether JWJᵀ was invertible (False: the matrix returned is meaningless)."""
    B = matmul_bt(H_inv, J) if consistent else np.ascontiguousarray(J.T)  # W Jᵀ, (n, m)
    inverse, det = spd_inverse(matmul(J, B))
    if not (det > 0.0 and math.isfinite(det)):
        return B, False
    return matmul(B, inverse), True


@njit(cache=True, error_model="numpy")
def avoidance_speed(distance: float, Kprox: float, v_max: float) -> tuple[float, float]:
    """(‖ẋ_o‖ [m/s], α_h [-]) at the signed distance ``distance`` [m]: v_max s and 3s² − 2s³, s = clip((K_prox −
    d)/K_prox, 0, 1)."""
    s = min(max((Kprox - distance) / Kprox, 0.0), 1.0)
    return v_max * s, s * s * (3.0 - 2.0 * s)


@njit(cache=True, error_model="numpy")
def null_projector(J: np.ndarray, J_inv: np.ndarray) -> np.ndarray:
    """N = I − J# J (n, n)."""
    N = matmul(J_inv, J)
    for a in range(N.shape[0]):
        for b in range(N.shape[1]):
            N[a, b] = (1.0 if a == b else 0.0) - N[a, b]
    return N


@njit(cache=True, error_model="numpy")
def mk_null_velocity(J_F: np.ndarray, N: np.ndarray, J_inv: np.ndarray, xe_dot: np.ndarray, xo_dot: np.ndarray,
                     damping: float) -> tuple[np.ndarray, float]:  # fmt: skip
    """Eq. 5 (Maciejewski & Klein): φ̇ = [J_F N]# (ẋ_o − J_F J# ẋ_e) (n,), and σ_min of J_F N."""
    A_inv, sigma = dls_pinv(matmul(J_F, N), damping)
    rhs = xo_dot - matvec(J_F, matvec(J_inv, xe_dot))
    return matvec(A_inv, rhs), sigma


@njit(cache=True, error_model="numpy")
def velocity_null_velocities(method: int, consistent: bool, J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray,
                             distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Kprox: np.ndarray,
                             other_velocities: np.ndarray, v_max: float, damping: float,
                             phi: np.ndarray) -> tuple[bool, float, float]:  # fmt: skip
    """The velocity strategies' φ̇ = Σ_i α_h(d_i) φ̇_i (Eq. 14) into ``phi`` (n,), φ̇_i from Eq. 5 (``method`` =
    :data:`MK`) or Eq. 7 (:data:`PINV`) with ẋ_o,i = −v_max s(d_i) n_i plus a moving obstacle's approach speed
    min(n_iᵀv₂, 0) n_i (``other_velocities``: zeros for static ones). Returns (whether J W Jᵀ was invertible, the
    largest ‖ẋ_o,i‖ [m/s], the smallest non-structural singular value of the inverted matrices, NaN if none)."""
    k, n = jacobians.shape[0], phi.shape[0]
    for c in range(n):
        phi[c] = 0.0
    largest, smallest = 0.0, np.inf
    if k == 0:
        return True, 0.0, np.nan
    J_inv, N = np.empty((n, J.shape[0])), np.empty((n, n))
    if method == MK:
        J_inv, ok = generalized_inverse(J, H_inv, consistent)
        if not ok:
            return False, 0.0, np.nan
        N = null_projector(J, J_inv)
    xo = np.empty(3)
    for i in range(k):
        speed, alpha = avoidance_speed(distances[i], Kprox[i], v_max)
        approach = 0.0
        for r in range(3):
            approach += normals[i, r] * other_velocities[i, r]
        approach = min(approach, 0.0)
        norm = 0.0
        for r in range(3):
            xo[r] = -speed * normals[i, r] + approach * normals[i, r]
            norm += xo[r] * xo[r]
        largest = max(largest, math.sqrt(norm))
        J_F = np.ascontiguousarray(jacobians[i])
        if method == MK:
            phi_i, sigma = mk_null_velocity(J_F, N, J_inv, xe_dot, xo, damping)
        else:
            A_inv, sigma = dls_pinv(J_F, damping)
            phi_i = matvec(A_inv, xo)
        if sigma == sigma:
            smallest = min(smallest, sigma)
        for c in range(n):
            phi[c] += alpha * phi_i[c]
    return True, largest, smallest if smallest < np.inf else np.nan


@warms_up
def _warm() -> None:
    d, n, J, kp = np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3, 3)), np.full(1, 0.2)
    force_torques(d, n, J, 1.0, kp, 1.0)
    force_damping(d, n, J, kp, np.zeros(3), np.zeros((1, 3)), 1.0, np.zeros((1, 3)), np.zeros(3))
    task, H_inv = np.ones((2, 3)), np.eye(3)
    for method in (MK, PINV):
        velocity_null_velocities(method, True, task, H_inv, np.zeros(2), d, n, J, kp, np.zeros((1, 3)), 0.1, 0.0,
                                 np.zeros(3))  # fmt: skip
    generalized_inverse(task, H_inv, False)
