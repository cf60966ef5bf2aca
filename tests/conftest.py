"""Shared fixtures: models load once per session from urdf/; random numbers are seeded."""

from __future__ import annotations

import numpy as np
import pytest

from pinavoid.model import Robot, resolve_urdf
from pinavoid.scenarios import build_simulation, load_scenario
from pinavoid.state import RobotState


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot(resolve_urdf("planar10"), gravity=[0.0, -9.81, 0.0])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def state(robot: Robot) -> RobotState:
    return RobotState(robot, "tip", "xy")


def random_state(robot: Robot, rng: np.random.Generator, task: str = "xy") -> tuple[RobotState, np.ndarray, np.ndarray]:
    q = rng.uniform(-1.2, 1.2, robot.nv)
    dq = rng.uniform(-1.0, 1.0, robot.nv)
    return RobotState(robot, "tip", task).update(q, dq), q, dq


@pytest.fixture(scope="session")
def paper_runs() -> dict:
    """The full default scene run once per strategy, each with its [tuning] gains (shared by the closed-loop tests)."""
    scenario = load_scenario()
    return {name: build_simulation(scenario, name).run() for name in ("force", "velocity-mk", "velocity-pinv", "none")}
