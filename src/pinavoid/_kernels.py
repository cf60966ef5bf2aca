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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B with plain loops (no BLAS call: cheaper at these sizes)."""
    r, k = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for t in range(k):
            a = A[i, t]
            for j in range(c):
                out[i, j] += a * B[t, j]
    return out


@njit(cache=True, inline="always")
def _matmul_bt(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ Bᵀ with plain loops."""
    r, k = A.shape
    c = B.shape[0]
    out = np.zeros((r, c))
    for i in range(r):
        for j in range(c):
            s = 0.0
            for t in range(k):
                s += A[i, t] * B[j, t]
            out[i, j] = s
    return out


@njit(cache=True, inline="always")
def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True, inline="always")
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
    """Eq. 15 with Eq. 12 and 13; fills ``terms`` (6, n) = (τ, τ_task, τ_null, τ_obstacle, τ_bias, ė_n) and ``xc``,
    with ė_n = N̄(φ̇ − q̇) the null-space velocity error of Eq. 13.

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
        terms[5, k] = Nu[k]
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


@njit(cache=True, inline="always")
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
    J6: np.ndarray, dJ6: np.ndarray, rows: np.ndarray, before: np.ndarray, dq: np.ndarray, Km: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """p = K_m √det(JJᵀ), ∇p and d∇p/dt in closed form, for J the ``rows`` of the frame Jacobian J6.

    ∇p_k = p⟨M, D_k⟩ with M = A⁻¹J, A = JJᵀ, D_k = ∂J/∂q_k (:func:`_jacobian_derivative`), and
    d∇p_k/dt = ṗ⟨M, D_k⟩ + p⟨Ṁ, D_k⟩ + p⟨M, Ḋ_k⟩ with ṗ = ∇p·q̇, Ṁ = A⁻¹(J̇ − ȦM), Ȧ = J̇Jᵀ + JJ̇ᵀ and Ḋ_k the
    same cross products with (ω̇, J̇) in turn (dJ6 = J̇6, so no third derivative of the kinematics is needed).
    """
    m, n = rows.shape[0], J6.shape[1]
    J = np.empty((m, n))
    dJ = np.empty((m, n))
    for i in range(m):
        for c in range(n):
            J[i, c] = J6[rows[i], c]
            dJ[i, c] = dJ6[rows[i], c]
    A_inv, det = spd_inverse(_matmul_bt(J, J))
    grad = np.zeros(n)
    rate = np.zeros(n)
    if not det > 0.0:
        return 0.0, grad, rate
    p = Km * np.sqrt(det)
    M = _matmul(A_inv, J)
    dA = _matmul_bt(dJ, J)
    dA += dA.T.copy()
    dM = _matmul(A_inv, dJ - _matmul(dA, M))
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
def point_jacobians(J_world: np.ndarray, points: np.ndarray, masks: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """J_F[i] = mask_{pairs[i]} ⊙ (J_v − skew(p_i) J_ω) from the WORLD joint Jacobians (6, n); returns (k, 3, n)."""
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


def warm_up() -> None:
    """Load (or compile) every kernel now, with the array layouts the control loop passes (``data.J`` is
    Fortran-ordered), so a timed loop does not pay numba's one-off start-up (~1 s) or a per-signature load."""
    n, z, e = 3, np.zeros(3), np.eye(3)
    rows, before = np.array([0, 1]), np.ones((n, n), dtype=np.bool_)
    J6 = np.vstack([e, e])
    spd_inverse(np.eye(2))
    manipulability_terms(J6, J6, rows, before, z, 0.1)
    frame_jacobian_hessian(J6, before)
    priority_torques(e, e, e[:2], e[:2], e, z, z, z[:2], z[:2], z[:2], z[:2], z[:2], z[:2], z, z, z, z, z,
                     np.empty((6, n)), np.empty(2))  # fmt: skip
    points = np.zeros((1, 3))
    point_jacobians(np.asfortranarray(J6), points, np.ones((1, n)), np.zeros(1, dtype=np.int64))
    force_torques(np.zeros(1), points, np.zeros((1, 3, n)), 1.0, 0.2, 1.0)
    rk4_start(z, z, z, z.copy(), z.copy(), z.copy())
    rk4_stage(z, z, z, z, 0.1, z, z, 1.0, z.copy(), z.copy(), z.copy(), z.copy(), z.copy())
    rk4_finish(z, z, z, z, z, z, 0.1)
