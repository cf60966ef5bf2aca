"""The controller for your own control loop: one call per control period, no simulator.

    controller = AvoidanceController.from_scenario(load_scenario("panda-pole"))
    while running:                                   # e.g. a real robot's 1 kHz loop
        q, dq = read_joints()
        tau = controller.step(t, q, dq, obstacles)   # the obstacles as sensed, or None: the scenario's own
        send_torques(tau)

``obstacles`` holds one entry per obstacle of the scenario, in its order: an
:class:`~pinavoid.distance.ObstacleState` (pose and twist), a ``pin.SE3`` or a 4×4 pose (at rest), or for a point
cloud (``shape = "points"``) its points as sensed, an (N, 3) array in the world frame [m] (a fresh cloud each call
is clustered anew, ~15 ms for 10,000 points; pass the same array object again while the camera has no new frame).
The robot's state, the distances and every term are recomputed from (t, q, q̇) at each call; :attr:`last` keeps the
step's :class:`~pinavoid.control.ControlOutput`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .._jit import compile_done
from ..distance import Distances, ObstacleState, Points, Proximity
from ..errors import ConfigError
from ..safety import SafetyFilter, SafetyOutput
from ..state import RobotState
from ..tasks import Target
from .controller import ControlOutput, PriorityController


def _state(entry: Any, where: str, obstacle: Any = None) -> ObstacleState:
    if isinstance(entry, ObstacleState):
        return entry
    if isinstance(obstacle, Points) and not isinstance(entry, pin.SE3):
        points = np.asarray(entry, dtype=float)
        if points.ndim == 2 and points.shape[1] == 3:  # the cloud as sensed, world frame
            if len(points) == 0 or not np.all(np.isfinite(points)):
                raise ConfigError(where, f"a sensed cloud must hold finite points, got {len(points)} points")
            return ObstacleState(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), points)
    if isinstance(entry, pin.SE3):
        return ObstacleState(entry.translation.copy(), entry.rotation.copy(), np.zeros(3), np.zeros(3))
    pose = np.asarray(entry, dtype=float)
    if pose.shape == (4, 4):
        return ObstacleState(pose[:3, 3].copy(), pose[:3, :3].copy(), np.zeros(3), np.zeros(3))
    cloud = " or, for a point cloud, an N×3 array of its points" if isinstance(obstacle, Points) else ""
    raise ConfigError(where, f"expected an ObstacleState, a pin.SE3 or a 4x4 pose{cloud}, got {type(entry).__name__} "
                      f"of shape {np.shape(entry)}")  # fmt: skip


def _finite(q: np.ndarray, dq: np.ndarray) -> bool:
    """Whether every entry of ``q`` and ``dq`` is finite: their sum is (a NaN or an infinity makes it NaN or
    infinite), else entry by entry (finite values whose sum overflows are finite)."""
    return math.isfinite(q.sum() + dq.sum()) or bool(np.isfinite(q).all() and np.isfinite(dq).all())


class AvoidanceController:
    """A scenario's controller (task, terms, distances) as one call per control period.

    Args:
        controller: the Eq. 15 controller (its task and terms).
        distances: the collision pairs it watches.
        state: the robot state it updates (default: its own).
        compiled: step in one compiled call (:mod:`pinavoid.control.compiled`: the state's terms, the compiled
            distances, the term table and Eq. 15) when the state has the compiled dynamics (``sim.dynamics =
            "compiled"``) and the controller's terms and shapes have kernels
            (:func:`pinavoid.control.compiled.unsupported`); the torques are the per-step path's to round-off, and
            :attr:`last` and :attr:`proximity` are then computed on demand by that path from the same inputs (a call
            given ``out`` takes the per-step path). :meth:`from_scenario` turns it on.
        safety: the safety filter (:mod:`pinavoid.safety`) applied after Eq. 15 at every step, on either path (on
            the compiled one, its points within ``safety.range`` come from the compiled distances:
            :meth:`~pinavoid.control.compiled.CompiledStep.range_points`); :attr:`last_safety` keeps what it did.
    """

    def __init__(self, controller: PriorityController, distances: Distances, state: RobotState | None = None, *,
                 compiled: bool = False, safety: SafetyFilter | None = None) -> None:  # fmt: skip
        self.controller = controller
        self.distances = distances
        self.state = state if state is not None else RobotState(distances.robot)
        self.nv = self.state.nv
        self._last: ControlOutput | None = None
        self._proximity: Proximity | None = None
        self._pending: tuple | None = None  # a compiled step's inputs, for `last` and `proximity` on demand
        self._fused = None
        self.safety = safety
        #: what the safety filter did at the last step (None without one, or before the first call)
        self.last_safety: SafetyOutput | None = None
        #: why :meth:`step` takes the per-step path ("" when it runs the compiled kernel)
        self.compiled_reason = "not asked for (compiled = False)"
        if compiled:
            from .compiled import CompiledStep, unsupported

            self.compiled_reason = unsupported(self.state, controller, distances)
            if not self.compiled_reason:
                self._fused = CompiledStep(self.state, controller, distances)
                if safety is not None:
                    self._fused.warm_range(safety)
            compile_done()  # the compile notice's line, if the kernels compiled now, ends here
        self._displaced = False

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs the compiled kernel."""
        return self._fused is not None

    @property
    def last(self) -> ControlOutput | None:
        """The last step's output (every term), or None before the first call."""
        self._catch_up()
        return self._last

    @property
    def proximity(self) -> Proximity | None:
        """The last step's distances as the controller saw them, or None before the first call."""
        self._catch_up()
        return self._proximity

    @property
    def n_critical(self) -> int:
        """The last step's number of critical points (0 before the first call)."""
        if self._pending is not None and self._fused is not None and self._fused.row is not None:
            scalars = self._fused.row[1]
            return int(scalars[0, 2] + scalars[0, 3])
        return 0 if self._proximity is None else self._proximity.n_points

    def _catch_up(self) -> None:
        """A compiled step's output and distances, by the per-step path from its inputs."""
        if self._pending is not None:
            t, q, dq, sensed, target = self._pending
            self._pending = None
            state = self.state.update(q, dq)
            self._proximity = self.distances.compute(state.data, t, sensed, q)
            self._last = self.controller.compute(t, state, self._proximity, target)
            if self.last_safety is not None and self.last_safety.active_rows:  # what was commanded, as apply writes it
                self._last.tau[:] = self.last_safety.tau

    @classmethod
    def from_scenario(cls, scenario: Any, strategy: str | None = None) -> AvoidanceController:
        """The controller a run of ``scenario`` (a :class:`~pinavoid.scenarios.Scenario`) would use:
        ``scenario.controller(strategy)`` (:func:`pinavoid.scenarios.build_controller`, which builds it from the
        scenario's parts; the scenarios import this layer, not the other way round)."""
        return scenario.controller(strategy)

    def reset(self) -> None:
        """Start again: forget what the terms remember over time (the tactile skin's touches) and the distance
        queries' warm starts, as a new run of the simulator does."""
        self.controller.reset()
        self.distances.reset()
        self._last = self._proximity = self._pending = self.last_safety = None

    def step(self, t: float, q: np.ndarray, dq: np.ndarray,
             obstacles: Sequence[ObstacleState | pin.SE3 | np.ndarray] | None = None, *, target: Target | None = None,
             out: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Joint torques τ [N m], shape (nv,), at time ``t`` [s] for the measured (q [rad], q̇ [rad/s]); with a
        safety filter, the torque it commands (:attr:`last_safety`).

        ``target`` is the task's reference at ``t`` (default: the scenario's path at ``t``); ``out`` a (6, nv) array
        for the controller's rows (:meth:`PriorityController.compute`).

        Raises:
            ConfigError: ``q``/``dq`` of the wrong size or not finite, ``obstacles`` not one per obstacle, or
                ``target`` not the task's sizes or not finite.
        """
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (self.nv,) or dq.shape != (self.nv,) or not _finite(q, dq):
            raise ConfigError("q, dq", f"expected {self.nv} finite joint positions and velocities each, got shapes "
                              f"{q.shape} and {dq.shape}")  # fmt: skip
        if obstacles is not None and len(obstacles) != len(self.distances.obstacles):
            raise ConfigError("obstacles", f"expected {len(self.distances.obstacles)} obstacle states, got "
                              f"{len(obstacles)}")  # fmt: skip
        sensed = None if obstacles is None else [_state(o, f"obstacles[{i}]", self.distances.obstacles[i])
                                                 for i, o in enumerate(obstacles)]  # fmt: skip
        if self._fused is not None and out is None:
            tau = self._compiled_step(t, q, dq, sensed, target)  # (CompiledStep.control_step checks the target's sizes)
        else:
            if target is not None:
                self.controller.task.check_target(target, finite=False)
            state = self.state.update(q, dq)
            proximity = self._proximity = self.distances.compute(state.data, t, sensed, q)
            self._pending = None
            self._last = self.controller.compute(t, state, proximity, target, out)
            if self.safety is not None:  # a stage after Eq. 15: the torque commanded in place of the strategy's
                self.last_safety = self.safety.apply(state, self._last, proximity)
            tau = self._last.tau
        if target is not None and not math.isfinite(float(tau @ tau)):  # a target not finite gives such torques
            self.controller.task.check_target(target)  # (naming it, if it was not finite)
        return tau

    def _compiled_step(self, t: float, q: np.ndarray, dq: np.ndarray, sensed: list[ObstacleState] | None,
                       target: Target | None) -> np.ndarray:  # fmt: skip
        fused = self._fused
        assert fused is not None
        states = self.distances.query_states(t, sensed, every=self._displaced)  # (as Distances.compute takes them)
        for j, state in states.items():  # placed before anything may raise, as Distances.compute places them
            fused.pairs.place_state(j, state)
        self._displaced = sensed is not None
        if target is None:
            if self.controller.reference is None:
                raise ConfigError("target", "the controller has no reference: pass the step's target")
            target = self.controller.reference(t)
        self._pending, self._last, self._proximity = (t, q.copy(), dq.copy(), sensed, target), None, None
        fused.read_gains()  # as the per-step path, the gains as they are now
        if self.safety is None:
            return fused.control_step(q, dq, target, states, t=t)
        # a stage after Eq. 15, its points within the range from the compiled distances (in the step's call)
        _, self.last_safety = fused.filtered_step(q, dq, target, self.safety, states, t=t)
        return self.last_safety.tau
