"""The velocity strategies (sections 3.1 and 4.1): a desired velocity ẋ_o of each critical point away from the
obstacle, turned into a null-space velocity φ̇ (Eq. 5 or Eq. 7), summed over the points (Eq. 14) and tracked by the
null-space controller of Eq. 13; at the kinematic level the same φ̇ enters q̇ = J#ẋ_e + N φ̇ (Eq. 3, 6, 8).
Robot–robot critical points are treated alike, with their relative Jacobian J_F = J(p₁) − J(p₂). A moving
obstacle's approach speed along n is added to ẋ_o (``control.obstacle_velocity``; φ̇, and so this speed too, is
scaled by α_h below).

Desired critical-point velocity (after Maciejewski & Klein, the paper's ref. [7]): with the signed distance d and
the unit normal n from the link to the obstacle, and s(d) = clip((K_prox − d)/K_prox, 0, 1),

    ẋ_o = −v_max s(d) n          (0 at K_prox and beyond, v_max at contact and inside)

and the homogeneous solution enters scaled by α_h(d) = 3s² − 2s³ (smooth, 0 at K_prox, 1 at contact), so a
point crossing K_prox switches its term on without a jump.

Pseudoinverses are damped least squares, A# = V diag(σ/(σ² + λ²)) Uᵀ with the damping λ (``control.damping``);
λ = 0 is the plain pseudoinverse. Singular values below 1e-9 σ_max are structural (e.g. the z row of a planar
arm's J_F) and are neither inverted nor reported; the smallest other singular value of the inverted matrix
([J_F N] for Eq. 5, J_F for Eq. 7) is reported per step.

At torque level the controller's φ̈ (Eq. 13) is the criterion's d∇p/dt only: the rate of Σφ̇_i, which switches
with the critical points, is not fed forward, so the gain K_n alone makes the arm track it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..distance import OBSTACLE, SELF, Proximity
from ..errors import ConfigError
from ..linalg import small_inverse
from ..terms import NullSpaceTerm, StepContext, Term, TermOutput
from .base import Strategy

#: generalized inverses J# usable in Eq. 3–8
INVERSES = ("consistent", "pinv")
#: relative threshold below which a singular value is structural
STRUCTURAL = 1e-9


def dls_pinv(A: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Damped least-squares pseudoinverse of ``A`` (shape (r, c)) and its smallest non-structural singular value.

    Returns ``(A#, σ_min)`` with A# of shape (c, r); σ_min is ``nan`` when ``A`` is zero.
    """
    U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
    top = sigma[0] if sigma.size else 0.0
    if not top > 0.0:
        return np.zeros(A.T.shape), float("nan")
    keep = sigma > STRUCTURAL * top
    inv = np.zeros_like(sigma)
    inv[keep] = sigma[keep] / (sigma[keep] ** 2 + damping**2)
    return (Vt.T * inv) @ U.T, float(sigma[keep].min())


def generalized_inverse(J: np.ndarray, H_inv: np.ndarray, kind: str) -> np.ndarray:
    """J# of Eq. 1: the dynamically consistent J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹ or the Moore–Penrose J⁺ = Jᵀ(JJᵀ)⁻¹."""
    W = H_inv if kind == "consistent" else np.eye(J.shape[1])
    B = W @ J.T
    return B @ small_inverse(J @ B)[0]


def avoidance_speed(distance: np.ndarray, Kprox: float | np.ndarray, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """(‖ẋ_o‖ [m/s], α_h [-]) for signed distances ``distance`` [m]: v_max s(d) and 3s² − 2s³."""
    s = np.clip((Kprox - np.asarray(distance, dtype=float)) / Kprox, 0.0, 1.0)
    return v_max * s, s * s * (3.0 - 2.0 * s)


def mk_null_velocity(
    J_F: np.ndarray, N: np.ndarray, J_inv: np.ndarray, xe_dot: np.ndarray, xo_dot: np.ndarray, damping: float
) -> tuple[np.ndarray, float]:
    """Eq. 5 (Maciejewski & Klein): φ̇ = [J_F N]# (ẋ_o − J_F J# ẋ_e); returns (φ̇, σ_min of J_F N)."""
    A_inv, sigma = dls_pinv(J_F @ N, damping)
    return A_inv @ (xo_dot - J_F @ (J_inv @ xe_dot)), sigma


def pinv_null_velocity(J_F: np.ndarray, xo_dot: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Eq. 7: φ̇ = J_F# ẋ_o; returns (φ̇, σ_min of J_F)."""
    A_inv, sigma = dls_pinv(J_F, damping)
    return A_inv @ xo_dot, sigma


class AvoidanceVelocity(NullSpaceTerm):
    """φ̇ = Σ_i α_h(d_i) φ̇_i over the critical points of one pair kind, φ̇_i from Eq. 5 (``method="mk"``) or Eq. 7
    (``"pinv"``).

    Args:
        method: ``mk`` (Eq. 5/6) or ``pinv`` (Eq. 7/8).
        v_max: avoidance speed at contact [m/s].
        damping: damping λ of the pseudoinverses [m] (0: undamped).
        inverse: J# of Eq. 3–8, ``consistent`` (J̄, default) or ``pinv`` (Moore–Penrose).
        kind: ``OBSTACLE`` or ``SELF`` points.
    """

    def __init__(self, method: str, v_max: float, damping: float, inverse: str = "consistent",
                 kind: int = OBSTACLE, obstacle_velocity: bool = True) -> None:  # fmt: skip
        if method not in ("mk", "pinv"):
            raise ConfigError("strategy", f"unknown velocity method {method!r}; allowed: mk, pinv")
        if inverse not in INVERSES:
            raise ConfigError("control.inverse", f"unknown inverse {inverse!r}; allowed: {', '.join(INVERSES)}")
        self.method = method
        self.v_max = float(v_max)
        self.damping = float(damping)
        self.inverse = inverse
        self.kind = kind
        self.obstacle_velocity = bool(obstacle_velocity)
        self.name = "obstacle_avoidance" if kind == OBSTACLE else "self_collision_avoidance"

    def null_velocities(
        self, points: Proximity, J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per critical point: (α_h φ̇_i of shape (k, nv), ẋ_o,i of shape (k, 3), σ_min,i of shape (k,)) for the task
        Jacobian ``J``, H⁻¹ and the task velocity ``xe_dot`` of Eq. 5."""
        k, nv = points.n_points, J.shape[1]
        speed, alpha = avoidance_speed(points.point_distances, points.kprox, self.v_max)
        xo_dot = -speed[:, None] * points.normals
        if self.obstacle_velocity and points.other_velocities is not None and k:
            # a moving obstacle's approach speed along n (as NEO's velocity damper adds n̂ᵀv_obs), scaled with the
            # rest of φ̇ by α_h: in full only at contact (α_h = 0.5 at half K_prox, 0 at K_prox)
            approach = np.minimum(np.einsum("ki,ki->k", points.normals, points.other_velocities), 0.0)
            xo_dot = xo_dot + approach[:, None] * points.normals
        phi = np.zeros((k, nv))
        sigma = np.full(k, np.nan)
        if k == 0:
            return phi, xo_dot, sigma
        if self.method == "mk":
            J_inv = generalized_inverse(J, H_inv, self.inverse)
            N = np.eye(nv) - J_inv @ J
            for i in range(k):
                phi[i], sigma[i] = mk_null_velocity(points.jacobians[i], N, J_inv, xe_dot, xo_dot[i], self.damping)
        else:
            for i in range(k):
                phi[i], sigma[i] = pinv_null_velocity(points.jacobians[i], xo_dot[i], self.damping)
        return alpha[:, None] * phi, xo_dot, sigma

    def compute(self, ctx: StepContext) -> TermOutput:
        points, _ = ctx.proximity.select(self.kind)
        zero = np.zeros(ctx.state.nv)
        if points.n_points == 0:
            return TermOutput(zero, diagnostics={"max_avoid_speed": 0.0})
        phi, xo_dot, sigma = self.null_velocities(points, ctx.task.J, ctx.state.H_inv, ctx.target.dx)
        speeds = np.sqrt((xo_dot**2).sum(axis=1))
        finite = sigma[np.isfinite(sigma)]
        return TermOutput(
            phi.sum(axis=0),  # Eq. 14
            diagnostics={"max_avoid_speed": float(speeds.max()),
                         "min_singular_value": float(finite.min()) if finite.size else float("nan")},
        )  # fmt: skip


class VelocityStrategy(Strategy):
    """A desired velocity of every critical point away from its obstacle, tracked in the null space (Eq. 5 or 7).

    Args:
        method: ``mk`` (Eq. 5/6) or ``pinv`` (Eq. 7/8).
    """

    def __init__(self, method: str) -> None:
        self.method = method
        self.name = f"velocity-{method}"
        self.doc = {"mk": "Maciejewski–Klein null-space velocity φ̇ = [J_F N]#(ẋ_o − J_F J#ẋ_e) (Eq. 5, 6)",
                    "pinv": "φ̇ = J_F# ẋ_o (Eq. 7, 8)"}[method]  # fmt: skip

    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        options = (control["v_max"], control["damping"], control["inverse"])
        return [AvoidanceVelocity(self.method, *options, kind, control["obstacle_velocity"])
                for kind in (OBSTACLE, SELF) if kind in kinds]  # fmt: skip
