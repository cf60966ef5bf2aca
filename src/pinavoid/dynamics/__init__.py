"""Compiled rigid-body dynamics of the robots pinavoid controls: trees of revolute and prismatic joints.

Pinocchio computes the dynamics; at the sizes of a control step (7–50 joints) each of its Python calls costs about as
much in dispatch (~1 µs) as in arithmetic, and a step makes a dozen of them (4 ABA per RK4 step, CRBA, M⁻¹, h + g, the
Coriolis matrix). :class:`ChainDynamics` runs the same algorithms (world-frame ABA, composite-body H and C, RNEA,
Cholesky M⁻¹) in one compiled call per use: the plant's whole integration step (:meth:`ChainDynamics.integrate`) and
the state's dynamic terms (:meth:`ChainDynamics.state_terms`). Pinocchio stays the model (URDF parsing, kinematics of
frames, collision placements) and the oracle: the tests compare every quantity with Pinocchio's to 1e-12 of its
largest entry on every shipped robot and a branched tree, and whole trajectories with the Pinocchio path.

It is opt-in (``sim.dynamics = "compiled"``; default ``"pinocchio"``): its arithmetic is not Pinocchio's bit for bit,
and a run that round-off decides (a task driven through its singularity, distances to convex meshes, whose GJK
tolerance turns a 1e-16 change into a 1e-8 one) then ends elsewhere; its kernels take ~5–6 s to compile on a new
machine.

A model with any other joint (free-flyer, spherical, continuous — nq ≠ nv —, mimic, helical, universal …) or a gravity
with an angular part has no :class:`ChainDynamics` (:func:`compile_chain` returns None) and runs on Pinocchio's calls.
Its joints need not be depth first (parents before children suffices; Pinocchio's CRBA needs every subtree
contiguous, as a URDF gives it).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from . import _kernels
from ._kernels import ARMATURE, AXIS, COM, INERTIA, MASS, PRISMATIC, REVOLUTE, ROTATION, TRANSLATION

#: Pinocchio joint models (``shortname()``) with a compiled counterpart: kind and axis (None: the model's own)
_JOINTS = {
    "JointModelRX": (REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRY": (REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRZ": (REVOLUTE, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (REVOLUTE, None),
    "JointModelPX": (PRISMATIC, (1.0, 0.0, 0.0)),
    "JointModelPY": (PRISMATIC, (0.0, 1.0, 0.0)),
    "JointModelPZ": (PRISMATIC, (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": (PRISMATIC, None),
}


#: how a simulation computes the robot's dynamics (``sim.dynamics``): ``pinocchio`` — Pinocchio's calls (the default,
#: the reference); ``compiled`` — :class:`ChainDynamics` where the robot has one
DYNAMICS = ("pinocchio", "compiled")
_WARM = [False]  # whether this process has loaded the kernels


class ChainDynamics:
    """The dynamics of a ``pin.Model`` whose joints are all 1-DoF revolute or prismatic ones (any axis, any tree),
    as two tables for the compiled kernels (:mod:`pinavoid.dynamics._kernels`). Build it with
    :func:`compile_chain`.

    The tables are a copy: a change to the model's inertias, armature or gravity afterwards needs a new one.
    """

    def __init__(self, parents: np.ndarray, table: np.ndarray) -> None:
        self.P = parents
        self.T = table
        self.nv = parents.shape[0] - 1
        if not _WARM[0]:  # on a cold cache compiled now (and the kernels a run on them uses, two processes sharing it)
            from .._jit import warm_up

            warm_up(dynamics=True, lazy=True)  # (on a warm one each kernel loads at its first call)
            _WARM[0] = True

    def integrate(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, friction: np.ndarray, h: float,
                  substeps: int, integrator: str = "rk4") -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The state after ``substeps`` steps of length ``h`` [s] of q̈ = ABA(q, q̇, τ − B_v q̇) with ``tau`` held:
        classical Runge–Kutta (``rk4``) or ``semi-implicit-euler``. Fresh arrays."""
        if integrator not in ("rk4", "semi-implicit-euler"):
            raise ConfigError("sim.integrator", f"unknown integrator {integrator!r}; allowed: rk4, semi-implicit-euler")
        out = np.empty((2, self.nv))
        step = _kernels.rk4 if integrator == "rk4" else _kernels.semi_implicit_euler
        step(self.P, self.T, q, dq, tau, friction, h, substeps, out)
        return out[0], out[1]

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = ABA(q, q̇, τ) [rad/s²] (as ``pin.aba``)."""
        ddq = np.empty(self.nv)
        _kernels.aba(self.P, self.T, q, dq, tau, ddq)
        return ddq

    def state_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """One (3n + 1, n) array: H (rows 0:n), H⁻¹ (n:2n), C (2n:3n), h + g (row 3n); and the kinetic energy."""
        n = self.nv
        out = np.empty((3 * n + 1, n))
        energy = _kernels.state_terms(self.P, self.T, q, dq, out)
        return out, energy


def dynamics_for(model: pin.Model, dynamics: str = "pinocchio") -> ChainDynamics | None:
    """The :class:`ChainDynamics` of ``model`` for ``dynamics = "compiled"`` (None when it has none), None for
    ``"pinocchio"``; :class:`~pinavoid.errors.ConfigError` naming ``sim.dynamics`` otherwise."""
    if dynamics not in DYNAMICS:
        raise ConfigError("sim.dynamics", f"unknown dynamics {dynamics!r}; allowed: {', '.join(DYNAMICS)}")
    return compile_chain(model) if dynamics == "compiled" else None


def compile_chain(model: pin.Model) -> ChainDynamics | None:
    """The :class:`ChainDynamics` of ``model``, or None when a joint has no compiled counterpart (see the module)."""
    if model.nq != model.nv or model.njoints < 2 or np.any(model.gravity.angular != 0.0):
        return None  # (a gravity with an angular part: the kernels take its linear one only)
    N = model.njoints
    parents = np.zeros((N, 2), dtype=np.int64)
    table = np.zeros((N, 29))
    table[0, 0:3] = model.gravity.linear
    for i in range(1, N):
        joint = model.joints[i]
        kind_axis = _JOINTS.get(joint.shortname())
        if kind_axis is None or joint.nv != 1 or joint.idx_v != i - 1 or joint.idx_q != i - 1:
            return None
        kind, principal = kind_axis
        axis = np.asarray(joint.extract().axis if principal is None else principal, dtype=float)
        parents[i] = model.parents[i], kind
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        table[i, AXIS : AXIS + 3] = axis
        table[i, ROTATION : ROTATION + 9] = placement.rotation.reshape(-1)
        table[i, TRANSLATION : TRANSLATION + 3] = placement.translation
        table[i, MASS] = inertia.mass
        table[i, COM : COM + 3] = inertia.lever
        table[i, INERTIA : INERTIA + 9] = inertia.inertia.reshape(-1)
        table[i, ARMATURE] = model.armature[i - 1]
    if np.any(parents[1:, 0] >= np.arange(1, N)):  # Pinocchio orders joints parents first; keep it an invariant
        return None
    return ChainDynamics(parents, table)


__all__ = ["DYNAMICS", "ChainDynamics", "compile_chain", "dynamics_for"]
