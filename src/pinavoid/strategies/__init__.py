"""Obstacle-avoidance strategies: a strategy maps the critical points of a step to joint torques τ_o ∈ ℝⁿ
(force strategy, Eq. 9 and 16, applied as N̄ᵀτ_o) and/or a desired null-space velocity φ̇ ∈ ℝⁿ (velocity
strategies, Eq. 14), as controller terms (:mod:`pinavoid.terms`), one per pair kind.

:data:`STRATEGIES` is the registry used by scenario files and the CLI (the schema's choices come from it).
"""

from __future__ import annotations

from .base import Strategy
from .force import ArtificialForces, ForceStrategy, artificial_force
from .none import NoAvoidance
from .tactile import TactileStrategy, TactileVelocity, tactile_speed
from .velocity import (
    INVERSES,
    AvoidanceVelocity,
    VelocityStrategy,
    avoidance_speed,
    dls_pinv,
    generalized_inverse,
    mk_null_velocity,
    pinv_null_velocity,
)

#: strategies by scenario name
STRATEGIES: dict[str, Strategy] = {
    s.name: s
    for s in (ForceStrategy(), VelocityStrategy("mk"), VelocityStrategy("pinv"), NoAvoidance(), TactileStrategy())
}

__all__ = [
    "INVERSES",
    "STRATEGIES",
    "ArtificialForces",
    "AvoidanceVelocity",
    "ForceStrategy",
    "NoAvoidance",
    "Strategy",
    "TactileStrategy",
    "TactileVelocity",
    "VelocityStrategy",
    "artificial_force",
    "avoidance_speed",
    "dls_pinv",
    "generalized_inverse",
    "mk_null_velocity",
    "pinv_null_velocity",
    "tactile_speed",
]
