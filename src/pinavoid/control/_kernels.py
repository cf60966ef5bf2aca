"""Compiled kernel of the priority-task controller (Eq. 15); its NumPy oracle is :mod:`pinavoid.control.consistent`
with the reference controller of the tests."""

from __future__ import annotations

import numpy as np
from numba import njit

from .._jit import group_scale, matmul, matmul_bt, matTvec, matvec, singular_factor, spd_inverse, warms_up


@njit(cache=True)
def priority_torques(
    H: np.ndarray,
    H_inv: np.ndarray,
    J: np.ndarray,
    dJ: np.ndarray,
    C: np.ndarray,
    nle: np.ndarray,
    dq: np.ndarray,
    dx: np.ndarray,
    a: np.ndarray,
    Kn: np.ndarray,
    friction: np.ndarray,
    phi_dot: np.ndarray,
    phi_ddot: np.ndarray,
    tau_o: np.ndarray,
    terms: np.ndarray,
    singular: float,
    p: int,
) -> int:
    """Eq. 15 with Eq. 13 for the task's ẋ = J q̇ (``dx``) and a = ẍ_c − J̇q̇ (``a``, Eq. 12 from the task);
    fills ``terms`` (6, n) = (τ, τ_task, τ_null, τ_obstacle, τ_bias, ė_n), with ė_n = N̄(φ̇ − q̇) the null-space
    velocity error of Eq. 13.

    Uses H J̄ = JᵀΛ and N̄ᵀτ = τ − JᵀΛBᵀτ, N̄u = u − BΛJu with B = H⁻¹Jᵀ, Λ = (JB)⁻¹, so no n×n product is formed;
    J̄̇ẋ = ḂΛẋ + BΛ̇ẋ with Ḃ = H⁻¹(J̇ᵀ − ḢB), Λ̇ = −Λ(J̇B + JḂ)Λ and Ḣ = C + Cᵀ (C the Coriolis matrix).
    Damped task-space inertia: Λ = (JH⁻¹Jᵀ + μD)⁻¹ with D = :func:`pinavoid._jit.group_scale` (JH⁻¹Jᵀ) and μ from
    the kinematic conditioning of JJᵀ (:func:`pinavoid._jit.singular_factor`: 0 unless it is below ε =
    ``singular``; ``p`` is the number of position rows), so a task at a singularity or out of reach keeps a bounded
    torque and leaves an error instead of stopping the run.

    Returns 1 (exact), 2 (damped) or 0 when JH⁻¹Jᵀ is zero or not finite.
    """
    m, n = J.shape
    # B = H⁻¹ Jᵀ (n, m); Λ⁻¹ = J B
    B = matmul_bt(H_inv, J)
    L = matmul(J, B)
    Lam, det = spd_inverse(L)
    status = 1
    if m > 1 and singular > 0.0:
        # near a kinematic singularity of J (the conditioning of JJᵀ, not of the inertia-weighted L: a light wrist
        # makes L anisotropic without any singularity), damp L in its own scale
        A = matmul_bt(J, J)
        mu = singular_factor(A, spd_inverse(A)[1], p, singular)
        if mu > 0.0:
            scale = group_scale(L, p)
            for r in range(m):
                L[r, r] += mu * scale[r]
            Lam, det = spd_inverse(L)
            status = 2
    if not det > 0.0:
        return 0
    # task term: JᵀΛ(xc − J̇q̇)
    tau_task = matTvec(J, matvec(Lam, a))
    # (explicit loops for the element-wise steps, in the order of the formulas: array expressions cost seconds of
    # compilation)
    # null-space law: φ = φ̈ + Kn N̄(φ̇ − q̇), N̄u = u − BΛJu
    u = np.empty(n)
    for k in range(n):
        u[k] = phi_dot[k] - dq[k]
    Nu = matvec(B, matvec(Lam, matvec(J, u)))
    for k in range(n):
        Nu[k] = u[k] - Nu[k]
    # J̄̇ẋ = Ḃy + BΛ̇ẋ, y = Λẋ
    y = matvec(Lam, dx)
    By = matvec(B, y)
    w = matTvec(dJ, y)  # (J̇ᵀ − Ḣ B) y
    CBy, CtBy = matvec(C, By), matTvec(C, By)
    for k in range(n):
        w[k] = w[k] - CBy[k] - CtBy[k]
    dBy = matvec(H_inv, w)
    s = matvec(dJ, By)
    JdBy = matvec(J, dBy)
    for r in range(m):
        s[r] = s[r] + JdBy[r]
    dLam_dx = matvec(Lam, s)
    for r in range(m):
        dLam_dx[r] = -dLam_dx[r]
    BdL = matvec(B, dLam_dx)
    z = np.empty(n)
    for k in range(n):
        z[k] = phi_ddot[k] + Kn[k] * Nu[k] + dBy[k] + BdL[k]
    # null term: H N̄ z = H z − JᵀΛJz
    tau_null = matvec(H, z)
    JLJz = matTvec(J, matvec(Lam, matvec(J, z)))
    for k in range(n):
        tau_null[k] = tau_null[k] - JLJz[k]
    # obstacle term: N̄ᵀτ_o = τ_o − JᵀΛBᵀτ_o
    tau_obs = matTvec(J, matvec(Lam, matTvec(B, tau_o)))
    for k in range(n):
        tau_obs[k] = tau_o[k] - tau_obs[k]
    for k in range(n):
        bias = nle[k] + friction[k] * dq[k]
        terms[1, k] = tau_task[k]
        terms[2, k] = tau_null[k]
        terms[3, k] = tau_obs[k]
        terms[4, k] = bias
        terms[5, k] = Nu[k]
        terms[0, k] = tau_task[k] + tau_null[k] + tau_obs[k] + bias
    return status


@warms_up
def _warm() -> None:
    n, z, e = 3, np.zeros(3), np.eye(3)
    priority_torques(e, e, e[:2], e[:2], e, z, z, z[:2], z[:2], z, z, z, z, z, np.empty((6, n)), 1e-2, 2)
