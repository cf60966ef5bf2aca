"""Compiled kernels of the tasks: the task-space PD law (Eq. 12), the pose error's SO(3) logarithm, the manipulability
criterion's gradient and rate (Eq. 17, the φ̈ of Eq. 13) and measure √det(JJᵀ), and the joint-space criteria
(posture, joint range). Each is the one arithmetic of its law: the term objects (per step) and the compiled loop
call the same kernel. Their oracles (tests/test_kernels.py): the laws written in NumPy, ``pin.log3``, and
Pinocchio's kinematic Hessian with central finite differences."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import group_scale, matmul, matmul_bt, matvec, singular_factor, spd_inverse, warms_up


@njit(cache=True)
def task_acceleration(
    J: np.ndarray,
    dJ: np.ndarray,
    dq: np.ndarray,
    e: np.ndarray,
    xd_dot: np.ndarray,
    xd_ddot: np.ndarray,
    Kp: np.ndarray,
    Kv: np.ndarray,
    xc: np.ndarray,
    a: np.ndarray,
    dx: np.ndarray,
) -> None:
    """Eq. 12, ẍ_c = ẍ_d + K_v (ẋ_d − ẋ) + K_p e, with ẋ = J q̇; fills ``xc`` (ẍ_c), ``a`` (ẍ_c − J̇q̇) and ``dx`` (ẋ).

    Args:
        J: task Jacobian, shape (m, n).
        dJ: its time derivative J̇, shape (m, n).
        dq: joint velocities, shape (n,).
        e: task error (x_d − x for positions, the SO(3) logarithm for orientations), shape (m,).
        xd_dot, xd_ddot: desired task velocity and acceleration, shape (m,).
        Kp, Kv: diagonal gains, shape (m,).
    """
    m = J.shape[0]
    v = matvec(J, dq)
    b = matvec(dJ, dq)
    for i in range(m):
        dx[i] = v[i]
        xc[i] = xd_ddot[i] + Kv[i] * (xd_dot[i] - v[i]) + Kp[i] * e[i]
        a[i] = xc[i] - b[i]


@njit(cache=True)
def manipulability_gradient(J: np.ndarray, G: np.ndarray, rows: np.ndarray, Km: float) -> tuple[float, np.ndarray]:
    """p = K_m √det(JJᵀ) and ∂p/∂q_k = p ⟨(JJᵀ)⁻¹J, ∂J/∂q_k⟩.

    Args:
        J: task Jacobian, shape (m, n).
        G: kinematic Hessian of the task frame with G[k, c, r] = ∂J6[r, c]/∂q_k, shape (n, n, 6).
        rows: the rows of the 6-D frame Jacobian that J holds, shape (m,).
        Km: criterion scale.
    """
    m, n = J.shape
    A = matmul_bt(J, J)
    A_inv, det = spd_inverse(A)
    grad = np.zeros(n)
    if not det > 0.0:
        return 0.0, grad
    p = Km * np.sqrt(det)
    M = matmul(A_inv, J)  # A⁻¹J
    for k in range(n):
        s = 0.0
        for i in range(m):
            r = rows[i]
            for c in range(n):
                s += M[i, c] * G[k, c, r]
        grad[k] = p * s
    return p, grad


@njit(cache=True, inline="always")  # called n² times per criterion: inlined (~1 µs a step)
def _jacobian_derivative(J6: np.ndarray, before: np.ndarray, c: int, k: int, out: np.ndarray) -> None:
    """∂J6[:, c]/∂q_k of a frame Jacobian (LOCAL_WORLD_ALIGNED, rows v then ω) of a chain of 1-DoF joints.

    With ω_c the angular and J_c the linear part of column c: for k an ancestor of c (or k = c),
    ∂J_c/∂q_k = ω_k × J_c and ∂ω_c/∂q_k = ω_k × ω_c; otherwise (k after c on the chain)
    ∂J_c/∂q_k = ω_c × J_k and ∂ω_c/∂q_k = 0. Columns of joints that do not move the frame are zero.
    """
    if before[k, c]:
        a, b = k, c
    else:
        a, b = c, k
    wx, wy, wz = J6[3, a], J6[4, a], J6[5, a]
    vx, vy, vz = J6[0, b], J6[1, b], J6[2, b]
    out[0] = wy * vz - wz * vy
    out[1] = wz * vx - wx * vz
    out[2] = wx * vy - wy * vx
    if before[k, c]:
        ox, oy, oz = J6[3, c], J6[4, c], J6[5, c]
        out[3] = wy * oz - wz * oy
        out[4] = wz * ox - wx * oz
        out[5] = wx * oy - wy * ox
    else:
        out[3] = 0.0
        out[4] = 0.0
        out[5] = 0.0


@njit(cache=True)
def frame_jacobian_hessian(J6: np.ndarray, before: np.ndarray) -> np.ndarray:
    """The kinematic Hessian H[:, c, k] = ∂J6[:, c]/∂q_k (shape (6, n, n)) from the frame Jacobian alone."""
    n = J6.shape[1]
    out = np.zeros((6, n, n))
    col = np.empty(6)
    for c in range(n):
        for k in range(n):
            _jacobian_derivative(J6, before, c, k, col)
            for r in range(6):
                out[r, c, k] = col[r]
    return out


@njit(cache=True)
def manipulability_terms(
    J6: np.ndarray,
    dJ6: np.ndarray,
    rows: np.ndarray,
    before: np.ndarray,
    dq: np.ndarray,
    Km: float,
    singular: float,
) -> tuple[float, np.ndarray, np.ndarray]:
    """p = K_m √det(JJᵀ), ∇p and d∇p/dt in closed form, for J the ``rows`` of the frame Jacobian J6.

    ∇p_k = p⟨M, D_k⟩ with M = A⁻¹J, A = JJᵀ, D_k = ∂J/∂q_k (:func:`_jacobian_derivative`), and
    d∇p_k/dt = ṗ⟨M, D_k⟩ + p⟨Ṁ, D_k⟩ + p⟨M, Ḋ_k⟩ with ṗ = ∇p·q̇, Ṁ = A⁻¹(J̇ − ȦM), Ȧ = J̇Jᵀ + JJ̇ᵀ and Ḋ_k the
    same cross products with (ω̇, J̇) in turn (dJ6 = J̇6, so no third derivative of the kinematics is needed).

    Near a singularity p A⁻¹ grows as 1/σ_min in Ṁ: there A⁻¹ is damped, (A + μD)⁻¹ with
    D = :func:`pinavoid._jit.group_scale` (A) and μ of :func:`pinavoid._jit.singular_factor` (ε = ``singular``;
    0 never damps), which bounds ∇p and its rate.
    """
    m, n = rows.shape[0], J6.shape[1]
    J = np.empty((m, n))
    dJ = np.empty((m, n))
    for i in range(m):
        for c in range(n):
            J[i, c] = J6[rows[i], c]
            dJ[i, c] = dJ6[rows[i], c]
    A = matmul_bt(J, J)
    A_inv, det = spd_inverse(A)
    grad = np.zeros(n)
    rate = np.zeros(n)
    if not det > 0.0:
        return 0.0, grad, rate
    linear = 0
    for i in range(m):
        if rows[i] < 3:
            linear += 1
    mu = singular_factor(A, det, linear, singular)
    if mu > 0.0:
        scale = group_scale(A, linear)
        for i in range(m):
            A[i, i] += mu * scale[i]
        A_inv = spd_inverse(A)[0]
    p = Km * np.sqrt(det)
    M = matmul(A_inv, J)
    dA = matmul_bt(dJ, J)
    for i in range(m):  # Ȧ = J̇Jᵀ + JJ̇ᵀ (explicit loops: array expressions cost seconds of compilation)
        for j in range(i, m):
            dA[i, j] = dA[j, i] = dA[i, j] + dA[j, i]
    dAM = matmul(dA, M)
    for i in range(m):
        for c in range(n):
            dAM[i, c] = dJ[i, c] - dAM[i, c]
    dM = matmul(A_inv, dAM)
    D = np.empty(6)
    Da = np.empty(6)
    Db = np.empty(6)
    g = np.zeros(n)
    h = np.zeros(n)
    for k in range(n):
        gk = 0.0
        hk = 0.0
        for c in range(n):
            _jacobian_derivative(J6, before, c, k, D)
            _mixed_derivative(J6, dJ6, before, c, k, Da, Db)  # Ḋ = Da + Db (product rule)
            for i in range(m):
                r = rows[i]
                gk += M[i, c] * D[r]
                hk += dM[i, c] * D[r] + M[i, c] * (Da[r] + Db[r])
        g[k] = gk
        h[k] = hk
    for k in range(n):
        grad[k] = p * g[k]
    p_dot = 0.0
    for k in range(n):
        p_dot += grad[k] * dq[k]
    for k in range(n):
        rate[k] = p_dot * g[k] + p * h[k]
    return p, grad, rate


@njit(cache=True, inline="always")
def _mixed_derivative(
    J6: np.ndarray, dJ6: np.ndarray, before: np.ndarray, c: int, k: int, Da: np.ndarray, Db: np.ndarray
) -> None:
    """d/dt of :func:`_jacobian_derivative` split in two: Da from the rate of its first factor (ω̇_a × ·),
    Db from the rate of its second (ω_a × J̇_b or ω_a × ω̇_c)."""
    if before[k, c]:
        a, b = k, c
    else:
        a, b = c, k
    wx, wy, wz = J6[3, a], J6[4, a], J6[5, a]
    dwx, dwy, dwz = dJ6[3, a], dJ6[4, a], dJ6[5, a]
    vx, vy, vz = J6[0, b], J6[1, b], J6[2, b]
    dvx, dvy, dvz = dJ6[0, b], dJ6[1, b], dJ6[2, b]
    Da[0] = dwy * vz - dwz * vy
    Da[1] = dwz * vx - dwx * vz
    Da[2] = dwx * vy - dwy * vx
    Db[0] = wy * dvz - wz * dvy
    Db[1] = wz * dvx - wx * dvz
    Db[2] = wx * dvy - wy * dvx
    if before[k, c]:
        ox, oy, oz = J6[3, c], J6[4, c], J6[5, c]
        dox, doy, doz = dJ6[3, c], dJ6[4, c], dJ6[5, c]
        Da[3] = dwy * oz - dwz * oy
        Da[4] = dwz * ox - dwx * oz
        Da[5] = dwx * oy - dwy * ox
        Db[3] = wy * doz - wz * doy
        Db[4] = wz * dox - wx * doz
        Db[5] = wx * doy - wy * dox
    else:
        for r in range(3, 6):
            Da[r] = 0.0
            Db[r] = 0.0


#: the SO(3) logarithm's Taylor branch: a rotation's quaternion with ‖v‖ below this × w [-]
_LOG_SMALL = 1e-5


@njit(cache=True, error_model="numpy")
def log3(R: np.ndarray, out: np.ndarray) -> None:
    """The SO(3) logarithm of ``R`` (the rotation vector θ u [rad], θ ∈ [0, π]) into ``out`` (3,), as ``pin.log3``:
    through the unit quaternion (w, v) of R (Shepperd's branches, w ≥ 0), θ u = 2 atan2(‖v‖, w) v / ‖v‖, accurate at
    every angle (at π, θu and −θu are the same rotation)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = math.sqrt(x * x + y * y + z * z)
    # 2 atan(n/w)/n, with its series (2/w)(1 − n²/(3w²) + …) for tiny angles
    k = 2.0 / w * (1.0 - norm * norm / (3.0 * w * w)) if norm < _LOG_SMALL * w else 2.0 * math.atan2(norm, w) / norm
    out[0], out[1], out[2] = k * x, k * y, k * z


@njit(cache=True)
def manipulability_measure(J: np.ndarray) -> float:
    """√det(JJᵀ) of a task Jacobian J (m, n): the manipulability a run logs when no criterion computes it (0 at a
    singularity)."""
    return math.sqrt(max(spd_inverse(matmul_bt(J, J))[1], 0.0))


@njit(cache=True)
def posture_rates(q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray, K: np.ndarray, value: np.ndarray,
                  rate: np.ndarray) -> None:  # fmt: skip
    """The posture criterion (Eq. 13's φ̇ and φ̈): φ̇ = K (q_ref − q) [rad/s], φ̈ = −K q̇, per joint (K (n,) [1/s]),
    into ``value`` and ``rate`` (n,)."""
    for c in range(q.shape[0]):
        value[c], rate[c] = K[c] * (q_ref[c] - q[c]), -K[c] * dq[c]


@njit(cache=True)
def joint_range_rates(q: np.ndarray, dq: np.ndarray, middle: np.ndarray, half_range: np.ndarray, K: float,
                      value: np.ndarray, rate: np.ndarray) -> None:  # fmt: skip
    """The joint-range criterion (Liégeois): φ̇ = −K (q − q̄)/h [rad/s], φ̈ = −K q̇/h, with q̄ the middle and h the
    half range of each joint (n,) and K [rad/s] the speed asked for at a limit, into ``value`` and ``rate`` (n,)."""
    gain = -K
    for c in range(q.shape[0]):
        half = half_range[c]
        value[c], rate[c] = gain * (q[c] - middle[c]) / half, gain * dq[c] / half


@warms_up
def _warm() -> None:
    n, z = 3, np.zeros(3)
    rows, before = np.array([0, 1]), np.ones((n, n), dtype=np.bool_)
    J6 = np.vstack([np.eye(3), np.eye(3)])
    manipulability_terms(J6, J6, rows, before, z, 0.1, 1e-2)
    task_acceleration(J6[:2], J6[:2], z, z[:2], z[:2], z[:2], z[:2], z[:2], np.empty(2), np.empty(2), np.empty(2))
    log3(np.eye(3), np.empty(3))
    manipulability_measure(J6[:2])
    posture_rates(z, z, z, z, np.empty(n), np.empty(n))
    joint_range_rates(z, z, z, np.ones(n), 0.1, np.empty(n), np.empty(n))
