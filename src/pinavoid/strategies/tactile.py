"""The tactile strategy (section 3.1, ref. [12]): a skin that senses only contact, no proximity.

A critical point is "touched" while its signed distance is below the skin thickness ``skin`` [m]. The desired
velocity of a touched point is ẋ_o = −v n (Eq. 5, as the velocity strategies), whose magnitude grows with the
contact's duration at ``rate`` [m/s²] up to ``cap`` [m/s]; when the contact ends the reached speed is held for
``hold`` [s], then decays exponentially with time constant ``decay`` [s] (:func:`tactile_speed`). The point keeps
the normal it was last touched along. The term remembers each pair's contact over time (it is reset at the start of
each run).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..distance import OBSTACLE, SELF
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
        self.skin, self.rate, self.cap = float(skin), float(rate), float(cap)
        self.hold, self.decay, self.damping, self.inverse = float(hold), float(decay), float(damping), inverse
        self.kind = kind
        self.name = "tactile" if kind == OBSTACLE else "tactile_self"
        self.reset()

    def reset(self) -> None:
        #: per pair: (contact start [s], release time [s] or None, speed at release [m/s], last normal)
        self._memory: dict[int, list[Any]] = {}

    def speed(self, pair: int, t: float) -> float:
        """The avoidance speed [m/s] of ``pair`` at ``t`` [s] from what the term remembers."""
        memory = self._memory.get(pair)
        if memory is None:
            return 0.0
        began, released, reached, _ = memory
        if released is None:
            return tactile_speed(t - began, None, 0.0, self.rate, self.cap, self.hold, self.decay)
        return tactile_speed(0.0, t - released, reached, self.rate, self.cap, self.hold, self.decay)

    def compute(self, ctx: StepContext) -> TermOutput:
        points, _ = ctx.proximity.select(self.kind)
        t, nv = ctx.t, ctx.state.nv
        touched = set()
        for k, pair in enumerate(points.pair_index.tolist()):
            if points.point_distances[k] < self.skin:
                touched.add(pair)
                memory = self._memory.get(pair)
                if memory is None or memory[1] is not None:  # a new contact (or a new one after a release)
                    self._memory[pair] = [t, None, 0.0, points.normals[k].copy()]
                else:
                    memory[3] = points.normals[k].copy()
        for pair, memory in list(self._memory.items()):
            if pair not in touched and memory[1] is None:  # released now: keep the speed reached
                memory[2] = tactile_speed(t - memory[0], None, 0.0, self.rate, self.cap, self.hold, self.decay)
                memory[1] = t
        phi = np.zeros(nv)
        largest = 0.0
        active = []
        for k, pair in enumerate(points.pair_index.tolist()):
            v = self.speed(pair, t)
            if v > 0.0:
                active.append((k, pair, v))
            elif pair in self._memory and self._memory[pair][1] is not None:
                del self._memory[pair]  # decayed away
        if not active:
            return TermOutput(phi, diagnostics={"max_avoid_speed": 0.0})
        J_inv = generalized_inverse(ctx.task.J, ctx.state.H_inv, self.inverse)
        N = np.eye(nv) - J_inv @ ctx.task.J
        for k, pair, v in active:
            xo_dot = -v * self._memory[pair][3]
            phi_k, _ = mk_null_velocity(points.jacobians[k], N, J_inv, ctx.target.dx, xo_dot, self.damping)
            phi += phi_k
            largest = max(largest, v)
        return TermOutput(phi, diagnostics={"max_avoid_speed": largest})


class TactileStrategy(Strategy):
    """Touch only: Eq. 5 with a speed that grows with the contact's duration and is held after it."""

    name = "tactile"
    doc = "tactile skin: ẋ_o of Eq. 5 growing with the contact's duration, held after it (section 3.1, ref. [12])"

    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        options = (control["skin"], control["tactile_rate"], control["tactile_cap"], control["tactile_hold"],
                   control["tactile_decay"], control["damping"], control["inverse"])  # fmt: skip
        return [TactileVelocity(*options, kind=kind) for kind in (OBSTACLE, SELF) if kind in kinds]
