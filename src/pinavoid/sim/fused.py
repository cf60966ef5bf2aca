"""The compiled closed loop: a run of :class:`~pinavoid.sim.Simulation` whose steps are one compiled call per block.

A step of :meth:`Simulation.run` makes some forty calls from Python into Pinocchio, coal and the compiled kernels,
each ~0.5–2 µs of dispatch at the sizes of a control step (a 10-R arm, a few obstacles): most of its ~60 µs. When
the scene is one the kernels cover, :class:`FusedLoop` runs the same steps in one compiled call per block of steps
(:func:`pinavoid.sim._loop.run_steps`, the same kernels in the same order) and writes the same log; Python keeps the
buffer, the progress callback (between blocks of ``progress_every`` steps), interrupts (at the end of the current
block), the errors, and coal's distances of the pairs the kernel has no closed form for (between two of its calls).

It is what ``sim.dynamics = "compiled"`` runs when the scene allows it (:func:`fused_loop`; the reason otherwise);
the result is the per-step loop's to round-off (tests/test_fused.py compares whole runs: `paper-fig2` to 1e-11 rad).
It covers the compiled dynamics (:class:`~pinavoid.dynamics.ChainDynamics`) in the plant and the state; pinavoid's
own plant without contact or disturbances (saturated or not, ``rk4`` or ``semi-implicit-euler``); a position or pose
task; every controller term with a kernel (its row of the term table, :mod:`pinavoid.control.step`): the
manipulability criterion, posture, joint range, joint limits, the force strategy (Eq. 9, 16, with or without its
damping K_d) and the velocity strategies (Eq. 5, 7, 14); obstacles of any shape (spheres, capsules and half-spaces
in closed form, as coal computes them; the other shapes by coal, at the kernel's poses: a distance then carries
GJK's tolerance, as in the per-step loop), static or moving (placed at each step by their motion, evaluated in
Python for the block ahead); perfect sensing; no live viewer. Anything else (a term without a kernel: a user's own,
the tactile skin; sensed obstacles, point clouds, contact, MuJoCo, the safety filter) runs the per-step loop, and
``loop_reason`` says why. :class:`~pinavoid.control.AvoidanceController` steps the same kernel without the plant,
the obstacles placed as sensed (:meth:`FusedLoop.control_step`).
"""

from __future__ import annotations

import contextlib
import weakref
from typing import TYPE_CHECKING, Any

import coal
import numpy as np

from ..control import PriorityController
from ..control.step import packable, term_table
from ..distance import Distances
from ..distance.proximity import _bounding_sphere
from ..model.geometry import bounding_capsule
from ..state import RobotState
from ..tasks import PoseTask, PositionTask
from ..tasks.manipulability import ancestry
from ..terms import FORCES, VELOCITY
from . import _loop
from .plant import Plant

if TYPE_CHECKING:
    from ..distance.motion import ObstacleState
    from ..tasks import Target
    from .simulator import Simulation

#: whether this process has loaded (or compiled) the loop's kernel
_WARM = [False]


def fused_loop(sim: Simulation) -> tuple[FusedLoop | None, str]:
    """The :class:`FusedLoop` of ``sim`` and ``""``, or None and why its steps need the per-step loop."""
    plant = sim.plant
    if type(plant) is not Plant or "step" in vars(plant):
        why = "the plant is not pinavoid's Plant (an external engine, a subclass or its step replaced)"
    elif plant.dynamics is None:
        why = "the dynamics are Pinocchio's (sim.dynamics = 'pinocchio', or a robot with other joints)"
    elif plant.world is not None:
        why = "the plant has contact or disturbances"
    elif plant.dynamics.nv != sim.state.nv:
        why = "the plant's robot has another number of joints than the controller's"
    elif sim.sensor is not None:
        why = "the obstacles are sensed"
    elif getattr(sim, "safety", None) is not None:
        why = "the safety filter runs per step"
    else:
        why = unsupported(sim.state, sim.controller, sim.distances)
    if not why:  # counted before the loop is built (its tables, and its kernel loaded on first use)
        geometries = sim.distances.geometry_model.geometryObjects
        coal_pairs = sum(_needs_coal(geometries[pair.first].geometry) or _needs_coal(geometries[pair.second].geometry)
                         for pair in sim.distances.geometry_model.collisionPairs)  # fmt: skip
        if coal_pairs > COAL_PAIRS_LIMIT:
            why = (f"{coal_pairs} pairs only coal measures (convex hulls, boxes, cylinders): the compiled loop returns "
                   f"to Python for them, slower than the per-step loop above {COAL_PAIRS_LIMIT}")  # fmt: skip
    if why:
        return None, why
    return FusedLoop(sim.state, sim.controller, sim.distances, plant, sim.dt, sim.max_kinetic_energy), ""


#: more pairs than this that only coal measures send a run to the per-step loop: each return of the compiled loop to
#: Python for coal's pairs costs ~100 µs of dispatch (measured on the default Panda scenes, force strategy, side by
#: side: panda-fold's 44 self pairs of convex hulls 2.0× slower on the compiled loop; panda-pose-ball's 16 pairs
#: 1.3× faster, panda-pole's and xarm7-table-wall's 16 and 14 alike). One coal call a step is issue 17's next step.
COAL_PAIRS_LIMIT = 32


def unsupported(state: RobotState, controller: PriorityController, distances: Distances) -> str:
    """Why the compiled kernel cannot compute this controller's steps ("" when it can): the parts of a step without
    the plant (:class:`~pinavoid.control.AvoidanceController` steps it with the obstacles as sensed)."""
    if state.dynamics is None:
        return "the dynamics are Pinocchio's (sim.dynamics = 'pinocchio', or a robot with other joints)"
    task = controller.task
    if type(controller) is not PriorityController or type(task) not in (PositionTask, PoseTask):
        return "the task is neither a position nor a pose task"
    parts = ((state, "update"), (controller, "compute"), (task, "update"), (task, "error"), (distances, "compute"),
             *((term, "compute") for term in (*controller.null_terms, *controller.torque_terms)))  # fmt: skip
    if type(state) is not RobotState or type(distances) is not Distances or any(name in vars(part)
                                                                                 for part, name in parts):  # fmt: skip
        return "a part of the step is a subclass or has a method replaced"
    if term_table(controller) is None:
        terms = (*controller.null_terms, *controller.torque_terms)
        names = [term.name for term in terms if not packable(term) or term.pack() is None]
        if names:
            return (f"the controller's term(s) {', '.join(names)} have no kernel (a user's own term, or the tactile "
                    "skin, which remembers its contacts): the per-step loop computes them")  # fmt: skip
        return "the manipulability criterion is on another frame or other rows than the task's"
    if distances.pair_tables().clouds:
        return "a point cloud"
    for go in distances.geometry_model.geometryObjects:
        shape = go.geometry
        bounded = isinstance(shape, (*_SEGMENTS, coal.Halfspace, coal.Box, coal.Cylinder, coal.Cone))
        if not bounded and not (hasattr(shape, "points") or hasattr(shape, "vertices")):
            return f"a geometry the compiled loop cannot bound ({type(shape).__name__})"
    geoms = distances.geometry_model.geometryObjects
    if any(isinstance(geoms[pair.first].geometry, coal.Halfspace) for pair in distances.geometry_model.collisionPairs):
        return "a robot geometry that is a half-space"
    return ""


#: the geometries the compiled loop computes in closed form (others go to coal between two calls of the kernel)
_SEGMENTS = (coal.Sphere, coal.Capsule)


def _needs_coal(shape: Any) -> bool:
    """Whether the kernel has no closed form for ``shape``: its pairs go to coal (a half-space's with a sphere or a
    capsule do not)."""
    return not isinstance(shape, (*_SEGMENTS, coal.Halfspace))


def _motion_row(row: np.ndarray, state: ObstacleState) -> None:
    """An obstacle's state into its row (18,) of the kernel's ``motion``: rotation row-major, position, velocity,
    angular velocity (see :func:`pinavoid.sim._loop.run_steps`)."""
    row[:9], row[9:12], row[12:15], row[15:] = (state.rotation.reshape(-1), state.position, state.velocity,
                                                state.angular_velocity)  # fmt: skip


#: each mesh's holding capsule, fitted once a shape (a run builds its loop's tables again, not the fits)
_HOLDING: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _holding_capsule(shape: coal.CollisionGeometry) -> tuple[float, float, np.ndarray, np.ndarray]:
    """A capsule holding ``shape`` (half-length, radius [m], centre and unit axis in the shape's frame): the distance
    between two such capsules bounds that of the shapes from below (a little larger than needed: ×(1 + 1e-9))."""
    try:
        fit = _HOLDING.get(shape)
    except TypeError:  # a shape that takes no weak reference: fitted each time
        fit = None
    if fit is None:
        fit = _fit_holding_capsule(shape)
        with contextlib.suppress(TypeError):
            _HOLDING[shape] = fit
    half, radius, centre, axis = fit
    return half, radius, centre.copy(), axis.copy()


def _fit_holding_capsule(shape: coal.CollisionGeometry) -> tuple[float, float, np.ndarray, np.ndarray]:
    """:func:`_holding_capsule`, computed."""
    grow = 1.0 + 1e-9
    z = np.array([0.0, 0.0, 1.0])
    if isinstance(shape, (coal.Cylinder, coal.Cone)):
        return float(shape.halfLength), float(shape.radius) * grow, np.zeros(3), z
    if isinstance(shape, coal.Box):
        half = np.asarray(shape.halfSide, dtype=float)
        k = int(np.argmax(half))
        return float(half[k]), float(np.hypot(*np.delete(half, k))) * grow, np.zeros(3), np.eye(3)[k]
    try:
        capsule, placement = bounding_capsule(shape)
        return (float(capsule.halfLength), float(capsule.radius) * grow, np.array(placement.translation),
                np.array(placement.rotation[:, 2]))  # fmt: skip
    except Exception:  # a shape without vertices: its bounding sphere
        centre, radius = _bounding_sphere(shape)
        return 0.0, float(radius) * grow, np.asarray(centre, dtype=float), z


class FusedLoop:
    """The tables of a simulation's parts for :func:`pinavoid.sim._loop.run_steps` (a simulation's: build it with
    :func:`fused_loop`). They are a copy: build a new one after changing the parts. Without a ``plant`` a call
    computes the controller's torques of one step and does not integrate (:meth:`control_step`)."""

    def __init__(self, state: RobotState, controller: PriorityController, distances: Distances, plant: Plant | None,
                 dt: float, max_kinetic_energy: float = np.inf) -> None:  # fmt: skip
        chain, task = state.dynamics, controller.task
        table = term_table(controller)
        assert chain is not None and table is not None
        self.table = table
        model, nv = state.model, state.nv
        self.P, self.T = chain.P, chain.T
        plant_chain = chain if plant is None else plant.dynamics
        assert plant_chain is not None
        self.plant_P, self.plant_T = plant_chain.P, plant_chain.T
        gm = distances.geometry_model
        self.G = np.zeros((len(gm.geometryObjects), 23))
        poses = np.zeros((len(self.G), 4, 3))  # each geometry's world pose (the kernel's; a half-space's, for coal)
        for g, go in enumerate(gm.geometryObjects):
            shape, placement, row = go.geometry, go.placement, self.G[g]
            row[_loop.JOINT] = go.parentJoint
            if isinstance(shape, coal.Halfspace):  # fixed to the world: its normal and plane there
                row[_loop.KIND] = _loop.HALFSPACE
                row[_loop.ROTATION : _loop.ROTATION + 3] = placement.rotation @ shape.n
                row[_loop.TRANSLATION : _loop.TRANSLATION + 3] = placement.translation
                row[_loop.HALF] = shape.d
                poses[g, :3], poses[g, 3] = placement.rotation, placement.translation  # (the kernel skips it)
                continue
            row[_loop.KIND] = _loop.COAL if _needs_coal(shape) else _loop.SEGMENT
            row[_loop.ROTATION : _loop.ROTATION + 9] = placement.rotation.reshape(-1)
            row[_loop.TRANSLATION : _loop.TRANSLATION + 3] = placement.translation
            if isinstance(shape, _SEGMENTS):
                row[_loop.HALF] = shape.halfLength if isinstance(shape, coal.Capsule) else 0.0
                row[_loop.RADIUS] = shape.radius
                row[_loop.BOUND] = row[_loop.HALF] + row[_loop.RADIUS]
            else:
                half, radius, centre, axis = _holding_capsule(shape)
                row[_loop.HALF], row[_loop.RADIUS] = half, radius
                row[_loop.CENTRE : _loop.CENTRE + 3], row[_loop.AXIS : _loop.AXIS + 3] = centre, axis
        kinds = self.G[:, _loop.KIND]
        # each pair's geometries and how it is computed (in closed form, or coal's: a COAL geometry in it)
        self.pairs = np.array(
            [
                (
                    cp.first,
                    cp.second,
                    _loop.COAL if _loop.COAL in (kinds[cp.first], kinds[cp.second]) else _loop.SEGMENT,
                )
                for cp in gm.collisionPairs
            ],
            dtype=np.int64,
        ).reshape(-1, 3)
        #: the coal pairs' shapes, requests (the distances' own: the same GJK start) and results
        self._shapes = [g.geometry for g in gm.geometryObjects]
        self._requests = list(distances.geometry_data.distanceRequests)
        self._results = [coal.DistanceResult() for _ in self._requests]
        #: each obstacle's geometry (None: a point cloud) and a half-space's normal and offset in its own frame
        tables = distances.pair_tables()
        self._obstacle_geometry = list(tables.obstacle_geometries)
        planes = [g for g in self._obstacle_geometry if g is not None and isinstance(self._shapes[g], coal.Halfspace)]
        self._planes = {g: (np.array(self._shapes[g].n, dtype=float), float(self._shapes[g].d)) for g in planes}
        self._one: tuple | None = None  # the buffers of control_step, made at its first call
        #: the obstacles that move (their index, their geometry), placed by the kernel from `motion` at each step
        self._moving = list(tables.moving)
        self._obstacles = distances.obstacles
        self._pair_obstacle = tables.pair_obstacle
        #: their geometries, planes, motion rows (grown to the buffer's rows) and each pair's index among them (−1: a
        #: static obstacle or a robot–robot pair)
        self.moving, self.planes, self._motion, self.pair_moving = self._mover_tables(tuple(j for j, _ in self._moving))
        self._no_pair_moving = np.full(len(self.pair_moving), -1, dtype=np.int64)
        self._still = np.zeros(0, dtype=np.int64)  # no motion: a control step's obstacles are placed by the caller
        self._still_movers = (self._still, self.planes, self._motion, self._no_pair_moving)
        #: a control step's obstacles with a twist (their indices) → their tables (:meth:`_movers`)
        self._step_movers: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.kprox = np.ascontiguousarray(tables.kprox, dtype=float)
        self.masks = np.ascontiguousarray(tables.masks, dtype=float)
        self.other_masks = np.ascontiguousarray(tables.other_masks, dtype=float)
        self.relative = np.ascontiguousarray(tables.relative, dtype=np.bool_)
        frame = model.frames[task.frame_id]
        self.frame = np.ascontiguousarray(np.vstack([frame.placement.rotation, frame.placement.translation]))
        self.Kp, self.Kv, self.Kn, self.friction = np.zeros(task.m), np.zeros(task.m), np.zeros(nv), np.zeros(nv)
        self.effort = np.full(nv, np.inf)
        self.plant_friction = np.zeros(nv) if plant is None else plant.friction.astype(float)
        self.rows = np.ascontiguousarray(task.rows, dtype=np.int64)
        #: the controller's parameters and the plant's, as run_steps takes them (read_gains fills them)
        self.controller: tuple = ()
        self.plant: tuple = ()
        self._parts = (controller, plant, dt, max_kinetic_energy, frame.parentJoint, task.p, ancestry(model))
        self.read_gains()
        self._geometry = (self.G, self.pairs, self.kprox, self.masks, self.other_masks, self.relative,
                          distances.n_obstacle_pairs)  # fmt: skip
        #: the simulator's log of each table row's term
        self.term_logs = table.names
        self._spare = np.empty((1, nv))
        self._no_rotation = np.empty((1, 3, 3))
        self._terms = np.empty((len(table.names), 0, nv))
        N, count = model.njoints, len(self.pairs)
        #: the step's workspace (see run_steps)
        self.work = (np.empty((3 * nv + 1, nv)), np.empty((N, 3, 3)), np.empty((N, 3)), np.empty((N, 6)),
                     np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6, 6)), np.zeros((len(self.G), 2, 3)), poses,
                     np.full(count, np.nan), np.zeros((count, 3, 3)), np.zeros(count + 1, dtype=np.int64))  # fmt: skip
        self._models = (self.P, self.T, self.plant_P, self.plant_T)
        #: the last control_step's row: its arrays (q … critical_pairs), scalars (the simulator's columns) and the
        #: controller's (6, nv) terms (None before the first)
        self.row: tuple | None = None
        # compiled (once a machine: ~8 s, its pieces warmed up with the dynamics) or loaded now, not in the timed loop
        if not _WARM[0]:
            empty, q = np.empty((1, 3)), np.zeros(nv)
            self.steps(
                q, q.copy(), 0, 0, empty, empty, empty, None, {}, np.empty((1, 11)), np.empty((1, 6, nv)), motion=False
            )
            _WARM[0] = True

    def read_gains(self) -> None:
        """Read the gains and limits of the controller and its terms again (into the tables, in place): what a step
        uses is what they are now (:class:`~pinavoid.control.AvoidanceController` calls it before each step)."""
        controller, plant, dt, max_kinetic_energy, joint, p, before = self._parts
        task = controller.task
        self.table.read()
        self.effort[:] = np.inf if plant is None or plant.effort_limit is None else plant.effort_limit
        self.Kp[:], self.Kv[:], self.Kn[:], self.friction[:] = task.Kp, task.Kv, controller.Kn, controller.friction
        self.controller = (np.int64(joint), self.frame, self.rows, np.int64(p), self.Kp, self.Kv, self.Kn,
                           self.friction, float(controller.singular), before)  # fmt: skip
        integrator = _loop.RK4 if plant is None or plant.integrator == "rk4" else _loop.EULER
        substeps = 1 if plant is None else plant.substeps
        self.plant = (plant is not None, np.int64(integrator), np.int64(substeps), dt / substeps,
                      float(max_kinetic_energy), self.plant_friction, self.effort)  # fmt: skip

    def steps(self, q: np.ndarray, dq: np.ndarray, start: int, stop: int, xd: np.ndarray, xd_dot: np.ndarray,
              xd_ddot: np.ndarray, Rd: np.ndarray | None, arrays: dict[str, np.ndarray], scalars: np.ndarray,
              terms: np.ndarray, *, motion: bool = True) -> tuple[int, int]:  # fmt: skip
        """Rows ``start`` .. ``stop − 1`` of the simulator's buffer (``arrays``, ``scalars``, ``terms``) from
        (``q``, ``dq``), which are updated in place; (status, row), see :func:`pinavoid.sim._loop.run_steps`.
        The pairs only coal computes are computed here when the kernel asks for them. With ``motion`` the moving
        obstacles are placed at each row's time (``arrays["t"]``); without, they stay where last placed."""
        moving = self.moving if motion else self._still
        if moving.size:  # the moving obstacles' poses at the rows' times, as Distances places them
            if self._motion.shape[0] < terms.shape[0]:
                self._motion = np.zeros((terms.shape[0], len(self._moving), 18))
            times, motion_rows = arrays["t"], self._motion
            for j in range(start, stop):
                for i, (index, _) in enumerate(self._moving):
                    _motion_row(motion_rows[j, i], self._obstacles[index].state(float(times[j])))
        return self._run(
            q,
            dq,
            start,
            stop,
            xd,
            xd_dot,
            xd_ddot,
            Rd,
            arrays,
            scalars,
            terms,
            (moving, self.planes, self._motion, self.pair_moving if motion else self._no_pair_moving),
        )

    def _run(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        start: int,
        stop: int,
        xd: np.ndarray,
        xd_dot: np.ndarray,
        xd_ddot: np.ndarray,
        Rd: np.ndarray | None,
        arrays: dict[str, np.ndarray],
        scalars: np.ndarray,
        terms: np.ndarray,
        movers: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> tuple[int, int]:
        """:meth:`steps` with the obstacles the kernel places at each row (``movers``: their geometries, planes,
        motion rows and each pair's index among them, see :func:`pinavoid.sim._loop.run_steps`)."""
        spare, a = self._spare, arrays.get
        if self._terms.shape[1] < terms.shape[0]:  # each term's rows, copied to its log after the call
            self._terms = np.empty((len(self.term_logs), terms.shape[0], q.shape[0]))
        reference = (np.ascontiguousarray(xd), np.ascontiguousarray(xd_dot), np.ascontiguousarray(xd_ddot),
                     self._no_rotation if Rd is None else np.ascontiguousarray(Rd))  # fmt: skip
        logs = (a("q", spare), a("dq", spare), a("x", spare), a("orientation_error", spare), a("phi_dot", spare),
                a("critical_pairs", np.empty((1, 1), dtype=np.int64)), a("critical_distances", spare), scalars, terms,
                self._terms)  # fmt: skip
        row, resume = start, False
        parts = (self._models, self._geometry, self.controller, self.table.arrays(), self.plant, reference, logs,
                 self.work, movers)  # fmt: skip
        while True:
            status, row = _loop.run_steps(*parts, q, dq, row, stop, resume)
            if status != _loop.COAL_PAIRS:
                break
            self._coal(row)
            resume = True
        end = row + 1 if status == _loop.STATE else row  # a step the plant made non-finite is logged
        for t, name in enumerate(self.term_logs):
            if name in arrays:
                arrays[name][start:end] = self._terms[t, start:end]
        return int(status), int(row)

    def place_obstacle(self, index: int, rotation: np.ndarray, position: np.ndarray) -> None:
        """Put obstacle ``index`` (of the distances' obstacles) at (``rotation``, ``position``), world frame, for the
        next calls (as ``Distances`` places a sensed or moving obstacle)."""
        g = self._obstacle_geometry[index]
        if g is None:
            return
        row = self.G[g]
        plane = self._planes.get(g)
        if plane is not None:
            row[_loop.ROTATION : _loop.ROTATION + 3] = rotation @ plane[0]
            self.work[8][g, :3], self.work[8][g, 3] = rotation, position  # its pose, for coal's pairs with it
        else:
            row[_loop.ROTATION : _loop.ROTATION + 9] = np.asarray(rotation, dtype=float).reshape(-1)
        row[_loop.TRANSLATION : _loop.TRANSLATION + 3] = position

    def control_step(self, q: np.ndarray, dq: np.ndarray, target: Target,
                     states: dict[int, ObstacleState] | None = None) -> np.ndarray:  # fmt: skip
        """The controller's torques τ [N m] (a fresh array) at (q, q̇) for ``target``, the obstacles where last
        placed (:meth:`place_obstacle`), those in ``states`` (by index, as :meth:`Distances.query_states` gives
        them) moving with their states' twists for the damped forces (K_d). The step's row (its critical points,
        scalars, terms) stays in :attr:`row`.

        Raises:
            numpy.linalg.LinAlgError: JH⁻¹Jᵀ is zero (no joint moves the task frame), as the controller's compute.
            ConfigError: ``target``'s sizes do not fit the task (:meth:`~pinavoid.tasks.base.Task.check_target`).
        """
        nv = q.shape[0]
        self._parts[0].task.check_target(target, finite=False)  # (the kernel checks no bounds)
        if self._one is None:
            width = max(len(self.pairs), 1)
            arrays = {name: np.full((1, size), np.nan) for name, size in
                      (("q", nv), ("dq", nv), ("x", 3), ("orientation_error", 3), ("phi_dot", nv),
                       ("critical_distances", width))}  # fmt: skip
            arrays["critical_pairs"] = np.full((1, width), -1, dtype=np.int64)
            self._one = (arrays, np.full((1, 11), np.nan), np.full((1, 6, nv), np.nan))
        arrays, scalars, terms = self._one
        self.row = self._one
        xd, xd_dot, xd_ddot = (np.asarray(a, dtype=float)[None] for a in (target.x, target.dx, target.ddx))
        Rd = None if target.R is None else np.asarray(target.R, dtype=float)[None]
        q, dq = np.array(q, dtype=float), np.array(dq, dtype=float)
        movers = self._still_movers
        if states and self._uses_velocities():  # their points' velocities, from their twists
            turning = tuple(j for j, state in states.items() if self._obstacle_geometry[j] is not None
                            and (state.velocity.any() or state.angular_velocity.any()))  # fmt: skip
            if turning:
                movers = self._movers(turning)
                for i, j in enumerate(turning):
                    _motion_row(movers[2][0, i], states[j])
        status, _ = self._run(q, dq, 0, 1, xd, xd_dot, xd_ddot, Rd, arrays, scalars, terms, movers)
        if status == _loop.SINGULAR:
            raise np.linalg.LinAlgError("singular task-space inertia J H⁻¹ Jᵀ (no joint moves the task frame)")
        return terms[0, 0].copy()

    def _uses_velocities(self) -> bool:
        """Whether a term reads the obstacles' velocities v₂ (damped forces, K_d > 0; a velocity strategy that adds
        a moving obstacle's approach speed)."""
        codes, ints, reals, _ = self.table.arrays()
        return bool(np.any(((codes == FORCES) & (reals[:, 2] > 0.0)) | ((codes == VELOCITY) & (ints[:, 3] != 0))))

    def _movers(self, obstacles: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernel's moving-obstacle tables for a control step whose ``obstacles`` (indices) have a twist: their
        geometries, planes, a one-row motion (filled by the caller) and each pair's index among them (kept for the
        next steps with the same ones)."""
        movers = self._step_movers.get(obstacles)
        if movers is None:
            if len(self._step_movers) >= 64:  # (a sensor whose moving set keeps changing: no unbounded growth)
                self._step_movers.clear()
            movers = self._step_movers[obstacles] = self._mover_tables(obstacles, rows=1)
        return movers

    def _mover_tables(self, obstacles: tuple[int, ...],
                      rows: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """The kernel's tables of the moving ``obstacles`` (indices; each with a geometry): their geometries, their
        planes (a half-space's normal in its own frame and 1; 0 for other shapes), ``rows`` rows of motion (zeros)
        and each pair's index among them (−1: none)."""
        geometries = [self._obstacle_geometry[j] for j in obstacles]
        planes = np.zeros((len(obstacles), 4))
        for i, g in enumerate(geometries):
            if g in self._planes:
                planes[i, :3], planes[i, 3] = self._planes[g][0], 1.0
        index = {j: i for i, j in enumerate(obstacles)}
        pair_moving = np.array([index.get(int(j), -1) for j in self._pair_obstacle], dtype=np.int64)
        return np.array(geometries, dtype=np.int64), planes, np.zeros((rows, len(obstacles), 18)), pair_moving

    def _coal(self, row: int) -> None:
        """coal's distance, nearest points and normal of the pairs the kernel listed (``need``), at its poses."""
        poses, values, nearest, need = self.work[8], self.work[9], self.work[10], self.work[11]
        shapes, pairs = self._shapes, self.pairs
        for i in need[: need[-1]].tolist():
            f, s = pairs[i, 0], pairs[i, 1]
            result = self._results[i]
            result.clear()
            coal.distance(shapes[f], coal.Transform3s(poses[f, :3], poses[f, 3]), shapes[s],
                          coal.Transform3s(poses[s, :3], poses[s, 3]), self._requests[i], result)  # fmt: skip
            values[i] = result.min_distance
            nearest[i, 0], nearest[i, 1], nearest[i, 2] = (result.getNearestPoint1(), result.getNearestPoint2(),
                                                           result.normal)  # fmt: skip
