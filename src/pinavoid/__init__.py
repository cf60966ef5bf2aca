"""pinavoid: on-line obstacle avoidance for kinematically redundant robots (Nemec & Žlajpah).

The layers, one sub-package each: ``model`` (URDF robots), ``state`` (kinematics and dynamics of one step),
``distance`` (critical points), ``tasks`` (path, task-space law, manipulability), ``strategies`` (force, none),
``control`` (the Eq. 15 controller), ``sim`` (plant and closed loop), ``scenarios`` (TOML scenes), ``results``
(files and plots) and ``cli``.
"""

from .errors import ConfigError, FrameNotFound, PinavoidError, RobotModelError, SimulationDiverged
from .scenarios import build_simulation, builtin_scenarios, load_scenario, scenario_from_dict
from .sim import Result, Simulation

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
    "load_scenario",
    "scenario_from_dict",
]
