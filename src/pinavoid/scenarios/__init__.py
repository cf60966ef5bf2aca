"""Scenarios are data: TOML files validated against one schema, served by one registry to the CLI, the tests and
the notebooks. :func:`load_scenario` reads a built-in name or a file; :func:`build_simulation` turns a scenario into
a ready-to-run :class:`~pinavoid.sim.Simulation`, :func:`build_controller` into the controller for one's own loop
(:class:`~pinavoid.control.AvoidanceController`) and :func:`build_mujoco_plant` into a MuJoCo plant: the
scenario-level factories live here, as ``control/`` and ``sim/`` import no scenario."""

from .loader import (
    DEFAULT_SCENARIO,
    Scenario,
    build_controller,
    build_mujoco_plant,
    build_simulation,
    builtin_scenarios,
    load_scenario,
    scenario_from_dict,
)
from .schema import SCHEMA, STRATEGY_NAMES, Field, Table, check_strategies, lookup, validate

__all__ = [
    "DEFAULT_SCENARIO",
    "SCHEMA",
    "STRATEGY_NAMES",
    "Field",
    "Scenario",
    "Table",
    "build_controller",
    "build_mujoco_plant",
    "build_simulation",
    "builtin_scenarios",
    "check_strategies",
    "load_scenario",
    "lookup",
    "scenario_from_dict",
    "validate",
]
