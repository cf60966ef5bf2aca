"""The closed loop: state update, distances, controller, plant, one row of the result per control step."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, cast

import numpy as np

from .._jit import compile_done, warm_up
from ..control import AvoidanceController, ControlOutput, PriorityController
from ..distance import PAIR_KINDS, SELF, Distances, Proximity, Sensor
from ..errors import ConfigError, SimulationDiverged
from ..provenance import build_info
from ..safety import SafetyFilter, SafetyOutput
from ..state import RobotState
from ..tasks import PoseTrajectory, SplinePath, Target
from ._loop import ENERGY, KINETIC_ENERGY, N_CRITICAL, SCALARS, SINGULAR, STATE, TORQUE, WIDEN
from .filtered import filtered_step
from .fused import fused_loop
from .plant import Plant
from .result import ARRAYS, SAFETY_ARRAYS, Result, RunningMetrics, StreamedLog, empty_slot, widen_columns

#: rows of the (6, nv) buffer the controller writes its torque terms and ė_n into
_TERM_ROWS = ("tau", "tau_task", "tau_null", "tau_obstacle", "tau_bias", "null_velocity_error")
#: the per-step scalars, logged as one row of a (steps, 11) block (each array is a column view of it): the compiled
#: loop's, which writes them by their columns
_SCALARS = SCALARS
#: steps per call of the compiled loop at most (a Ctrl-C waits for its end: ~5–50 ms)
_BLOCK = 256
#: disk a streamed run leaves free beyond its log's 5 % margin [bytes] (packing a short log into trajectory.npz, plots)
_DISK_RESERVE = 320 * 2**20


class Simulation:
    """A closed-loop run: a controller driving a plant along a reference among obstacles.

    Args:
        state: the controller's robot state.
        distances: the scene's collision pairs.
        controller: the controller of Eq. 15 (its task and terms).
        plant: the simulated robot.
        path: the task's reference trajectory.
        q0: initial joint positions [rad], shape (nv,); the robot starts at rest.
        dt: control period [s]; τ is held over each period.
        duration: simulated time [s].
        max_kinetic_energy: a run whose kinetic energy exceeds this [J] is stopped as diverged.
        meta: extra metadata copied into the :class:`Result` (scenario name, strategy, limits, ...).
        sensor: how the controller senses the obstacles (:class:`~pinavoid.distance.Sensor`); None or a perfect
            one: as they are. The logged clearances and distances are always the true ones.
        log_every: the log keeps every ``log_every``-th step (steps 0, N, 2N, ...); the metrics are those of every
            step whatever it keeps.
        chunk_steps: steps per block of a decimated or streamed run's log (the buffer the loop fills; each full
            block goes to the metrics and to the log at once).
        safety: the safety filter (:mod:`pinavoid.safety`), a stage after Eq. 15 at every step (the per-step loop);
            None: none. The log's ``tau`` is then the torque commanded, ``tau_safety`` the filter's correction.
    """

    def __init__(
        self,
        state: RobotState,
        distances: Distances,
        controller: PriorityController,
        plant: Plant,
        path: SplinePath | PoseTrajectory,
        q0: np.ndarray,
        *,
        dt: float,
        duration: float,
        max_kinetic_energy: float = 1e5,
        meta: dict | None = None,
        sensor: Sensor | None = None,
        log_every: int = 1,
        chunk_steps: int = 4096,
        safety: SafetyFilter | None = None,
    ) -> None:
        self.state = state
        self.distances = distances
        self.controller = controller
        self.plant = plant
        self.path = path
        self.q0 = np.asarray(q0, dtype=float)
        self.dt = float(dt)
        self.steps = round(duration / dt)
        self.max_kinetic_energy = float(max_kinetic_energy)
        self.meta = dict(meta or {})
        self.sensor = sensor if sensor is not None and not sensor.perfect else None
        if isinstance(log_every, bool) or not isinstance(log_every, int) or log_every < 1:
            raise ConfigError("sim.log_every", f"must be an integer >= 1, got {log_every!r}")
        self.log_every = log_every
        self.chunk_steps = max(1, int(chunk_steps))
        self.safety = safety
        d = distances
        #: the true distances, when the controller's are sensed
        self.true_distances = None if self.sensor is None else Distances(d.robot, d.obstacles, d.Kprox, d.self_pairs,
                                                                         d.Kprox_self)  # fmt: skip
        #: the steps completed before an interrupted :meth:`run` (``status = "interrupted"``), else None
        self.partial_result: Result | None = None
        #: how the last :meth:`run` stepped: ``compiled`` (:mod:`pinavoid.sim.fused`) or ``per-step``, and why not
        #: compiled ("" when it was)
        self._loop, self._loop_reason = "per-step", ""
        #: an external engine's loop drives the controller through its public step (None: pinavoid's own plant)
        self.runtime = AvoidanceController(controller, distances, state, safety=safety) if plant.external else None

    @property
    def task(self) -> Any:
        """The controller's main task."""
        return self.controller.task

    def log_bytes(self, n: int | None = None) -> int:
        """Bytes of the in-memory log of a run of ``n`` steps (default: :attr:`steps`): every array of
        :meth:`_allocate` and the controller's rows, 8 bytes a value."""
        n = self.steps if n is None else n
        return n * (self.row_bytes() + 8 * (6 * self.state.nv + len(_SCALARS)))

    def row_bytes(self) -> int:
        """Bytes of one row of the log as stored (every array, 8 bytes a value, the critical points at the log's
        starting width): what a streamed run writes per logged step."""
        shapes, nv = self._row_shapes(), self.state.nv
        values = sum(math.prod(shapes[shape]) for shape, _unit in ARRAYS.values())
        if self.safety is not None:
            values += sum(math.prod(shapes[shape]) for shape, _unit in SAFETY_ARRAYS.values())
        return 8 * (values + nv * (len(self.controller.null_terms) + len(self.controller.torque_terms)))

    def check_log(self, log_dir: str | Path | None = None) -> None:
        """Refuse up front (:class:`ConfigError` naming ``sim.duration``, never a MemoryError or a full disk mid-way)
        a run whose log cannot fit: in memory (all of it without ``log_dir``; a streamed run holds one block), and
        with ``log_dir`` on its disk (``shutil.disk_usage`` of its nearest existing folder, the log plus 5 % and
        320 MiB for packing and plots)."""
        n, every = self.steps, self.log_every
        kept = -(-n // every)  # steps 0, N, 2N, ...
        steps = f"{n} steps" if every == 1 else f"{n} steps ({kept} logged, sim.log_every = {every})"
        if log_dir is None and every == 1:
            needed = self.log_bytes(n)
        else:
            needed = self.log_bytes(min(self.chunk_steps, n)) + (0 if log_dir is not None else kept * self.row_bytes())
        available = _available_memory()
        if available is not None and needed > 0.8 * available:
            raise ConfigError("sim.duration", f"{n * self.dt:g} s at dt = {self.dt:g} s is {steps}, whose log needs "
                              f"{needed / 2**30:.3g} GiB of memory; {available / 2**30:.3g} GiB are available: shorten "
                              "the run or raise control.dt")  # fmt: skip
        if log_dir is not None:
            disk = kept * self.row_bytes()
            where = Path(log_dir).absolute()
            while not where.exists() and where != where.parent:
                where = where.parent
            free = shutil.disk_usage(where).free
            if disk + disk // 20 + _DISK_RESERVE > free:
                raise ConfigError("sim.duration", f"{n * self.dt:g} s at dt = {self.dt:g} s is {steps}, whose log "
                                  f"needs {disk / 2**30:.3g} GiB of disk in {where}; {free / 2**30:.3g} GiB are free: "
                                  "shorten the run, raise sim.log_every or write it elsewhere")  # fmt: skip

    @property
    def _critical_columns(self) -> int:
        """Columns of the critical-point log at the start (it widens when a step has more)."""
        return min(self.distances.n_pairs, 8)

    def _row_shapes(self) -> dict[str, tuple[int, ...]]:
        """The shape of one row of each kind of :data:`~pinavoid.sim.result.ARRAYS` array, by its label."""
        task, K = self.task, self._critical_columns
        nv, m, p, C = self.state.nv, task.m, task.p, self.plant.normal_forces.size
        G = self.state.robot.collision_model.ngeoms  # the robot's collision geometries (safety_barriers)
        return {"(nv,)": (nv,), "(m,)": (m,), "(p,)": (p,), "(o,)": (m - p,), "(K,)": (K,), "(C,)": (C,), "(G,)": (G,),
                "()": ()}  # fmt: skip

    def _allocate(self, n: int) -> dict[str, np.ndarray]:
        shapes, nv, K, C = self._row_shapes(), self.state.nv, self._critical_columns, self.plant.normal_forces.size
        arrays = {name: np.full((n, *shapes[shape]), np.nan) for name, (shape, _unit) in ARRAYS.items()}
        arrays["critical_pairs"] = np.full((n, K), -1, dtype=np.int64)
        if not C:
            arrays["penetration"][:] = 0.0
        for term in self.controller.null_terms:
            arrays[f"phi_dot_{term.name}"] = np.full((n, nv), np.nan)
        for torque_term in self.controller.torque_terms:
            arrays[f"tau_o_{torque_term.name}"] = np.full((n, nv), np.nan)
        if self.safety is not None:
            for name, (shape, _unit) in SAFETY_ARRAYS.items():
                arrays[name] = np.full((n, *shapes[shape]), np.nan)
        return arrays

    def run(
        self,
        progress: Callable[[int, int], None] | None = None,
        progress_every: int = 250,
        observe: Callable[[int, float, np.ndarray], None] | None = None,
        *,
        log_dir: str | Path | None = None,
    ) -> Result:
        """Simulate and return the :class:`Result`.

        Without ``log_dir`` and with ``log_every = 1`` the whole log is in memory, one row per step. Otherwise the
        loop fills a buffer of :attr:`chunk_steps` steps; each full buffer goes to the metrics (every step) and its
        every ``log_every``-th step to the log: in memory, or with ``log_dir`` to that folder's files
        (:class:`~pinavoid.sim.result.StreamedLog`: memory stays flat however long the run, and the Result's arrays
        are memory maps of the files). The metrics are the same bits either way.

        Args:
            progress: called as ``progress(done_steps, total_steps)`` every ``progress_every`` steps.
            observe: called as ``observe(step, t, q)`` before every step (a live viewer; it must not modify ``q``);
                one with a ``period`` [s] attribute (:class:`~pinavoid.viz.LiveView`'s frames) only before the steps
                at multiples of it, so that the compiled loop can run the steps between, in blocks ending at frames.
            log_dir: stream the log to this folder (created; an earlier log there is replaced).

        Raises:
            ConfigError: the log cannot fit in memory or on ``log_dir``'s disk (:meth:`check_log`), before any work.
            SimulationDiverged: on a non-finite state or torque, a kinetic energy above ``max_kinetic_energy``,
                or a task frame no joint moves; its ``result`` holds every step completed before (a streamed run's
                flushed, its ``meta.json`` saying ``diverged``).
            KeyboardInterrupt: passed through; :attr:`partial_result` then holds the steps completed before.
        """
        n, nv = self.steps, self.state.nv
        self.check_log(log_dir)
        chunked = log_dir is not None or self.log_every > 1
        B = min(self.chunk_steps, n) if chunked else n  # rows of the buffer the loop fills
        arrays = self._allocate(B)
        # the controller writes its torque terms and ė_n straight into these rows
        terms = np.full((B, 6, nv), np.nan)
        for i, name in enumerate(_TERM_ROWS):
            arrays[name] = terms[:, i]
        scalars = np.full((B, len(_SCALARS)), np.nan)
        for i, name in enumerate(_SCALARS):
            arrays[name] = scalars[:, i]
        # the target is known in advance: evaluate the reference of a whole buffer at once
        xd, xd_dot, xd_ddot, Rd = self._reference(arrays, 0, B)
        chunks = None
        if chunked:
            meta = self._meta(None, "running", None)
            sink: StreamedLog | _MemoryLog = (
                StreamedLog(log_dir, arrays, meta) if log_dir is not None
                else _MemoryLog(self._allocate(-(-n // self.log_every)))
            )  # fmt: skip
            chunks = _Chunks(arrays, RunningMetrics(meta, arrays), sink, self.log_every, self.plant.normal_forces.size)
        base = 0  # the step of the buffer's row 0
        term_logs = [(name, arrays[f"phi_dot_{name}"]) for name in (t.name for t in self.controller.null_terms)]
        term_logs += [(name, arrays[f"tau_o_{name}"]) for name in (t.name for t in self.controller.torque_terms)]
        a_q, a_dq, a_x, a_oe = arrays["q"], arrays["dq"], arrays["x"], arrays["orientation_error"]
        a_pairs, a_critical, a_phi = arrays["critical_pairs"], arrays["critical_distances"], arrays["phi_dot"]
        a_contact, a_depth = arrays["contact_force"], arrays["penetration"]
        contact = self.plant.normal_forces.size > 0
        nan = math.nan
        p = self.task.p
        q = self.q0.copy()
        dq = np.zeros(nv)
        state, dt, controller = self.state, self.dt, self.controller
        sensor, true_distances, runtime, safety = self.sensor, self.true_distances, self.runtime, self.safety
        pair_geometries = None if safety is None else _pair_geometries(self.distances)
        if true_distances is not None:
            true_distances.reset()
        k = done = 0  # the step under way, the steps complete
        self.partial_result = None
        self.distances.reset()  # the same run gives the same result, whatever was computed before
        self.controller.reset()
        if self.plant.world is not None:
            self.plant.world.reset()
        warm_up(lazy=True)  # a cold cache compiles now (two processes); the loop's wall time has no compilation
        # the compiled loop where the scene allows it (an observer of every step needs the per-step loop; one of
        # frames, every `period` simulated seconds, is called between blocks that end at them)
        period = getattr(observe, "period", None)
        frame = 0
        if isinstance(period, (int, float)) and period > 0:  # (LiveView's own spacing)
            frame = max(1, math.ceil((float(period) - 1e-12) / dt))
        every = observe is not None and not frame
        fused, why = fused_loop(self) if not every else (None, "every step is observed (an observe without a period)")
        if fused is None:  # the per-step loop's kernels loaded now, not in its timed loop (the compiled one's are)
            warm_up(dynamics=self.state.dynamics is not None or self.plant.dynamics is not None)
        filtered = filtered_step(self) if fused is None else None  # a filtered run: the compiled controller step
        if filtered is not None:
            why += " (each step the compiled controller step, then the filter)"
        self._loop, self._loop_reason = "per-step" if fused is None else "compiled", why
        compile_done()  # the compile notice's line, if one is open, ends before the progress bar

        def advance(k: int, j: int, t: float, q: np.ndarray, dq: np.ndarray,
                    tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
            """The plant's step k (row j) under ``tau``, the row's contact columns; a non-finite torque or state
            stops the run."""
            if not math.isfinite(tau.sum()):
                raise self._diverged(TORQUE, k)
            q, dq = self.plant.step(q, dq, tau, dt, t)
            if contact:
                a_contact[j], a_depth[j] = self.plant.normal_forces, self.plant.penetration
            if not math.isfinite(q.sum() + dq.sum()):
                raise self._diverged(STATE, k)
            return q, dq

        start = time.perf_counter()
        try:
            # blocks of steps in one compiled call each (the per-step loop below then has none left)
            while fused is not None and k < n:
                j = k - base
                if j == B:
                    with _deferred_signals():
                        cast(_Chunks, chunks).flush(k)
                    base, j = k, 0
                    xd, xd_dot, xd_ddot, Rd = self._reference(arrays, k, min(B, n - k))
                stop = min(n, base + B, k + _BLOCK)  # (a signal waits for the block's end: ≤ _BLOCK steps)
                if progress is not None:
                    stop = min(stop, (k // progress_every + 1) * progress_every)
                if frame:  # a frame before this step, and the block ends at the next one
                    if k % frame == 0:
                        cast(Callable, observe)(k, k * dt, q)
                    stop = min(stop, (k // frame + 1) * frame)
                with _deferred_signals():  # a Ctrl-C lands once the block's steps are counted
                    status, row = fused.steps(q, dq, j, j + stop - k, xd, xd_dot, xd_ddot, Rd, arrays, scalars,
                                              terms)  # fmt: skip
                    k = done = base + row
                if status == WIDEN:  # more critical points than ever before: a wider log, and the step again
                    widen_columns(arrays, "critical_pairs", int(scalars[row, N_CRITICAL]))
                    widen_columns(arrays, "critical_distances", int(scalars[row, N_CRITICAL]))
                elif status == ENERGY:
                    raise self._diverged(ENERGY, k, scalars[row, KINETIC_ENERGY])
                elif status in (SINGULAR, TORQUE):
                    raise self._diverged(status, k)
                elif status == STATE:
                    done = k + 1
                    raise self._diverged(STATE, k)
                elif progress is not None and k % progress_every == 0:
                    progress(k, n)
            for k in range(k, n):  # noqa: B020 (the steps the compiled loop left: none, or all of them)
                j = k - base
                if j == B:  # the buffer is full: its steps go to the metrics and the log before step k
                    with _deferred_signals():
                        cast(_Chunks, chunks).flush(k)
                    base, j = k, 0
                    xd, xd_dot, xd_ddot, Rd = self._reference(arrays, k, min(B, n - k))
                t = k * dt
                if observe is not None and (not frame or k % frame == 0):
                    observe(k, t, q)
                if filtered is not None:  # the compiled controller step, the filter, the log's row; then the plant
                    target = Target(xd[j], xd_dot[j], xd_ddot[j], None if Rd is None else Rd[j])
                    try:
                        commanded = filtered(t, q, dq, target, j, arrays, scalars, terms)
                    except np.linalg.LinAlgError:
                        raise self._diverged(SINGULAR, k) from None
                    a_pairs, a_critical = arrays["critical_pairs"], arrays["critical_distances"]  # (maybe widened)
                    energy = scalars[j, KINETIC_ENERGY]
                    if not energy <= self.max_kinetic_energy:
                        raise self._diverged(ENERGY, k, energy)
                    self._log_guard(commanded, j, arrays, cast(np.ndarray, pair_geometries))
                    q, dq = advance(k, j, t, q, dq, terms[j, 0])
                    done = k + 1
                    if progress is not None and (k + 1) % progress_every == 0:
                        progress(k + 1, n)
                    continue
                state.update(q, dq)
                energy = state.kinetic_energy()
                if not energy <= self.max_kinetic_energy:
                    raise self._diverged(ENERGY, k, energy)
                target = Target(xd[j], xd_dot[j], xd_ddot[j], None if Rd is None else Rd[j])
                try:
                    if runtime is not None:  # as a user's loop around an engine: only the controller's public step
                        runtime.step(t, q, dq, None if sensor is None else sensor.measure(t), target=target,
                                     out=terms[j])  # fmt: skip
                        out, proximity = cast(ControlOutput, runtime.last), cast(Proximity, runtime.proximity)
                        true = proximity if true_distances is None else true_distances.compute(state.data, t, q=q)
                        guard = runtime.last_safety
                    else:
                        if sensor is None:
                            proximity = true = self.distances.compute(state.data, t, q=q)
                        else:
                            proximity = self.distances.compute(state.data, t, sensor.measure(t), q)
                            true = true_distances.compute(state.data, t, q=q)  # type: ignore[union-attr]
                        out = controller.compute(t, state, proximity, target, terms[j])
                        # the safety filter: a stage after Eq. 15, out.tau (the log's row) becomes what is commanded
                        guard = None if safety is None else safety.apply(state, out, proximity)
                except np.linalg.LinAlgError:
                    raise self._diverged(SINGULAR, k) from None
                if guard is not None:
                    self._log_guard(guard, j, arrays, cast(np.ndarray, pair_geometries))
                diagnostics = out.diagnostics
                a_q[j], a_dq[j], a_x[j], a_phi[j] = q, dq, out.task.x, out.phi_dot
                critical = true.pair_index.size
                if critical:
                    if critical > a_pairs.shape[1]:  # more critical points than ever before: a wider log
                        a_pairs = widen_columns(arrays, "critical_pairs", critical)
                        a_critical = widen_columns(arrays, "critical_distances", critical)
                    a_pairs[j, :critical], a_critical[j, :critical] = true.pair_index, true.point_distances
                if p < out.task.e.size:
                    a_oe[j] = out.task.e[p:]
                n_obs = proximity.n_obstacle_points
                scalars[j] = (
                    true.clearance,
                    true.self_clearance,
                    n_obs,
                    proximity.n_points - n_obs,
                    diagnostics["manipulability"],
                    diagnostics.get("max_force", 0.0),
                    diagnostics.get("max_avoid_speed", 0.0),
                    diagnostics.get("min_singular_value", nan),
                    diagnostics["task_damped"],
                    energy,
                    proximity.clearance,
                )  # fmt: skip (SCALARS' order)
                for name, log in term_logs:
                    log[j] = out.terms[name].value
                q, dq = advance(k, j, t, q, dq, out.tau)
                done = k + 1
                if progress is not None and (k + 1) % progress_every == 0:
                    progress(k + 1, n)
        except SimulationDiverged as exc:
            if chunks is not None:
                exc.result = self._finish(chunks, exc.step, start, "diverged", str(exc))
                raise
            exc.result = self._result({name: a[: exc.step].copy() for name, a in arrays.items()}, start, "diverged",
                                      str(exc))  # fmt: skip
            raise
        except (KeyboardInterrupt, SystemExit, SystemError) as exc:
            # a signal that lands inside a compiled kernel surfaces as a SystemError chained to the interrupt (twice
            # when it lands in numba's unpickling of a constant)
            cause: BaseException | None = exc
            while isinstance(cause, SystemError):
                cause = cause.__cause__ or cause.__context__
            if not isinstance(cause, (KeyboardInterrupt, SystemExit)):
                raise
            # rows 0..done-1 are complete; keep them for the caller before letting the interrupt through
            error = f"interrupted at t = {done * dt:.4f} s"
            if chunks is not None:
                self.partial_result = self._finish(chunks, done, start, "interrupted", error)
            else:
                self.partial_result = self._result({name: a[:done].copy() for name, a in arrays.items()}, start,
                                                   "interrupted", error)  # fmt: skip
            raise cause from None
        else:
            if progress is not None:
                progress(n, n)
            if chunks is not None:
                return self._finish(chunks, n, start, "ok", None)
        finally:
            if chunks is not None:  # on any error too: the log stays as flushed
                chunks.sink.close()
        return self._result(arrays, start, "ok", None)

    @staticmethod
    def _log_guard(guard: SafetyOutput, j: int, arrays: dict[str, np.ndarray], pair_geometries: np.ndarray) -> None:
        """Row ``j`` of the safety filter's arrays from its output ``guard``."""
        arrays["tau_safety"][j], arrays["safety_rows"][j] = guard.correction, guard.active_rows
        arrays["safety_slack"][j] = max(guard.barrier_slack, guard.joint_slack)
        barriers = arrays["safety_barriers"][j]
        barriers[:] = 0.0
        if guard.active_rows and guard.barriers.b.size:
            barriers[_binding_geometries(guard, pair_geometries)] = 1.0

    def _diverged(self, status: int, k: int, energy: float = math.nan) -> SimulationDiverged:
        """The error of step ``k`` stopping a run for ``status`` (the compiled loop's: ENERGY — the kinetic energy
        ``energy`` above its bound —, SINGULAR, TORQUE; STATE: its state after the step is not finite, the step
        itself kept), as either loop raises it."""
        t = k * self.dt
        if status == ENERGY:
            return SimulationDiverged(f"simulation diverged at t = {t:.4f} s: kinetic energy {energy:.3g} J exceeds "
                                      f"max_kinetic_energy = {self.max_kinetic_energy:g} J", k)  # fmt: skip
        if status == SINGULAR:
            return SimulationDiverged(f"simulation stopped at t = {t:.4f} s: no joint moves the task frame", k)
        if status == TORQUE:
            return SimulationDiverged(f"simulation diverged at t = {t:.4f} s: non-finite joint torque", k)
        return SimulationDiverged(f"simulation diverged at t = {t + self.dt:.4f} s: non-finite joint state", k + 1)

    def _reference(self, arrays: dict[str, np.ndarray], base: int, rows: int) -> tuple:
        """Times and reference of steps ``base`` .. ``base + rows - 1`` into the buffer's first rows; the reference
        (x_d, ẋ_d, ẍ_d, R_d), fresh arrays (a target handed to the controller is never overwritten)."""
        t = np.arange(base, base + rows) * self.dt
        arrays["t"][:rows] = t
        xd, xd_dot, xd_ddot, Rd = self.path.evaluate(t)
        arrays["xd"][:rows], arrays["xd_dot"][:rows], arrays["xd_ddot"][:rows] = xd, xd_dot, xd_ddot
        return xd, xd_dot, xd_ddot, Rd

    def _meta(self, start: float | None, status: str, error: str | None) -> dict[str, Any]:
        meta = dict(self.meta)
        meta.update(
            dt_s=self.dt,
            wall_time_s=None if start is None else time.perf_counter() - start,
            status=status,
            error=error,
            pairs=self.distances.pairs,
            pair_kinds=tuple(PAIR_KINDS[int(k)] for k in self.distances.kinds),
            Kprox_m=self.distances.Kprox,
            Kprox_self_m=self.distances.Kprox_self,
            terms=self.controller.term_names,
            log_every=self.log_every,
            loop=self._loop,
            loop_reason=self._loop_reason,
            build=build_info(),
        )
        if self.safety is not None:  # the columns of safety_barriers
            meta["geometries"] = [g.name for g in self.state.robot.collision_model.geometryObjects]
        return meta

    def _result(self, arrays: dict[str, np.ndarray], start: float, status: str, error: str | None) -> Result:
        return Result(arrays, self._meta(start, status, error))

    def _finish(self, chunks: _Chunks, stop: int, start: float, status: str, error: str | None) -> Result:
        """The steps up to ``stop`` (excluded) flushed, the log closed with ``status``: the run's Result."""
        with _deferred_signals():
            chunks.flush(stop)
            meta = self._meta(start, status, error)
            return chunks.sink.finish(meta, chunks.metrics.metrics(meta))


class _MemoryLog:
    """The logged rows of a decimated run, in memory: ``arrays`` have a row for every step kept."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = arrays
        self.rows = 0

    def append(self, block: Mapping[str, np.ndarray]) -> None:
        rows, start = block["t"].shape[0], self.rows
        for name, a in block.items():
            log = self.arrays[name]
            if a.ndim == 2:
                if a.shape[1] > log.shape[1]:
                    log = widen_columns(self.arrays, name, a.shape[1])
                log[start : start + rows, : a.shape[1]] = a
            else:
                log[start : start + rows] = a
        self.rows += rows

    def close(self) -> None:
        pass

    def finish(self, meta: dict[str, Any], metrics: dict[str, Any]) -> Result:
        return Result({name: a[: self.rows] for name, a in self.arrays.items()}, meta, metrics)


class _Chunks:
    """A decimated or streamed run's buffer (``arrays``, the rows the loop fills): :meth:`flush` hands its steps to
    the metrics of every step and every ``every``-th step to the log (``sink``), then clears it for the next."""

    def __init__(self, arrays: dict[str, np.ndarray], metrics: RunningMetrics, sink: StreamedLog | _MemoryLog,
                 every: int, contacts: int) -> None:  # fmt: skip
        self.arrays, self.metrics, self.sink, self.every = arrays, metrics, sink, every
        self.zero_penetration = contacts == 0
        self.base = 0  # the step of the buffer's row 0

    def flush(self, stop: int) -> None:
        """Steps ``base`` .. ``stop - 1`` (the buffer's first rows) to the metrics and the log."""
        rows = stop - self.base
        if rows > 0:
            block = {name: a[:rows] for name, a in self.arrays.items()}
            self.metrics.update(block)
            first = -self.base % self.every  # the buffer's first row whose step is a multiple of `every`
            if first < rows:
                self.sink.append({name: a[first : rows : self.every] for name, a in block.items()})
            for name, a in self.arrays.items():  # as allocated: the next steps' rows start empty
                a.fill(0.0 if name == "penetration" and self.zero_penetration else empty_slot(a.dtype))
        self.base = stop


@contextlib.contextmanager
def _deferred_signals() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block is done, then deliver them: a Ctrl-C lands after a block of
    the log is written and counted, never half-way (in the main thread; elsewhere signals raise nothing anyway)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: object) -> None:
        pending.append(signum)

    held = {}
    try:
        for name in ("SIGINT", "SIGTERM", "SIGHUP"):
            number = getattr(signal, name, None)
            if number is not None and signal.getsignal(number) is not None:
                held[number] = signal.signal(number, hold)
        yield
    finally:
        for number, handler in held.items():
            signal.signal(number, handler)
        for number in dict.fromkeys(pending):
            signal.raise_signal(number)


def _pair_geometries(distances: Distances) -> np.ndarray:
    """The robot collision geometries (ids) of every pair, shape (n_pairs, 2): the link of a robot–obstacle pair and
    −1, both links of a robot–robot pair."""
    model = distances.robot.collision_model
    ids = [(model.getGeometryId(first), model.getGeometryId(second) if kind == SELF else -1)
           for (first, second), kind in zip(distances.pairs, distances.kinds.tolist(), strict=True)]  # fmt: skip
    return np.array(ids, dtype=np.int64).reshape(len(ids), 2)


def _binding_geometries(guard: SafetyOutput, pair_geometries: np.ndarray) -> np.ndarray:
    """The robot collision geometries of the barrier rows that bind in the filter's solution (A q̈ ≤ b to 1e-6
    relative: at equality, or relaxed)."""
    rows = guard.barriers
    binding = rows.A @ guard.ddq <= rows.b + 1e-6 * (1.0 + np.abs(rows.b))
    ids = pair_geometries[rows.pairs[binding]].ravel()
    return ids[ids >= 0]


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``; else the physical memory), or None
    when the system does not say."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None
