"""The layers hold (import-linter's contracts in pyproject.toml, which see imports inside functions too), and the
check would catch the cycles it is there for; the scenario-level factories build only what they return."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from pinavoid import _jit, warmup
from pinavoid.control import AvoidanceController
from pinavoid.scenarios import build_controller, build_simulation, load_scenario
from pinavoid.scenarios import loader as scenario_loader

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")  # the venv's (import-linter, in the test extra)


def lint_imports(source: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` with the project's contracts on the ``pinavoid`` package under ``source`` (a ``src`` folder)."""
    assert LINT_IMPORTS.exists(), f"{LINT_IMPORTS} missing: pip install -e '.[test]' (import-linter)"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(source), os.environ.get("PYTHONPATH"))))}
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo", str(ROOT / "pyproject.toml")], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=300)  # fmt: skip


def python_only(folder: str, names: list[str]) -> list[str]:
    """What a copy of the sources for the check leaves out: every file but Python's."""
    kept = [name for name in names if name.endswith(".py") or os.path.isdir(os.path.join(folder, name))]
    return [name for name in names if name not in kept or name == "__pycache__"]


def test_the_layers_hold():
    done = lint_imports(ROOT / "src", ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_the_check_catches_the_cycles_it_is_there_for(tmp_path):
    """On a copy of the sources with the imports issue 17 took out put back, inside functions (the controller
    building a simulation, the MuJoCo plant a scenario, _jit the kernels of its consumers) and a kernel module
    importing Pinocchio (the second process compiling them would load it), every contract is broken and names
    the import."""
    package = tmp_path / "src" / "pinavoid"
    shutil.copytree(ROOT / "src" / "pinavoid", package, ignore=python_only)
    cycles = {
        "control/runtime.py": "from ..scenarios import build_simulation",
        "sim/mujoco_engine.py": "from ..scenarios import build_simulation",
        "_jit.py": "from .sim import _loop",
        "tasks/_kernels.py": "import pinocchio",
    }
    for path, statement in cycles.items():
        with (package / path).open("a") as module:
            module.write(f"\n\ndef _cycle():\n    {statement}\n")
    done = lint_imports(tmp_path / "src", tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    report = " ".join(done.stdout.split())  # (long lines wrap)
    assert "Contracts: 0 kept, 5 broken." in report, report
    for broken in ("pinavoid.control is not allowed to import pinavoid.scenarios",
                   "pinavoid.sim is not allowed to import pinavoid.scenarios",
                   "pinavoid._jit is not allowed to import pinavoid.sim",
                   "pinavoid.tasks._kernels is not allowed to import pinocchio"):  # fmt: skip
        assert broken in report, report
    assert "pinavoid.control.runtime -> pinavoid.scenarios" in report
    assert "pinavoid.sim.mujoco_engine -> pinavoid.scenarios" in report


def test_the_controller_is_built_without_a_simulation(monkeypatch):
    """AvoidanceController.from_scenario asks the scenario (control/ imports none), which builds the controller,
    distances, state and safety filter, no plant, sensor or simulation; it steps as the simulation's controller."""
    scenario = load_scenario("paper-fig2").with_overrides(sim={"dynamics": "pinocchio"})
    sim = build_simulation(scenario, "velocity-mk")
    own = AvoidanceController(sim.controller, sim.distances, sim.state, safety=sim.safety)

    def unwanted(*args, **kwargs):
        raise AssertionError("built for a controller")

    for name in ("Simulation", "Plant", "Sensor", "_mujoco_plant", "build_world"):
        monkeypatch.setattr(scenario_loader, name, unwanted)
    for controller in (AvoidanceController.from_scenario(scenario, "velocity-mk"),
                       scenario.controller("velocity-mk"), build_controller(scenario, "velocity-mk")):  # fmt: skip
        assert isinstance(controller, AvoidanceController) and controller.distances is not sim.distances
        q, dq = sim.q0 + 0.1, np.full(sim.state.nv, 0.2)
        np.testing.assert_allclose(controller.step(0.3, q, dq), own.step(0.3, q, dq), rtol=1e-9, atol=1e-9)


def test_the_kernels_warm_up_is_the_one_module_that_imports_them_all():
    """The simulator and the compiled dynamics call _jit.warm_up (it imports no kernel module): it runs
    pinavoid.warmup's, which `import pinavoid` installs."""
    assert len(_jit._WARM_ALL) == 1 and _jit._WARM_ALL[0] is warmup.warm_up
    assert {warmup._module_of(f) for f in _jit._WARM_UPS} >= set(warmup.MODULES)
