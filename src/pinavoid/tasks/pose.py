"""Pose task: position and orientation of the task frame (6 rows).

The orientation error is the SO(3) logarithm e_o = log₃(R_d Rᵀ) [rad], a rotation vector in the WORLD frame (the
rotation that takes the current orientation R to the desired R_d by left multiplication, R_d = exp(e_o) R); the
angular rows of the LOCAL_WORLD_ALIGNED Jacobian give the world-frame angular velocity ω, so Eq. 12 reads
ω̇_c = ω̇_d + K_v (ω_d − ω) + K_p e_o with ω_d and ω̇_d from the reference's orientation path.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model import Robot
from ._kernels import log3
from .base import Target, Task


def orientation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """log₃(R_d Rᵀ): the world-frame rotation vector from R to R_d [rad], shape (3,) (the compiled loop's kernel,
    :func:`pinavoid.tasks._kernels.log3`; ``pin.log3`` is its oracle)."""
    out = np.empty(3)
    log3(R_d @ R.T, out)
    return out


class PoseTask(Task):
    """Position (world x, y, z) and orientation of the task frame.

    Args:
        robot: the robot (at least 6 joints).
        frame: task frame.
        Kp: [1/s²], Kv: [1/s], scalars or 6 values (3 position rows, then 3 orientation rows).
    """

    name = "pose"
    #: rows of the 6-D frame Jacobian: linear x, y, z, then angular x, y, z
    ROWS = (0, 1, 2, 3, 4, 5)

    def __init__(self, robot: Robot, frame: str, Kp: float | np.ndarray, Kv: float | np.ndarray) -> None:
        super().__init__(robot, frame, self.ROWS, Kp, Kv)

    def error(self, placement: pin.SE3, target: Target) -> np.ndarray:
        e = np.empty(6)
        e[:3] = target.x - placement.translation
        e[3:] = orientation_error(placement.rotation, target.R)  # type: ignore[arg-type]
        return e

    def error_jacobian(self, q: np.ndarray, target: Target) -> np.ndarray:
        """∂e/∂q at ``q`` for a fixed target, shape (6, nv): −J_v for the position rows and
        −Jlog₃(R_d Rᵀ) J_ω for the orientation rows (the finite-difference tests check it)."""
        data = self.model.createData()
        pin.computeJointJacobians(self.model, data, q)
        placement = pin.updateFramePlacement(self.model, data, self.frame_id)
        J6 = pin.getFrameJacobian(self.model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        E = target.R @ placement.rotation.T  # type: ignore[operator]
        out = np.empty((6, self.model.nv))
        out[:3] = -J6[:3]
        # d/dt log(E) with Ė = −E[ω]× (a right perturbation of E by −ω): Jlog₃(E)(−ω)
        out[3:] = -pin.Jlog3(E) @ J6[3:]
        return out
