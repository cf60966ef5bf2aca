"""The plant: forward dynamics of the robot with viscous joint friction, integrated over one control period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..dynamics import dynamics_for
from ..errors import ConfigError
from ..model import Robot
from ._kernels import rk4_finish, rk4_stage, rk4_start, saturate
from .contact import PlantWorld

INTEGRATORS = ("rk4", "semi-implicit-euler")
#: plants a scenario may run on (``sim.engine``); ``mujoco`` is :class:`pinavoid.sim.mujoco_engine.MujocoPlant`
ENGINES = ("pinocchio", "mujoco")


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
        world: contact and disturbances (:class:`~pinavoid.sim.contact.PlantWorld`), evaluated at every
            integration stage; None: the robot alone.

    Attributes:
        dynamics: None (the default, ``dynamics = "pinocchio"``): ``pin.aba`` at every stage; with
            ``dynamics = "compiled"`` the :class:`~pinavoid.dynamics.ChainDynamics` integrating a whole step without a
            world in one call (the same formulas, its ABA Pinocchio's to 1e-12; None still for a robot with other
            joints than revolute and prismatic ones).
    """

    #: an engine of its own (MuJoCo): the simulator then drives the controller only through the public
    #: :meth:`~pinavoid.control.AvoidanceController.step`, as a user's loop around that engine would
    external: bool = False

    def __init__(
        self, robot: Robot, friction: float | np.ndarray = 0.0, integrator: str = "rk4", substeps: int = 1,
        effort_limit: np.ndarray | None = None, world: PlantWorld | None = None, dynamics: str = "pinocchio",
    ) -> None:  # fmt: skip
        if integrator not in INTEGRATORS:
            raise ConfigError("sim.integrator", f"unknown integrator {integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        self.model = robot.model
        self.data = robot.model.createData()
        self.friction = np.array(np.broadcast_to(np.asarray(friction, dtype=float), (robot.nv,)))
        self.integrator = integrator
        self.substeps = int(substeps)
        self._work = np.zeros((5, robot.nv))  # RK4 accumulators and stage arguments (sim._kernels rows)
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float).copy()
        self.world = world if world is not None and world.active else None
        #: contact normal force of every pair [N] and deepest penetration [m] at the start of the last step
        self.normal_forces = np.zeros(0 if self.world is None else self.world.n_pairs)
        self.penetration = 0.0
        self.dynamics = dynamics_for(robot.model, dynamics)

    def applied(self, tau: np.ndarray) -> np.ndarray:
        """The torque that acts for a commanded ``tau`` [N m]: saturated at ±``effort_limit`` when set."""
        limit = self.effort_limit
        if limit is None:
            return tau
        return saturate(np.asarray(tau, dtype=float), limit, np.empty(limit.shape[0]))

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations q̈ [rad/s²] under torque ``tau`` [N m]."""
        return pin.aba(self.model, self.data, q, dq, tau - self.friction * dq)

    def step(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float, t: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] from time ``t`` [s] with the commanded ``tau`` held constant (saturated by
        :meth:`applied`); contact and disturbances act at every stage."""
        tau = self.applied(tau)
        if self.world is not None:
            return self._step_in_world(q, dq, tau, dt, t, self.world)
        h = dt / self.substeps
        if self.dynamics is not None:
            return self.dynamics.integrate(q, dq, tau, self.friction, h, self.substeps, self.integrator)
        half = 0.5 * h
        model, data, B, aba = self.model, self.data, self.friction, pin.aba
        if self.integrator == "rk4":
            # stage arguments and the final combination run in compiled kernels (same formulas, fewer calls)
            # v_prev may be the v_s buffer itself: the kernel reads each element before overwriting it
            work = self._work
            qs, vs, ts = work[2], work[3], work[4]
            for _ in range(self.substeps):
                rk4_start(dq, tau, B, work)
                a = aba(model, data, q, dq, ts)
                rk4_stage(q, dq, dq, a, half, tau, B, 1.0, work)
                a = aba(model, data, qs, vs, ts)
                rk4_stage(q, dq, vs, a, half, tau, B, 2.0, work)
                a = aba(model, data, qs, vs, ts)
                rk4_stage(q, dq, vs, a, h, tau, B, 2.0, work)
                a = aba(model, data, qs, vs, ts)
                q, dq = rk4_finish(q, dq, vs, a, work, h)
        else:
            for _ in range(self.substeps):
                dq = dq + h * aba(model, data, q, dq, tau - B * dq)
                q = q + h * dq
        return q, dq

    def _step_in_world(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float, t: float,
                       world: PlantWorld) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The same integrators with the world's torque τ_w(q, q̇, t) added at every stage."""
        h = dt / self.substeps
        model, data, B, aba = self.model, self.data, self.friction, pin.aba
        first = True
        for i in range(self.substeps):
            t0 = t + i * h
            if self.integrator == "rk4":
                f1 = world.torque(q, dq, t0)
                if first:  # the contact at the start of the step, for the log
                    self.normal_forces, self.penetration, first = world.normal_forces.copy(), world.penetration, False
                a1 = aba(model, data, q, dq, tau - B * dq + f1)
                q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
                a2 = aba(model, data, q2, v2, tau - B * v2 + world.torque(q2, v2, t0 + 0.5 * h))
                q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
                a3 = aba(model, data, q3, v3, tau - B * v3 + world.torque(q3, v3, t0 + 0.5 * h))
                q4, v4 = q + h * v3, dq + h * a3
                a4 = aba(model, data, q4, v4, tau - B * v4 + world.torque(q4, v4, t0 + h))
                q = q + h / 6.0 * (dq + 2.0 * v2 + 2.0 * v3 + v4)
                dq = dq + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            else:
                f = world.torque(q, dq, t0)
                if first:
                    self.normal_forces, self.penetration, first = world.normal_forces.copy(), world.penetration, False
                dq = dq + h * aba(model, data, q, dq, tau - B * dq + f)
                q = q + h * dq
        return q, dq

    def energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Kinetic plus gravitational potential energy [J]."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, dq)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic + potential)
