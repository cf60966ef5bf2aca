"""The manipulability criterion p = K_m √det(J Jᵀ), its gradient (Eq. 17's φ̇ = K ∇p) and the gradient's rate.

With A = J Jᵀ, ∂p/∂q_k = p · tr(A⁻¹ (∂J/∂q_k) Jᵀ) = p · ⟨A⁻¹J, ∂J/∂q_k⟩ (Frobenius product).

For chains of 1-DoF joints (revolute, prismatic: every robot :class:`~pinavoid.model.Robot` loads) ∂J/∂q_k has a
closed form in the columns of the frame Jacobian itself, ∂J_c/∂q_k = ω_a × J_b with (a, b) = (k, c) when joint k
is joint c or one of its ancestors and (c, k) otherwise (ω: angular, J: linear columns of the LOCAL_WORLD_ALIGNED
frame Jacobian), and so does its time derivative, from J̇. This gives ∇p and d∇p/dt = ∇²p q̇ (the φ̈ of Eq. 13)
exactly, without third derivatives of the kinematics (:func:`pinavoid.tasks._kernels.manipulability_terms`).
:meth:`Manipulability.value_and_gradient` computes ∇p from Pinocchio's kinematic Hessian instead: the reference
the tests check the closed form against, with central finite differences of p and ∇p.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..terms import MANIPULABILITY, NullSpaceTerm, PackedTerm, StepContext, TermOutput
from ._kernels import manipulability_gradient, manipulability_terms
from .base import Task


def ancestry(model: pin.Model) -> np.ndarray:
    """before[k, c]: the joint of velocity k is joint c's or one of its ancestors, shape (nv, nv)."""
    before = np.zeros((model.nv, model.nv), dtype=np.bool_)
    for j in range(1, model.njoints):
        c = model.joints[j].idx_v
        for a in model.supports[j]:
            if a > 0:
                before[model.joints[a].idx_v : model.joints[a].idx_v + model.joints[a].nv, c] = True
    return before


class Manipulability(NullSpaceTerm):
    """The criterion p(q) = K_m √det(J Jᵀ) on the task Jacobian; φ̇ = ∇p, φ̈ = d∇p/dt (Eq. 17 with K = I).

    Args:
        task: the task whose frame and rows define J.
        Km: scale K_m of the criterion [-].
        singular: near a singularity (unit-free conditioning of JJᵀ below this) (JJᵀ)⁻¹ is damped, so ∇p and its
            rate stay bounded (0: never damped).
    """

    name = "manipulability"

    def __init__(self, task: Task, Km: float, singular: float = 0.005) -> None:
        self.Km = float(Km)
        self.singular = float(singular)
        self.model = task.model
        self.frame_id = task.frame_id
        self.rows = task.rows
        self._sel = task._sel
        self._data = task.model.createData()
        self._shape = (task.model.nv, task.model.nv, 6)
        self._before = ancestry(task.model)

    def compute(self, ctx: StepContext) -> TermOutput:
        p, grad, rate = self.gradient_and_rate(ctx.task.J6, ctx.task.dJ6, ctx.state.dq)
        return TermOutput(grad, rate, diagnostics={"manipulability": p / self.Km if self.Km > 0.0 else 0.0})

    def pack(self) -> PackedTerm:
        """Its row of the compiled controller's term table: K_m and the damping threshold (the criterion of the task's
        own frame and rows: the table computes it from the task's Jacobian)."""
        return PackedTerm(MANIPULABILITY, reals=(self.Km, self.singular))

    def gradient_and_rate(
        self, J6: np.ndarray, dJ6: np.ndarray, dq: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """p [-], ∇p and d∇p/dt (shape (nv,) each) from the task frame's J6, J̇6 and q̇, in closed form."""
        return manipulability_terms(J6, dJ6, self.rows, self._before, dq, self.Km, self.singular)

    def value_and_gradient(self, J: np.ndarray, data: pin.Data) -> tuple[float, np.ndarray]:
        """p [-] and ∇p (shape (nv,)) from Pinocchio's kinematic Hessian (the reference implementation).

        ``data`` must hold ``data.J`` for that configuration (any ``computeJointJacobians*`` call).
        """
        pin.computeJointKinematicHessians(self.model, data)
        hess = pin.getFrameKinematicHessian(self.model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        # read_kinematic_hessian(hess)[r, c, k] = ∂J[r, c]/∂q_k is G[k, c, r] for G the (nv, nv, 6) C-order view
        G = hess.reshape(-1).reshape(self._shape)
        return manipulability_gradient(J, G, self.rows, self.Km)

    def at(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """p and ∇p at an arbitrary configuration ``q`` (uses a private Pinocchio data)."""
        data = self._data
        pin.computeJointJacobians(self.model, data, q)
        J = pin.getFrameJacobian(self.model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[self._sel]
        return self.value_and_gradient(J, data)
