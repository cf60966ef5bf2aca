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
from .velocity import (
    INVERSES,
    VelocityStrategy,
    avoidance_speed,
    dls_pinv,
    generalized_inverse,
    mk_null_velocity,
    pinv_null_velocity,
)

STRATEGIES: dict[str, Callable[[Mapping[str, Any]], Strategy]] = {
    "force": lambda c: ForceStrategy(Ks=c["Ks"], Kprox=c["Kprox"], p=c["p"]),
    "velocity-mk": lambda c: VelocityStrategy("mk", c["Kprox"], c["v_max"], c["damping"], c["inverse"]),
    "velocity-pinv": lambda c: VelocityStrategy("pinv", c["Kprox"], c["v_max"], c["damping"], c["inverse"]),
    "none": lambda c: NoAvoidance(),
}

__all__ = [
    "INVERSES",
    "STRATEGIES",
    "ForceStrategy",
    "NoAvoidance",
    "Strategy",
    "StrategyOutput",
    "VelocityStrategy",
    "artificial_force",
    "avoidance_speed",
    "dls_pinv",
    "generalized_inverse",
    "mk_null_velocity",
    "pinv_null_velocity",
]
