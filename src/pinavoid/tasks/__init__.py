"""Tasks: the main task (desired path and the task-space PD law of Eq. 12) and the secondary criterion whose
gradient the null-space controller tracks (Eq. 17). Each task maps the :class:`~pinavoid.state.RobotState` of a
step to a desired acceleration or velocity."""

from .manipulability import Manipulability
from .path import SplinePath
from .task_space import TaskSpacePD

__all__ = ["Manipulability", "SplinePath", "TaskSpacePD"]
