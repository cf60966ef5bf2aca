"""Compiled (numba) kernels of the control loop's dense algebra.

At the sizes of a control step (n ≈ 10 joints, m ≈ 2–6 task rows) NumPy spends ~0.5–1 µs of call overhead per
operation, which dominates the step. These kernels fuse those operations into explicit loops. Each one has a
readable NumPy counterpart that documents the same mathematics and serves as the test oracle:

- :func:`priority_torques` — :mod:`pinavoid.control.consistent` and the reference controller in the tests;
- :func:`manipulability_gradient` — the formula of :mod:`pinavoid.tasks.manipulability`;
- :func:`rk4_stage` / :func:`rk4_combine` — the classical Runge–Kutta step of :mod:`pinavoid.sim.plant`.

Compiled once per machine (``cache=True``), so only the first run pays the ~10 s of compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def spd_inverse(A: np.ndarray) -> tuple[np.ndarray, float]:
    """Inverse and determinant of a small symmetric positive-definite matrix (Gauss–Jordan, no pivoting needed).

    Returns a determinant <= 0 (and an arbitrary matrix) when ``A`` is not positive definite.
    """
    m = A.shape[0]
    work = A.copy()
    inv = np.eye(m)
    det = 1.0
    for i in range(m):
        pivot = work[i, i]
        if not pivot > 1e-300:
            return inv, 0.0
        det *= pivot
        scale = 1.0 / pivot
        for j in range(m):
            work[i, j] *= scale
            inv[i, j] *= scale
        for r in range(m):
            if r != i:
                f = work[r, i]
                if f != 0.0:
                    for j in range(m):
                        work[r, j] -= f * work[i, j]
                        inv[r, j] -= f * inv[i, j]
    return inv, det


@njit(cache=True)
def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True)
def _matTvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    r, c = A.shape
    out = np.zeros(c)
    for i in range(r):
        xi = x[i]
        for j in range(c):
            out[j] += A[i, j] * xi
    return out


@njit(cache=True)
def priority_torques(
    H: np.ndarray,
    H_inv: np.ndarray,
    J: np.ndarray,
    dJ: np.ndarray,
    C: np.ndarray,
    nle: np.ndarray,
    dq: np.ndarray,
    x: np.ndarray,
    xd: np.ndarray,
    xd_dot: np.ndarray,
    xd_ddot: np.ndarray,
    Kp: np.ndarray,
    Kv: np.ndarray,
    Kn: np.ndarray,
    friction: np.ndarray,
    phi_dot: np.ndarray,
    phi_ddot: np.ndarray,
    tau_o: np.ndarray,
    terms: np.ndarray,
    xc: np.ndarray,
) -> bool:
    """Eq. 15 with Eq. 12 and 13; fills ``terms`` (5, n) = (τ, τ_task, τ_null, τ_obstacle, τ_bias) and ``xc``.

    Uses H J̄ = JᵀΛ and N̄ᵀτ = τ − JᵀΛBᵀτ, N̄u = u − BΛJu with B = H⁻¹Jᵀ, Λ = (JB)⁻¹, so no n×n product is formed;
    J̄̇ẋ = ḂΛẋ + BΛ̇ẋ with Ḃ = H⁻¹(J̇ᵀ − ḢB), Λ̇ = −Λ(J̇B + JḂ)Λ and Ḣ = C + Cᵀ (C the Coriolis matrix).
    Returns False if JH⁻¹Jᵀ is singular.
    """
    m, n = J.shape
    dx = _matvec(J, dq)
    for i in range(m):
        xc[i] = xd_ddot[i] + Kv[i] * (xd_dot[i] - dx[i]) + Kp[i] * (xd[i] - x[i])
    # B = H⁻¹ Jᵀ (n, m); Λ⁻¹ = J B
    B = np.zeros((n, m))
    for i in range(n):
        for r in range(m):
            s = 0.0
            for j in range(n):
                s += H_inv[i, j] * J[r, j]
            B[i, r] = s
    L = np.zeros((m, m))
    for r in range(m):
        for t in range(m):
            s = 0.0
            for j in range(n):
                s += J[r, j] * B[j, t]
            L[r, t] = s
    Lam, det = spd_inverse(L)
    if not det > 0.0:
        return False
    # task term: JᵀΛ(xc − J̇q̇)
    a = xc - _matvec(dJ, dq)
    tau_task = _matTvec(J, _matvec(Lam, a))
    # null-space law: φ = φ̈ + Kn N̄(φ̇ − q̇), N̄u = u − BΛJu
    u = phi_dot - dq
    Nu = u - _matvec(B, _matvec(Lam, _matvec(J, u)))
    # J̄̇ẋ = Ḃy + BΛ̇ẋ, y = Λẋ
    y = _matvec(Lam, dx)
    By = _matvec(B, y)
    w = _matTvec(dJ, y) - _matvec(C, By) - _matTvec(C, By)  # (J̇ᵀ − Ḣ B) y
    dBy = _matvec(H_inv, w)
    dLam_dx = -_matvec(Lam, _matvec(dJ, By) + _matvec(J, dBy))
    z = phi_ddot + Kn * Nu + dBy + _matvec(B, dLam_dx)
    # null term: H N̄ z = H z − JᵀΛJz
    tau_null = _matvec(H, z) - _matTvec(J, _matvec(Lam, _matvec(J, z)))
    # obstacle term: N̄ᵀτ_o = τ_o − JᵀΛBᵀτ_o
    tau_obs = tau_o - _matTvec(J, _matvec(Lam, _matTvec(B, tau_o)))
    for k in range(n):
        bias = nle[k] + friction[k] * dq[k]
        terms[1, k] = tau_task[k]
        terms[2, k] = tau_null[k]
        terms[3, k] = tau_obs[k]
        terms[4, k] = bias
        terms[0, k] = tau_task[k] + tau_null[k] + tau_obs[k] + bias
    return True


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
    A = np.zeros((m, m))
    for r in range(m):
        for t in range(m):
            s = 0.0
            for c in range(n):
                s += J[r, c] * J[t, c]
            A[r, t] = s
    A_inv, det = spd_inverse(A)
    grad = np.zeros(n)
    if not det > 0.0:
        return 0.0, grad
    p = Km * np.sqrt(det)
    M = np.zeros((m, n))  # A⁻¹J
    for i in range(m):
        for c in range(n):
            s = 0.0
            for t in range(m):
                s += A_inv[i, t] * J[t, c]
            M[i, c] = s
    for k in range(n):
        s = 0.0
        for i in range(m):
            r = rows[i]
            for c in range(n):
                s += M[i, c] * G[k, c, r]
        grad[k] = p * s
    return p, grad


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


@njit(cache=True)
def point_jacobians(J_world: np.ndarray, points: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """J_F[i] = mask_i ⊙ (J_v − skew(p_i) J_ω) from the WORLD joint Jacobians (6, n); returns (k, 3, n)."""
    k, n = points.shape[0], J_world.shape[1]
    out = np.empty((k, 3, n))
    for i in range(k):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for c in range(n):
            m = masks[i, c]
            wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
            # v + ω × p
            out[i, 0, c] = m * (J_world[0, c] + wy * pz - wz * py)
            out[i, 1, c] = m * (J_world[1, c] + wz * px - wx * pz)
            out[i, 2, c] = m * (J_world[2, c] + wx * py - wy * px)
    return out


@njit(cache=True)
def force_torques(
    distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Ks: float, Kprox: float, p: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Eq. 9 and 16: F_i = −K_s (K_prox − d_i)^p n_i (0 beyond K_prox), τ_o = Σ J_F,iᵀ F_i, and max ‖F_i‖."""
    k, n = jacobians.shape[0], jacobians.shape[2]
    forces = np.zeros((k, 3))
    tau = np.zeros(n)
    largest = 0.0
    for i in range(k):
        gap = Kprox - distances[i]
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
