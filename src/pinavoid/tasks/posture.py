"""Joint-space criteria tracked in the null space (Eq. 13): a pull toward a posture, and away from the joint limits.

- :class:`Posture`: φ̇ = K_post (q_ref − q) [rad/s], φ̈ = −K_post q̇: the redundancy settles near ``q_ref`` (the
  scenario's q0), so avoidance does not swing a joint far from where it started.
- :class:`JointRange`: φ̇ = −K_range ∇w with w(q) = Σ_k (q_k − q̄_k)²/(2 h_k), q̄ the middle and h the half range of
  each joint (Liégeois' criterion): −K_range (q_k − q̄_k)/h_k, K_range [rad/s] at a limit.
"""

from __future__ import annotations

import numpy as np

from ..terms import JOINT_RANGE, POSTURE, NullSpaceTerm, PackedTerm, StepContext, TermOutput
from ._kernels import joint_range_rates, posture_rates


class Posture(NullSpaceTerm):
    """Null-space pull toward ``q_ref`` with gain ``K`` [1/s]."""

    name = "posture"

    def __init__(self, q_ref: np.ndarray, K: float | np.ndarray) -> None:
        self.q_ref = np.asarray(q_ref, dtype=float).copy()
        self.K = np.asarray(K, dtype=float)

    def compute(self, ctx: StepContext) -> TermOutput:
        q = ctx.state.q
        value, rate, K = np.empty_like(q), np.empty_like(q), np.empty_like(q)
        K[:] = self.K  # the gain as it is now, scalar or per joint (a contiguous array: the kernel's one signature)
        posture_rates(q, ctx.state.dq, self.q_ref, K, value, rate)
        return TermOutput(value, rate)

    def pack(self) -> PackedTerm:
        """Its row of the compiled controller's term table: the gain per joint and q_ref."""
        K = np.empty_like(self.q_ref)
        K[:] = self.K
        return PackedTerm(POSTURE, vectors=(K, self.q_ref))


class JointRange(NullSpaceTerm):
    """Null-space push toward the middle of each joint's range, gain ``K`` [rad/s].

    Args:
        lower, upper: joint position limits [rad or m], shape (nv,).
        K: gain [rad/s] (the speed asked for at a limit).
    """

    name = "joint_range"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, K: float) -> None:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.middle = 0.5 * (lower + upper)
        self.half_range = 0.5 * (upper - lower)
        self.K = float(K)

    def compute(self, ctx: StepContext) -> TermOutput:
        q = ctx.state.q
        value, rate = np.empty_like(q), np.empty_like(q)
        joint_range_rates(q, ctx.state.dq, self.middle, self.half_range, float(self.K), value, rate)
        return TermOutput(value, rate)

    def pack(self) -> PackedTerm:
        """Its row of the compiled controller's term table: K, then each joint's middle and half range."""
        return PackedTerm(JOINT_RANGE, reals=(float(self.K),), vectors=(self.middle, self.half_range))
