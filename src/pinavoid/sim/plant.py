"""The plant: forward dynamics of the robot with viscous joint friction, integrated over one control period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model import Robot
from ._kernels import rk4_finish, rk4_stage, rk4_start

INTEGRATORS = ("rk4", "semi-implicit-euler")


class Plant:
    """q̈ = ABA(q, q̇, τ − B_v q̇), with τ held constant over each control period (zero-order hold).

    Pinocchio's ABA ignores ``model.damping``, so the viscous friction is subtracted from τ here. With
    ``effort_limit`` the commanded torque saturates at ±τ_max per joint (the motors' ratings) before it acts.

    Args:
        robot: the robot (its model's gravity is the plant's).
        friction: viscous friction B_v [N m s/rad], scalar or one per joint.
        integrator: ``rk4`` (classical Runge–Kutta, 4 ABA calls per substep) or ``semi-implicit-euler``
            (symplectic Euler, 1 ABA call per substep).
        substeps: integration substeps per control period [-].
        effort_limit: τ_max [N m] per joint, shape (nv,), or None for no saturation.
    """

    def __init__(
        self, robot: Robot, friction: float | np.ndarray = 0.0, integrator: str = "rk4", substeps: int = 1,
        effort_limit: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        if integrator not in INTEGRATORS:
            raise ConfigError("sim.integrator", f"unknown integrator {integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        self.model = robot.model
        self.data = robot.model.createData()
        self.friction = np.array(np.broadcast_to(np.asarray(friction, dtype=float), (robot.nv,)))
        self.integrator = integrator
        self.substeps = int(substeps)
        self._buffers = tuple(np.zeros(robot.nv) for _ in range(5))  # RK4 accumulators and stage arguments
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float).copy()

    def applied(self, tau: np.ndarray) -> np.ndarray:
        """The torque that acts for a commanded ``tau`` [N m]: saturated at ±``effort_limit`` when set."""
        limit = self.effort_limit
        if limit is None:
            return tau
        return np.minimum(np.maximum(tau, -limit), limit)  # np.clip, without its overhead

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations q̈ [rad/s²] under torque ``tau`` [N m]."""
        return pin.aba(self.model, self.data, q, dq, tau - self.friction * dq)

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] with the commanded ``tau`` held constant (saturated by :meth:`applied`)."""
        tau = self.applied(tau)
        h = dt / self.substeps
        half = 0.5 * h
        model, data, B, aba = self.model, self.data, self.friction, pin.aba
        if self.integrator == "rk4":
            # stage arguments and the final combination run in compiled kernels (same formulas, fewer calls)
            # v_prev may be the v_s buffer itself: the kernel reads each element before overwriting it
            acc_q, acc_v, qs, vs, ts = self._buffers
            for _ in range(self.substeps):
                rk4_start(dq, tau, B, acc_q, acc_v, ts)
                a = aba(model, data, q, dq, ts)
                rk4_stage(q, dq, dq, a, half, tau, B, 1.0, acc_q, acc_v, qs, vs, ts)
                a = aba(model, data, qs, vs, ts)
                rk4_stage(q, dq, vs, a, half, tau, B, 2.0, acc_q, acc_v, qs, vs, ts)
                a = aba(model, data, qs, vs, ts)
                rk4_stage(q, dq, vs, a, h, tau, B, 2.0, acc_q, acc_v, qs, vs, ts)
                a = aba(model, data, qs, vs, ts)
                q, dq = rk4_finish(q, dq, vs, a, acc_q, acc_v, h)
        else:
            for _ in range(self.substeps):
                dq = dq + h * aba(model, data, q, dq, tau - B * dq)
                q = q + h * dq
        return q, dq

    def energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Kinetic plus gravitational potential energy [J]."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, dq)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic + potential)
