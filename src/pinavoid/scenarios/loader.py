"""Scenario files: loading, the built-in registry, and building a ready-to-run :class:`~pinavoid.sim.Simulation`."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control import PriorityController
from ..distance import SHAPE_FIELDS, Obstacle, ObstacleDistances
from ..errors import ConfigError
from ..model import Robot, parse_task, resolve_urdf
from ..sim import Plant, Simulation
from ..state import RobotState
from ..strategies import STRATEGIES
from ..tasks import SplinePath, TaskSpacePD
from .schema import STRATEGY_NAMES, validate

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
DEFAULT_SCENARIO = "paper-fig2"


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        config: the validated document, defaults filled in (same keys as the TOML file).
        base_dir: folder that relative paths in the scenario (``robot.urdf``) are resolved against.
        source: the file it was read from, if any.
    """

    config: dict[str, Any]
    base_dir: Path
    source: Path | None = None

    @property
    def name(self) -> str:
        return str(self.config["name"])

    @property
    def strategy(self) -> str:
        return str(self.config["control"]["strategy"])

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(
            Obstacle(
                name=o["name"],
                shape=o["shape"],
                position=tuple(o["position"]),
                rpy=tuple(o["rpy"]),
                radius=o["radius"],
                length=o["length"],
                size=tuple(o["size"]) if o["size"] is not None else None,
            )
            for o in self.config["obstacles"]
        )

    def control(self, strategy: str | None = None) -> dict[str, Any]:
        """The ``[control]`` values a run of ``strategy`` (default: ``control.strategy``) uses: ``[control]``
        updated with ``[tuning.<strategy>]``."""
        name = self.strategy if strategy is None else strategy
        if name not in STRATEGIES:
            raise ConfigError("strategy", f"unknown strategy {name!r}; allowed: {', '.join(STRATEGY_NAMES)}")
        return {**self.config["control"], **self.config["tuning"].get(name, {}), "strategy": name}

    def with_overrides(self, **sections: dict[str, Any]) -> Scenario:
        """A new validated scenario with some values replaced, e.g. ``with_overrides(control={"Kn": 10.0})``.

        A ``control`` value applies to every strategy: the same key is dropped from the ``[tuning.*]`` tables (as
        ``pinavoid sweep`` does). ``tuning={"velocity-mk": {...}}`` replaces one strategy's table.
        """
        document = copy.deepcopy(self.config)
        for section, values in sections.items():
            if section not in document or not isinstance(document[section], dict):
                raise ConfigError(section, "not a table of the scenario")
            document[section].update(values)
            if section == "control":
                for tuning in document["tuning"].values():
                    for key in values:
                        tuning.pop(key, None)
        return scenario_from_dict(document, base_dir=self.base_dir, source=self.source)


def scenario_from_dict(document: dict[str, Any], base_dir: str | Path = ".", source: Path | None = None) -> Scenario:
    """Validate a scenario given as a dict (the structure of the TOML file)."""
    config = validate(document)
    _check_consistency(config)
    return Scenario(config, Path(base_dir), source)


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO) -> Scenario:
    """Load a built-in scenario by name or a TOML file by path."""
    text_name = str(name_or_path)
    builtin = BUILTIN_DIR / f"{text_name}.toml"
    if "/" not in text_name and not text_name.endswith(".toml") and builtin.is_file():
        path = builtin
    else:
        path = Path(name_or_path).expanduser()
        if not path.is_file():
            raise ConfigError(
                "scenario",
                f"{text_name!r} is neither a built-in scenario ({', '.join(builtin_scenarios())}) nor a file",
            )
    try:
        document = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), f"cannot read: {exc}") from None
    return scenario_from_dict(document, base_dir=path.parent, source=path)


def _check_consistency(config: dict[str, Any]) -> None:
    """Checks across fields that need no robot model."""
    rows = parse_task(config["robot"]["task"])
    m = len(rows)
    width = len(config["path"]["waypoints"][0])
    if width != m:
        raise ConfigError(
            "path.waypoints",
            f"each waypoint needs {m} coordinates for task {config['robot']['task']!r}, got {width}",
        )
    tables = [("control", config["control"])] + [(f"tuning.{n}", t) for n, t in config["tuning"].items()]
    for where, table in tables:  # [control] and each strategy's merged overrides
        for key in ("Kp", "Kv"):
            value = table.get(key)
            if isinstance(value, list) and len(value) != m:
                raise ConfigError(f"{where}.{key}", f"expected a number or {m} numbers (one per task row), "
                                  f"got {len(value)}")  # fmt: skip
        dt = table.get("dt")
        if dt is not None and config["sim"]["duration"] < dt:
            raise ConfigError("sim.duration", f"must be at least one control period ({where}.dt = {dt:g} s), "
                              f"got {config['sim']['duration']:g} s")  # fmt: skip
    names = set()
    for i, obstacle in enumerate(config["obstacles"]):
        where = f"obstacles[{i}]"
        if obstacle["name"] in names:
            raise ConfigError(f"{where}.name", f"duplicate obstacle name {obstacle['name']!r}")
        names.add(obstacle["name"])
        needed = SHAPE_FIELDS[obstacle["shape"]]
        for key in ("radius", "length", "size"):
            if key in needed and obstacle[key] is None:
                raise ConfigError(
                    f"{where}.{key}", f"required for shape {obstacle['shape']!r} (needs {', '.join(needed)})"
                )
            if key not in needed and obstacle[key] is not None:
                raise ConfigError(
                    f"{where}.{key}", f"not used by shape {obstacle['shape']!r} (it takes {', '.join(needed)})"
                )


def _per_joint(value: float | list[float], nv: int, field: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != nv:
            raise ConfigError(field, f"expected a number or {nv} numbers (one per joint), got {len(value)}")
        return np.array(value)
    return np.full(nv, float(value))


def build_simulation(scenario: Scenario, strategy: str | None = None) -> Simulation:
    """Everything a run needs, built from ``scenario`` (with ``strategy`` overriding ``control.strategy``)."""
    cfg = scenario.config
    robot_cfg, sim = cfg["robot"], cfg["sim"]
    control = scenario.control(strategy)
    urdf = resolve_urdf(robot_cfg["urdf"], scenario.base_dir)
    robot = Robot(urdf, gravity=robot_cfg["gravity"], capsules=robot_cfg["capsules"])
    nv = robot.nv
    q0 = np.array(robot_cfg["q0"])
    if q0.size != nv:
        raise ConfigError("robot.q0", f"expected {nv} joint positions for {urdf.name} (nv = {nv}), got {q0.size}")
    state = RobotState(robot, robot_cfg["task_frame"], robot_cfg["task"])
    friction = _per_joint(robot_cfg["friction"], nv, "robot.friction")
    Kn = _per_joint(control["Kn"], nv, "control.Kn")
    if robot.collision_model.ngeoms == 0 and cfg["obstacles"]:
        raise ConfigError("robot.urdf", f"{urdf.name} has no collision geometry, so no distance to obstacles")
    distances = ObstacleDistances(robot, scenario.obstacles, control["Kprox"])
    controller = PriorityController(
        state,
        TaskSpacePD(control["Kp"], control["Kv"]),
        STRATEGIES[control["strategy"]](control),
        Kn=Kn,
        Km=control["Km"],
        friction=friction,
    )
    plant = Plant(robot, friction, sim["integrator"], sim["substeps"])
    start = state.update(q0, np.zeros(nv)).x.copy()
    sigma = np.linalg.svd(state.J, compute_uv=False)
    if not sigma[-1] > 1e-9 * max(sigma[0], 1e-300):
        raise ConfigError(
            "robot.task",
            f"the task rows {robot_cfg['task']!r} of frame {robot_cfg['task_frame']!r} are not all controllable at "
            f"q0 (J has rank {int(np.sum(sigma > 1e-9 * max(sigma[0], 1e-300)))} of {state.m}): a planar arm has "
            "no z, a frame fixed to the base none, a stretched arm loses a row",
        )
    path = SplinePath(start, np.array(cfg["path"]["waypoints"]), cfg["path"]["duration"])
    return Simulation(
        state,
        distances,
        controller,
        plant,
        path,
        q0,
        dt=control["dt"],
        duration=sim["duration"],
        max_kinetic_energy=sim["max_kinetic_energy"],
        meta={"scenario": scenario.name, "strategy": control["strategy"]},
    )
