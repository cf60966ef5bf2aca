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
from ..distance.compiled import CompiledPairs, motion_row, needs_coal, unbounded
from ..model import Robot
from ._contact import contact_torque, no_world, push_torque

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
        #: the law's parameters and each push's row (start, stop, F, M), as the kernels take them (sim._contact)
        self.law = np.zeros(5) if contact is None else np.array(
            [contact.stiffness, contact.exponent, contact.damping, contact.friction, contact.slip_speed], dtype=float
        )  # fmt: skip
        self.push_rows = [np.array([p.start, p.stop, *p.force, *p.torque], dtype=float) for p in self.disturbances]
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
        for push, row in zip(self.disturbances, self.push_rows, strict=True):
            if push.start <= t < push.stop:  # (the kernel's law: sim._contact.push_torque)
                joint = model.frames[push.frame_id].parentJoint
                point = pin.updateFramePlacement(model, data, push.frame_id).translation
                J_world = np.ascontiguousarray(pin.getJointJacobian(model, data, joint, pin.WORLD).reshape(6, -1))
                push_torque(J_world, np.ascontiguousarray(point, dtype=float), row, tau)
        return tau

    def _contact(self, distances: Distances, p: ContactParameters, data: pin.Data, q: np.ndarray, dq: np.ndarray,
                 t: float) -> np.ndarray:  # fmt: skip
        prox = distances.compute(data, t, q=q)
        self.last_contacts = prox
        self.normal_forces[:] = 0.0
        self.penetration = max(0.0, -float(prox.distances.min())) if prox.distances.size else 0.0
        if prox.n_points == 0:
            return np.zeros(self.model.nv)
        k = prox.n_points
        others = prox.other_velocities if prox.other_velocities is not None else np.zeros((k, 3))
        f_n, tau = np.empty(k), np.zeros(self.model.nv)
        contact_torque(np.ascontiguousarray(prox.jacobians), np.ascontiguousarray(prox.normals),
                       -prox.point_distances, np.ascontiguousarray(dq, dtype=float), np.ascontiguousarray(others),
                       self.law, f_n, tau)  # fmt: skip
        self.normal_forces[prox.pair_index] = f_n
        return tau

    def compiled_reason(self) -> str:
        """Why the compiled loop cannot evaluate this world at every stage ("" when it can: pushes, and contact
        between spheres, capsules and half-spaces, whose distances have closed forms)."""
        if self.distances is None:
            return ""
        why = unbounded(self.distances)
        if why:
            return f"{why} in contact"
        geoms = self.distances.geometry_model.geometryObjects
        named = []
        for pair in self.distances.geometry_model.collisionPairs:
            for g in (pair.first, pair.second):
                go = geoms[g]
                label = f"{type(go.geometry).__name__} {go.name!r}"
                if needs_coal(go.geometry) and label not in named:
                    named.append(label)
        if named:
            return ("the plant's contact would call coal at every integration stage (coal-only shapes in contact: "
                    f"{', '.join(named[:3])}{', ...' if len(named) > 3 else ''})")  # fmt: skip
        return ""


class CompiledWorld:
    """A :class:`PlantWorld`'s tables for the compiled loop (:func:`pinavoid.sim._contact.world_step`; a copy:
    build a new one after changing the world): the contact pairs' geometry (the world's own distances, K_prox = 0:
    :class:`~pinavoid.distance.compiled.CompiledPairs`), the law's parameters and the pushes; :meth:`tables` adds
    the moving obstacles' motion at every stage time of a block of steps and the log's rows.

    Args:
        world: the world (:meth:`PlantWorld.compiled_reason` empty).
        integrator: the plant's (``rk4`` or ``semi-implicit-euler``).
        substeps: the plant's integration substeps per control period [-].
        dt: the control period [s].
    """

    def __init__(self, world: PlantWorld, integrator: str, substeps: int, dt: float) -> None:
        model = world.model
        empty = no_world(model.nv)
        contact, work = empty[1], empty[4]
        #: the obstacles that move (the world's), in the order of the kernel's motion rows
        self.movers: list[Obstacle] = []
        if world.distances is not None and world.n_pairs:  # (contact with no pair: off, as its log then has no rows)
            pairs = CompiledPairs(world.distances)
            G, table, _, masks, other_masks, relative = pairs.geometry[:6]
            contact = (True, world.law.copy(), G, table, masks, other_masks, relative, pairs.moving, pairs.planes,
                       pairs.pair_moving)  # fmt: skip
            ends, poses, values, nearest, _ = pairs.work
            work = (ends, poses, nearest, values)
            self.movers = [world.distances.obstacles[index] for index, _ in pairs.movers_of_run]
        frames = [model.frames[push.frame_id] for push in world.disturbances]
        pushes = (np.array(world.push_rows, dtype=float).reshape(-1, 8),
                  np.array([f.parentJoint for f in frames], dtype=np.int64),
                  np.array([f.placement.translation for f in frames], dtype=float).reshape(-1, 3))  # fmt: skip
        self.n_pairs = world.n_pairs
        self._substeps, self._h, self._rk4 = int(substeps), dt / substeps, integrator == "rk4"
        #: stage times of a substep (RK4: t₀, t₀ + h/2, t₀ + h; Euler: t₀)
        self.stages = (3 if self._rk4 else 1) * self._substeps
        self._motion = np.zeros((0, self.stages, len(self.movers), 18))
        self._times = np.zeros((0, self.stages))
        self._parts = (contact, pushes, work)
        self._no_logs = empty[5]

    def tables(self, times: np.ndarray, start: int, stop: int, rows: int, arrays: dict[str, np.ndarray]) -> tuple:
        """The kernel's world for rows ``start`` .. ``stop − 1`` of a buffer of ``rows`` rows whose steps start at
        ``times`` [s]: each stage's time, as the per-step plant computes it (t₀ = t + i h, then t₀ + h/2 and
        t₀ + h), and the moving obstacles' states then (their motion evaluated in Python); the log's rows are
        ``arrays``' ``contact_force`` and ``penetration``."""
        if self._times.shape[0] < rows:
            self._motion = np.zeros((rows, self.stages, len(self.movers), 18))
            self._times = np.zeros((rows, self.stages))
        h = self._h
        for j in range(start, stop):
            t = float(times[j])
            stage = 0
            for i in range(self._substeps):
                t0 = t + i * h
                for when in (t0, t0 + 0.5 * h, t0 + h) if self._rk4 else (t0,):
                    self._times[j, stage] = when
                    for m, obstacle in enumerate(self.movers):
                        motion_row(self._motion[j, stage, m], obstacle.state(when))
                    stage += 1
        logs = self._no_logs
        if self.n_pairs and "contact_force" in arrays:
            logs = (arrays["contact_force"], arrays["penetration"])
        contact, pushes, work = self._parts
        return (True, contact, pushes, (self._motion, self._times), work, logs)
