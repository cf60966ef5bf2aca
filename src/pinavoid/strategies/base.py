"""Base class of the obstacle-avoidance strategies."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..distance import DistanceQuery
from ..state import RobotState


@dataclass(frozen=True)
class StrategyOutput:
    """What a strategy contributes to the controller of Eq. 15 at one step.

    Attributes:
        tau_o: joint torques τ_o of the artificial forces (Eq. 16) [N m], shape (nv,); the controller applies
            N̄ᵀτ_o. Zero for velocity strategies.
        phi_dot: desired null-space velocity from the critical points (Eq. 14) [rad/s], shape (nv,); the
            controller adds it to the criterion's K∇p. Zero for the force strategy.
        forces: artificial force F_o,i on each critical point, world frame [N], shape (k, 3).
        max_force: the largest ‖F_o,i‖ [N] (0 without forces).
        max_speed: the largest desired critical-point speed ‖ẋ_o,i‖ [m/s] (velocity strategies; else 0).
        min_singular_value: the smallest singular value of the matrices a velocity strategy inverts
            ([J_F N] or J_F) at this step [-]; ``nan`` when none is inverted.
    """

    tau_o: np.ndarray
    phi_dot: np.ndarray
    forces: np.ndarray
    max_force: float = 0.0
    max_speed: float = 0.0
    min_singular_value: float = float("nan")


class Strategy(ABC):
    """Maps the critical points of a step to the obstacle-avoidance terms of the controller."""

    #: name used in scenario files and on the command line
    name: str = ""

    @abstractmethod
    def compute(self, state: RobotState, query: DistanceQuery, target: tuple) -> StrategyOutput:
        """The strategy's terms for ``state``, the step's critical points ``query`` and the task target
        ``(x_d, ẋ_d, ẍ_d)`` (the velocity strategies use ẋ_e = ẋ_d in Eq. 5)."""
