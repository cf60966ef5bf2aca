"""Shared fixtures: models load once per session from urdf/; random numbers are seeded."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pinavoid import Result, SimulationDiverged
from pinavoid.distance import Distances
from pinavoid.model import Robot, resolve_urdf
from pinavoid.scenarios import build_simulation, load_scenario
from pinavoid.state import RobotState
from pinavoid.tasks import PositionTask, Target, TaskTerms
from pinavoid.terms import StepContext

#: test modules that run on one pytest-xdist worker together: the planar runs they share (builtin_run), the Dask
#: clusters they start (two at once would share two cores among four workers)
GROUPS = {
    "test_regression": "planar-runs", "test_scenes": "planar-runs", "test_sim": "planar-runs",
    "test_sweep": "dask", "test_sweep_faults": "dask",
}  # fmt: skip


def _kernels_cached() -> bool:
    """Whether numba's cache holds the compiled loop's kernel (its index file: where ``NUMBA_CACHE_DIR`` points, else
    beside the sources); a stale one (a kernel edited since) recompiles in the tests that reach it, as without this."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        roots = [Path(os.environ["NUMBA_CACHE_DIR"])]
    else:
        spec = importlib.util.find_spec("pinavoid")
        roots = [Path(folder) / "sim" / "__pycache__" for folder in (spec.submodule_search_locations or [])]
    return any(root.is_dir() and any(root.rglob("_loop.run_steps-*.nbi")) for root in roots)


def pytest_sessionstart(session: pytest.Session) -> None:
    """On a cold kernel cache (a fresh clone), compile every kernel once before the tests start (``pinavoid warm-up``,
    two processes), rather than in each pytest-xdist worker's first tests, each on its own; the controller runs it
    before it starts the workers. tests/test_warm_up.py tests the warm-up itself, on a cache of its own."""
    if hasattr(session.config, "workerinput") or _kernels_cached():
        return
    # (a failure: the tests that need the kernels say what)
    subprocess.run([sys.executable, "-m", "pinavoid", "warm-up"], check=False, stdout=subprocess.DEVNULL)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Each module's tests on one worker (``--dist loadgroup``): its module-scoped fixtures are computed once."""
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else item.nodeid
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(GROUPS.get(module, module)))


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot(resolve_urdf("planar10"), gravity=[0.0, -9.81, 0.0])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def state(robot: Robot) -> RobotState:
    return RobotState(robot)


def task_terms(robot: Robot, q: np.ndarray, dq: np.ndarray, axes: str = "xy", frame: str = "tip",
               target: Target | None = None) -> tuple[RobotState, TaskTerms]:  # fmt: skip
    """The state at (q, q̇) and a position task's quantities (target: the frame's position at q, at rest)."""
    state = RobotState(robot).update(q, dq)
    task = PositionTask(robot, frame, axes, 1000.0, 80.0)
    if target is None:
        zero = np.zeros(task.m)
        target = Target(task.placement(q).translation[task.rows], zero, zero)
    return state, task.update(state, target)


def random_state(robot: Robot, rng: np.random.Generator, task: str = "xy"
                 ) -> tuple[RobotState, TaskTerms, np.ndarray, np.ndarray]:  # fmt: skip
    q = rng.uniform(-1.2, 1.2, robot.nv)
    dq = rng.uniform(-1.0, 1.0, robot.nv)
    state, terms = task_terms(robot, q, dq, task)
    return state, terms, q, dq


def context(robot: Robot, q: np.ndarray, dq: np.ndarray, obstacles=(), Kprox: float = 0.2, axes: str = "xy",
            target: Target | None = None, self_pairs=(), Kprox_self: float | None = None) -> StepContext:  # fmt: skip
    """The step context of the planar arm (or any robot with a ``tip`` frame) at (q, q̇) among ``obstacles``."""
    state, terms = task_terms(robot, q, dq, axes, target=target)
    proximity = Distances(robot, obstacles, Kprox, self_pairs, Kprox_self).compute(state.data)
    zero = np.zeros(terms.J.shape[0])
    return StepContext(0.0, state, proximity, target or Target(terms.x.copy(), zero, zero), terms)


#: the built-in scenes' runs as they are shipped (the default sim.dynamics), once a session: see builtin_run
_BUILTIN_RUNS: dict[tuple[str, str], Result] = {}


def builtin_run(scene: str, strategy: str) -> Result:
    """The run of a built-in scene with ``strategy`` as shipped (its [tuning] gains, the default dynamics), computed
    once a session and shared by the tests that read it (tests/test_regression.py, test_scenes.py, test_sim.py):
    a diverged run's partial result. Callers must not change it."""
    key = (scene, strategy)
    if key not in _BUILTIN_RUNS:
        try:
            _BUILTIN_RUNS[key] = build_simulation(load_scenario(scene), strategy).run()
        except SimulationDiverged as exc:
            _BUILTIN_RUNS[key] = exc.result
    return _BUILTIN_RUNS[key]


@pytest.fixture(scope="session")
def paper_runs() -> dict:
    """The full default scene run once per strategy, each with its [tuning] gains (shared by the closed-loop tests)."""
    return {name: builtin_run("paper-fig2", name) for name in ("force", "velocity-mk", "velocity-pinv", "none")}
