"""Position task: any subset of the task frame's world-frame x, y, z, with error e = x_d − x [m]."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model import Robot
from .base import Target, Task

#: Position axes a task string may name, and the row of the 6-D LOCAL_WORLD_ALIGNED frame Jacobian each selects.
TASK_AXES = {"x": 0, "y": 1, "z": 2}


def parse_axes(task: str, field: str = "robot.task") -> tuple[int, ...]:
    """Rows of the 6-D frame Jacobian a position task string selects: ``"xy"`` -> ``(0, 1)``."""
    if not isinstance(task, str) or not task or any(c not in TASK_AXES for c in task) or len(set(task)) != len(task):
        raise ConfigError(field, f"unknown task {task!r}; allowed: pose, or a non-empty set of position axes from "
                          "'xyz' such as 'xy' or 'xyz'")  # fmt: skip
    return tuple(TASK_AXES[c] for c in task)


class PositionTask(Task):
    """The task frame's position along ``axes`` (e.g. ``"xy"``, ``"xyz"``).

    Args:
        robot: the robot.
        frame: task frame.
        axes: world axes controlled, a subset of ``"xyz"``.
        Kp: [1/s²], Kv: [1/s], scalars or one per axis.
    """

    name = "position"

    def __init__(self, robot: Robot, frame: str, axes: str, Kp: float | np.ndarray, Kv: float | np.ndarray) -> None:
        super().__init__(robot, frame, parse_axes(axes), Kp, Kv)
        self.axes = "".join("xyz"[r] for r in self.rows)

    def error(self, placement: pin.SE3, target: Target) -> np.ndarray:
        return target.x - placement.translation[self._sel]
