"""The priority-task torque controller of Eq. 15 (Eq. 11 when no term gives a τ_o):

    τ = H(J̄(ẍ_c − J̇q̇) + N̄(φ + J̄̇ẋ)) + N̄ᵀτ_o + h + g + B_v q̇

with ẍ_c from the task (Eq. 12), φ = φ̈ + K_n N̄(φ̇ − q̇) from Eq. 13, φ̇ the sum of the null-space terms
(manipulability, Eq. 17; posture; joint range; a velocity strategy's Eq. 14) and τ_o the sum of the torque terms
(obstacle and self-collision forces, Eq. 16; joint limits). One pure composition: every term is returned.

The algebra runs in the compiled kernel :func:`pinavoid.control._kernels.priority_torques`; the tests check it
against the NumPy formulas of :mod:`pinavoid.control.consistent` (J̄, N̄, J̄̇).

The controller holds no simulator state: :meth:`PriorityController.compute` takes the time, the updated robot
state and the step's distances, and works the same in pinavoid's simulator and in a real robot's control loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ..distance import Proximity
from ..errors import ConfigError
from ..state import RobotState
from ..tasks import Target, Task, TaskTerms
from ..terms import DIAGNOSTICS, NullSpaceTerm, StepContext, TermOutput, TorqueTerm
from ._kernels import priority_torques

#: kernel status of a step whose task-space inertia was damped
DAMPED = 2


class ControlOutput(NamedTuple):
    """The joint torques of one step and each of their terms.

    Attributes:
        tau: total joint torque τ [N m], shape (nv,): the sum of the four terms below.
        tau_task: H J̄ (ẍ_c − J̇q̇) [N m], shape (nv,).
        tau_null: H N̄ (φ + J̄̇ẋ) [N m], shape (nv,).
        tau_obstacle: N̄ᵀτ_o, τ_o the sum of the torque terms [N m], shape (nv,).
        tau_bias: h + g + B_v q̇ (Coriolis/centrifugal, gravity, modelled viscous friction) [N m], shape (nv,).
        en_dot: null-space velocity error ė_n = N̄(φ̇ − q̇) of Eq. 13 [rad/s], shape (nv,).
        phi_dot: desired null-space velocity φ̇, the sum of the null-space terms [rad/s], shape (nv,).
        task: the task's quantities at this step (error, J, ẍ_c, ...).
        terms: each term's output by name (``value`` is its φ̇ or its τ_o before the projection N̄ᵀ).
        forces: artificial force on each critical point [N], shape (k, 3) (zero where no force term acts).
        diagnostics: the terms' diagnostics combined (:data:`~pinavoid.terms.DIAGNOSTICS`), plus
            ``manipulability`` √det(J Jᵀ) [-] and ``task_damped`` (1.0 when the task-space inertia was damped).
    """

    tau: np.ndarray
    tau_task: np.ndarray
    tau_null: np.ndarray
    tau_obstacle: np.ndarray
    tau_bias: np.ndarray
    en_dot: np.ndarray
    phi_dot: np.ndarray
    task: TaskTerms
    terms: dict[str, TermOutput]
    forces: np.ndarray
    diagnostics: dict[str, float]

    @property
    def xc_ddot(self) -> np.ndarray:
        """Commanded task acceleration ẍ_c of Eq. 12, shape (m,)."""
        return self.task.xc


def _combine(outputs: Sequence[TermOutput]) -> dict[str, float]:
    combined: dict[str, float] = {}
    for output in outputs:
        for key, value in output.diagnostics.items():
            old = combined.get(key)
            if old is None or not math.isfinite(old):
                combined[key] = value
            elif math.isfinite(value):
                combined[key] = min(old, value) if DIAGNOSTICS.get(key, ("", "max"))[1] == "min" else max(old, value)
    return combined


class PriorityController:
    """Eq. 15: the task's PD law in the range of J̄, null-space velocity control in N̄, torque terms through N̄ᵀ.

    Args:
        task: the main task (Eq. 12).
        null_terms: the terms whose φ̇ are summed (Eq. 13, 14, 17).
        torque_terms: the terms whose τ_o are summed (Eq. 15, 16).
        Kn: null-space gain K_n [1/s], scalar or one per joint.
        friction: modelled viscous friction B_v [N m s/rad], scalar or one per joint.
        reference: the task's reference x_d(t) (a callable returning a :class:`~pinavoid.tasks.Target`), used when
            :meth:`compute` is given no target.
        singular: the damped task-space inertia's threshold ε on the kinematic conditioning of JJᵀ [-] (see the
            kernel; 0: never damped).
    """

    def __init__(
        self,
        task: Task,
        null_terms: Sequence[NullSpaceTerm] = (),
        torque_terms: Sequence[TorqueTerm] = (),
        *,
        Kn: float | np.ndarray,
        friction: float | np.ndarray = 0.0,
        reference: Callable[[float], Target] | None = None,
        singular: float = 0.005,
    ) -> None:
        names = [term.name for term in (*null_terms, *torque_terms)]
        if len(set(names)) != len(names):
            raise ConfigError("control", f"controller terms need unique names, got {names}")
        nv = task.model.nv
        self.task = task
        self.null_terms = tuple(null_terms)
        self.torque_terms = tuple(torque_terms)
        self.reference = reference
        self.singular = float(singular)
        # per-joint copies of the gains for the compiled kernel
        self._Kn = np.array(np.broadcast_to(np.asarray(Kn, dtype=float), (nv,)), dtype=float)  # writable copy
        self._friction = np.array(np.broadcast_to(np.asarray(friction, dtype=float), (nv,)), dtype=float)
        self._zero = np.zeros(nv)
        self._no_forces = np.zeros((0, 3))

    @property
    def Kn(self) -> np.ndarray:
        """K_n per joint [1/s], shape (nv,)."""
        return self._Kn

    @property
    def friction(self) -> np.ndarray:
        """The modelled viscous friction B_v per joint [N m s/rad], shape (nv,)."""
        return self._friction

    def reset(self) -> None:
        """Forget what the terms remember over time (the tactile skin's contacts): a run starts."""
        for term in (*self.null_terms, *self.torque_terms):
            term.reset()

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(term.name for term in (*self.null_terms, *self.torque_terms))

    def compute(
        self,
        t: float,
        state: RobotState,
        proximity: Proximity,
        target: Target | None = None,
        out: np.ndarray | None = None,
    ) -> ControlOutput:
        """Torques at time ``t`` [s] for the updated ``state`` and the step's ``proximity``.

        ``target`` is the task's reference at ``t`` (default: ``reference(t)``). ``out``, if given, is a (6, nv)
        array that receives (τ, τ_task, τ_null, τ_obstacle, τ_bias, ė_n); the returned arrays are then its rows.

        Raises:
            numpy.linalg.LinAlgError: if JH⁻¹Jᵀ is zero or not finite (a task frame no joint moves).
        """
        if target is None:
            if self.reference is None:
                raise ConfigError("target", "the controller has no reference: pass the step's target")
            target = self.reference(t)
        task = self.task.update(state, target)
        ctx = StepContext(t, state, proximity, target, task)
        outputs: dict[str, TermOutput] = {}
        phi_dot = phi_ddot = None
        for term in self.null_terms:
            result = outputs[term.name] = term.compute(ctx)
            phi_dot = result.value if phi_dot is None else phi_dot + result.value
            if result.rate is not None:
                phi_ddot = result.rate if phi_ddot is None else phi_ddot + result.rate
        tau_o = None
        forces = self._no_forces if proximity.n_points == 0 else np.zeros((proximity.n_points, 3))
        for torque_term in self.torque_terms:
            result = outputs[torque_term.name] = torque_term.compute(ctx)
            tau_o = result.value if tau_o is None else tau_o + result.value
            if result.forces is not None and result.points is not None and len(result.points):
                forces[result.points] = result.forces
        phi_dot = self._zero if phi_dot is None else phi_dot
        phi_ddot = self._zero if phi_ddot is None else phi_ddot
        tau_o = self._zero if tau_o is None else tau_o
        if out is None:
            out = np.empty((6, state.nv))
        status = priority_torques(
            state.H, state.H_inv, task.J, task.dJ, state.C, state.nle, state.dq, task.dx, task.a, self._Kn,
            self._friction, phi_dot, phi_ddot, tau_o, out, self.singular, self.task.p,
        )  # fmt: skip
        if not status:
            raise np.linalg.LinAlgError("singular task-space inertia J H⁻¹ Jᵀ (no joint moves the task frame)")
        diagnostics = _combine(list(outputs.values()))
        if "manipulability" not in diagnostics:
            J = task.J
            diagnostics["manipulability"] = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
        diagnostics["task_damped"] = 1.0 if status == DAMPED else 0.0
        tau, tau_task, tau_null, tau_obstacle, tau_bias, en_dot = out
        return ControlOutput(tau, tau_task, tau_null, tau_obstacle, tau_bias, en_dot, phi_dot, task, outputs, forces,
                             diagnostics)  # fmt: skip
