"""The main task of the priority controller: error e, Jacobian J, J̇q̇ and the commanded acceleration of Eq. 12,

    ẍ_c = ẍ_d + K_v (ẋ_d − ẋ) + K_p e,

computed in one place (:meth:`Task.update`) from a :class:`~pinavoid.state.RobotState` and the reference
:class:`Target` of the step. Task rows are rows of the task frame's 6-D LOCAL_WORLD_ALIGNED Jacobian (linear
x, y, z, then angular x, y, z): velocities are world-frame linear [m/s] and angular [rad/s] velocities of the
frame.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model import Robot
from ..state import RobotState
from ._kernels import task_acceleration


class Target(NamedTuple):
    """The reference of a task at one instant.

    Attributes:
        x: desired positions of the task's position rows, world frame [m], shape (p,).
        dx: desired task velocity (position rows [m/s], then angular rows [rad/s]), shape (m,).
        ddx: desired task acceleration [m/s², rad/s²], shape (m,).
        R: desired orientation of the task frame in the world frame, shape (3, 3); ``None`` for position tasks.
    """

    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray
    R: np.ndarray | None = None


class TaskTerms(NamedTuple):
    """A task's quantities at one step.

    Attributes:
        x: the task frame's position rows, world frame [m], shape (p,).
        e: task error (x_d − x for position rows; log₃(R_d Rᵀ) for the orientation rows), shape (m,).
        J: task Jacobian, shape (m, nv).
        dJ: its time derivative J̇, shape (m, nv).
        J6: 6-D LOCAL_WORLD_ALIGNED frame Jacobian of the task frame, shape (6, nv).
        dJ6: its time derivative, shape (6, nv).
        dx: task velocity ẋ = J q̇, shape (m,).
        xc: commanded task acceleration ẍ_c of Eq. 12, shape (m,).
        a: ẍ_c − J̇q̇, the right-hand side of J q̈ = ẍ_c − J̇q̇, shape (m,).
    """

    x: np.ndarray
    e: np.ndarray
    J: np.ndarray
    dJ: np.ndarray
    J6: np.ndarray
    dJ6: np.ndarray
    dx: np.ndarray
    xc: np.ndarray
    a: np.ndarray


def _gains(value: float | np.ndarray, m: int, field: str) -> np.ndarray:
    gains = np.asarray(value, dtype=float)
    if gains.ndim == 1 and gains.size != m:
        raise ConfigError(field, f"expected a number or {m} numbers (one per task row), got {gains.size}")
    return np.array(np.broadcast_to(gains, (m,)), dtype=float)  # writable copy, one per row


class Task(ABC):
    """A frame task with diagonal PD gains (Eq. 12).

    Args:
        robot: the robot.
        frame: name of the task frame.
        rows: rows of the 6-D frame Jacobian the task controls, increasing, shape (m,).
        Kp: position gain [1/s²], scalar or one per task row.
        Kv: velocity gain [1/s], scalar or one per task row.
    """

    #: name used in scenario files (``robot.task``)
    name: str = ""
    #: rows of the 6-D frame Jacobian of a task with fixed rows (empty when given per instance, as axes)
    ROWS: tuple[int, ...] = ()

    def __init__(self, robot: Robot, frame: str, rows: tuple[int, ...], Kp: float | np.ndarray,
                 Kv: float | np.ndarray) -> None:  # fmt: skip
        self.robot = robot
        self.model = robot.model
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.rows = np.array(rows, dtype=int)
        self.m = int(self.rows.size)
        self.position_rows = self.rows[self.rows < 3]
        self.p = int(self.position_rows.size)
        contiguous = bool(np.all(np.diff(self.rows) == 1))
        # basic slicing is cheaper than fancy indexing in the loop
        self._sel = slice(int(self.rows[0]), int(self.rows[-1]) + 1) if contiguous else self.rows
        self._psel = self._sel if self.p == self.m else slice(0, 3)
        self.Kp = _gains(Kp, self.m, "control.Kp")
        self.Kv = _gains(Kv, self.m, "control.Kv")

    @abstractmethod
    def error(self, placement: pin.SE3, target: Target) -> np.ndarray:
        """Task error e for the task frame at ``placement`` (world frame), shape (m,)."""

    def check_target(self, target: Target, finite: bool = True) -> None:
        """Refuse a reference that does not fit the task: x (p,), dx and ddx (m,), R (3, 3) for a task with
        orientation rows, each finite (unless not ``finite``: the sizes only).

        Raises:
            ConfigError: naming ``target``.
        """
        m, p = self.m, self.p
        x, dx, ddx = np.asarray(target.x), np.asarray(target.dx), np.asarray(target.ddx)
        R = None if target.R is None else np.asarray(target.R)
        if x.shape != (p,) or dx.shape != (m,) or ddx.shape != (m,) or (p < m and (R is None or R.shape != (3, 3))):
            raise ConfigError("target", f"expected x ({p},), dx and ddx ({m},) each{' and R (3, 3)' if p < m else ''}, "
                              f"got shapes {x.shape}, {dx.shape}, {ddx.shape} and R "
                              f"{'None' if R is None else R.shape}")  # fmt: skip
        if finite:  # (a NaN or an infinity anywhere makes the sum of squares non-finite)
            total = float(x @ x + dx @ dx + ddx @ ddx) + (0.0 if R is None or p == m else float(np.vdot(R, R)))
            if not math.isfinite(total):
                raise ConfigError("target", "x, dx, ddx (and R) must be finite")

    def update(self, state: RobotState, target: Target) -> TaskTerms:
        """The task's quantities at an updated :class:`~pinavoid.state.RobotState` for the reference ``target``."""
        model, data, fid, rows = self.model, state.data, self.frame_id, self._sel
        placement = pin.updateFramePlacement(model, data, fid)
        J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        dJ6 = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        J, dJ = J6[rows], dJ6[rows]
        e = self.error(placement, target)
        xc, a, dx = np.empty(self.m), np.empty(self.m), np.empty(self.m)
        task_acceleration(J, dJ, state.dq, e, target.dx, target.ddx, self.Kp, self.Kv, xc, a, dx)
        return TaskTerms(placement.translation[self._psel], e, J, dJ, J6, dJ6, dx, xc, a)

    def acceleration(self, e: np.ndarray, dx: np.ndarray, target: Target) -> np.ndarray:
        """Eq. 12 in NumPy, ẍ_c = ẍ_d + K_v (ẋ_d − ẋ) + K_p e (the oracle of the compiled kernel)."""
        return target.ddx + self.Kv * (target.dx - dx) + self.Kp * e

    def placement(self, q: np.ndarray) -> pin.SE3:
        """Pose of the task frame in the world frame at configuration ``q`` (own Pinocchio data)."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return data.oMf[self.frame_id].copy()
