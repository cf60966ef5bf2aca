"""Obstacle-avoidance strategies: a strategy maps the critical points of a step to joint torques τ_o ∈ ℝⁿ
(force strategy, Eq. 9 and 16, applied as N̄ᵀτ_o) and/or a desired null-space velocity φ̇ ∈ ℝⁿ (velocity
strategies, Eq. 14).

:data:`STRATEGIES` is the registry used by scenario files and the CLI: name -> factory taking the validated
``[control]`` table.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .base import Strategy, StrategyOutput
from .force import ForceStrategy, artificial_force
from .none import NoAvoidance

STRATEGIES: dict[str, Callable[[Mapping[str, Any]], Strategy]] = {
    "force": lambda c: ForceStrategy(Ks=c["Ks"], Kprox=c["Kprox"], p=c["p"]),
    "none": lambda c: NoAvoidance(),
}

__all__ = ["STRATEGIES", "ForceStrategy", "NoAvoidance", "Strategy", "StrategyOutput", "artificial_force"]
