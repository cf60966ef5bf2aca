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
from ..terms import VELOCITY, NullSpaceTerm, PackedTerm, StepContext, Term, TermOutput
from . import _kernels
from ._kernels import MK, PINV
from .base import Strategy

#: generalized inverses J# usable in Eq. 3–8
INVERSES = ("consistent", "pinv")
#: relative threshold below which a singular value is structural
STRUCTURAL = _kernels.STRUCTURAL


def dls_pinv(A: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Damped least-squares pseudoinverse of ``A`` (shape (r, c)) and its smallest non-structural singular value.

    Returns ``(A#, σ_min)`` with A# of shape (c, r); σ_min is ``nan`` when ``A`` is zero (the kernel's,
    ``strategies._kernels.dls_pinv``).
    """
    inverse, sigma = _kernels.dls_pinv(np.ascontiguousarray(A, dtype=float), float(damping))
    return inverse, float(sigma)


def generalized_inverse(J: np.ndarray, H_inv: np.ndarray, kind: str) -> np.ndarray:
    """J# of Eq. 1: the dynamically consistent J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹ or the Moore–Penrose J⁺ = Jᵀ(JJᵀ)⁻¹.

    Raises:
        numpy.linalg.LinAlgError: JWJᵀ is singular (no joint moves the task frame).
    """
    c = np.ascontiguousarray
    J_inv, ok = _kernels.generalized_inverse(c(J, dtype=float), c(H_inv, dtype=float), kind == "consistent")
    if not ok:
        raise np.linalg.LinAlgError(f"singular {J.shape[0]}x{J.shape[0]} matrix J W Jᵀ (no joint moves the task frame)")
    return J_inv


def avoidance_speed(distance: np.ndarray, Kprox: float | np.ndarray, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """(‖ẋ_o‖ [m/s], α_h [-]) for signed distances ``distance`` [m]: v_max s(d) and 3s² − 2s³ (the kernel's, point
    by point)."""
    d, kp = np.broadcast_arrays(np.asarray(distance, dtype=float), np.asarray(Kprox, dtype=float))
    pairs = [_kernels.avoidance_speed(float(a), float(b), float(v_max))
             for a, b in zip(d.ravel(), kp.ravel(), strict=True)]  # fmt: skip
    speed = np.array([p[0] for p in pairs], dtype=float).reshape(d.shape)
    return speed, np.array([p[1] for p in pairs], dtype=float).reshape(d.shape)


def mk_null_velocity(
    J_F: np.ndarray, N: np.ndarray, J_inv: np.ndarray, xe_dot: np.ndarray, xo_dot: np.ndarray, damping: float
) -> tuple[np.ndarray, float]:
    """Eq. 5 (Maciejewski & Klein): φ̇ = [J_F N]# (ẋ_o − J_F J# ẋ_e); returns (φ̇, σ_min of J_F N)."""
    c = np.ascontiguousarray
    phi, sigma = _kernels.mk_null_velocity(c(J_F, dtype=float), c(N, dtype=float), c(J_inv, dtype=float),
                                           c(xe_dot, dtype=float), c(xo_dot, dtype=float), float(damping))  # fmt: skip
    return phi, float(sigma)


def pinv_null_velocity(J_F: np.ndarray, xo_dot: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Eq. 7: φ̇ = J_F# ẋ_o; returns (φ̇, σ_min of J_F)."""
    A_inv, sigma = dls_pinv(J_F, damping)
    return A_inv @ np.asarray(xo_dot, dtype=float), sigma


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

    def pack(self) -> PackedTerm:
        """The term's entry in the compiled controller's term table (:mod:`pinavoid.control.step`)."""
        return PackedTerm(VELOCITY, (self.kind, MK if self.method == "mk" else PINV, self.inverse == "consistent",
                                     self.obstacle_velocity), (self.v_max, self.damping))  # fmt: skip

    def _sum(self, points: Proximity, J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray, phi: np.ndarray,
             index: slice = slice(None)) -> tuple[float, float]:  # fmt: skip
        """Σ_i α_h φ̇_i over the points ``index`` into ``phi``, and (max ‖ẋ_o‖, σ_min): the kernel's."""
        others = points.other_velocities if self.obstacle_velocity else None
        d = points.point_distances[index]
        c = np.ascontiguousarray
        ok, speed, sigma = _kernels.velocity_null_velocities(
            MK if self.method == "mk" else PINV, self.inverse == "consistent", c(J, dtype=float), H_inv,
            c(xe_dot, dtype=float), c(d), c(points.normals[index]), c(points.jacobians[index]), c(points.kprox[index]),
            np.zeros((d.size, 3)) if others is None else c(others[index], dtype=float), self.v_max, self.damping,
            phi)  # fmt: skip
        if not ok:
            raise np.linalg.LinAlgError("singular J W Jᵀ (no joint moves the task frame)")
        return speed, sigma

    def null_velocities(
        self, points: Proximity, J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per critical point: (α_h φ̇_i of shape (k, nv), ‖ẋ_o,i‖ of shape (k,), σ_min,i of shape (k,)) for the task
        Jacobian ``J``, H⁻¹ and the task velocity ``xe_dot`` of Eq. 5 (the kernel's, a point at a time)."""
        k, nv = points.n_points, J.shape[1]
        phi, speeds, sigma = np.zeros((k, nv)), np.zeros(k), np.full(k, np.nan)
        for i in range(k):
            speeds[i], sigma[i] = self._sum(points, J, H_inv, xe_dot, phi[i], slice(i, i + 1))
        return phi, speeds, sigma

    def compute(self, ctx: StepContext) -> TermOutput:
        points, _ = ctx.proximity.select(self.kind)
        phi = np.zeros(ctx.state.nv)
        if points.n_points == 0:
            return TermOutput(phi, diagnostics={"max_avoid_speed": 0.0})
        speed, sigma = self._sum(points, ctx.task.J, ctx.state.H_inv, ctx.target.dx, phi)
        return TermOutput(phi, diagnostics={"max_avoid_speed": speed, "min_singular_value": sigma})  # Eq. 14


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
