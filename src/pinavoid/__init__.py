"""pinavoid: on-line obstacle avoidance for kinematically redundant robots (Nemec & Žlajpah).

The layers, one sub-package each: ``model`` (URDF and example-robot-data robots), ``state`` (kinematics and
dynamics of one step), ``terms`` (the step context and the two kinds of controller terms), ``tasks`` (main tasks
with Eq. 12, trajectories, null-space criteria), ``limits`` (joint-limit torques), ``distance`` (obstacle shapes,
robot–obstacle and robot–robot pairs, critical points), ``strategies`` (force, velocity, none: recipes of terms),
``control`` (the Eq. 15 controller), ``sim`` (plant and closed loop), ``scenarios`` (TOML scenes), ``results``
(files and plots), ``experiments`` (compare, sweep), ``viz`` (browser viewer) and ``cli``.
"""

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
