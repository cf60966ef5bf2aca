"""The force strategy (section 3.2, 4.2): artificial forces at the critical points (Eq. 9), τ_o = Σ J_F,iᵀ F_o,i
(Eq. 16), applied by the controller through N̄ᵀτ_o (Eq. 15)."""

from __future__ import annotations

import numpy as np

from ..distance import DistanceQuery
from ..state import RobotState
from .base import Strategy, StrategyOutput


def artificial_force(distance: np.ndarray, normal: np.ndarray, Ks: float, Kprox: float, p: float) -> np.ndarray:
    """Eq. 9: F_o = −K_s (K_prox − d)^p n for d < K_prox, else 0 [N], for k points at once.

    ``d`` (shape (k,)) is the signed distance [m] and ``n`` (shape (k, 3)) the unit normal from the link to the
    obstacle, so −n = d_o/‖d_o‖ points from the obstacle to the link and the law stays defined at and through
    contact. Returns shape (k, 3).
    """
    magnitude = Ks * np.maximum(Kprox - np.asarray(distance, dtype=float), 0.0) ** p
    return -magnitude[..., None] * normal


class ForceStrategy(Strategy):
    """Artificial-force obstacle avoidance.

    Args:
        Ks: artificial-force gain K_s [N/m^p].
        Kprox: critical distance K_prox [m].
        p: exponent of the force law [-].
    """

    name = "force"

    def __init__(self, Ks: float, Kprox: float, p: float = 1.0) -> None:
        self.Ks = float(Ks)
        self.Kprox = float(Kprox)
        self.p = float(p)

    def compute(self, state: RobotState, query: DistanceQuery) -> StrategyOutput:
        zero = np.zeros(state.nv)
        if query.count == 0:
            return StrategyOutput(zero, zero, query.normals)
        forces = artificial_force(query.point_distances, query.normals, self.Ks, self.Kprox, self.p)
        tau_o = forces.reshape(-1) @ query.jacobians.reshape(-1, state.nv)  # Σ_i J_F,iᵀ F_o,i
        return StrategyOutput(tau_o, zero, forces)
