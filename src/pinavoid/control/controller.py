"""The priority-task torque controller of Eq. 15 (Eq. 11 when the strategy gives no τ_o):

    τ = H(J̄(ẍ_c − J̇q̇) + N̄(φ + J̄̇ẋ)) + N̄ᵀτ_o + h + g + B_v q̇

with ẍ_c from Eq. 12, φ = φ̈ + K_n N̄(φ̇ − q̇) from Eq. 13, φ̇ = ∇p (Eq. 17) plus the strategy's φ̇ (Eq. 14),
and τ_o = Σ J_F,iᵀ F_o,i (Eq. 16).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..distance import DistanceQuery
from ..linalg import small_inverse
from ..state import RobotState
from ..strategies import Strategy
from ..tasks import Manipulability, TaskSpacePD
from .consistent import consistent_inverse_rate_times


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
        self._eye = np.eye(state.nv)

    def compute(
        self,
        state: RobotState,
        target: tuple[np.ndarray, np.ndarray, np.ndarray],
        query: DistanceQuery,
    ) -> ControlOutput:
        """Torques for the updated ``state``, the target (x_d, ẋ_d, ẍ_d) and the step's distances."""
        J, dq = state.J, state.dq
        xd, xd_dot, xd_ddot = target
        dx = J @ dq
        xc_ddot = self.task.acceleration(state.x, dx, xd, xd_dot, xd_ddot)
        B = state.H_inv @ J.T
        Lam = small_inverse(J @ B)[0]
        J_bar = B @ Lam
        N_bar = self._eye - J_bar @ J
        dJbar_dx = consistent_inverse_rate_times(J, state.dJ, state.H_inv, state.dH, Lam, B, dx)

        if self.criterion.Km > 0.0:
            p, grad = self.criterion.value_and_gradient(J, state.data)
            grad_rate = self.criterion.gradient_rate(state.q, dq, grad)
            w = p / self.criterion.Km
        else:  # criterion off: no gradient to track, manipulability still reported
            grad = grad_rate = np.zeros_like(dq)
            w = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
        terms = self.strategy.compute(state, query)
        phi_dot = grad + terms.phi_dot
        phi = grad_rate + self.Kn * (N_bar @ (phi_dot - dq))

        H = state.H
        tau_task = H @ (J_bar @ (xc_ddot - state.dJ_dq))
        tau_null = H @ (N_bar @ (phi + dJbar_dx))
        tau_obstacle = N_bar.T @ terms.tau_o
        tau_bias = state.nle + self.friction * dq
        tau = tau_task + tau_null + tau_obstacle + tau_bias
        return ControlOutput(tau, tau_task, tau_null, tau_obstacle, tau_bias, xc_ddot, phi_dot, terms.forces, w)
