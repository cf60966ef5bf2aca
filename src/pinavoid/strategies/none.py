"""No avoidance: the controller of Eq. 15 with τ_o = 0 and only the criterion in the null space."""

from __future__ import annotations

import numpy as np

from ..distance import DistanceQuery
from ..state import RobotState
from .base import Strategy, StrategyOutput


class NoAvoidance(Strategy):
    """Ignores the critical points (the baseline that shows what avoidance buys)."""

    name = "none"

    def compute(self, state: RobotState, query: DistanceQuery, target: tuple = ()) -> StrategyOutput:
        zero = np.zeros(state.nv)
        return StrategyOutput(zero, zero, np.zeros((0, 3)))
