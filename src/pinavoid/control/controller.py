"""The priority-task torque controller of Eq. 15 (Eq. 11 when the strategy gives no τ_o):

    τ = H(J̄(ẍ_c − J̇q̇) + N̄(φ + J̄̇ẋ)) + N̄ᵀτ_o + h + g + B_v q̇

with ẍ_c from Eq. 12, φ = φ̈ + K_n N̄(φ̇ − q̇) from Eq. 13, φ̇ = ∇p (Eq. 17) plus the strategy's φ̇ (Eq. 14),
and τ_o = Σ J_F,iᵀ F_o,i (Eq. 16).

The algebra runs in the compiled kernel :func:`pinavoid._kernels.priority_torques`; the tests check it against
the NumPy formulas of :mod:`pinavoid.control.consistent` (J̄, N̄, J̄̇).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._kernels import priority_torques
from ..distance import DistanceQuery
from ..state import RobotState
from ..strategies import Strategy
from ..tasks import Manipulability, TaskSpacePD


class ControlOutput(NamedTuple):
    """The joint torques of one step and each of their terms.

    Attributes:
        tau: total joint torque τ [N m], shape (nv,): the sum of the four terms below.
        tau_task: H J̄ (ẍ_c − J̇q̇) [N m], shape (nv,).
        tau_null: H N̄ (φ + J̄̇ẋ) [N m], shape (nv,).
        tau_obstacle: N̄ᵀτ_o [N m], shape (nv,).
        tau_bias: h + g + B_v q̇ (Coriolis/centrifugal, gravity, modelled viscous friction) [N m], shape (nv,).
        xc_ddot: commanded task acceleration ẍ_c [m/s²], shape (m,).
        phi_dot: desired null-space velocity φ̇ [rad/s], shape (nv,).
        forces: artificial forces F_o,i [N], shape (k, 3).
        manipulability: √det(J Jᵀ) [-] (the criterion without its scale K_m).
        max_force: the largest ‖F_o,i‖ [N].
        max_speed: the largest desired critical-point speed ‖ẋ_o,i‖ [m/s] (velocity strategies).
        min_singular_value: smallest singular value inverted by a velocity strategy this step [-] (else nan).
        en_dot: null-space velocity error ė_n = N̄(φ̇ − q̇) of Eq. 13 [rad/s], shape (nv,).
    """

    tau: np.ndarray
    tau_task: np.ndarray
    tau_null: np.ndarray
    tau_obstacle: np.ndarray
    tau_bias: np.ndarray
    xc_ddot: np.ndarray
    phi_dot: np.ndarray
    forces: np.ndarray
    manipulability: float
    max_force: float
    max_speed: float = 0.0
    min_singular_value: float = float("nan")
    en_dot: np.ndarray | None = None


class PriorityController:
    """Eq. 15: task-space PD in the range of J̄, null-space velocity control in N̄, strategy terms on top.

    Args:
        state: the state the controller reads (its task frame and rows define J).
        task: the task-space law (Eq. 12).
        strategy: the obstacle-avoidance strategy.
        Kn: null-space gain K_n [1/s], scalar or one per joint.
        Km: scale of the manipulability criterion [-] (0 disables the criterion).
        friction: modelled viscous friction B_v [N m s/rad], scalar or one per joint.
    """

    def __init__(
        self,
        state: RobotState,
        task: TaskSpacePD,
        strategy: Strategy,
        *,
        Kn: float | np.ndarray,
        Km: float,
        friction: float | np.ndarray = 0.0,
    ) -> None:
        self.task = task
        self.strategy = strategy
        self.Kn = np.asarray(Kn, dtype=float)
        self.criterion = Manipulability(state, Km)
        self.friction = np.asarray(friction, dtype=float)
        # per-row / per-joint copies of the gains for the compiled kernel
        self._Kp = np.array(np.broadcast_to(task.Kp, (state.m,)), dtype=float)  # writable copy
        self._Kv = np.array(np.broadcast_to(task.Kv, (state.m,)), dtype=float)  # writable copy
        self._Kn = np.array(np.broadcast_to(self.Kn, (state.nv,)), dtype=float)  # writable copy
        self._friction = np.array(np.broadcast_to(self.friction, (state.nv,)), dtype=float)  # writable copy
        self._zero = np.zeros(state.nv)

    def compute(
        self,
        state: RobotState,
        target: tuple[np.ndarray, np.ndarray, np.ndarray],
        query: DistanceQuery,
        out: np.ndarray | None = None,
    ) -> ControlOutput:
        """Torques for the updated ``state``, the target (x_d, ẋ_d, ẍ_d) and the step's distances.

        ``out``, if given, is a (6, nv) array that receives (τ, τ_task, τ_null, τ_obstacle, τ_bias, ė_n); the
        returned arrays are then its rows.
        """
        J, dq = state.J, state.dq
        crit = self.criterion
        if crit.Km > 0.0:
            p, grad, grad_rate = crit.gradient_and_rate(state)
            w = p / crit.Km
        else:  # criterion off: no gradient to track, manipulability still reported
            grad = grad_rate = self._zero
            w = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
        terms = self.strategy.compute(state, query, target)
        phi_dot = grad + terms.phi_dot
        if out is None:
            out = np.empty((6, state.nv))
        xc_ddot = np.empty(state.m)
        ok = priority_torques(
            state.H, state.H_inv, J, state.dJ, state.C, state.nle, dq, state.x, target[0], target[1], target[2],
            self._Kp, self._Kv, self._Kn, self._friction, phi_dot, grad_rate, terms.tau_o, out, xc_ddot,
        )  # fmt: skip
        if not ok:
            raise np.linalg.LinAlgError("singular task-space inertia J H⁻¹ Jᵀ (task Jacobian lost rank)")
        tau, tau_task, tau_null, tau_obstacle, tau_bias, en_dot = out
        return ControlOutput(
            tau, tau_task, tau_null, tau_obstacle, tau_bias, xc_ddot, phi_dot, terms.forces, w, terms.max_force,
            terms.max_speed, terms.min_singular_value, en_dot,
        )  # fmt: skip
