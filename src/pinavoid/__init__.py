"""pinavoid: on-line obstacle avoidance for kinematically redundant robots (Nemec & Žlajpah).

The layers, one sub-package each: ``model`` (URDF and example-robot-data robots), ``state`` (kinematics and
dynamics of one step), ``terms`` (the step context and the two kinds of controller terms), ``tasks`` (main tasks
with Eq. 12, trajectories, null-space criteria), ``limits`` (joint-limit torques), ``distance`` (obstacle shapes,
robot–obstacle and robot–robot pairs, critical points), ``strategies`` (force, velocity, none: recipes of terms),
``control`` (the Eq. 15 controller), ``sim`` (plant and closed loop), ``scenarios`` (TOML scenes and what they
build), ``results`` (files and plots), ``experiments`` (compare, sweep), ``viz`` (browser viewer) and ``cli``. Their
order, each importing only those below it, is import-linter's contracts in ``pyproject.toml``; ``_jit`` (the
kernels' helpers) imports none of them, and ``warmup`` is the one module that imports every kernel.
"""

from . import warmup  # noqa: F401  (it installs the warm-up of every kernel as _jit.warm_up)
from .errors import ConfigError, FrameNotFound, PinavoidError, RobotModelError, SimulationDiverged
from .scenarios import build_simulation, builtin_scenarios, load_scenario, scenario_from_dict
from .sim import Result, Simulation, load_result

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "FrameNotFound",
    "PinavoidError",
    "Result",
    "RobotModelError",
    "Simulation",
    "SimulationDiverged",
    "__version__",
    "build_simulation",
    "builtin_scenarios",
    "load_result",
    "load_scenario",
    "scenario_from_dict",
]
