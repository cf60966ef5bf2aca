"""The robot state of one control step: the kinematics and dynamics every controller term reads, computed once.

:meth:`RobotState.update` runs the dynamics and the kinematics for ``(q, q̇)``; everything else only reads the
attributes (tasks read their frame's placement and Jacobians from :attr:`RobotState.data`). Units: positions [m],
joint coordinates [rad] (or [m] for prismatic joints); world frame throughout.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .dynamics import dynamics_for
from .model import Robot


def read_kinematic_hessian(H: np.ndarray) -> np.ndarray:
    """Reorder the (6, nv, nv) array of ``pin.get{Joint,Frame}KinematicHessian`` so ``H[:, c, k] = ∂J[:, c]/∂q_k``.

    In ``pin`` 4.1 the returned array has the right shape but its buffer is laid out column-major; this reads it
    the way the shape suggests. Checked against central finite differences in the tests.
    """
    return H.reshape(-1, order="C").reshape(H.shape, order="F")


class RobotState:
    """Kinematics and dynamics of a robot at one ``(q, q̇)``; it holds no task.

    Attributes (valid after :meth:`update`):
        q: joint positions [rad], shape (nv,).
        dq: joint velocities [rad/s], shape (nv,).
        H: joint-space inertia matrix [kg m²], shape (nv, nv).
        H_inv: its inverse, shape (nv, nv).
        C: Coriolis matrix (C q̇ = Coriolis/centrifugal torques), shape (nv, nv).
        nle: h + g, Coriolis/centrifugal plus gravity torques [N m], shape (nv,).
        data: the Pinocchio data holding the joint placements ``data.oMi``, the WORLD joint Jacobians ``data.J``
            and their time variation ``data.dJ`` of this state (frame placements are updated on demand by the
            tasks, ``pin.updateFramePlacement``).
        dynamics: None (the default, ``dynamics = "pinocchio"``): H, H⁻¹, C and h + g from Pinocchio's ``crba``,
            ``computeMinverse``, ``computeCoriolisMatrix`` and ``nonLinearEffects``; with ``dynamics = "compiled"``
            the :class:`~pinavoid.dynamics.ChainDynamics` computing them in one call (Pinocchio's to 1e-12; None
            still for a robot with other joints than revolute and prismatic ones).
    """

    def __init__(self, robot: Robot, dynamics: str = "pinocchio") -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.nv = robot.nv
        self.dynamics = dynamics_for(robot.model, dynamics)
        self._energy: float | None = None

    def update(self, q: np.ndarray, dq: np.ndarray) -> RobotState:
        """Compute every quantity for ``(q, dq)`` and return ``self``."""
        model, data = self.model, self.data
        self.q = q
        self.dq = dq
        chain = self.dynamics
        if chain is not None:  # fresh arrays, views of one
            terms, self._energy = chain.state_terms(q, dq)
            n = self.nv
            self.H, self.H_inv, self.C, self.nle = terms[:n], terms[n : 2 * n], terms[2 * n : 3 * n], terms[3 * n]
        else:
            # dynamics first: these algorithms reuse data buffers that the kinematics below must own at the end
            # (these calls return fresh arrays in pin 4.1; placements and data.J are views into data)
            self.H = pin.crba(model, data, q)
            self.H_inv = pin.computeMinverse(model, data, q)
            self.nle = pin.nonLinearEffects(model, data, q, dq)
            self.C = pin.computeCoriolisMatrix(model, data, q, dq)
            self._energy = None
        # kinematics: placements, velocities, WORLD joint Jacobians data.J and their time variation data.dJ
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        return self

    @property
    def dH(self) -> np.ndarray:
        """Ḣ = C + Cᵀ [kg m²/s], shape (nv, nv)."""
        return self.C + self.C.T

    def kinetic_energy(self) -> float:
        """½ q̇ᵀ H q̇ [J]."""
        if self._energy is not None:
            return self._energy
        return 0.5 * float(self.dq @ self.H @ self.dq)
