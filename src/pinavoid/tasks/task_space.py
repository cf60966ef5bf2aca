"""The main task: the task-space PD law of Eq. 12, ẍ_c = ẍ_d + K_v ė + K_p e."""

from __future__ import annotations

import numpy as np


class TaskSpacePD:
    """Eq. 12 with diagonal gains.

    Args:
        Kp: position gain [1/s²], scalar or one per task row.
        Kv: velocity gain [1/s], scalar or one per task row.
    """

    def __init__(self, Kp: float | np.ndarray, Kv: float | np.ndarray) -> None:
        self.Kp = np.asarray(Kp, dtype=float)
        self.Kv = np.asarray(Kv, dtype=float)

    def acceleration(
        self, x: np.ndarray, dx: np.ndarray, xd: np.ndarray, xd_dot: np.ndarray, xd_ddot: np.ndarray
    ) -> np.ndarray:
        """Commanded task acceleration ẍ_c [m/s²] for error e = x_d − x, ė = ẋ_d − ẋ."""
        return xd_ddot + self.Kv * (xd_dot - dx) + self.Kp * (xd - x)
