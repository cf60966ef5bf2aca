"""The compiled closed loop: a run of :class:`~pinavoid.sim.Simulation` whose steps are one compiled call per block.

A step of :meth:`Simulation.run` makes some forty calls from Python into Pinocchio, coal and the compiled kernels,
each ~0.5–2 µs of dispatch at the sizes of a control step (a 10-R arm, a few obstacles): most of its ~60 µs. When
the scene is one the kernels cover, :class:`FusedLoop` runs the same steps in one compiled call per block of steps
(:func:`pinavoid.sim._loop.run_steps`, the same kernels in the same order), with the distances of its sphere and
capsule pairs in closed form, and writes the same log; Python keeps the buffer, the progress callback (between
blocks of ``progress_every`` steps), interrupts (at the end of the current block) and the errors.

It is what ``sim.dynamics = "compiled"`` runs when the scene allows it (:func:`fused_loop`, the reason otherwise);
the result is the per-step loop's to round-off (tests/test_fused.py compares whole runs, to 1e-11 rad on
`paper-fig2`). It covers: the compiled dynamics (:class:`~pinavoid.dynamics.ChainDynamics`) in the plant and the
state, pinavoid's own plant without contact or disturbances (saturated or not, ``rk4`` or ``semi-implicit-euler``),
a position task, the manipulability criterion, the force strategy without damping (Eq. 9, 16), static sphere and
capsule obstacles and link geometries with a sphere in every pair, perfect sensing and no live viewer. Anything else
(pose tasks, the velocity strategies, joint-limit, posture and range terms, moving obstacles, boxes, meshes,
point clouds, capsule–capsule pairs, a sensor, contact, MuJoCo) runs the per-step loop.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import coal
import numpy as np

from ..control import PriorityController
from ..distance import OBSTACLE, SELF
from ..strategies.force import ArtificialForces
from ..tasks import PositionTask
from ..tasks.manipulability import Manipulability, ancestry
from . import _loop

if TYPE_CHECKING:
    from .simulator import Simulation

#: whether this process has loaded (or compiled) the loop's kernel
_WARM = [False]


def fused_loop(sim: Simulation) -> tuple[FusedLoop | None, str]:
    """The :class:`FusedLoop` of ``sim`` and ``""``, or None and why its steps need the per-step loop."""
    why = _unsupported(sim)
    return (None, why) if why else (FusedLoop(sim), "")


def _unsupported(sim: Simulation) -> str:
    state, plant, controller, distances = sim.state, sim.plant, sim.controller, sim.distances
    if state.dynamics is None or getattr(plant, "dynamics", None) is None:
        return "the dynamics are Pinocchio's (sim.dynamics = 'pinocchio', or a robot with other joints)"
    if plant.external or plant.world is not None:
        return "the plant is an external engine or has contact or disturbances"
    if sim.sensor is not None:
        return "the obstacles are sensed"
    if type(controller) is not PriorityController or type(controller.task) is not PositionTask:
        return "the task is not a position task"
    if any(type(term) is not Manipulability for term in controller.null_terms) or len(controller.null_terms) > 1:
        return "a null-space term other than the manipulability criterion"
    kinds = [getattr(term, "kind", None) for term in controller.torque_terms]
    if (any(type(term) is not ArtificialForces or term.Kd != 0.0 for term in controller.torque_terms)
            or len(set(kinds)) != len(kinds)):  # fmt: skip
        return "a torque term other than the force strategy's undamped forces"
    if distances._clouds is not None or distances.moving:
        return "a point cloud or a moving obstacle"
    geoms = distances.geometry_model.geometryObjects
    if any(not isinstance(g.geometry, (coal.Sphere, coal.Capsule)) for g in geoms):
        return "a geometry other than a sphere or a capsule"
    for pair in distances.geometry_model.collisionPairs:
        if isinstance(geoms[pair.first].geometry, coal.Capsule) and isinstance(geoms[pair.second].geometry,
                                                                                 coal.Capsule):  # fmt: skip
            return "a capsule–capsule pair"
    return ""


class FusedLoop:
    """The tables of one :class:`~pinavoid.sim.Simulation` for :func:`pinavoid.sim._loop.run_steps` (build it with
    :func:`fused_loop`). They are a copy: build a new one after changing the simulation's parts."""

    def __init__(self, sim: Simulation) -> None:
        state, plant, controller, distances = sim.state, sim.plant, sim.controller, sim.distances
        chain, task = state.dynamics, controller.task
        assert chain is not None and isinstance(task, PositionTask)
        model, nv = state.model, state.nv
        self.P, self.T = chain.P, chain.T
        gm = distances.geometry_model
        self.G = np.zeros((len(gm.geometryObjects), 15))
        for g, go in enumerate(gm.geometryObjects):
            shape = go.geometry
            self.G[g, _loop.JOINT] = go.parentJoint
            self.G[g, _loop.ROTATION : _loop.ROTATION + 9] = go.placement.rotation.reshape(-1)
            self.G[g, _loop.TRANSLATION : _loop.TRANSLATION + 3] = go.placement.translation
            self.G[g, _loop.HALF] = shape.halfLength if isinstance(shape, coal.Capsule) else 0.0
            self.G[g, _loop.RADIUS] = shape.radius
        self.pairs = np.array([(cp.first, cp.second) for cp in gm.collisionPairs], dtype=np.int64).reshape(-1, 2)
        self.kinds = np.ascontiguousarray(distances.kinds, dtype=np.int64)
        self.kprox = np.ascontiguousarray(distances._kprox, dtype=float)
        self.masks = np.ascontiguousarray(distances._masks, dtype=float)
        self.other_masks = np.ascontiguousarray(distances._other_masks, dtype=float)
        self.relative = np.ascontiguousarray(distances._relative, dtype=np.bool_)
        frame = model.frames[task.frame_id]
        self.frame = np.array(frame.placement.translation, dtype=float)
        manipulability = cast(Manipulability, controller.null_terms[0]) if controller.null_terms else None
        forces = {term.kind: term for term in cast(tuple[ArtificialForces, ...], controller.torque_terms)}
        obstacle, self_forces = forces.get(OBSTACLE), forces.get(SELF)
        integrator = _loop.RK4 if plant.integrator == "rk4" else _loop.EULER
        self.ints = np.array([frame.parentJoint, task.m, task.p, manipulability is not None, obstacle is not None,
                              self_forces is not None, distances.n_obstacle_pairs, integrator, plant.substeps],
                             dtype=np.int64)  # fmt: skip
        self.reals = np.array([
            0.0 if manipulability is None else manipulability.Km,
            0.0 if manipulability is None else manipulability.singular,
            controller.singular,
            0.0 if obstacle is None else obstacle.Ks, 1.0 if obstacle is None else obstacle.p,
            0.0 if self_forces is None else self_forces.Ks, 1.0 if self_forces is None else self_forces.p,
            sim.max_kinetic_energy, sim.dt / plant.substeps,
        ])  # fmt: skip
        self.rows = np.ascontiguousarray(task.rows, dtype=np.int64)
        self.Kp, self.Kv = task.Kp.copy(), task.Kv.copy()
        self.Kn, self.friction = controller.Kn.copy(), controller._friction.copy()
        self.plant_friction = plant.friction.astype(float)
        self.effort = np.full(nv, np.inf) if plant.effort_limit is None else plant.effort_limit.astype(float)
        self.before = ancestry(model)
        #: the term logs the kernel writes: the manipulability gradient's, the obstacle and self-collision forces'
        self.term_names = (None if manipulability is None else manipulability.name,
                           None if obstacle is None else obstacle.name,
                           None if self_forces is None else self_forces.name)  # fmt: skip
        self._spare = np.empty((1, nv))
        if not _WARM[0]:  # compiled (once a machine: ~10 s) or loaded now, not in the timed loop
            empty, q = np.empty((1, 3)), np.zeros(nv)
            self.steps(q, q.copy(), 0, 0, empty, empty, empty, {}, np.empty((1, 11)), np.empty((1, 6, nv)))
            _WARM[0] = True

    def steps(self, q: np.ndarray, dq: np.ndarray, start: int, stop: int, xd: np.ndarray, xd_dot: np.ndarray,
              xd_ddot: np.ndarray, arrays: dict[str, np.ndarray], scalars: np.ndarray,
              terms: np.ndarray) -> tuple[int, int]:  # fmt: skip
        """Rows ``start`` .. ``stop − 1`` of the simulator's buffer (``arrays``, ``scalars``, ``terms``) from
        (``q``, ``dq``), which are updated in place; (status, row), see :func:`pinavoid.sim._loop.run_steps`."""
        spare, a = self._spare, arrays.get
        logs = [spare if name is None else a(f"{'phi_dot' if i == 0 else 'tau_o'}_{name}", spare)
                for i, name in enumerate(self.term_names)]  # fmt: skip
        status, row = _loop.run_steps(
            self.P, self.T, self.G, self.pairs, self.kinds, self.kprox, self.masks, self.other_masks, self.relative,
            self.frame, self.ints, self.reals, self.rows, self.Kp, self.Kv, self.Kn, self.friction,
            self.plant_friction, self.effort, self.before, q, dq, start, stop, np.ascontiguousarray(xd),
            np.ascontiguousarray(xd_dot), np.ascontiguousarray(xd_ddot), a("q", spare), a("dq", spare),
            a("x", spare), a("phi_dot", spare), a("critical_pairs", np.empty((1, 1), dtype=np.int64)),
            a("critical_distances", spare), scalars, terms, *logs,
        )  # fmt: skip
        return int(status), int(row)
