"""What the plant feels and the controller does not: compliant contact with the obstacles (and between links), and
external pushes.

Contact (``[sim] contact = "compliant"``): each pair with a signed distance d < 0 (coal's, for the robot geometries
and the obstacles, moving ones at their pose at t) presses with the Hunt–Crossley force along the normal n (from
the link to the obstacle) and a regularised Coulomb friction in the tangent plane:

    δ = −d,  δ̇ = nᵀ v_r,  f_n = max(k δ^e (1 + c δ̇), 0),  F = −f_n n − μ f_n v_t / √(‖v_t‖² + v_ε²)

with v_r = J_F q̇ − v₂ the velocity of the link's point relative to the obstacle's (J_F relative for robot–robot
pairs, v₂ a moving obstacle's point velocity) and v_t its tangential part; τ_c = Σ J_Fᵀ F. It is evaluated at
every stage of the integrator (a function of the stage's q, q̇ and t), never held over a control period.

Disturbances (``[[disturbances]]``): a force F [N] and torque M [N m] (world-aligned, at a frame's origin) over a
time window, τ_d = J_frameᵀ [F; M] (LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..distance import Distances, Obstacle, Proximity
from ..model import Robot

#: contact models of the plant (``sim.contact``)
CONTACT_MODELS = ("none", "compliant")


@dataclass(frozen=True)
class ContactParameters:
    """Hunt–Crossley contact with regularised Coulomb friction.

    Attributes:
        stiffness: k [N/m^e].
        exponent: e [-] (1.5: Hertz).
        damping: c [s/m] (Hunt–Crossley's; c = 3(1 − r)/(2 v₀) gives a restitution r at impact speed v₀).
        friction: Coulomb coefficient μ [-].
        slip_speed: v_ε [m/s], the tangential speed below which friction is regularised (viscous).
    """

    stiffness: float = 1.0e7
    exponent: float = 1.5
    damping: float = 0.5
    friction: float = 0.3
    slip_speed: float = 1.0e-3


@dataclass(frozen=True)
class Disturbance:
    """A push on a frame: ``force`` [N] and ``torque`` [N m] in world axes at its origin, from ``start`` to ``stop``."""

    frame_id: int
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start: float = 0.0
    stop: float = float("inf")


class PlantWorld:
    """The external torques on the plant at (q, q̇, t): contact and disturbances.

    Args:
        robot: the robot.
        obstacles: the true obstacles (the plant's world, not what the controller senses).
        contact: contact parameters, or None for no contact.
        self_pairs: robot–robot geometry pairs that can touch (as for self-collision avoidance).
        disturbances: the pushes.
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: Sequence[Obstacle],
        contact: ContactParameters | None,
        self_pairs: Sequence[tuple[int, int]] = (),
        disturbances: Sequence[Disturbance] = (),
    ) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.contact = contact
        # K_prox = 0: the critical points are the penetrating pairs, with J_F and the obstacles' point velocities
        self.distances = Distances(robot, obstacles, 0.0, self_pairs, 0.0) if contact is not None else None
        self.disturbances = tuple(disturbances)
        n_pairs = self.distances.n_pairs if self.distances is not None else 0
        #: normal force [N] of every pair and the deepest penetration [m] at the last evaluation
        self.normal_forces = np.zeros(n_pairs)
        self.penetration = 0.0
        #: the penetrating pairs of the last evaluation (points, normals), for a viewer; None before it
        self.last_contacts: Proximity | None = None

    @property
    def active(self) -> bool:
        return self.distances is not None or bool(self.disturbances)

    @property
    def n_pairs(self) -> int:
        return 0 if self.distances is None else self.distances.n_pairs

    def reset(self) -> None:
        if self.distances is not None:
            self.distances.reset()

    def elastic_energy(self, q: np.ndarray, t: float) -> float:
        """The contacts' stored energy Σ k δ^(e+1)/(e+1) at (q, t) [J] (what the mechanical energy adds up with)."""
        if self.distances is None or self.contact is None:
            return 0.0
        pin.computeJointJacobians(self.model, self.data, q)
        depth = np.maximum(-self.distances.compute(self.data, t, q=q).distances, 0.0)
        e = self.contact.exponent
        return float(self.contact.stiffness * np.sum(depth ** (e + 1.0)) / (e + 1.0))

    def torque(self, q: np.ndarray, dq: np.ndarray, t: float) -> np.ndarray:
        """τ_c + τ_d [N m] at (q, q̇, t), shape (nv,); updates :attr:`normal_forces` and :attr:`penetration`.
        A non-finite state (an integration stage that blew up) gives a non-finite torque: the run stops as diverged."""
        model, data = self.model, self.data
        if not math.isfinite(q.sum() + dq.sum()):
            return np.full(model.nv, np.nan)
        pin.computeJointJacobians(model, data, q)
        tau = np.zeros(model.nv)
        if self.distances is not None and self.contact is not None:
            tau += self._contact(self.distances, self.contact, data, q, dq, t)
        for push in self.disturbances:
            if push.start <= t < push.stop:
                pin.updateFramePlacement(model, data, push.frame_id)
                J = pin.getFrameJacobian(model, data, push.frame_id, pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)
                tau += J.T @ np.concatenate([push.force, push.torque])
        return tau

    def _contact(self, distances: Distances, p: ContactParameters, data: pin.Data, q: np.ndarray, dq: np.ndarray,
                 t: float) -> np.ndarray:  # fmt: skip
        prox = distances.compute(data, t, q=q)
        self.last_contacts = prox
        self.normal_forces[:] = 0.0
        self.penetration = max(0.0, -float(prox.distances.min())) if prox.distances.size else 0.0
        if prox.n_points == 0:
            return np.zeros(self.model.nv)
        J, n = prox.jacobians, prox.normals
        v_rel = np.einsum("kin,n->ki", J, dq)
        if prox.other_velocities is not None:
            v_rel = v_rel - prox.other_velocities
        depth = -prox.point_distances
        rate = np.einsum("ki,ki->k", n, v_rel)  # δ̇ > 0 while the link goes further in
        f_n = np.maximum(p.stiffness * depth**p.exponent * (1.0 + p.damping * rate), 0.0)
        tangential = v_rel - rate[:, None] * n
        slip = np.sqrt((tangential**2).sum(axis=1) + p.slip_speed**2)
        forces = -f_n[:, None] * n - (p.friction * f_n / slip)[:, None] * tangential
        self.normal_forces[prox.pair_index] = f_n
        return np.einsum("kin,ki->n", J, forces)
