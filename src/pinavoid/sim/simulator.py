"""The closed loop: state update, distances, controller, plant, one row of the result per control step."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np

from .._jit import warm_up
from ..control import AvoidanceController, ControlOutput, PriorityController
from ..distance import PAIR_KINDS, Distances, Proximity, Sensor
from ..errors import ConfigError, SimulationDiverged
from ..state import RobotState
from ..tasks import PoseTrajectory, SplinePath, Target
from .plant import Plant
from .result import ARRAYS, Result

#: rows of the (6, nv) buffer the controller writes its torque terms and ė_n into
_TERM_ROWS = ("tau", "tau_task", "tau_null", "tau_obstacle", "tau_bias", "null_velocity_error")
#: the per-step scalars, logged as one row of a (steps, 11) block (each array is a column view of it)
_SCALARS = ("clearance", "self_clearance", "n_critical", "n_self_critical", "manipulability", "max_force",
            "max_avoid_speed", "min_singular_value", "task_damped", "kinetic_energy", "sensed_clearance")  # fmt: skip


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
        d = distances
        #: the true distances, when the controller's are sensed
        self.true_distances = None if self.sensor is None else Distances(d.robot, d.obstacles, d.Kprox, d.self_pairs,
                                                                         d.Kprox_self)  # fmt: skip
        #: the steps completed before an interrupted :meth:`run` (``status = "interrupted"``), else None
        self.partial_result: Result | None = None
        #: an external engine's loop drives the controller through its public step (None: pinavoid's own plant)
        self.runtime = AvoidanceController(controller, distances, state) if plant.external else None

    @property
    def task(self) -> Any:
        """The controller's main task."""
        return self.controller.task

    def log_bytes(self, n: int | None = None) -> int:
        """Bytes of the in-memory log of a run of ``n`` steps (default: :attr:`steps`): every array of
        :meth:`_allocate` and the controller's rows, 8 bytes a value."""
        n = self.steps if n is None else n
        task, nv = self.task, self.state.nv
        sizes = {"(nv,)": nv, "(m,)": task.m, "(p,)": task.p, "(o,)": task.m - task.p, "(K,)": self._critical_columns,
                 "(C,)": self.plant.normal_forces.size, "()": 1}  # fmt: skip
        per_step = sum(sizes[shape] for shape, _unit in ARRAYS.values()) + 6 * nv + len(_SCALARS)
        per_step += nv * (len(self.controller.null_terms) + len(self.controller.torque_terms))
        return 8 * n * per_step

    @property
    def _critical_columns(self) -> int:
        """Columns of the critical-point log at the start (it widens when a step has more)."""
        return min(self.distances.n_pairs, 8)

    def _allocate(self, n: int) -> dict[str, np.ndarray]:
        task = self.task
        nv, m, p, K = self.state.nv, task.m, task.p, self._critical_columns
        C = self.plant.normal_forces.size
        shapes = {"(nv,)": (nv,), "(m,)": (m,), "(p,)": (p,), "(o,)": (m - p,), "(K,)": (K,), "(C,)": (C,), "()": ()}
        arrays = {name: np.full((n, *shapes[shape]), np.nan) for name, (shape, _unit) in ARRAYS.items()}
        arrays["critical_pairs"] = np.full((n, K), -1, dtype=np.int64)
        if not C:
            arrays["penetration"][:] = 0.0
        for term in self.controller.null_terms:
            arrays[f"phi_dot_{term.name}"] = np.full((n, nv), np.nan)
        for torque_term in self.controller.torque_terms:
            arrays[f"tau_o_{torque_term.name}"] = np.full((n, nv), np.nan)
        return arrays

    def run(
        self,
        progress: Callable[[int, int], None] | None = None,
        progress_every: int = 250,
        observe: Callable[[int, float, np.ndarray], None] | None = None,
    ) -> Result:
        """Simulate and return the :class:`Result`.

        Args:
            progress: called as ``progress(done_steps, total_steps)`` every ``progress_every`` steps.
            observe: called as ``observe(step, t, q)`` before every step (a live viewer; it must not modify ``q``).

        Raises:
            SimulationDiverged: on a non-finite state or torque, a kinetic energy above ``max_kinetic_energy``,
                or a task frame no joint moves; its ``result`` holds every step completed before.
            KeyboardInterrupt: passed through; :attr:`partial_result` then holds the steps completed before.
        """
        n, nv = self.steps, self.state.nv
        needed, available = self.log_bytes(n), _available_memory()
        if available is not None and needed > 0.8 * available:  # refused up front, never a MemoryError mid-way
            raise ConfigError("sim.duration", f"{n * self.dt:g} s at dt = {self.dt:g} s is {n} steps, whose log needs "
                              f"{needed / 2**30:.3g} GiB of memory; {available / 2**30:.3g} GiB are available: shorten "
                              "the run or raise control.dt")  # fmt: skip
        arrays = self._allocate(n)
        # the controller writes its torque terms and ė_n straight into these rows
        terms = np.full((n, 6, nv), np.nan)
        for i, name in enumerate(_TERM_ROWS):
            arrays[name] = terms[:, i]
        scalars = np.full((n, len(_SCALARS)), np.nan)
        for i, name in enumerate(_SCALARS):
            arrays[name] = scalars[:, i]
        # the target is known in advance: evaluate the whole reference at once
        arrays["t"][:] = np.arange(n) * self.dt
        reference = self.path.evaluate(arrays["t"])
        xd, xd_dot, xd_ddot, Rd = reference
        arrays["xd"][:], arrays["xd_dot"][:], arrays["xd_ddot"][:] = xd, xd_dot, xd_ddot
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
        sensor, true_distances, runtime = self.sensor, self.true_distances, self.runtime
        if true_distances is not None:
            true_distances.reset()
        k = 0
        self.partial_result = None
        self.distances.reset()  # the same run gives the same result, whatever was computed before
        self.controller.reset()
        if self.plant.world is not None:
            self.plant.world.reset()
        warm_up()  # numba's start-up is not part of the loop's wall time
        start = time.perf_counter()
        try:
            for k in range(n):
                t = k * dt
                if observe is not None:
                    observe(k, t, q)
                state.update(q, dq)
                energy = state.kinetic_energy()
                if not energy <= self.max_kinetic_energy:
                    raise SimulationDiverged(
                        f"simulation diverged at t = {t:.4f} s: kinetic energy {energy:.3g} J exceeds "
                        f"max_kinetic_energy = {self.max_kinetic_energy:g} J",
                        k,
                    )
                target = Target(xd[k], xd_dot[k], xd_ddot[k], None if Rd is None else Rd[k])
                try:
                    if runtime is not None:  # as a user's loop around an engine: only the controller's public step
                        runtime.step(t, q, dq, None if sensor is None else sensor.measure(t), target=target,
                                     out=terms[k])  # fmt: skip
                        out, proximity = cast(ControlOutput, runtime.last), cast(Proximity, runtime.proximity)
                        true = proximity if true_distances is None else true_distances.compute(state.data, t, q=q)
                    else:
                        if sensor is None:
                            proximity = true = self.distances.compute(state.data, t, q=q)
                        else:
                            proximity = self.distances.compute(state.data, t, sensor.measure(t), q)
                            true = true_distances.compute(state.data, t, q=q)  # type: ignore[union-attr]
                        out = controller.compute(t, state, proximity, target, terms[k])
                except np.linalg.LinAlgError:
                    raise SimulationDiverged(
                        f"simulation stopped at t = {t:.4f} s: no joint moves the task frame", k
                    ) from None
                diagnostics = out.diagnostics
                a_q[k], a_dq[k], a_x[k], a_phi[k] = q, dq, out.task.x, out.phi_dot
                critical = true.pair_index.size
                if critical:
                    if critical > a_pairs.shape[1]:  # more critical points than ever before: a wider log
                        a_pairs = _widen(arrays, "critical_pairs", critical)
                        a_critical = _widen(arrays, "critical_distances", critical)
                    a_pairs[k, :critical], a_critical[k, :critical] = true.pair_index, true.point_distances
                if p < out.task.e.size:
                    a_oe[k] = out.task.e[p:]
                n_obs = proximity.n_obstacle_points
                scalars[k] = (true.clearance, true.self_clearance, n_obs, proximity.n_points - n_obs,
                              diagnostics["manipulability"], diagnostics.get("max_force", 0.0),
                              diagnostics.get("max_avoid_speed", 0.0), diagnostics.get("min_singular_value", nan),
                              diagnostics["task_damped"], energy, proximity.clearance)  # fmt: skip
                for name, log in term_logs:
                    log[k] = out.terms[name].value
                if not math.isfinite(out.tau.sum()):
                    raise SimulationDiverged(f"simulation diverged at t = {t:.4f} s: non-finite joint torque", k)
                q, dq = self.plant.step(q, dq, out.tau, dt, t)
                if contact:
                    a_contact[k], a_depth[k] = self.plant.normal_forces, self.plant.penetration
                if not math.isfinite(q.sum() + dq.sum()):
                    raise SimulationDiverged(
                        f"simulation diverged at t = {t + dt:.4f} s: non-finite joint state", k + 1
                    )
                if progress is not None and (k + 1) % progress_every == 0:
                    progress(k + 1, n)
        except SimulationDiverged as exc:
            exc.result = self._result({name: a[: exc.step].copy() for name, a in arrays.items()}, start, "diverged",
                                      str(exc))  # fmt: skip
            raise
        except (KeyboardInterrupt, SystemExit, SystemError) as exc:
            # a signal that lands inside a compiled kernel surfaces as a SystemError chained to the interrupt
            cause = exc.__context__ if isinstance(exc, SystemError) else exc
            if not isinstance(cause, (KeyboardInterrupt, SystemExit)):
                raise
            # rows 0..k-1 are complete; keep them for the caller before letting the interrupt through
            self.partial_result = self._result({name: a[:k].copy() for name, a in arrays.items()}, start,
                                               "interrupted", f"interrupted at t = {k * dt:.4f} s")  # fmt: skip
            raise cause from None
        if progress is not None:
            progress(n, n)
        return self._result(arrays, start, "ok", None)

    def _result(self, arrays: dict[str, np.ndarray], start: float, status: str, error: str | None) -> Result:
        meta = dict(self.meta)
        meta.update(
            dt_s=self.dt,
            wall_time_s=time.perf_counter() - start,
            status=status,
            error=error,
            pairs=self.distances.pairs,
            pair_kinds=tuple(PAIR_KINDS[int(k)] for k in self.distances.kinds),
            Kprox_m=self.distances.Kprox,
            Kprox_self_m=self.distances.Kprox_self,
            terms=self.controller.term_names,
        )
        return Result(arrays, meta)


def _widen(arrays: dict[str, np.ndarray], name: str, columns: int) -> np.ndarray:
    """Replace ``arrays[name]`` (n, K) by a copy with at least ``columns`` columns (doubling), padded as it was."""
    old = arrays[name]
    wide = np.full((old.shape[0], max(columns, 2 * old.shape[1])), -1 if old.dtype.kind == "i" else np.nan,
                   dtype=old.dtype)  # fmt: skip
    wide[:, : old.shape[1]] = old
    arrays[name] = wide
    return wide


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
