"""Scenario files: loading, the built-in registry, and the factories that build from a scenario: a ready-to-run
:class:`~pinavoid.sim.Simulation` (:func:`build_simulation`), the controller for one's own loop
(:func:`build_controller`) and a MuJoCo plant (:func:`build_mujoco_plant`). They live here, above the layers they
build (``control/`` and ``sim/`` import no scenario)."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..control import AvoidanceController, PriorityController
from ..distance import OBSTACLE, SELF, Distances, Obstacle, Sensor, make_obstacle
from ..errors import ConfigError, FrameNotFound
from ..limits import JointLimitTorque
from ..model import Robot, get_example_robot, load_example_robot, resolve_urdf, shipped_urdfs
from ..safety import JointBounds, SafetyFilter
from ..sim import ContactParameters, Disturbance, Plant, PlantWorld, Simulation
from ..state import RobotState
from ..strategies import STRATEGIES
from ..tasks import (
    TASKS,
    JointRange,
    Manipulability,
    OrientationPath,
    PoseTask,
    PoseTrajectory,
    PositionTask,
    Posture,
    SplinePath,
    Task,
    task_rows,
)
from ..terms import NullSpaceTerm, TorqueTerm
from .schema import STRATEGY_NAMES, validate

if TYPE_CHECKING:
    from ..sim.mujoco_engine import MujocoPlant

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
        """The obstacles, one shape class each (mesh files resolved against :attr:`base_dir`)."""
        return tuple(make_obstacle(o, self.base_dir, f"obstacles[{i}]") for i, o in enumerate(self.config["obstacles"]))

    @property
    def task(self) -> str:
        """``robot.task`` with its default: ``xy`` for a URDF, ``xyz`` for an example-robot-data model."""
        return task_name(self.config["robot"])

    def control(self, strategy: str | None = None) -> dict[str, Any]:
        """The ``[control]`` values a run of ``strategy`` (default: ``control.strategy``) uses: ``[control]``
        updated with ``[tuning.<strategy>]``."""
        name = self.strategy if strategy is None else strategy
        if name not in STRATEGIES:
            raise ConfigError("strategy", f"unknown strategy {name!r}; allowed: {', '.join(STRATEGY_NAMES)}")
        return {**self.config["control"], **self.config["tuning"].get(name, {}), "strategy": name}

    def controller(self, strategy: str | None = None) -> AvoidanceController:
        """The controller for one's own loop that a run of ``strategy`` (default: ``control.strategy``) would use
        (:func:`build_controller`; ``AvoidanceController.from_scenario`` calls this)."""
        return build_controller(self, strategy)

    def mujoco_plant(self, strategy: str | None = None) -> MujocoPlant:
        """The scenario's MuJoCo plant, whatever its ``sim.engine`` (:func:`build_mujoco_plant`;
        ``MujocoPlant.from_scenario`` calls this)."""
        return build_mujoco_plant(self, strategy)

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


def task_name(robot: dict[str, Any]) -> str:
    """A validated ``[robot]`` table's task: ``robot.task``, else ``xyz`` for a model and ``xy`` for a URDF."""
    task = robot["task"]
    return str(task) if task is not None else ("xyz" if robot["model"] else "xy")


def scenario_from_dict(document: dict[str, Any], base_dir: str | Path = ".", source: Path | None = None) -> Scenario:
    """Validate a scenario given as a dict (the structure of the TOML file)."""
    config = validate(document)
    _check_consistency(config, Path(base_dir))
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


def _check_consistency(config: dict[str, Any], base_dir: Path) -> None:
    """Checks across fields that need no robot model (the obstacles are made, so their shapes' fields are checked
    and mesh files read, here once)."""
    robot = config["robot"]
    if (robot["urdf"] is None) == (robot["model"] is None):
        raise ConfigError("robot", "give exactly one of robot.urdf (a URDF file, a shipped name or planarN) and "
                          "robot.model (an example-robot-data robot, see `pinavoid robots`)")  # fmt: skip
    safety = config["safety"]
    if safety["range"] <= safety["distance"]:
        raise ConfigError("safety.range", f"must be above safety.distance ({safety['distance']:g} m), got "
                          f"{safety['range']:g} m")  # fmt: skip
    if robot["urdf"] is not None:
        for key in ("task_frame", "q0"):
            if robot[key] is None:
                raise ConfigError(f"robot.{key}", "missing required field (a URDF robot has no default)")
    elif robot["srdf"] is not None or robot["package_dirs"] is not None:
        raise ConfigError("robot.srdf" if robot["srdf"] is not None else "robot.package_dirs",
                          "only for robot.urdf: a robot.model comes with its SRDF and meshes")  # fmt: skip
    task = task_name(robot)
    rows = task_rows(task)
    p = sum(1 for r in rows if r < 3)
    width = len(config["path"]["waypoints"][0])
    if width != p:
        raise ConfigError(
            "path.waypoints", f"each waypoint needs {p} coordinates for task {task!r} (its position rows), got {width}"
        )
    orientations = config["path"]["orientations"]
    if orientations is not None:
        if task != "pose":
            raise ConfigError("path.orientations", f"only for task = 'pose', the task is {task!r}")
        if len(orientations) != len(config["path"]["waypoints"]):
            count = len(config["path"]["waypoints"])
            raise ConfigError(
                "path.orientations",
                f"needs one [roll, pitch, yaw] per waypoint: {count} waypoints, {len(orientations)} orientations",
            )
    m = len(rows)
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
        make_obstacle(obstacle, base_dir, where)


class UnknownFrame(ConfigError, FrameNotFound):
    """A frame a scenario field names is not in the robot model: a :class:`ConfigError` naming that field (``field``)
    that is still a :class:`FrameNotFound` (``name``, ``available``), with the same message."""

    def __init__(self, exc: FrameNotFound, field: str) -> None:
        self.field, self.name, self.available = field, exc.name, exc.available
        Exception.__init__(self, str(exc))


def _frame_id(robot: Robot, name: str, field: str) -> int:
    """``robot.frame_id``, an unknown name raising :class:`UnknownFrame` on ``field``."""
    try:
        return robot.frame_id(name, field)
    except FrameNotFound as exc:
        raise UnknownFrame(exc, field) from None


def _per_joint(value: float | list[float], nv: int, field: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != nv:
            raise ConfigError(field, f"expected a number or {nv} numbers (one per joint), got {len(value)}")
        return np.array(value)
    return np.full(nv, float(value))


def build_robot(scenario: Scenario) -> Robot:
    """The scenario's robot: an example-robot-data ``model`` or a ``urdf`` (with its SRDF and package folders).

    Locked joints are held at their value in ``robot.q0`` when it is an SRDF configuration's name or a full-model
    list (every joint, locked ones included); with a list of the movable joints only, at the model's default
    configuration (a model's reference, a URDF's neutral one).
    """
    cfg = scenario.config["robot"]
    q0 = cfg["q0"]
    reference = q0 if isinstance(q0, str) else None
    locked = cfg["locked_joints"]
    try:
        if cfg["model"] is not None:
            get_example_robot(cfg["model"])  # unknown names: the list of those that work
            options = {"locked_joints": locked, "collision": cfg["collision"], "gravity": cfg["gravity"],
                       "capsules": cfg["capsules"]}  # fmt: skip
            robot = load_example_robot(cfg["model"], lock_reference=reference, **options)
            if isinstance(q0, list) and len(q0) == len(robot.full_joint_names) != robot.nv:  # hold them at q0
                robot = load_example_robot(cfg["model"], q_lock=q0, **options)
            return robot
        base = scenario.base_dir
        urdf = resolve_urdf(cfg["urdf"], base)
        dirs = [str(d if Path(d).is_absolute() else base / d) for d in (cfg["package_dirs"] or [])]
        srdf = None
        if cfg["srdf"] is not None:
            srdf = Path(cfg["srdf"]) if Path(cfg["srdf"]).is_absolute() else base / cfg["srdf"]
            if not srdf.is_file():
                raise ConfigError("robot.srdf", f"SRDF file {str(srdf)!r} not found")
        q_lock = None
        if locked and isinstance(q0, list) and len(q0) == pin.buildModelFromUrdf(str(urdf)).nq:
            q_lock = q0
        return Robot(urdf, gravity=cfg["gravity"], capsules=cfg["capsules"], package_dirs=dirs, srdf=srdf,
                     locked_joints=locked or (), lock_reference=reference, q_lock=q_lock,
                     collision=cfg["collision"])  # fmt: skip
    except ConfigError as exc:  # the loader's own names for what the scenario calls robot.q0
        if exc.field in ("robot.lock_reference", "robot.q_lock"):
            raise ConfigError("robot.q0", str(exc).split(": ", 1)[1]) from None
        raise


def initial_configuration(scenario: Scenario, robot: Robot) -> np.ndarray:
    """q0 [rad], shape (nv,): the list given, an SRDF configuration by name, or a model's default; inside the
    joint limits."""
    cfg = scenario.config["robot"]
    q0 = cfg["q0"]
    if q0 is None:  # only for a model (checked by the schema)
        return robot.check_configuration(get_example_robot(cfg["model"]).default_q0(robot))
    if isinstance(q0, str):
        if q0 not in robot.reference_configurations:
            names = ", ".join(sorted(robot.reference_configurations)) or "none (no SRDF)"
            raise ConfigError("robot.q0", f"unknown SRDF configuration {q0!r}; the robot has: {names}")
        return robot.check_configuration(robot.reference_configurations[q0])
    q = np.array(q0, dtype=float)
    if robot.locked_joints and q.size == len(robot.full_joint_names) != robot.nv:  # the full model's q0
        q = robot.reduce_configuration(q)
    if q.size != robot.nv:
        raise ConfigError("robot.q0", f"expected {robot.nv} joint positions for {robot.name} (nv = {robot.nv}, "
                          f"joints {', '.join(robot.joint_names)}), got {q.size}")  # fmt: skip
    return robot.check_configuration(q)


def build_task(scenario: Scenario, robot: Robot, control: dict[str, Any]) -> Task:
    """The main task of ``robot.task`` on ``robot.task_frame`` (a model's default frame when not given)."""
    cfg = scenario.config["robot"]
    frame = cfg["task_frame"] or get_example_robot(cfg["model"]).task_frame
    _frame_id(robot, frame, "robot.task_frame")
    task = TASKS.get(scenario.task, PositionTask)
    if task is PoseTask:
        if robot.nv < 6:
            raise ConfigError("robot.task", f"'pose' needs at least 6 joints, {robot.name} has {robot.nv} left "
                              "(after robot.locked_joints); use position axes such as 'xyz'")  # fmt: skip
        return PoseTask(robot, frame, control["Kp"], control["Kv"])
    return PositionTask(robot, frame, scenario.task, control["Kp"], control["Kv"])


def build_reference(scenario: Scenario, task: Task, q0: np.ndarray) -> SplinePath | PoseTrajectory:
    """The task's reference from ``[path]``, starting at the task frame's pose at q0."""
    path = scenario.config["path"]
    start = task.placement(q0)
    positions = SplinePath(start.translation[task.position_rows], np.array(path["waypoints"]), path["duration"])
    if not isinstance(task, PoseTask):
        return positions
    if path["orientations"] is None:  # hold the orientation at q0
        rotations = np.repeat(start.rotation[None], len(path["waypoints"]), axis=0)
    else:
        rotations = np.array([pin.rpy.rpyToMatrix(*map(float, rpy)) for rpy in path["orientations"]])
    return PoseTrajectory(positions, OrientationPath(start.rotation, rotations, path["duration"]))


def build_terms(robot: Robot, task: Task, control: dict[str, Any], q0: np.ndarray,
                kinds: list[int]) -> tuple[list[NullSpaceTerm], list[TorqueTerm]]:  # fmt: skip
    """The null-space and torque terms the ``[control]`` values switch on, then the strategy's."""
    null_terms: list[NullSpaceTerm] = []
    torque_terms: list[TorqueTerm] = []
    if control["Km"] > 0.0:
        null_terms.append(Manipulability(task, control["Km"], control["criterion_singular"]))
    posture = _per_joint(control["K_posture"], robot.nv, "control.K_posture")
    if np.any(posture > 0.0):
        null_terms.append(Posture(q0, posture))
    if control["K_range"] > 0.0:
        null_terms.append(JointRange(robot.lower, robot.upper, control["K_range"]))
    if control["K_limits"] > 0.0:
        torque_terms.append(JointLimitTorque(robot.lower, robot.upper, control["K_limits"], control["limit_margin"]))
    for term in STRATEGIES[control["strategy"]].terms(control, kinds):
        (null_terms if isinstance(term, NullSpaceTerm) else torque_terms).append(term)  # type: ignore[arg-type]
    return null_terms, torque_terms


def build_world(scenario: Scenario, robot: Robot, obstacles: tuple[Obstacle, ...],
                self_pairs: tuple[tuple[int, int], ...] | list[tuple[int, int]]) -> PlantWorld:  # fmt: skip
    """What the plant feels: contact with the (true) obstacles and between links (``sim.contact``), and the
    ``[[disturbances]]``."""
    sim = scenario.config["sim"]
    contact = None
    if sim["contact"] == "compliant":
        contact = ContactParameters(sim["contact_stiffness"], sim["contact_exponent"], sim["contact_damping"],
                                    sim["contact_friction"], sim["contact_slip_speed"])  # fmt: skip
    pushes = []
    for i, push in enumerate(scenario.config["disturbances"]):
        where = f"disturbances[{i}]"
        if push["stop"] <= push["start"]:
            raise ConfigError(f"{where}.stop", f"must be after start ({push['start']:g} s), got {push['stop']:g} s")
        if push["start"] >= sim["duration"]:
            raise ConfigError(f"{where}.start", f"must be within the run (sim.duration = {sim['duration']:g} s), got "
                              f"{push['start']:g} s")  # fmt: skip
        pushes.append(Disturbance(_frame_id(robot, push["frame"], f"{where}.frame"), tuple(push["force"]),
                                  tuple(push["torque"]), push["start"], push["stop"]))  # fmt: skip
    return PlantWorld(robot, obstacles, contact, self_pairs, pushes)


@dataclass(frozen=True)
class _Controlled:
    """What a scenario's controller is built from and acts on (:func:`_controlled`)."""

    robot: Robot
    q0: np.ndarray
    state: RobotState
    control: dict[str, Any]
    friction: np.ndarray
    self_pairs: tuple[tuple[int, int], ...] | list[tuple[int, int]]
    distances: Distances
    task: Task
    path: SplinePath | PoseTrajectory
    controller: PriorityController


def _controlled(scenario: Scenario, strategy: str | None) -> _Controlled:
    """The robot, its start and state, the distances and the Eq. 15 controller of ``scenario`` (with ``strategy``
    overriding ``control.strategy``): the part of a run that the simulator and one's own loop share."""
    cfg = scenario.config
    robot_cfg, sim = cfg["robot"], cfg["sim"]
    control = scenario.control(strategy)
    robot = build_robot(scenario)
    nv = robot.nv
    q0 = initial_configuration(scenario, robot)
    state = RobotState(robot, sim["dynamics"])
    friction = _per_joint(robot_cfg["friction"], nv, "robot.friction")
    tables = [("control", cfg["control"])] + [(f"tuning.{n}", t) for n, t in cfg["tuning"].items()]
    for where, table in tables:  # every strategy's per-joint values, so a [tuning] table is checked by any run
        for key in ("Kn", "K_posture"):
            if key in table:
                _per_joint(table[key], nv, f"{where}.{key}")
    Kn = _per_joint(control["Kn"], nv, "control.Kn")
    if robot.collision_model.ngeoms == 0 and (cfg["obstacles"] or robot_cfg["self_collision"]):
        raise ConfigError("robot.urdf", f"{robot.name} has no collision geometry, so no distance to obstacles")
    self_pairs = robot.self_collision_pairs() if robot_cfg["self_collision"] else ()
    safety = cfg["safety"]
    distances = Distances(robot, scenario.obstacles, control["Kprox"], self_pairs, control["Kprox_self"],
                          safety_range=safety["range"] if safety["enabled"] else 0.0)  # fmt: skip
    kinds = [OBSTACLE] + ([SELF] if self_pairs else [])
    task = build_task(scenario, robot, control)
    null_terms, torque_terms = build_terms(robot, task, control, q0, kinds)
    path = build_reference(scenario, task, q0)
    controller = PriorityController(task, null_terms, torque_terms, Kn=Kn, friction=friction, reference=path,
                                    singular=control["task_singular"])  # fmt: skip
    return _Controlled(robot, q0, state, control, friction, self_pairs, distances, task, path, controller)


def _check_controllable(scenario: Scenario, parts: _Controlled) -> None:
    """Raise unless every task row is controllable at q0 (J of full rank)."""
    task, nv = parts.task, parts.robot.nv
    J = task.update(parts.state.update(parts.q0, np.zeros(nv)), parts.path(0.0)).J
    sigma = np.linalg.svd(J, compute_uv=False)
    if not sigma[-1] > 1e-9 * max(sigma[0], 1e-300):
        raise ConfigError(
            "robot.task",
            f"the task rows {scenario.task!r} of frame {task.frame!r} are not all controllable at q0 (J has rank "
            f"{int(np.sum(sigma > 1e-9 * max(sigma[0], 1e-300)))} of {task.m}): a planar arm has no z, a frame "
            "fixed to the base none, a stretched arm loses a row",
        )


def _saturates(scenario: Scenario) -> bool:
    """Whether the plant saturates the commanded torques at the effort limits (``robot.saturate``; default: for a
    model, not for a URDF)."""
    robot_cfg = scenario.config["robot"]
    return bool(robot_cfg["saturate"] if robot_cfg["saturate"] is not None else robot_cfg["model"] is not None)


def _mujoco_plant(scenario: Scenario, robot: Robot, friction: np.ndarray, world: PlantWorld, dt: float,
                  obstacles: tuple[Obstacle, ...] = ()) -> MujocoPlant:  # fmt: skip
    """The MuJoCo plant (needs the optional extra)."""
    try:
        from ..sim.mujoco_engine import MujocoPlant
    except ImportError as exc:
        raise ConfigError("sim.engine", f"'mujoco' needs the optional extra: pip install 'pinavoid[mujoco]' "
                          f"({exc})") from None  # fmt: skip
    sim = scenario.config["sim"]
    effort = robot.effort_limit if _saturates(scenario) else None
    return MujocoPlant(robot, friction, sim["integrator"], sim["substeps"], effort, world, dt=dt,
                       obstacles=obstacles)  # fmt: skip


def build_simulation(scenario: Scenario, strategy: str | None = None) -> Simulation:
    """Everything a run needs, built from ``scenario`` (with ``strategy`` overriding ``control.strategy``)."""
    cfg = scenario.config
    sim = cfg["sim"]
    parts = _controlled(scenario, strategy)
    robot, q0, state, control, distances = parts.robot, parts.q0, parts.state, parts.control, parts.distances
    saturate = _saturates(scenario)
    world = build_world(scenario, robot, distances.obstacles, parts.self_pairs)
    effort = robot.effort_limit if saturate else None
    if sim["engine"] == "mujoco":
        plant: Plant = _mujoco_plant(scenario, robot, parts.friction, world, control["dt"])
    else:
        plant = Plant(robot, parts.friction, sim["integrator"], sim["substeps"], effort, world,
                      dynamics=sim["dynamics"])  # fmt: skip
    _check_controllable(scenario, parts)
    task = parts.task
    meta = {
        "scenario": scenario.name, "strategy": control["strategy"], "robot": robot.name, "task": scenario.task,
        "task_frame": task.frame, "lower": robot.lower.tolist(), "upper": robot.upper.tolist(),
        "velocity_limit": robot.velocity_limit.tolist(), "effort_limit": robot.effort_limit.tolist(),
        "saturate": bool(saturate), "joint_names": list(robot.joint_names), "contact": cfg["sim"]["contact"],
        "dynamics": "pinocchio" if state.dynamics is None else "compiled", "real_limits": real_limits(scenario),
    }  # fmt: skip
    sensing = cfg["sensor"]
    sensor = Sensor(distances.obstacles, sensing["rate"], sensing["latency"], sensing["noise"], sensing["seed"])
    meta["sensor"] = dict(sensing)
    safety_filter = build_safety(scenario, robot, distances, state, q0, control["dt"])
    meta["safety"] = None if safety_filter is None else safety_meta(safety_filter)
    return Simulation(state, distances, parts.controller, plant, parts.path, q0, dt=control["dt"],
                      duration=sim["duration"], max_kinetic_energy=sim["max_kinetic_energy"], meta=meta,
                      sensor=sensor, log_every=sim["log_every"], safety=safety_filter)  # fmt: skip


def build_controller(scenario: Scenario, strategy: str | None = None) -> AvoidanceController:
    """The controller for one's own loop that a run of ``scenario`` (with ``strategy`` overriding
    ``control.strategy``) would use: its Eq. 15 controller, distances, state (its ``sim.dynamics``) and safety filter,
    stepping on the compiled kernel where it can (:class:`~pinavoid.control.AvoidanceController`). No plant, sensor
    or simulation is built. :meth:`Scenario.controller` and ``AvoidanceController.from_scenario`` call it."""
    parts = _controlled(scenario, strategy)
    _check_controllable(scenario, parts)
    safety = build_safety(scenario, parts.robot, parts.distances, parts.state, parts.q0, parts.control["dt"])
    return AvoidanceController(parts.controller, parts.distances, parts.state, compiled=True, safety=safety)


def build_mujoco_plant(scenario: Scenario, strategy: str | None = None) -> MujocoPlant:
    """The MuJoCo plant of ``scenario``, whatever its ``sim.engine``: its robot, friction, integrator, limits,
    contact, disturbances and obstacles (placed even without contact), with the control period of ``strategy``'s
    ``[control]`` values. Needs the optional extra (``pinavoid[mujoco]``). :meth:`Scenario.mujoco_plant` and
    ``MujocoPlant.from_scenario`` call it."""
    cfg = scenario.config
    control = scenario.control(strategy)
    robot = build_robot(scenario)
    friction = _per_joint(cfg["robot"]["friction"], robot.nv, "robot.friction")
    self_pairs = robot.self_collision_pairs() if cfg["robot"]["self_collision"] else ()
    obstacles = scenario.obstacles
    world = build_world(scenario, robot, obstacles, self_pairs)
    return _mujoco_plant(scenario, robot, friction, world, control["dt"], obstacles)


def real_limits(scenario: Scenario) -> bool:
    """Whether the robot's joint and effort limits are real ones: an example-robot-data model's, or a URDF of the
    user's; the planar arms' (a shipped URDF or ``planarN``) are placeholders (the paper gives none)."""
    urdf = scenario.config["robot"]["urdf"]
    if urdf is None:
        return True
    name = str(urdf)
    return not ("/" not in name and (name in shipped_urdfs() or name.startswith("planar")))


def build_safety(scenario: Scenario, robot: Robot, distances: Distances, state: RobotState, q0: np.ndarray,
                 dt: float) -> SafetyFilter | None:  # fmt: skip
    """The ``[safety]`` filter (None when ``safety.enabled`` is false).

    The URDF's limits are the hardware's fault thresholds: positions are kept ``safety.margin`` [rad] inside them,
    speeds and efforts at ``safety.scale`` of them. The braking deceleration defaults to half the scaled effort limit
    over the joint's own inertia H_ii at q0 (the other half for gravity, the coupling of the joints and a heavier
    configuration). Joints without a finite limit get no row for it.

    Raises:
        ConfigError: ``safety.joint_limits`` or ``safety.efforts`` asked for on a robot without such limits (the
            planar arms'), a ``safety.braking`` of the wrong length (these two with the filter off too: a scenario
            file is checked whole, whichever ``--safety`` a run is given), or none derivable (no effort limit).
    """
    cfg = scenario.config["safety"]
    real, nv = real_limits(scenario), robot.nv
    for key in ("joint_limits", "efforts"):
        if cfg[key] and not real:
            raise ConfigError(f"safety.{key}", f"{robot.name}'s URDF limits are placeholders (a planar arm): allowed "
                              "false (or unset); give a URDF with real limits to use them")  # fmt: skip
    braking = None if cfg["braking"] is None else _per_joint(cfg["braking"], nv, "safety.braking")
    if not cfg["enabled"]:
        return None
    joint_limits = real if cfg["joint_limits"] is None else cfg["joint_limits"]
    efforts = real if cfg["efforts"] is None else cfg["efforts"]
    scale = cfg["scale"]
    tau_max = robot.effort_limit * scale
    has_effort = np.isfinite(tau_max) & (tau_max > 0.0)
    if efforts and not has_effort.any():
        raise ConfigError("safety.efforts", f"{robot.name} has no effort limits: allowed false")
    bounds = None
    if joint_limits:
        lower, upper = robot.lower + cfg["margin"], robot.upper - cfg["margin"]
        velocity = np.where(robot.velocity_limit > 0.0, robot.velocity_limit * scale, np.inf)
        if not (np.isfinite(lower) | np.isfinite(velocity)).any():
            raise ConfigError("safety.joint_limits", f"{robot.name} has no position or speed limits: allowed false")
        if braking is None:
            H = state.update(q0, np.zeros(nv)).H
            braking = np.where(has_effort, 0.5 * tau_max / np.diag(H), np.nan)
            if np.isnan(braking).any():
                missing = [robot.joint_names[i] for i in np.flatnonzero(np.isnan(braking))]
                raise ConfigError("safety.braking", f"no effort limit to derive it from for {', '.join(missing)}: "
                                  "give one [rad/s^2], a number or one per joint")  # fmt: skip
        try:
            bounds = JointBounds(lower, upper, velocity, braking, dt)
        except ConfigError as exc:
            if exc.field == "safety.margin":
                raise ConfigError("safety.margin", f"{cfg['margin']:g} rad leaves a joint no range; allowed: below "
                                  f"half the narrowest range ({float(np.min(robot.upper - robot.lower)) / 2:g} "
                                  "rad)") from None  # fmt: skip
            raise
    return SafetyFilter(nv, dt=dt, distance=cfg["distance"], gain=cfg["gain"], range=cfg["range"], bounds=bounds,
                        effort=tau_max if efforts else None,
                        distances=distances if distances.n_pairs else None)  # fmt: skip


def safety_meta(safety: SafetyFilter) -> dict[str, Any]:
    """What a run records of its filter (``meta["safety"]``)."""
    bounds = safety.bounds
    return {
        "distance_m": safety.distance, "gain_1_s": safety.gain, "range_m": safety.range,
        "joint_limits": bounds is not None, "efforts": bool(safety.effort_rows.size),
        "braking_rad_s2": None if bounds is None else bounds.braking.tolist(),
        "lower": None if bounds is None else bounds.lower.tolist(),
        "upper": None if bounds is None else bounds.upper.tolist(),
        "velocity_limit": None if bounds is None else bounds.velocity.tolist(),
        "effort_limit": safety.effort.tolist() if safety.effort_rows.size else None,
    }  # fmt: skip
