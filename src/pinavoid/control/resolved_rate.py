"""The kinematic-level controller of Eq. 3: resolved-rate control with a velocity strategy in the null space.

    q̇ = J#(ẋ_d + K_p e) + N φ̇,   N = I − J#J,   φ̇ = Σ_i φ̇_i (Eq. 14) + K_m∇p

with φ̇_i from Eq. 5 (``velocity-mk``, giving Eq. 6) or Eq. 7 (``velocity-pinv``, giving Eq. 8). No dynamics: the
result is a joint velocity to integrate, or to send to a velocity-controlled robot.
"""

from __future__ import annotations

import numpy as np

from ..distance import DistanceQuery
from ..errors import ConfigError
from ..state import RobotState
from ..strategies import NoAvoidance, VelocityStrategy, generalized_inverse
from ..tasks import Manipulability


class ResolvedRateController:
    """Eq. 3 with a velocity strategy.

    Args:
        state: the state the controller reads.
        strategy: a :class:`~pinavoid.strategies.VelocityStrategy` or :class:`~pinavoid.strategies.NoAvoidance`.
        Kp: task position gain [1/s] (kinematic level: ẋ_e = ẋ_d + K_p e).
        Km: manipulability criterion scale (0: none).
        inverse: J#, ``pinv`` (Moore–Penrose) or ``consistent`` (J̄). Default: the velocity strategy's own
            ``inverse`` (Eq. 6 needs the same J# in Eq. 3 and Eq. 5), ``pinv`` without one.
    """

    def __init__(
        self,
        state: RobotState,
        strategy: VelocityStrategy | NoAvoidance,
        Kp: float | np.ndarray = 10.0,
        Km: float = 0.0,
        inverse: str | None = None,
    ) -> None:
        own = getattr(strategy, "inverse", None)
        if inverse is None:
            inverse = own or "pinv"
        elif own is not None and own != inverse:
            raise ConfigError(
                "inverse", f"{inverse!r} differs from the strategy's {own!r}; Eq. 6 needs the same J# in Eq. 3 and 5"
            )
        self.strategy = strategy
        self.Kp = np.asarray(Kp, dtype=float)
        self.criterion = Manipulability(state, Km)
        self.inverse = inverse

    def velocity(
        self, state: RobotState, target: tuple[np.ndarray, np.ndarray, np.ndarray], query: DistanceQuery
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q̇ [rad/s], φ̇ [rad/s]) for the updated ``state``, the target (x_d, ẋ_d, ẍ_d) and the critical points."""
        xe_dot = target[1] + self.Kp * (target[0] - state.x)
        J_inv = generalized_inverse(state.J, state.H_inv, self.inverse)
        N = np.eye(state.nv) - J_inv @ state.J
        phi_dot = self.strategy.compute(state, query, (target[0], xe_dot, target[2])).phi_dot
        if self.criterion.Km > 0.0:
            phi_dot = phi_dot + self.criterion.gradient_and_rate(state)[1]
        return J_inv @ xe_dot + N @ phi_dot, phi_dot
