"""The manipulability criterion p = K_m √det(J Jᵀ) and its gradient (Eq. 17's φ̇ = K ∇p).

With A = J Jᵀ, ∂p/∂q_k = p · tr(A⁻¹ (∂J/∂q_k) Jᵀ) = p · ⟨A⁻¹J, ∂J/∂q_k⟩ (Frobenius product), where ∂J/∂q_k comes
from Pinocchio's kinematic Hessian of the task frame. Its time derivative d∇p/dt = ∇²p q̇ (the φ̈ of Eq. 13)
needs third derivatives of the kinematics, which Pinocchio does not provide: it is the forward directional
difference of ∇p along q̇ at the current state, (∇p(q + h q̇) − ∇p(q))/h with a joint-space step h‖q̇‖ = δ =
1e-7 rad (one extra gradient evaluation; relative error ~1e-7, checked against a central difference in the tests).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..linalg import small_inverse
from ..state import RobotState


class Manipulability:
    """The criterion p(q) = K_m √det(J Jᵀ) on the task Jacobian of a :class:`~pinavoid.state.RobotState`.

    Args:
        state: the state whose model, task frame and task rows define J.
        Km: scale K_m of the criterion [-] (Eq. 17 then uses K = I).
    """

    #: joint-space step of the directional difference for d∇p/dt [rad]
    step = 1e-7

    def __init__(self, state: RobotState, Km: float) -> None:
        self.Km = float(Km)
        self.model = state.model
        self.frame_id = state.frame_id
        self.rows = state.rows
        self._data = state.model.createData()
        nv = state.nv
        # M6[c, r]: A⁻¹J scattered into the 6 rows of the frame Jacobian, so that ∇p is one matrix product
        self._M6 = np.zeros((nv, 6))

    def value_and_gradient(self, J: np.ndarray, data: pin.Data) -> tuple[float, np.ndarray]:
        """p [-] and ∇p (shape (nv,)) at the configuration whose joint Jacobians ``data`` holds.

        ``data`` must hold ``data.J`` for that configuration (any ``computeJointJacobians*`` call).
        """
        nv = self.model.nv
        pin.computeJointKinematicHessians(self.model, data)
        hess = pin.getFrameKinematicHessian(self.model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        # read_kinematic_hessian(hess)[r, c, k] = ∂J[r, c]/∂q_k is G[k, c, r] with G the (nv, nv, 6) C-order view
        G = hess.reshape(-1).reshape(nv, 6 * nv)
        try:
            A_inv, det = small_inverse(J @ J.T)
        except np.linalg.LinAlgError:
            return 0.0, np.zeros(nv)
        p = self.Km * np.sqrt(max(det, 0.0))
        self._M6[:, self.rows] = (A_inv @ J).T
        return p, p * (G @ self._M6.reshape(-1))

    def at(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """p and ∇p at an arbitrary configuration ``q`` (uses a private Pinocchio data)."""
        data = self._data
        pin.computeJointJacobians(self.model, data, q)
        J = pin.getFrameJacobian(self.model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[self.rows]
        return self.value_and_gradient(J, data)

    def gradient_rate(self, q: np.ndarray, dq: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """d∇p/dt = ∇²p q̇ along the current joint velocity, shape (nv,), given ``grad`` = ∇p(q)."""
        speed = float(np.sqrt(dq @ dq))
        if speed == 0.0:
            return np.zeros(self.model.nv)
        h = self.step / speed  # [s]
        return (self.at(q + h * dq)[1] - grad) / h
