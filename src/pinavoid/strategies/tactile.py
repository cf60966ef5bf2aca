"""The tactile strategy (section 3.1, ref. [12]): a skin that senses only contact, no proximity.

A critical point is "touched" while its signed distance is below the skin thickness ``skin`` [m]. The desired
velocity of a touched point is ẋ_o = −v n (Eq. 5, as the velocity strategies), whose magnitude grows with the
contact's duration at ``rate`` [m/s²] up to ``cap`` [m/s]; when the contact ends the reached speed is held for
``hold`` [s], then decays exponentially with time constant ``decay`` [s] (:func:`tactile_speed`). A new touch
during the hold or the decay starts from the speed the point still has. The term remembers each touched point,
fixed to its link, and the normal it was last touched along, so the held speed acts wherever the link goes (the
pair may leave K_prox); it is reset at the start of each run. For a robot–robot pair both links' points are
remembered and J_F is their relative Jacobian, as for the distance's rate.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..distance import OBSTACLE, SELF, point_jacobians
from ..errors import ConfigError
from ..terms import NullSpaceTerm, StepContext, Term, TermOutput
from .base import Strategy
from .velocity import generalized_inverse, mk_null_velocity


def tactile_speed(touched_for: float, released_for: float | None, reached: float, rate: float, cap: float,
                  hold: float, decay: float) -> float:  # fmt: skip
    """The avoidance speed [m/s] of a point touched for ``touched_for`` [s] (while in contact: ``released_for`` is
    None) or released ``released_for`` [s] ago at the speed ``reached`` [m/s]."""
    if released_for is None:
        return min(rate * touched_for, cap)
    if released_for <= hold:
        return reached
    return reached * math.exp(-(released_for - hold) / decay) if decay > 0.0 else 0.0


class TactileVelocity(NullSpaceTerm):
    """φ̇ = Σ_i [J_F,i N]#(ẋ_o,i − J_F,i J# ẋ_e) (Eq. 5) over the touched (and recently released) points.

    Args:
        skin: skin thickness [m]: touched below this signed distance.
        rate: growth of the speed with the contact's duration [m/s²].
        cap: the largest speed [m/s].
        hold: how long the reached speed is kept after the contact ends [s].
        decay: time constant of the decay after the hold [s].
        damping: damping λ of the pseudoinverse [m].
        inverse: J# of Eq. 5 (``consistent`` or ``pinv``).
        kind: ``OBSTACLE`` or ``SELF`` points.
    """

    def __init__(self, skin: float, rate: float, cap: float, hold: float, decay: float, damping: float = 0.05,
                 inverse: str = "consistent", kind: int = OBSTACLE) -> None:  # fmt: skip
        if not (rate > 0.0 and cap > 0.0 and hold >= 0.0 and decay >= 0.0 and skin >= 0.0):
            raise ConfigError("control.tactile_rate", f"the tactile law needs rate > 0, cap > 0 and skin, hold, decay "
                              f">= 0, got rate {rate}, cap {cap}, skin {skin}, hold {hold}, decay {decay}")  # fmt: skip
        self.skin, self.rate, self.cap = float(skin), float(rate), float(cap)
        self.hold, self.decay, self.damping, self.inverse = float(hold), float(decay), float(damping), inverse
        self.kind = kind
        self.name = "tactile" if kind == OBSTACLE else "tactile_self"
        self.reset()

    def reset(self) -> None:
        #: per pair: [contact start [s], release time [s] or None, speed at release [m/s], last normal (world),
        #: (joint of the touched link, the touched point in its frame, the same of the second link or (−1, None))]
        self._memory: dict[int, list[Any]] = {}

    def speed(self, pair: int, t: float) -> float:
        """The avoidance speed [m/s] of ``pair`` at ``t`` [s] from what the term remembers."""
        memory = self._memory.get(pair)
        if memory is None:
            return 0.0
        began, released, reached = memory[0], memory[1], memory[2]
        if released is None:
            return tactile_speed(t - began, None, 0.0, self.rate, self.cap, self.hold, self.decay)
        return tactile_speed(0.0, t - released, reached, self.rate, self.cap, self.hold, self.decay)

    def compute(self, ctx: StepContext) -> TermOutput:
        points, _ = ctx.proximity.select(self.kind)
        t, nv, data = ctx.t, ctx.state.nv, ctx.state.data
        joints = ctx.proximity.pair_joints
        touched = set()
        for k, pair in enumerate(points.pair_index.tolist()):
            if points.point_distances[k] < self.skin:
                touched.add(pair)
                joint, other = (int(j) for j in joints[pair]) if joints is not None else (0, -1)
                # the touched point(s), fixed to their link: the first link's, and the second's for a robot–robot pair
                fixed = (joint, data.oMi[joint].actInv(points.p_robot[k]),
                         other, data.oMi[other].actInv(points.p_other[k]) if other >= 0 else None)  # fmt: skip
                memory = self._memory.get(pair)
                if memory is None or memory[1] is not None:  # a new touch: from the speed it still has
                    began = t - self.speed(pair, t) / self.rate
                    self._memory[pair] = [began, None, 0.0, points.normals[k].copy(), fixed]
                else:
                    memory[3], memory[4] = points.normals[k].copy(), fixed
        for pair, memory in list(self._memory.items()):
            if pair not in touched and memory[1] is None:  # released now: keep the speed reached
                memory[2] = tactile_speed(t - memory[0], None, 0.0, self.rate, self.cap, self.hold, self.decay)
                memory[1] = t
        phi = np.zeros(nv)
        active = []
        for pair, memory in list(self._memory.items()):
            v = self.speed(pair, t)
            if v > 1e-9:
                active.append((pair, v, memory))
            elif memory[1] is not None:
                del self._memory[pair]  # released and decayed away
        if not active:
            return TermOutput(phi, diagnostics={"max_avoid_speed": 0.0})
        J_inv = generalized_inverse(ctx.task.J, ctx.state.H_inv, self.inverse)
        N = np.eye(nv) - J_inv @ ctx.task.J
        J_world = data.J if data.J.ndim == 2 else data.J.reshape(6, -1)
        robot = ctx.state.robot
        for _pair, v, memory in active:
            # J_F at the remembered point(s), fixed to their links (the pair may have left K_prox since the touch):
            # J(p₁), or J(p₁) − J(p₂) for a robot–robot pair, as the distance's rate sees it
            joint, local, other, other_local = memory[4]
            point = data.oMi[joint].act(local)
            J_F = point_jacobians(J_world, point[None], robot.support_mask(joint).astype(float)[None])[0]
            if other >= 0:
                second = data.oMi[other].act(other_local)
                J_F = J_F - point_jacobians(J_world, second[None], robot.support_mask(other).astype(float)[None])[0]
            phi_k, _ = mk_null_velocity(J_F, N, J_inv, ctx.target.dx, -v * memory[3], self.damping)
            phi += phi_k
        return TermOutput(phi, diagnostics={"max_avoid_speed": max(v for _, v, _ in active)})


class TactileStrategy(Strategy):
    """Touch only: Eq. 5 with a speed that grows with the contact's duration and is held after it."""

    name = "tactile"
    doc = "tactile skin: ẋ_o of Eq. 5 growing with the contact's duration, held after it (section 3.1, ref. [12])"

    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        for kind, field in ((OBSTACLE, "Kprox"), (SELF, "Kprox_self")):
            if kind in kinds and not control["skin"] < control[field]:
                raise ConfigError("control.skin", f"must be below control.{field} ({control[field]:g} m), the "
                                  f"distance its points are found within, got {control['skin']:g} m")  # fmt: skip
        options = (control["skin"], control["tactile_rate"], control["tactile_cap"], control["hold"],
                   control["tactile_decay"], control["damping"], control["inverse"])  # fmt: skip
        return [TactileVelocity(*options, kind=kind) for kind in (OBSTACLE, SELF) if kind in kinds]
