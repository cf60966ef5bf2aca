"""The robot state of one control step: every quantity the controller terms read, computed once.

:meth:`RobotState.update` runs the kinematics and dynamics for ``(q, q̇)``; everything else only reads the
attributes. Frames and units: positions in the world frame [m]; Jacobians map q̇ [rad/s] to world-frame linear
velocities (Pinocchio's LOCAL_WORLD_ALIGNED at the task frame) [m/s].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .model import Robot, parse_task


def read_kinematic_hessian(H: np.ndarray) -> np.ndarray:
    """Reorder the (6, nv, nv) array of ``pin.get{Joint,Frame}KinematicHessian`` so ``H[:, c, k] = ∂J[:, c]/∂q_k``.

    In ``pin`` 4.1 the returned array has the right shape but its buffer is laid out column-major; this reads it
    the way the shape suggests. Checked against central finite differences in the tests.
    """
    return H.reshape(-1, order="C").reshape(H.shape, order="F")


class RobotState:
    """Kinematics and dynamics of a robot at one ``(q, q̇)``, for one task frame and task rows.

    Attributes (valid after :meth:`update`):
        q: joint positions [rad], shape (nv,).
        dq: joint velocities [rad/s], shape (nv,).
        x: task position (selected rows of the task frame's world position) [m], shape (m,).
        J6: 6-D frame Jacobian of the task frame (LOCAL_WORLD_ALIGNED: linear rows, then angular), shape (6, nv).
        dJ6: its time derivative, shape (6, nv).
        J: task Jacobian (the task rows of J6), shape (m, nv).
        dJ: its time derivative J̇, shape (m, nv).
        H: joint-space inertia matrix [kg m²], shape (nv, nv).
        H_inv: its inverse, shape (nv, nv).
        C: Coriolis matrix (C q̇ = Coriolis/centrifugal torques), shape (nv, nv).
        nle: h + g, Coriolis/centrifugal plus gravity torques [N m], shape (nv,).
        data: the Pinocchio data holding placements and WORLD joint Jacobians ``data.J`` of this state.
    """

    def __init__(self, robot: Robot, task_frame: str, task: str = "xy") -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.frame_id = robot.frame_id(task_frame)
        self.task_frame = task_frame
        self.rows = np.array(parse_task(task), dtype=int)
        self.m = int(self.rows.size)
        contiguous = bool(np.all(np.diff(self.rows) == 1))
        # basic slicing is cheaper than fancy indexing in the loop
        self._sel = slice(int(self.rows[0]), int(self.rows[-1]) + 1) if contiguous else self.rows
        self.nv = robot.nv

    def update(self, q: np.ndarray, dq: np.ndarray) -> RobotState:
        """Compute every quantity for ``(q, dq)`` and return ``self``."""
        model, data, fid, rows = self.model, self.data, self.frame_id, self._sel
        self.q = q
        self.dq = dq
        # dynamics first: these algorithms reuse data buffers that the kinematics below must own at the end
        # (these calls return fresh arrays in pin 4.1; placements and data.J are views into data)
        self.H = pin.crba(model, data, q)
        self.H_inv = pin.computeMinverse(model, data, q)
        self.nle = pin.nonLinearEffects(model, data, q, dq)
        self.C = pin.computeCoriolisMatrix(model, data, q, dq)
        # kinematics: placements, velocities, WORLD joint Jacobians data.J and their time variation data.dJ
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        self.x = pin.updateFramePlacement(model, data, fid).translation[rows]
        self.J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        self.dJ6 = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        self.J = self.J6[rows]
        self.dJ = self.dJ6[rows]
        return self

    @property
    def dH(self) -> np.ndarray:
        """Ḣ = C + Cᵀ [kg m²/s], shape (nv, nv)."""
        return self.C + self.C.T

    @property
    def dJ_dq(self) -> np.ndarray:
        """J̇ q̇ [m/s²], shape (m,)."""
        return self.dJ @ self.dq

    @property
    def dx(self) -> np.ndarray:
        """Task velocity ẋ = J q̇ [m/s], shape (m,)."""
        return self.J @ self.dq

    def kinetic_energy(self) -> float:
        """½ q̇ᵀ H q̇ [J]."""
        return 0.5 * float(self.dq @ self.H @ self.dq)
