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

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..distance import Distances, ObstacleState, Points, Proximity
from ..errors import ConfigError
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


class AvoidanceController:
    """A scenario's controller (task, terms, distances) as one call per control period.

    Args:
        controller: the Eq. 15 controller (its task and terms).
        distances: the collision pairs it watches.
        state: the robot state it updates (default: its own).
    """

    def __init__(self, controller: PriorityController, distances: Distances, state: RobotState | None = None) -> None:
        self.controller = controller
        self.distances = distances
        self.state = state if state is not None else RobotState(distances.robot)
        self.nv = self.state.nv
        #: the last step's output (every term) and distances as the controller saw them, or None before the first call
        self.last: ControlOutput | None = None
        self.proximity: Proximity | None = None

    @classmethod
    def from_scenario(cls, scenario: Any, strategy: str | None = None) -> AvoidanceController:
        """The controller a run of ``scenario`` (a :class:`~pinavoid.scenarios.Scenario`) would use."""
        from ..scenarios import build_simulation

        sim = build_simulation(scenario, strategy)
        d = sim.distances
        own = Distances(d.robot, d.obstacles, d.Kprox, d.self_pairs, d.Kprox_self)
        return cls(sim.controller, own, sim.state)  # its state: the scenario's sim.dynamics

    def reset(self) -> None:
        """Start again: forget what the terms remember over time (the tactile skin's touches) and the distance
        queries' warm starts, as a new run of the simulator does."""
        self.controller.reset()
        self.distances.reset()
        self.last = self.proximity = None

    def step(self, t: float, q: np.ndarray, dq: np.ndarray,
             obstacles: Sequence[ObstacleState | pin.SE3 | np.ndarray] | None = None, *, target: Target | None = None,
             out: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Joint torques τ [N m], shape (nv,), at time ``t`` [s] for the measured (q [rad], q̇ [rad/s]).

        ``target`` is the task's reference at ``t`` (default: the scenario's path at ``t``); ``out`` a (6, nv) array
        for the controller's rows (:meth:`PriorityController.compute`).

        Raises:
            ConfigError: ``q``/``dq`` of the wrong size or not finite, or ``obstacles`` not one per obstacle.
        """
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (self.nv,) or dq.shape != (self.nv,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise ConfigError("q, dq", f"expected {self.nv} finite joint positions and velocities each, got shapes "
                              f"{q.shape} and {dq.shape}")  # fmt: skip
        if obstacles is not None and len(obstacles) != len(self.distances.obstacles):
            raise ConfigError("obstacles", f"expected {len(self.distances.obstacles)} obstacle states, got "
                              f"{len(obstacles)}")  # fmt: skip
        sensed = None if obstacles is None else [_state(o, f"obstacles[{i}]", self.distances.obstacles[i])
                                                 for i, o in enumerate(obstacles)]  # fmt: skip
        state = self.state.update(q, dq)
        proximity = self.proximity = self.distances.compute(state.data, t, sensed, q)
        self.last = self.controller.compute(t, state, proximity, target, out)
        return self.last.tau
