"""Controllers: the priority-task torque controller (Eq. 11/15), one pure composition of the task term, the
null-space terms, the torque terms and the bias torques, all returned in a :class:`ControlOutput`; and the
kinematic-level resolved-rate controller of Eq. 3 for the velocity strategies."""

from .consistent import (
    consistent_inverse,
    consistent_inverse_rate,
    null_space_projector,
)
from .controller import DAMPED, ControlOutput, PriorityController
from .resolved_rate import ResolvedRateController
from .runtime import AvoidanceController

__all__ = [
    "DAMPED",
    "AvoidanceController",
    "ControlOutput",
    "PriorityController",
    "ResolvedRateController",
    "consistent_inverse",
    "consistent_inverse_rate",
    "null_space_projector",
]
