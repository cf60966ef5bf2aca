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
own plant (saturated or not, ``rk4`` or ``semi-implicit-euler``), with its compliant contact and pushes evaluated
at every integration stage (:mod:`pinavoid.sim._contact`: the law's kernels, which the per-step plant calls too, on
the closed-form distances of the plant's own pairs, moving obstacles at their pose at each stage's time) where every
contact pair is of spheres, capsules and half-spaces (a step meeting a contact whose nearest points coincide, whose
normal is coal's choice, has its plant stepped in Python, :meth:`Plant.step`); a position or pose
task; every controller term with a kernel (its row of the term table, :mod:`pinavoid.control.step`): the
manipulability criterion, posture, joint range, joint limits, the force strategy (Eq. 9, 16, with or without its
damping K_d) and the velocity strategies (Eq. 5, 7, 14); obstacles of any shape (spheres, capsules and half-spaces
in closed form, as coal computes them; two convex hulls or boxes by the compiled GJK, to coal's round-off; the
other pairs by coal, at the kernel's poses: a distance then carries GJK's tolerance, as in the per-step loop),
static or moving (placed at each step by their motion, evaluated in Python for the block ahead); perfect or sensed
obstacles (:class:`SensedLoop`: a sensor's rate, latency and noise; the controller's obstacles placed at each step
as :meth:`Sensor.measure <pinavoid.distance.Sensor.measure>` gives them for the block ahead, the noise drawn in
Python from the sensor's seeded generator as in the per-step loop, the log's distances those of the true world,
:func:`pinavoid.sim._loop.true_rows`); the tactile skin (Eq. 5; its memory, the term's own array in the table,
carried across blocks); compliant contact and pushes in the plant where every contact pair has a closed form
(:mod:`pinavoid.sim._contact`, at every integration stage); the live viewer's frames between blocks. Anything else
(a term without a kernel: a user's own; a point cloud sensed with noise, or against a link that is not a capsule or
sphere; contact with a shape only coal measures (a box, a cylinder, a convex hull or a mesh); MuJoCo; the safety
filter, whose steps are then the compiled controller step,
the filter and the plant, :mod:`pinavoid.sim.filtered`) runs the per-step loop, and ``loop_reason`` says why.
:class:`~pinavoid.control.AvoidanceController` steps the same controller step without the plant, the obstacles
placed as sensed (:class:`pinavoid.control.compiled.CompiledStep`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from ..control.compiled import CompiledStep, unsupported
from ..distance.compiled import CompiledPairs, unsensed
from . import _loop
from ._contact import PLANT_COAL, no_world
from .contact import CompiledWorld
from .plant import Plant

if TYPE_CHECKING:
    from ..control import PriorityController
    from ..distance import Distances, Sensor
    from ..state import RobotState
    from .simulator import Simulation

__all__ = ["FusedLoop", "SensedLoop", "fused_loop", "unsupported"]

#: whether this process has loaded (or compiled) the loop's kernel
_WARM = [False]


def fused_loop(sim: Simulation) -> tuple[FusedLoop | None, str]:
    """The :class:`FusedLoop` of ``sim`` and ``""``, or None and why its steps need the per-step loop."""
    plant = sim.plant
    if type(plant) is not Plant or "step" in vars(plant):
        why = "the plant is not pinavoid's Plant (an external engine, a subclass or its step replaced)"
    elif plant.dynamics is None:
        why = "the dynamics are Pinocchio's (sim.dynamics = 'pinocchio', or a robot with other joints)"
    elif plant.world is not None and (world_why := plant.world.compiled_reason()):
        why = world_why
    elif plant.dynamics.nv != sim.state.nv:
        why = "the plant's robot has another number of joints than the controller's"
    elif getattr(sim, "safety", None) is not None:
        why = "the safety filter runs per step"
    elif any(getattr(term, "period", None) not in (None, sim.dt) for term in sim.controller.null_terms):
        why = "a term that remembers over time (the tactile skin) has another control period than sim.dt"
    else:
        why = unsupported(sim.state, sim.controller, sim.distances) or unsensed(sim.distances, sim.sensor)
    if why:
        return None, why
    if sim.sensor is not None and sim.true_distances is not None:
        return SensedLoop(sim.state, sim.controller, sim.distances, plant, sim.dt, sim.max_kinetic_energy, sim.sensor,
                          sim.true_distances), ""  # fmt: skip
    return FusedLoop(sim.state, sim.controller, sim.distances, plant, sim.dt, sim.max_kinetic_energy), ""


class FusedLoop:
    """The tables of a simulation's parts for :func:`pinavoid.sim._loop.run_steps` (a simulation's: build it with
    :func:`fused_loop`): the controller's step (:class:`~pinavoid.control.compiled.CompiledStep`, its distances'
    tables among them) and the plant's. They are a copy: build a new one after changing the parts."""

    def __init__(self, state: RobotState, controller: PriorityController, distances: Distances, plant: Plant | None,
                 dt: float, max_kinetic_energy: float = np.inf) -> None:  # fmt: skip
        nv = state.nv
        #: the controller's compiled step: its term table, gains and the distances' tables
        self.step = CompiledStep(state, controller, distances, load=False)
        self.table, self.pairs_ = self.step.table, self.step.pairs
        plant_chain = state.dynamics if plant is None else plant.dynamics
        assert plant_chain is not None
        self._models = (*self.step.models, plant_chain.P, plant_chain.T)
        self.effort = np.full(nv, np.inf)
        self.plant_friction = np.zeros(nv) if plant is None else plant.friction.astype(float)
        self.plant: tuple = ()
        self._plant = (plant, dt, max_kinetic_energy)
        #: the plant's contact and pushes (None: none), their tables added to the plant's by each call of steps
        self.world = None if plant is None or plant.world is None else CompiledWorld(
            plant.world, plant.integrator, plant.substeps, dt
        )  # fmt: skip
        self._no_world = no_world(nv)
        self.read_gains()
        #: the simulator's log of each table row's term
        self.term_logs = self.table.names
        self._spare = np.empty((1, nv))
        self._no_rotation = np.empty((1, 3, 3))
        self._terms = np.empty((len(self.term_logs), 0, nv))
        #: the step's workspace (see run_steps): the state's terms and kinematics, then the distances'
        self.work = (*self.step.dynamics_work, *self.pairs_.work)
        # compiled (once a machine, its pieces warmed up with the dynamics) or loaded now, not in the timed loop
        if not _WARM[0]:
            empty, q = np.empty((1, 3)), np.zeros(nv)
            self.steps(q, q.copy(), 0, 0, empty, empty, empty, None, {}, np.empty((1, len(_loop.SCALARS))),
                       np.empty((1, 6, nv)), motion=False)  # fmt: skip
            _WARM[0] = True

    @property
    def G(self) -> np.ndarray:
        """The geometry table (:mod:`pinavoid.distance._pairs`)."""
        return self.pairs_.G

    @property
    def pairs(self) -> np.ndarray:
        """Each pair's geometries and how it is computed (pairs, 3)."""
        return self.pairs_.pairs

    @property
    def row(self) -> tuple | None:
        """The last :meth:`control_step`'s row (:attr:`CompiledStep.row`)."""
        return self.step.row

    def read_gains(self) -> None:
        """Read the gains and limits of the controller, its terms and the plant again (into the tables, in place):
        what a step uses is what they are now."""
        self.step.read_gains()
        plant, dt, max_kinetic_energy = self._plant
        self.effort[:] = np.inf if plant is None or plant.effort_limit is None else plant.effort_limit
        integrator = _loop.RK4 if plant is None or plant.integrator == "rk4" else _loop.EULER
        substeps = 1 if plant is None else plant.substeps
        self.plant = (plant is not None, np.int64(integrator), np.int64(substeps), dt / substeps,
                      float(max_kinetic_energy), self.plant_friction, self.effort, self._no_world)  # fmt: skip

    def steps(self, q: np.ndarray, dq: np.ndarray, start: int, stop: int, xd: np.ndarray, xd_dot: np.ndarray,
              xd_ddot: np.ndarray, Rd: np.ndarray | None, arrays: dict[str, np.ndarray], scalars: np.ndarray,
              terms: np.ndarray, *, motion: bool = True) -> tuple[int, int]:  # fmt: skip
        """Rows ``start`` .. ``stop − 1`` of the simulator's buffer (``arrays``, ``scalars``, ``terms``) from
        (``q``, ``dq``), which are updated in place; (status, row), see :func:`pinavoid.sim._loop.run_steps`.
        The pairs only coal computes are computed here when the kernel asks for them. With ``motion`` the moving
        obstacles are placed at each row's time (``arrays["t"]``); without, they stay where last placed."""
        if motion and self.pairs_.moving.size:
            movers = self.pairs_.run_movers(arrays["t"], start, stop, terms.shape[0])
        else:
            movers = self.pairs_.still
        spare, a = self._spare, arrays.get
        if self._terms.shape[1] < terms.shape[0]:  # each term's rows, copied to its log after the call
            self._terms = np.empty((len(self.term_logs), terms.shape[0], q.shape[0]))
        reference = (np.ascontiguousarray(xd), np.ascontiguousarray(xd_dot), np.ascontiguousarray(xd_ddot),
                     self._no_rotation if Rd is None else np.ascontiguousarray(Rd))  # fmt: skip
        logs = (a("q", spare), a("dq", spare), a("x", spare), a("orientation_error", spare), a("phi_dot", spare),
                a("critical_pairs", np.empty((1, 1), dtype=np.int64)), a("critical_distances", spare), scalars, terms,
                self._terms)  # fmt: skip
        row, resume = start, False
        plant = self.plant
        if self.world is not None:  # the world's tables of these rows: the moving obstacles at every stage time
            plant = (*plant[:-1], self.world.tables(a("t", spare[0]), start, stop, terms.shape[0], arrays))
        parts = (self._models, self.pairs_.geometry, self.step.controller, self.table.arrays(), plant,
                 reference, logs, self.work, movers)  # fmt: skip
        while True:
            status, row = _loop.run_steps(*parts, q, dq, row, stop, resume)
            if status == PLANT_COAL:  # a contact whose normal only coal gives: this step's plant in Python, then on
                status = self._plant_step(q, dq, row, arrays, terms)
                if status != _loop.OK:
                    break
                row, resume = row + 1, False
                continue
            if status != _loop.COAL_PAIRS:
                break
            self.pairs_.coal()
            resume = True
        end = row + 1 if status == _loop.STATE else row  # a step the plant made non-finite is logged
        for t, name in enumerate(self.term_logs):
            if name in arrays:
                arrays[name][start:end] = self._terms[t, start:end]
        return int(status), int(row)

    def _plant_step(self, q: np.ndarray, dq: np.ndarray, j: int, arrays: dict[str, np.ndarray],
                    terms: np.ndarray) -> int:  # fmt: skip
        """Row ``j``'s plant step by :meth:`Plant.step` (its world's contact by coal), from (``q``, ``dq``), updated in
        place, with the torque the kernel commanded; its contact to the log. The status: OK, or STATE for a
        non-finite state."""
        plant, dt = cast(Plant, self._plant[0]), self._plant[1]
        q_next, dq_next = plant.step(q.copy(), dq.copy(), terms[j, 0], dt, float(arrays["t"][j]))
        if plant.normal_forces.size and "contact_force" in arrays:
            arrays["contact_force"][j], arrays["penetration"][j] = plant.normal_forces, plant.penetration
        q[:], dq[:] = q_next, dq_next
        return _loop.OK if np.isfinite(q_next.sum() + dq_next.sum()) else _loop.STATE


class SensedLoop(FusedLoop):
    """A :class:`FusedLoop` whose controller senses the obstacles (a :class:`~pinavoid.distance.Sensor` that is not
    perfect): the controller's distances among the obstacles as ``sensor`` measures them at each step (their sampled,
    delayed, noisy poses, and their sampled twists as v₂: the motion rows of the block, filled in Python from
    :meth:`Sensor.measure`, so both loops see the same draws), the log's clearances, critical pairs and distances
    of the true world (``true_distances``' pairs, the obstacles at t: :func:`pinavoid.sim._loop.true_rows` after each
    block), as the per-step loop logs them; ``n_critical``, ``n_self_critical`` and ``sensed_clearance`` are the
    sensed ones."""

    def __init__(self, state: RobotState, controller: PriorityController, distances: Distances, plant: Plant | None,
                 dt: float, max_kinetic_energy: float, sensor: Sensor, true_distances: Distances) -> None:  # fmt: skip
        super().__init__(state, controller, distances, plant, dt, max_kinetic_energy)
        self.pairs_.sense(sensor)
        #: the true world's tables and workspace (the log's distances)
        self.true_pairs = CompiledPairs(true_distances)
        N = state.nv + 1
        self._true_kinematics = (np.empty((N, 3, 3)), np.empty((N, 3)), np.zeros((N, 6)))
        #: the controller's critical pairs and distances (its rows of the log, which are the true world's)
        self._sensed_pairs, self._sensed_distances = np.empty((0, 1), dtype=np.int64), np.empty((0, 1))
        # the true world's kernel compiled (once a machine) or loaded now, not in the timed loop
        logs = (np.zeros((1, state.nv)), np.empty((1, 1), dtype=np.int64), np.empty((1, 1)),
                np.empty((1, len(_loop.SCALARS))))  # fmt: skip
        _loop.true_rows(self._models[:2], self.true_pairs.geometry, self.true_pairs.work, self.true_pairs.still, logs,
                        self._true_kinematics, 0, 0, False)  # fmt: skip

    def steps(self, q: np.ndarray, dq: np.ndarray, start: int, stop: int, xd: np.ndarray, xd_dot: np.ndarray,
              xd_ddot: np.ndarray, Rd: np.ndarray | None, arrays: dict[str, np.ndarray], scalars: np.ndarray,
              terms: np.ndarray, *, motion: bool = True) -> tuple[int, int]:  # fmt: skip
        """:meth:`FusedLoop.steps` among the sensed obstacles, then the true world of the rows done into the log;
        (:data:`~pinavoid.sim._loop.WIDEN`, row) when the true world has more critical points than the log's columns
        (``q``, ``dq`` put back to that row's, its ``n_critical`` the count)."""
        rows = terms.shape[0]
        if not motion or stop <= start:  # (the warm-up's call)
            return super().steps(q, dq, start, stop, xd, xd_dot, xd_ddot, Rd, arrays, scalars, terms, motion=motion)
        pairs = arrays["critical_pairs"]
        if self._sensed_pairs.shape[0] < rows or self._sensed_pairs.shape[1] < pairs.shape[1]:
            self._widen_sensed(rows, pairs.shape[1])
        sensed = dict(arrays)  # the controller's critical points go to its own rows, not the log's
        row = start
        while True:
            sensed["critical_pairs"], sensed["critical_distances"] = self._sensed_pairs, self._sensed_distances
            status, row = super().steps(q, dq, row, stop, xd, xd_dot, xd_ddot, Rd, sensed, scalars, terms)
            if status != _loop.WIDEN:
                break
            self._widen_sensed(rows, max(int(scalars[row, _loop.N_CRITICAL]), 2 * self._sensed_pairs.shape[1]))
        end = row + 1 if status == _loop.STATE else row
        true_status, true_row, count = self._true_world(arrays, scalars, start, end, rows)
        if true_status == _loop.WIDEN:
            q[:], dq[:] = arrays["q"][true_row], arrays["dq"][true_row]  # that row's state: the step again
            scalars[true_row, _loop.N_CRITICAL] = count
            return int(_loop.WIDEN), int(true_row)
        return status, row

    def _widen_sensed(self, rows: int, columns: int) -> None:
        """The controller's rows of critical points, at least ``rows`` × ``columns``."""
        rows, columns = max(rows, self._sensed_pairs.shape[0]), max(columns, self._sensed_pairs.shape[1])
        self._sensed_pairs = np.full((rows, columns), -1, dtype=np.int64)
        self._sensed_distances = np.full((rows, columns), np.nan)

    def _true_world(self, arrays: dict[str, np.ndarray], scalars: np.ndarray, start: int, stop: int,
                    rows: int) -> tuple[int, int, int]:  # fmt: skip
        """Rows ``start`` .. ``stop − 1`` of the log's true world (:func:`pinavoid.sim._loop.true_rows`), coal's
        pairs computed between calls; its (status, row, count)."""
        if stop <= start:
            return int(_loop.OK), start, 0
        true = self.true_pairs
        movers = true.run_movers(arrays["t"], start, stop, rows) if true.moving.size else true.still
        logs = (arrays["q"], arrays["critical_pairs"], arrays["critical_distances"], scalars)
        row, resume = start, False
        while True:
            status, row, count = _loop.true_rows(self._models[:2], true.geometry, true.work, movers, logs,
                                                 self._true_kinematics, row, stop, resume)  # fmt: skip
            if status != _loop.COAL_PAIRS:
                return int(status), int(row), int(count)
            true.coal()
            resume = True
