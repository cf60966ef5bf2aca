"""The priority-task torque controller (Eq. 11/15): one pure composition of the task term, the null-space term,
the strategy's term and the bias torques, all returned in a :class:`ControlOutput`."""

from .consistent import (
    consistent_inverse,
    consistent_inverse_rate,
    consistent_inverse_rate_times,
    null_space_projector,
)
from .controller import ControlOutput, PriorityController

__all__ = [
    "ControlOutput",
    "PriorityController",
    "consistent_inverse",
    "consistent_inverse_rate",
    "consistent_inverse_rate_times",
    "null_space_projector",
]
