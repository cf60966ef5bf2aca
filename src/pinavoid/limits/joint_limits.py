"""Joint position limits avoided by an artificial torque (the joint-space analogue of Eq. 9).

Inside a margin ρ [rad] of a limit, with d_k the distance of joint k to it:

    τ_k = +K_lim (ρ − d_k)   near the lower limit (d_k = q_k − q_min,k < ρ),
    τ_k = −K_lim (ρ − d_k)   near the upper limit (d_k = q_max,k − q_k < ρ),

and 0 elsewhere. The controller applies it through N̄ᵀ like τ_o (Eq. 15), so it never disturbs the main task.
"""

from __future__ import annotations

import numpy as np

from ..terms import JOINT_LIMITS, PackedTerm, StepContext, TermOutput, TorqueTerm
from ._kernels import joint_limit_torques


def joint_limit_torque(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, K: float, margin: float) -> np.ndarray:
    """τ [N m] of the joint-limit law at ``q`` (shape (nv,)), zero outside the margins (NumPy; the loop uses
    the compiled :func:`pinavoid.limits._kernels.joint_limit_torques`)."""
    push_up = np.maximum(margin - (q - lower), 0.0)
    push_down = np.maximum(margin - (upper - q), 0.0)
    return K * (push_up - push_down)


class JointLimitTorque(TorqueTerm):
    """Artificial torques that keep the joints inside their position limits.

    Args:
        lower, upper: position limits [rad or m], shape (nv,).
        K: stiffness K_lim [N m/rad].
        margin: distance to a limit where the torque starts, ρ [rad].
    """

    name = "joint_limits"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, K: float, margin: float) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.K = float(K)
        self.margin = float(margin)

    def compute(self, ctx: StepContext) -> TermOutput:
        return TermOutput(joint_limit_torques(ctx.state.q, self.lower, self.upper, self.K, self.margin))

    def pack(self) -> PackedTerm:
        """Its row of the compiled controller's term table: K_lim and ρ, then the lower and upper limits."""
        return PackedTerm(JOINT_LIMITS, reals=(self.K, self.margin), vectors=(self.lower, self.upper))
