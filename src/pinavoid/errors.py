"""Exceptions raised by pinavoid.

Every error a user can cause derives from :class:`PinavoidError`, so scripts can catch one type and the CLI can
turn each into a one-line message with exit code 2.
"""

from __future__ import annotations

from typing import Any


class PinavoidError(Exception):
    """Base class of every exception raised by pinavoid."""


class ConfigError(PinavoidError, ValueError):
    """A scenario (or an argument given in place of one) is invalid.

    Attributes:
        field: dotted path of the offending field, e.g. ``control.Kp`` (or a file name).
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class RobotModelError(PinavoidError):
    """A URDF cannot be found or parsed, or a model lacks something the scenario needs."""


class FrameNotFound(RobotModelError):
    """A frame name is not in the robot model; the message lists the frames that exist."""

    def __init__(self, name: str, available: list[str], field: str = "robot.task_frame") -> None:
        self.name = name
        self.available = available
        super().__init__(f"{field}: frame {name!r} not in the model; available frames: {', '.join(available)}")


class SimulationDiverged(PinavoidError):
    """The simulation produced a non-finite or runaway state.

    Attributes:
        result: the partial :class:`~pinavoid.sim.Result` computed up to the step before divergence.
        step: index of the control step at which divergence was detected.
    """

    def __init__(self, message: str, step: int, result: Any = None) -> None:
        self.step = step
        self.result = result
        super().__init__(message)
