"""The force strategy (section 3.2, 4.2): artificial forces at the critical points (Eq. 9), τ_o = Σ J_F,iᵀ F_o,i
(Eq. 16), applied by the controller through N̄ᵀτ_o (Eq. 15)."""

from __future__ import annotations

import numpy as np

from .._kernels import force_torques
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

    def compute(self, state: RobotState, query: DistanceQuery, target: tuple = ()) -> StrategyOutput:
        zero = np.zeros(state.nv)
        if query.n_points == 0:
            return StrategyOutput(zero, zero, query.normals)
        # artificial_force and Σ_i J_F,iᵀ F_o,i, fused in one compiled loop
        tau_o, forces, largest = force_torques(
            query.point_distances, query.normals, query.jacobians, self.Ks, self.Kprox, self.p
        )
        return StrategyOutput(tau_o, zero, forces, largest)
