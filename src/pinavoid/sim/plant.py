"""The plant: forward dynamics of the robot with viscous joint friction, integrated over one control period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model import Robot

INTEGRATORS = ("rk4", "semi-implicit-euler")


class Plant:
    """q̈ = ABA(q, q̇, τ − B_v q̇), with τ held constant over each control period (zero-order hold).

    Pinocchio's ABA ignores ``model.damping``, so the viscous friction is subtracted from τ here.

    Args:
        robot: the robot (its model's gravity is the plant's).
        friction: viscous friction B_v [N m s/rad], scalar or one per joint.
        integrator: ``rk4`` (classical Runge–Kutta, 4 ABA calls per substep) or ``semi-implicit-euler``
            (symplectic Euler, 1 ABA call per substep).
        substeps: integration substeps per control period [-].
    """

    def __init__(
        self, robot: Robot, friction: float | np.ndarray = 0.0, integrator: str = "rk4", substeps: int = 1
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ConfigError("sim.integrator", f"unknown integrator {integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        self.model = robot.model
        self.data = robot.model.createData()
        self.friction = np.asarray(friction, dtype=float)
        self.integrator = integrator
        self.substeps = int(substeps)

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations q̈ [rad/s²] under torque ``tau`` [N m]."""
        return pin.aba(self.model, self.data, q, dq, tau - self.friction * dq)

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] with ``tau`` held constant."""
        h = dt / self.substeps
        half, sixth = 0.5 * h, h / 6.0
        model, data, B, aba = self.model, self.data, self.friction, pin.aba
        if self.integrator == "rk4":
            for _ in range(self.substeps):
                a1 = aba(model, data, q, dq, tau - B * dq)
                v2 = dq + half * a1
                a2 = aba(model, data, q + half * dq, v2, tau - B * v2)
                v3 = dq + half * a2
                a3 = aba(model, data, q + half * v2, v3, tau - B * v3)
                v4 = dq + h * a3
                a4 = aba(model, data, q + h * v3, v4, tau - B * v4)
                q = q + sixth * (dq + 2.0 * (v2 + v3) + v4)
                dq = dq + sixth * (a1 + 2.0 * (a2 + a3) + a4)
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
