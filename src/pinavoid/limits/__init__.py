"""Joint limits as controller terms: a joint-space analogue of the artificial force of Eq. 9, applied through N̄ᵀ
like τ_o. (Velocity limits are reported by the results, effort limits saturate the plant: :mod:`pinavoid.sim`.)"""

from .joint_limits import JointLimitTorque, joint_limit_torque

__all__ = ["JointLimitTorque", "joint_limit_torque"]
