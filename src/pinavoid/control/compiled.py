"""The controller's step in one compiled call, for one's own loop (:class:`~pinavoid.control.AvoidanceController`)
and for the simulator's compiled loop (:mod:`pinavoid.sim.fused`, which adds the plant): the state's terms, the
compiled distances (:mod:`pinavoid.distance._pairs`, coal's pairs between two calls), the term table's terms and
Eq. 15 (:func:`pinavoid.control.step.control_once`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..distance import Distances
from ..distance import compiled as tables
from ..distance.compiled import CompiledPairs, coal_pair_count, unbounded
from ..safety import _kernels as safety_kernels
from ..state import RobotState
from ..tasks import PoseTask, PositionTask
from ..tasks.manipulability import ancestry
from ..terms import FORCES, MEMORIES, NEXT_T, VELOCITY
from . import step as _step
from .controller import PriorityController
from .step import packable, term_table

if TYPE_CHECKING:
    from ..distance.motion import ObstacleState
    from ..safety import SafetyFilter, SafetyOutput
    from ..tasks import Target

#: whether this process has loaded (or compiled) the step's kernel, and the safety filter's range kernel
_WARM = [False]
_WARM_RANGE = [False]
_WARM_FILTERED = [False]  # (and filtered_step's)


def unsupported(state: RobotState, controller: PriorityController, distances: Distances) -> str:
    """Why the compiled kernel cannot compute this controller's steps ("" when it can): the parts of a step without
    the plant."""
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
        rows = [term.pack() if packable(term) else None for term in terms]
        names = [term.name for term, row in zip(terms, rows, strict=True) if row is None]
        if names:
            return (f"the controller's term(s) {', '.join(names)} have no kernel (a user's own term, or a tactile "
                    "skin built without its control period): the per-step loop computes them")  # fmt: skip
        remembering = [term.name for term, row in zip(terms, rows, strict=True)
                       if row is not None and row.memory is not None]  # fmt: skip
        if len(remembering) > MEMORIES:
            return (f"more than {MEMORIES} terms remember over time ({', '.join(remembering)}): the compiled step "
                    f"carries {MEMORIES} memories")  # fmt: skip
        return "the manipulability criterion is on another frame or other rows than the task's"
    why = unbounded(distances)
    if not why:
        coal_pairs = coal_pair_count(distances)
        if coal_pairs > tables.COAL_PAIRS_LIMIT:
            why = (f"{coal_pairs} pairs only coal measures (a cylinder or cone against any shape, a half-space against "
                   f"a convex hull or box): the compiled step returns to Python for them, slower than the per-step "
                   f"loop above {tables.COAL_PAIRS_LIMIT}")  # fmt: skip
    return why


def _row(a: np.ndarray) -> np.ndarray:
    """``a`` as one row of a block (a view with a leading axis of 1), float64 and C-contiguous, as the kernels take
    a reference (copied only where it is not already so)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a[None]
    return np.ascontiguousarray(np.asarray(a, dtype=float)[None])


class CompiledStep:
    """The tables of a controller's parts for the compiled step (a copy: build a new one after changing the parts;
    the gains are read again before each step, :meth:`read_gains`). Build it where :func:`unsupported` says "".
    ``load``: load (or compile) its kernel now, not at the first step (the simulator's loop, which steps another
    kernel with these tables, does not).

    Attributes:
        table: the controller's term table (:func:`pinavoid.control.step.term_table`).
        pairs: the distances' tables (:class:`pinavoid.distance.compiled.CompiledPairs`).
        row: the last :meth:`control_step`'s row: its arrays (q … critical_pairs), scalars (the simulator's columns,
            :data:`pinavoid.control.step.SCALARS`) and the controller's (6, nv) terms (None before the first).
    """

    def __init__(self, state: RobotState, controller: PriorityController, distances: Distances, *,
                 load: bool = True) -> None:  # fmt: skip
        chain, task = state.dynamics, controller.task
        table = term_table(controller)
        assert chain is not None and table is not None
        model, nv = state.model, state.nv
        self.table, self.pairs = table, CompiledPairs(distances)
        self.models = (chain.P, chain.T)
        frame = model.frames[task.frame_id]
        self.frame = np.ascontiguousarray(np.vstack([frame.placement.rotation, frame.placement.translation]))
        self.rows = np.ascontiguousarray(task.rows, dtype=np.int64)
        self.Kp, self.Kv, self.Kn, self.friction = np.zeros(task.m), np.zeros(task.m), np.zeros(nv), np.zeros(nv)
        #: the controller's parameters, as the kernels take them (read_gains fills them)
        self.controller: tuple = ()
        self._parts = (controller, frame.parentJoint, task.p, ancestry(model))
        self.read_gains()
        N = model.njoints
        #: the state's terms and kinematics (H, H⁻¹, C, h stacked; oR, op, S, v, Ṡ, Y)
        self.dynamics_work = (np.empty((3 * nv + 1, nv)), np.empty((N, 3, 3)), np.empty((N, 3)), np.empty((N, 6)),
                              np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6, 6)))  # fmt: skip
        self.row: tuple | None = None
        self._one: tuple | None = None  # the buffers of control_step, made at its first call
        self._state: tuple | None = None  # the last control_step's (q, q̇)
        #: each pair's obstacle (−1: robot–robot), for range_points' motion table
        self._pair_obstacle = np.ascontiguousarray(distances.pair_tables().pair_obstacle, dtype=np.int64)
        self._range: tuple | None = None  # range_points' outputs, made at its first call, and their views by count
        #: the last filtered step's (barrier rows, whether the torque keeps them), None when it needed coal's pairs
        self._prepared: tuple[int, bool] | None = None
        self._views: dict[int, tuple] = {}
        #: the obstacles' motion table of range_points (position, velocity, angular velocity, acceleration), and
        #: whether it holds a state (else zeros)
        self._motion, self._moved = np.zeros((len(distances.obstacles), 12)), False
        self._no_rotation = np.empty((1, 3, 3))
        if load and not _WARM[0]:  # compiled (once a machine) or loaded now, not in a timed loop
            self._rest()
            _WARM[0] = True

    def _rest(self, filtered: tuple | None = None) -> None:
        """One step at q = q̇ = 0 toward a zero target (its row discarded): loads (or compiles) the kernel (with
        ``filtered``, :meth:`filtered_step`'s)."""
        nv, task = self.Kn.size, self._parts[0].task
        self._state = (np.zeros(nv), np.zeros(nv))
        remembered = [memory.copy() for memory in self.table.memories]  # (a step the terms must not remember)
        self._once(*self._state, (np.zeros((1, task.p)), np.zeros((1, task.m)), np.zeros((1, task.m)), np.eye(3)[None]),
                   self.pairs.still, filtered)  # fmt: skip
        for memory, before in zip(self.table.memories, remembered, strict=True):
            memory[:] = before

    def warm_range(self, safety: SafetyFilter | None = None) -> None:
        """Load (or compile) :meth:`range_points`' kernel now, not at the first filtered step; with ``safety``, also
        :meth:`filtered_step`'s (one step at rest)."""
        if not _WARM_RANGE[0]:
            if self._one is None:
                self._rest()
            self.range_points(0.1)
            _WARM_RANGE[0] = True
        if safety is not None and not _WARM_FILTERED[0]:
            filtered = self._filtered(safety, None)
            if filtered is not None:
                self._rest(filtered)
            _WARM_FILTERED[0] = True

    def read_gains(self) -> None:
        """Read the gains and limits of the controller and its terms again (into the tables, in place): what a step
        uses is what they are now."""
        controller, joint, p, before = self._parts
        task = controller.task
        self.table.read()
        self.Kp[:], self.Kv[:], self.Kn[:], self.friction[:] = task.Kp, task.Kv, controller.Kn, controller.friction
        self.controller = (np.int64(joint), self.frame, self.rows, np.int64(p), self.Kp, self.Kv, self.Kn,
                           self.friction, float(controller.singular), before)  # fmt: skip

    def uses_velocities(self) -> bool:
        """Whether a term reads the obstacles' velocities v₂ (damped forces, K_d > 0; a velocity strategy that adds
        a moving obstacle's approach speed)."""
        codes, ints, reals = self.table.codes, self.table.ints, self.table.reals
        return bool(np.any(((codes == FORCES) & (reals[:, 2] > 0.0)) | ((codes == VELOCITY) & (ints[:, 3] != 0))))

    def control_step(self, q: np.ndarray, dq: np.ndarray, target: Target,
                     states: dict[int, ObstacleState] | None = None, *, t: float | None = None,
                     filtered: tuple | None = None) -> np.ndarray:  # fmt: skip
        """The controller's torques τ [N m] (a fresh array) at (q, q̇) for ``target``, the obstacles where last
        placed (``pairs.place_state``), those in ``states`` (by index, as :meth:`Distances.query_states` gives
        them) moving with their states' twists (the damped forces' K_d, a velocity strategy's approach speed). The
        step's row (its critical points, scalars, terms) stays in :attr:`row`. ``t`` [s]: the step's time, for the
        terms that remember over time (the tactile skin; None: one control period after their last step, as the
        simulator's steps are spaced). ``filtered``: the safety filter's part of the same call
        (:meth:`filtered_step`).

        Raises:
            numpy.linalg.LinAlgError: JH⁻¹Jᵀ is zero (no joint moves the task frame), as the controller's compute.
            ConfigError: ``target``'s sizes do not fit the task (:meth:`~pinavoid.tasks.base.Task.check_target`).
        """
        self._parts[0].task.check_target(target, finite=False)  # (the kernel checks no bounds)
        Rd = self._no_rotation if target.R is None else _row(target.R)
        q, dq = np.array(q, dtype=float), np.array(dq, dtype=float)
        movers = self.pairs.sensed_movers(states) if states and self.uses_velocities() else self.pairs.still
        self._state = (q, dq)
        if t is not None:  # (the terms' kernels clear it)
            for memory in self.table.memories:
                memory[0, NEXT_T] = float(t)
        status = self._once(q, dq, (_row(target.x), _row(target.dx), _row(target.ddx), Rd), movers, filtered)
        self.row = self._one[:3]  # type: ignore[index]
        if status == _step.SINGULAR_TASK:
            raise np.linalg.LinAlgError("singular task-space inertia J H⁻¹ Jᵀ (no joint moves the task frame)")
        return self._one[2][0, 0].copy()  # type: ignore[index]

    def range_points(self, reach: float, states: dict[int, ObstacleState] | None = None) -> tuple[tuple, tuple]:
        """After :meth:`control_step`, what the safety filter needs (:meth:`pinavoid.safety.SafetyFilter.
        filter_points`): the state's terms (J, J̇ (6, nv), q, q̇, H, H⁻¹) and the points of every pair closer than
        max(K_prox, ``reach``) [m] (d, p_robot, p_other, n, J_F, v_o, a_o, their pairs), the obstacles in ``states``
        (by index) moving with their states' twists and accelerations (as ``Distances.compute`` gives
        ``within_range``). Views of buffers that the next call overwrites.

        Raises:
            RuntimeError: no control step before.
        """
        if self._one is None or self._state is None:
            raise RuntimeError("range_points follows a control_step")
        out, motion = self._range_out(), self._motion_table(states)
        S, Sd = self.dynamics_work[3], self.dynamics_work[5]
        while True:
            k = safety_kernels.range_points(self.pairs.geometry, self.pairs.work, S, Sd, float(reach),
                                            self._pair_obstacle, motion, out)  # fmt: skip
            if k >= 0:
                break
            self.pairs.coal()
        points = self._views.get(k)
        if points is None:  # (views made once for each count)
            points = self._views[k] = tuple(a[:k] for a in out[:8])
        return self._filter_terms(), points

    def filtered_step(self, q: np.ndarray, dq: np.ndarray, target: Target, safety: SafetyFilter,
                      states: dict[int, ObstacleState] | None = None, *,
                      t: float | None = None) -> tuple[np.ndarray, SafetyOutput]:  # fmt: skip
        """:meth:`control_step`, then ``safety`` on the points within its range (:meth:`range_points`): the
        strategy's torque τ [N m] (a fresh array) and the filter's output. Up to the filter's QP one compiled call
        (:func:`pinavoid.control.step.control_filtered`), where the filter has barrier rows and no pair within the
        range needs coal (else the step, then :meth:`range_points` and :meth:`SafetyFilter.filter_points`)."""
        tau = self.control_step(q, dq, target, states, t=t, filtered=self._filtered(safety, states))
        if self._prepared is None:  # (no barrier rows, or the points need coal's pairs: they, then the filter)
            terms, points = self.range_points(safety.range, states)
            return tau, safety.filter_points(terms, tau, self.bias, points)
        return tau, safety.filter_prepared(self._filter_terms()[4], tau, self.bias, self._prepared)

    def _filtered(self, safety: SafetyFilter, states: dict[int, ObstacleState] | None) -> tuple | None:
        """:func:`pinavoid.control.step.control_filtered`'s ``filtered`` for ``safety`` (None: the filter has no
        barrier rows, :meth:`SafetyFilter.compiled_args`)."""
        args = safety.compiled_args(len(self.pairs.pairs))
        if args is None:
            return None
        return (float(safety.range), self._pair_obstacle, self._motion_table(states), self._range_out(), *args)

    def _range_out(self) -> tuple:
        """The filter's points' arrays (see :func:`pinavoid.safety._kernels.range_points`), made at the first call:
        J and J̇ in Pinocchio's Fortran order, as the filter's warm-up."""
        if self._range is None:
            nv, c = self.Kn.size, max(len(self.pairs.pairs), 1)
            J, dJ = np.asfortranarray(np.zeros((6, nv))), np.asfortranarray(np.zeros((6, nv)))
            self._range = (np.zeros(c), np.zeros((c, 3)), np.zeros((c, 3)), np.zeros((c, 3)), np.zeros((c, 3, nv)),
                           np.zeros((c, 3)), np.zeros((c, 3)), np.zeros(c, dtype=np.int64), J, dJ)  # fmt: skip
        return self._range

    def _motion_table(self, states: dict[int, ObstacleState] | None) -> np.ndarray:
        """The obstacles' motion table of the filter's points: those of ``states`` (by index) with their position,
        twist and acceleration, the others at rest (zeros)."""
        motion = self._motion
        if states or self._moved:  # (a table of zeros stays so)
            motion[:] = 0.0
            for j, state in (states or {}).items():
                row = motion[j]
                row[0:3], row[3:6], row[6:9] = state.position, state.velocity, state.angular_velocity
                if state.acceleration is not None:
                    row[9:12] = state.acceleration
            self._moved = bool(states)
        return motion

    def _filter_terms(self) -> tuple:
        """The last step's terms as the filter takes them: J, J̇ (6, nv), q, q̇, H, H⁻¹ (views)."""
        assert self._state is not None
        out, st, nv = self._range_out(), self.dynamics_work[0], self.Kn.size
        q, dq = self._state
        return (out[8], out[9], q, dq, st[:nv], st[nv : 2 * nv])

    @property
    def term_values(self) -> np.ndarray:
        """The last :meth:`control_step`'s value of each table row's term (T, nv: φ̇ of a null-space term, τ of a
        torque term; :attr:`table`'s ``names``), a view."""
        assert self._one is not None
        return self._one[3][9][:, 0]

    @property
    def bias(self) -> np.ndarray:
        """The last :meth:`control_step`'s τ_bias = h + g + B_v q̇ [N m] (a view)."""
        assert self._one is not None
        return self._one[2][0, 4]

    def _once(self, q: np.ndarray, dq: np.ndarray, reference: tuple, movers: tuple,
              filtered: tuple | None = None) -> int:  # fmt: skip
        """One step into the row's buffers (made at the first call), coal's pairs between two calls; its status.
        With ``filtered`` (:func:`pinavoid.control.step.control_filtered`'s), the safety filter's points and its
        preparation too, into :attr:`_prepared` ((rows, feasible), or None where they need coal's pairs)."""
        nv = q.shape[0]
        if self._one is None:
            width = max(len(self.pairs.pairs), 1)
            arrays = {name: np.full((1, size), np.nan) for name, size in
                      (("q", nv), ("dq", nv), ("x", 3), ("orientation_error", 3), ("phi_dot", nv),
                       ("critical_distances", width))}  # fmt: skip
            arrays["critical_pairs"] = np.full((1, width), -1, dtype=np.int64)
            scalars, terms = np.full((1, len(_step.SCALARS)), np.nan), np.full((1, 6, nv), np.nan)
            logs = (arrays["q"], arrays["dq"], arrays["x"], arrays["orientation_error"], arrays["phi_dot"],
                    arrays["critical_pairs"], arrays["critical_distances"], scalars, terms,
                    np.empty((len(self.table.names), 1, nv)))  # fmt: skip
            self._one = (arrays, scalars, terms, logs)
        logs = self._one[3]
        resume = False
        self._prepared = None
        while True:
            parts = (self.models, self.controller, self.table.arrays(), reference, self.pairs.geometry,
                     self.pairs.work, movers, logs, self.dynamics_work, q, dq, resume)  # fmt: skip
            if filtered is None:
                status = _step.control_once(*parts)
            else:
                status, rows, feasible = _step.control_filtered(*parts, filtered)
                if status == _step.RANGE_COAL:  # the step is done; the filter's points need coal's pairs
                    return _step.OK
                if status == _step.OK:
                    self._prepared = (int(rows), bool(feasible))
            if status != _step.COAL_PAIRS:
                return int(status)
            self.pairs.coal()
            resume = True
