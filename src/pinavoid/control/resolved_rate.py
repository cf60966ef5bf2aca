"""The kinematic-level controller of Eq. 3: resolved-rate control with velocity terms in the null space.

    q̇ = J#(ẋ_d + K_p e) + N φ̇,   N = I − J#J,   φ̇ = Σ_i φ̇_i (Eq. 14) + K_m∇p + ...

with φ̇_i from Eq. 5 (``velocity-mk``, giving Eq. 6) or Eq. 7 (``velocity-pinv``, giving Eq. 8), plus any other
null-space term (manipulability, posture, joint range). No dynamics: the result is a joint velocity to integrate,
or to send to a velocity-controlled robot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..distance import Proximity
from ..errors import ConfigError
from ..state import RobotState
from ..strategies import generalized_inverse
from ..tasks import Target, Task
from ..terms import NullSpaceTerm, StepContext


class ResolvedRateController:
    """Eq. 3 with null-space velocity terms.

    Args:
        task: the main task (its error e and Jacobian J).
        null_terms: φ̇ terms (a velocity strategy's :class:`~pinavoid.strategies.AvoidanceVelocity`, the criteria).
        Kp: task error gain [1/s] (kinematic level: ẋ_e = ẋ_d + K_p e).
        inverse: J#, ``pinv`` (Moore–Penrose) or ``consistent`` (J̄). Default: the velocity terms' own ``inverse``
            (Eq. 6 needs the same J# in Eq. 3 and Eq. 5), ``pinv`` without one.
    """

    def __init__(self, task: Task, null_terms: Sequence[NullSpaceTerm] = (), Kp: float | np.ndarray = 10.0,
                 inverse: str | None = None) -> None:  # fmt: skip
        owns = {own for term in null_terms if (own := getattr(term, "inverse", None)) is not None}
        if len(owns) > 1:
            raise ConfigError("inverse", f"the velocity terms use different inverses: {sorted(owns)}")
        own = next(iter(owns), None)
        if inverse is None:
            inverse = own or "pinv"
        elif own is not None and own != inverse:
            raise ConfigError(
                "inverse", f"{inverse!r} differs from the strategy's {own!r}; Eq. 6 needs the same J# in Eq. 3 and 5"
            )
        self.task = task
        self.null_terms = tuple(null_terms)
        self.Kp = np.asarray(Kp, dtype=float)
        self.inverse = inverse

    def velocity(
        self, t: float, state: RobotState, proximity: Proximity, target: Target
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q̇ [rad/s], φ̇ [rad/s]) at time ``t`` for the updated ``state``, the reference and the critical points."""
        terms = self.task.update(state, target)
        xe_dot = target.dx + self.Kp * terms.e
        J = terms.J
        J_inv = generalized_inverse(J, state.H_inv, self.inverse)
        N = np.eye(state.nv) - J_inv @ J
        ctx = StepContext(t, state, proximity, target._replace(dx=xe_dot), terms)
        phi_dot = np.zeros(state.nv)
        for term in self.null_terms:
            phi_dot = phi_dot + term.compute(ctx).value
        return J_inv @ xe_dot + N @ phi_dot, phi_dot
