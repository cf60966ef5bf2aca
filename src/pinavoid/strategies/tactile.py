"""The tactile strategy (section 3.1, ref. [12]): a skin that senses only contact, no proximity.

A critical point is "touched" while its signed distance is below the skin thickness ``skin`` [m]. The desired
velocity of a touched point is ẋ_o = −v n (Eq. 5, as the velocity strategies), whose magnitude grows with the
contact's duration at ``rate`` [m/s²] up to ``cap`` [m/s]; when the contact ends the reached speed is held for
``hold`` [s], then decays exponentially with time constant ``decay`` [s] (:func:`tactile_speed`). A new touch
during the hold or the decay starts from the speed the point still has. The term remembers each touched point,
fixed to its link, and the normal it was last touched along, so the held speed acts wherever the link goes (the
pair may leave K_prox); it is reset at the start of each run. For a robot–robot pair both links' points are
remembered and J_F is their relative Jacobian, as for the distance's rate.

The law and its memory are one compiled kernel (:func:`pinavoid.strategies._kernels.tactile_null_velocities`) that
both loops call: the memory is a fixed array the term owns (:attr:`TactileVelocity.memory`, one slot per remembered
pair, :data:`~pinavoid.strategies._kernels.TACTILE_CAPACITY` of them) and hands to the compiled controller's term
table as that same array, so it is carried across the compiled loop's blocks and across
:meth:`~pinavoid.control.AvoidanceController.step` calls. When every slot holds a pair still remembered, a new touch
is not remembered (and does not act) until a slot frees; :attr:`TactileVelocity.dropped` counts such steps. The
per-step path takes each step's time t; the compiled step takes the time it is told
(:meth:`~pinavoid.control.compiled.CompiledStep.control_step`'s ``t``), else one control period (``period``,
``control.dt``) after the last step (the first after :meth:`~TactileVelocity.reset` at t = 0), as the simulator's
steps are spaced.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..distance import OBSTACLE, SELF
from ..errors import ConfigError
from ..terms import TACTILE, NullSpaceTerm, PackedTerm, StepContext, Term, TermOutput
from . import _kernels
from ._kernels import DROPPED, JOINT1, JOINT2, LAST_T, NEXT_T, PAIR, RELEASED, tactile_memory, tactile_reset
from .base import Strategy
from .velocity import INVERSES


def tactile_speed(touched_for: float, released_for: float | None, reached: float, rate: float, cap: float,
                  hold: float, decay: float) -> float:  # fmt: skip
    """The avoidance speed [m/s] of a point touched for ``touched_for`` [s] (while in contact: ``released_for`` is
    None) or released ``released_for`` [s] ago at the speed ``reached`` [m/s] (the kernel's,
    ``strategies._kernels.tactile_speed``)."""
    released = math.nan if released_for is None else float(released_for)
    return float(_kernels.tactile_speed(float(touched_for), released, float(reached), float(rate), float(cap),
                                        float(hold), float(decay)))  # fmt: skip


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
        period: the control period [s] by which the compiled step advances the term's time (the strategy passes
            ``control.dt``); None: the term has no row in the compiled controller's table (the per-step loop).

    Attributes:
        memory: what the term remembers, shape (1 + ``TACTILE_CAPACITY``, ``TACTILE_WIDTH``): a header (the last
            step's time [s], the touches not remembered) and a slot per remembered pair (its columns:
            ``strategies._kernels.PAIR`` …); updated in place by the kernel on both loops.
    """

    def __init__(self, skin: float, rate: float, cap: float, hold: float, decay: float, damping: float = 0.05,
                 inverse: str = "consistent", kind: int = OBSTACLE, period: float | None = None) -> None:  # fmt: skip
        if not (rate > 0.0 and cap > 0.0 and hold >= 0.0 and decay >= 0.0 and skin >= 0.0):
            raise ConfigError("control.tactile_rate", f"the tactile law needs rate > 0, cap > 0 and skin, hold, decay "
                              f">= 0, got rate {rate}, cap {cap}, skin {skin}, hold {hold}, decay {decay}")  # fmt: skip
        if inverse not in INVERSES:
            raise ConfigError("control.inverse", f"unknown inverse {inverse!r}; allowed: {', '.join(INVERSES)}")
        if period is not None and not (math.isfinite(period) and period > 0.0):
            raise ConfigError("control.dt", f"must be a finite control period > 0 [s], got {period!r}")
        self.skin, self.rate, self.cap = float(skin), float(rate), float(cap)
        self.hold, self.decay, self.damping, self.inverse = float(hold), float(decay), float(damping), inverse
        self.kind = kind
        self.period = None if period is None else float(period)
        self.name = "tactile" if kind == OBSTACLE else "tactile_self"
        self.memory = tactile_memory()
        self._support: tuple[Any, np.ndarray] | None = None  # (the robot, its joints' support masks (N, nv))

    def reset(self) -> None:
        """Forget every touch (in place: a term table holding :attr:`memory` sees it)."""
        tactile_reset(self.memory)

    def _law(self) -> tuple:
        return (self.skin, self.rate, self.cap, self.hold, self.decay, self.damping, self.inverse == "consistent")

    def pack(self) -> PackedTerm | None:
        """The term's row of the compiled controller's term table (:mod:`pinavoid.control.step`), its memory the
        same array as :attr:`memory`; None without a ``period``."""
        if self.period is None:
            return None
        return PackedTerm(TACTILE, (self.kind, self.inverse == "consistent"), (*self._law()[:6], self.period),
                          memory=self.memory)  # fmt: skip

    @property
    def remembered(self) -> dict[int, tuple[int, int]]:
        """The pairs remembered now: pair -> (the touched link's joint, the second link's or −1)."""
        slots = self.memory[1:]
        return {int(row[PAIR]): (int(row[JOINT1]), int(row[JOINT2])) for row in slots if row[PAIR] >= 0.0}

    @property
    def dropped(self) -> int:
        """The touches not remembered since the reset, every slot being taken [steps]."""
        return int(self.memory[0, DROPPED])

    def speed(self, pair: int, t: float) -> float:
        """The avoidance speed [m/s] of ``pair`` at ``t`` [s] from what the term remembers."""
        for row in self.memory[1:]:
            if row[PAIR] == pair:
                in_contact = row[RELEASED] != row[RELEASED]
                return tactile_speed(t - row[_kernels.BEGAN] if in_contact else 0.0,
                                     None if in_contact else t - row[RELEASED], row[_kernels.REACHED], self.rate,
                                     self.cap, self.hold, self.decay)  # fmt: skip
        return 0.0

    def _support_masks(self, robot: Any) -> np.ndarray:
        """The velocity columns moving each joint's body, shape (N, nv) (the robot's, computed once)."""
        if self._support is None or self._support[0] is not robot:
            masks = np.array([robot.support_mask(j) for j in range(robot.model.njoints)], dtype=float)
            self._support = (robot, masks)
        return self._support[1]

    def compute(self, ctx: StepContext) -> TermOutput:
        points, _ = ctx.proximity.select(self.kind)
        t, nv, data = float(ctx.t), ctx.state.nv, ctx.state.data
        phi = np.zeros(nv)
        d = points.point_distances
        if not np.any(d < self.skin) and not np.any(self.memory[1:, PAIR] >= 0.0):  # nothing touched, nothing held
            self.memory[0, LAST_T], self.memory[0, NEXT_T] = t, np.nan  # (as the kernel leaves its header)
            return TermOutput(phi, diagnostics={"max_avoid_speed": 0.0})
        c = np.ascontiguousarray
        pairs = c(points.pair_index, dtype=np.int64)
        joints = ctx.proximity.pair_joints
        if joints is None:  # (the first link's frame: the world's)
            joints = np.zeros((pairs.size, 2), dtype=np.int64)
            joints[:, 1] = -1
        else:
            joints = c(joints[pairs], dtype=np.int64)
        oR = np.array([M.rotation for M in data.oMi])
        op = np.array([M.translation for M in data.oMi])
        J_world = data.J if data.J.ndim == 2 else data.J.reshape(6, -1)
        placements = (oR, op, c(J_world, dtype=float), self._support_masks(ctx.state.robot))
        kind = (c(d, dtype=float), c(points.normals, dtype=float), pairs, c(points.p_robot, dtype=float),
                c(points.p_other, dtype=float), joints)  # fmt: skip
        ok, speed = _kernels.tactile_null_velocities(t, self._law(), self.memory, kind, placements,
                                                     c(ctx.task.J, dtype=float), c(ctx.state.H_inv, dtype=float),
                                                     c(ctx.target.dx, dtype=float), phi)  # fmt: skip
        if not ok:
            raise np.linalg.LinAlgError("singular J W Jᵀ (no joint moves the task frame)")
        return TermOutput(phi, diagnostics={"max_avoid_speed": float(speed)})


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
        return [TactileVelocity(*options, kind=kind, period=control.get("dt")) for kind in (OBSTACLE, SELF)
                if kind in kinds]  # fmt: skip
