"""The closed loop: state update, distances, controller, plant, one row of the result per control step."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .._kernels import warm_up
from ..control import PriorityController
from ..distance import ObstacleDistances
from ..errors import SimulationDiverged
from ..state import RobotState
from ..tasks import SplinePath
from .plant import Plant
from .result import ARRAYS, Result


class Simulation:
    """A closed-loop run: a controller driving a plant along a path among obstacles.

    Args:
        state: the controller's state (robot, task frame and rows).
        distances: link–obstacle distances of the scene.
        controller: the controller of Eq. 15.
        plant: the simulated robot.
        path: desired task trajectory.
        q0: initial joint positions [rad], shape (nv,); the robot starts at rest.
        dt: control period [s]; τ is held over each period.
        duration: simulated time [s].
        max_kinetic_energy: a run whose kinetic energy exceeds this [J] is stopped as diverged.
        meta: extra metadata copied into the :class:`Result` (scenario name, strategy, ...).
    """

    def __init__(
        self,
        state: RobotState,
        distances: ObstacleDistances,
        controller: PriorityController,
        plant: Plant,
        path: SplinePath,
        q0: np.ndarray,
        *,
        dt: float,
        duration: float,
        max_kinetic_energy: float = 1e5,
        meta: dict | None = None,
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
        #: the steps completed before an interrupted :meth:`run` (``status = "interrupted"``), else None
        self.partial_result: Result | None = None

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
                or a singular task Jacobian; its ``result`` holds every step completed before.
            KeyboardInterrupt: passed through; :attr:`partial_result` then holds the steps completed before.
        """
        n, nv, m, P = self.steps, self.state.nv, self.state.m, self.distances.n_pairs
        shapes = {"(nv,)": (nv,), "(m,)": (m,), "(P,)": (P,), "()": ()}
        arrays = {name: np.full((n, *shapes[shape]), np.nan) for name, (shape, _unit) in ARRAYS.items()}
        # the controller writes its torque terms and ė_n straight into these rows
        terms = np.full((n, 6, nv), np.nan)
        for i, name in enumerate(("tau", "tau_task", "tau_null", "tau_obstacle", "tau_bias", "null_velocity_error")):
            arrays[name] = terms[:, i]
        # the target is known in advance: evaluate the whole path at once
        arrays["t"][:] = np.arange(n) * self.dt
        xd, xd_dot, xd_ddot = self.path.evaluate(arrays["t"])
        arrays["xd"][:], arrays["xd_dot"][:], arrays["xd_ddot"][:] = xd, xd_dot, xd_ddot
        logged = (arrays["q"], arrays["dq"], arrays["x"], arrays["clearance"], arrays["distances"],
                  arrays["manipulability"], arrays["n_critical"], arrays["max_force"], arrays["phi_dot"],
                  arrays["kinetic_energy"], arrays["max_avoid_speed"], arrays["min_singular_value"])  # fmt: skip
        q = self.q0.copy()
        dq = np.zeros(nv)
        state, dt = self.state, self.dt
        k = 0
        self.partial_result = None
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
                query = self.distances.compute(state.data)
                try:
                    out = self.controller.compute(state, (xd[k], xd_dot[k], xd_ddot[k]), query, terms[k])
                except np.linalg.LinAlgError:
                    raise SimulationDiverged(
                        f"simulation stopped at t = {t:.4f} s: the task Jacobian is singular", k
                    ) from None
                row = (q, dq, state.x, query.clearance, query.distances, out.manipulability, query.n_points,
                       out.max_force, out.phi_dot, energy, out.max_speed, out.min_singular_value)  # fmt: skip
                for array, value in zip(logged, row, strict=True):
                    array[k] = value
                if not math.isfinite(out.tau.sum()):
                    raise SimulationDiverged(f"simulation diverged at t = {t:.4f} s: non-finite joint torque", k)
                q, dq = self.plant.step(q, dq, out.tau, dt)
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
            Kprox_m=self.distances.Kprox,
        )
        return Result(arrays, meta)
