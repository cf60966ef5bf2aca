"""Tasks: the main task of the priority controller (a frame's position rows or its pose, with the PD law of
Eq. 12 and a reference trajectory) and the secondary criteria tracked in its null space (Eq. 13, 17):
manipulability, posture, joint range.

:data:`TASKS` is the registry of main tasks used by scenario files (``robot.task``): a string of position axes
(``"xy"``, ``"xyz"``) builds a :class:`PositionTask`, ``"pose"`` a :class:`PoseTask`.
"""

from .base import Target, Task, TaskTerms
from .manipulability import Manipulability, ancestry
from .pose import PoseTask, orientation_error
from .position import TASK_AXES, PositionTask, parse_axes
from .posture import JointRange, Posture
from .trajectory import OrientationPath, PoseTrajectory, SplinePath, left_jacobian_and_rate

#: main tasks by scenario name (``robot.task``); any other value is a set of position axes for a PositionTask
TASKS: dict[str, type[Task]] = {"pose": PoseTask}


def task_rows(task: str, field: str = "robot.task") -> tuple[int, ...]:
    """Rows of the 6-D frame Jacobian the scenario task ``task`` controls (a name of :data:`TASKS` or axes)."""
    return TASKS[task].ROWS if task in TASKS else parse_axes(task, field)


__all__ = [
    "TASKS",
    "TASK_AXES",
    "JointRange",
    "Manipulability",
    "OrientationPath",
    "PoseTask",
    "PoseTrajectory",
    "PositionTask",
    "Posture",
    "SplinePath",
    "Target",
    "Task",
    "TaskTerms",
    "ancestry",
    "left_jacobian_and_rate",
    "orientation_error",
    "parse_axes",
    "task_rows",
]
