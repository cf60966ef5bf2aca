"""The dynamically consistent generalized inverse J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹, its null-space projector and J̄̇.

With B = H⁻¹Jᵀ and Λ = (J B)⁻¹ (the task-space inertia): J̄ = BΛ and N̄ = I − J̄J. Differentiating,
Ḃ = H⁻¹(J̇ᵀ − Ḣ B) (from d(H⁻¹)/dt = −H⁻¹ḢH⁻¹), Λ̇ = −Λ(J̇B + JḂ)Λ and J̄̇ = ḂΛ + BΛ̇, with Ḣ = C + Cᵀ.
"""

from __future__ import annotations

import numpy as np

from ..linalg import small_inverse


def consistent_inverse(J: np.ndarray, H_inv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J̄ (shape (nv, m)) and Λ = (J H⁻¹ Jᵀ)⁻¹ (shape (m, m)) for J (m, nv) and H⁻¹ (nv, nv)."""
    B = H_inv @ J.T
    Lam = small_inverse(J @ B)[0]
    return B @ Lam, Lam


def consistent_inverse_rate(
    J: np.ndarray, dJ: np.ndarray, H_inv: np.ndarray, dH: np.ndarray, Lam: np.ndarray, B: np.ndarray | None = None
) -> np.ndarray:
    """J̄̇, the time derivative of the dynamically consistent inverse, shape (nv, m).

    Args:
        J: task Jacobian, shape (m, nv).
        dJ: J̇, shape (m, nv).
        H_inv: H⁻¹, shape (nv, nv).
        dH: Ḣ = C + Cᵀ, shape (nv, nv).
        Lam: Λ = (J H⁻¹ Jᵀ)⁻¹, shape (m, m).
        B: H⁻¹Jᵀ if already computed, shape (nv, m).
    """
    if B is None:
        B = H_inv @ J.T
    dB = H_inv @ (dJ.T - dH @ B)
    dLam = -Lam @ (dJ @ B + J @ dB) @ Lam
    return dB @ Lam + B @ dLam


def null_space_projector(J: np.ndarray, J_inv: np.ndarray) -> np.ndarray:
    """N = I − J# J for a generalized inverse J# of J, shape (nv, nv)."""
    return np.eye(J.shape[1]) - J_inv @ J
