"""The force strategy (section 3.2, 4.2): artificial forces at the critical points (Eq. 9), τ_o = Σ J_F,iᵀ F_o,i
(Eq. 16), applied by the controller through N̄ᵀτ_o (Eq. 15). Robot–robot points use the relative Jacobian
J_F = J(p₁) − J(p₂), so each force acts on both links, equal and opposite."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..distance import OBSTACLE, SELF
from ..terms import FORCES, PackedTerm, StepContext, Term, TermOutput, TorqueTerm
from ._kernels import force_damping, force_torques
from .base import Strategy


def artificial_force(distance: np.ndarray, normal: np.ndarray, Ks: float, Kprox: float | np.ndarray,
                     p: float) -> np.ndarray:  # fmt: skip
    """Eq. 9: F_o = −K_s (K_prox − d)^p n for d < K_prox, else 0 [N], for k points at once.

    ``d`` (shape (k,)) is the signed distance [m] and ``n`` (shape (k, 3)) the unit normal from the link to the
    obstacle, so −n = d_o/‖d_o‖ points from the obstacle to the link and the law stays defined at and through
    contact. Returns shape (k, 3).
    """
    magnitude = Ks * np.maximum(Kprox - np.asarray(distance, dtype=float), 0.0) ** p
    return -magnitude[..., None] * normal


class ArtificialForces(TorqueTerm):
    """τ_o of Eq. 9 and 16 over the critical points of one pair kind.

    With ``Kd`` > 0 a damping force on the approach speed is added inside K_prox, F_d = K_d min(ḋ, 0) n with
    ḋ = nᵀ(v₂ − J_F q̇) the rate of the signed distance (v₂ the moving obstacle's velocity at its nearest point):
    it pushes only while the gap closes. K_d = 0 is the paper's Eq. 9.

    Args:
        Ks: artificial-force gain K_s [N/m^p].
        p: exponent of the force law [-].
        kind: ``OBSTACLE`` (robot–obstacle points) or ``SELF`` (robot–robot points).
        Kd: damping K_d on the approach speed [N s/m].
    """

    def __init__(self, Ks: float, p: float = 1.0, kind: int = OBSTACLE, Kd: float = 0.0) -> None:
        self.Ks = float(Ks)
        self.p = float(p)
        self.kind = kind
        self.Kd = float(Kd)
        self.name = "obstacle_forces" if kind == OBSTACLE else "self_collision_forces"

    def compute(self, ctx: StepContext) -> TermOutput:
        points, index = ctx.proximity.select(self.kind)
        if points.n_points == 0:
            return TermOutput(np.zeros(ctx.state.nv), forces=np.zeros((0, 3)), points=index,
                              diagnostics={"max_force": 0.0})  # fmt: skip
        # artificial_force and Σ_i J_F,iᵀ F_o,i, fused in one compiled loop
        tau_o, forces, largest = force_torques(points.point_distances, points.normals, points.jacobians, self.Ks,
                                               points.kprox, self.p)  # fmt: skip
        if self.Kd > 0.0:  # in place on forces and tau_o (v₂: the obstacle's velocity at its point, 0 if static)
            others = points.other_velocities
            others = np.zeros((points.n_points, 3)) if others is None else np.ascontiguousarray(others, dtype=float)
            largest = force_damping(points.point_distances, points.normals, points.jacobians, points.kprox,
                                    ctx.state.dq, others, self.Kd, forces, tau_o)  # fmt: skip
        return TermOutput(tau_o, forces=forces, points=index, diagnostics={"max_force": largest})

    def pack(self) -> PackedTerm:
        """Its row of the compiled controller's term table: its pair kind, then K_s, p and K_d."""
        return PackedTerm(FORCES, ints=(self.kind,), reals=(self.Ks, self.p, self.Kd))


class ForceStrategy(Strategy):
    """Artificial forces (Eq. 9) on every critical point, applied through N̄ᵀ (Eq. 15, 16)."""

    name = "force"
    doc = "artificial forces at the critical points through N̄ᵀ (Eq. 9, 15, 16)"

    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        return [ArtificialForces(control["Ks"], control["p"], kind, control["Kd_o"]) for kind in (OBSTACLE, SELF)
                if kind in kinds]  # fmt: skip
