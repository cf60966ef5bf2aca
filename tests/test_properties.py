"""Property tests over the scenario space (issue 9).

Random valid scenes (planar 2…30-R arms and the example-robot-data arms, random obstacles of every shape, some
overlapping the arm, gains drawn within the schema's bounds, every strategy) end with finite results or a
PinavoidError, never another exception nor a NaN in an "ok" result; random invalid values of every schema field
give a ConfigError naming that field. The bounds, choices and field kinds are read from the schema, so a field
added there is covered here. Each run is a few tens of milliseconds of simulated time.
"""

from __future__ import annotations

import copy
import math
import re
from collections import Counter
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from pinavoid import ConfigError, PinavoidError, SimulationDiverged, build_simulation, scenario_from_dict
from pinavoid.distance import MOTIONS, SHAPES
from pinavoid.model import example_robot_names, get_example_robot, load_example_robot
from pinavoid.scenarios import SCHEMA, STRATEGY_NAMES, Field, Table, loader

SETTINGS = {"deadline": None, "derandomize": True, "database": None, "suppress_health_check": [HealthCheck.too_slow]}

CONTROL = SCHEMA.fields["control"]
ROBOT = SCHEMA.fields["robot"]
SIM = SCHEMA.fields["sim"]
SENSOR = SCHEMA.fields["sensor"]
OBSTACLES = SCHEMA.fields["obstacles"]
#: which [control] values may be lists, and of what length
PER_ROW, PER_JOINT = ("Kp", "Kv"), ("Kn", "K_posture")
#: drawn apart: the control period sets the number of steps (a run must stay short)
DT_RANGE = (2e-4, 4e-3)
MAX_DURATION = 0.03  # [s] simulated


def test_the_schema_is_what_the_generators_assume():
    vectors = {key for key, f in CONTROL.fields.items() if f.kind == "scalar_or_vector"}
    assert vectors == {*PER_ROW, *PER_JOINT}
    assert set(STRATEGY_NAMES) == set(CONTROL.fields["strategy"].choices)
    assert set(OBSTACLES.fields["shape"].choices) == set(SHAPES)
    assert set(OBSTACLES.fields["motion"].fields["kind"].choices) == set(MOTIONS)
    dt = CONTROL.fields["dt"]
    assert DT_RANGE[0] > (dt.exclusive_minimum or 0.0) and DT_RANGE[0] >= (dt.minimum or 0.0)


# ---------------------------------------------------------------------------------------------------------------
# valid values, from the schema's bounds


def lower_bound(field: Field) -> tuple[float, bool]:
    """(bound, inclusive) of a number field; (-inf, False) when the schema gives none."""
    if field.minimum is not None:
        return float(field.minimum), True
    if field.exclusive_minimum is not None:
        return float(field.exclusive_minimum), False
    return -math.inf, False


def valid_number(field: Field, scale: float | None = None) -> st.SearchStrategy[float]:
    """A number within the field's bounds: the bound itself when inclusive, the default, or up to ten times the
    default above the bound (a practical range: the schema has no upper bounds)."""
    lo, inclusive = lower_bound(field)
    default = field.default if isinstance(field.default, (int, float)) and not isinstance(field.default, bool) else 1.0
    span = scale if scale is not None else 10.0 * max(abs(float(default)), 1.0 if lo == -math.inf else 0.01)
    base = lo if lo > -math.inf else -span
    top = base + span
    options = [st.floats(base, top, exclude_min=not inclusive and lo > -math.inf, allow_nan=False)]
    if inclusive:
        options.append(st.just(lo))
    if isinstance(field.default, (int, float)) and not isinstance(field.default, bool):
        options.append(st.just(float(field.default)))
    return st.one_of(*options)


def scalar_or_vector(field: Field, length: int) -> st.SearchStrategy[Any]:
    return st.one_of(valid_number(field), st.lists(valid_number(field), min_size=length, max_size=length))


def control_values(rows: int, joints: int, keys: list[str] | None = None) -> st.SearchStrategy[dict[str, Any]]:
    """Random [control] values (every field, or ``keys``) within the schema; the strategy is drawn apart."""
    parts: dict[str, st.SearchStrategy[Any]] = {}
    for key, field in CONTROL.fields.items():
        if key == "strategy" or (keys is not None and key not in keys):
            continue
        if key == "dt":
            parts[key] = st.floats(*DT_RANGE)
        elif field.choices:
            parts[key] = st.sampled_from(field.choices)
        elif field.kind == "bool":
            parts[key] = st.booleans()
        elif field.kind == "scalar_or_vector":
            parts[key] = scalar_or_vector(field, rows if key in PER_ROW else joints)
        else:
            assert field.kind == "number", key
            parts[key] = valid_number(field)
    return st.fixed_dictionaries({}, optional=parts) if keys is not None else st.fixed_dictionaries(parts)


@st.composite
def sim_and_sensor(draw: st.DrawFn, dt: float) -> tuple[dict[str, Any], dict[str, Any]]:
    sim: dict[str, Any] = {"duration": draw(st.floats(dt, max(dt, MAX_DURATION)))}
    for key in ("integrator", "contact", "dynamics"):
        sim[key] = draw(st.sampled_from(SIM.fields[key].choices))
    sim["substeps"] = draw(st.integers(int(SIM.fields["substeps"].minimum), 3))
    if sim["contact"] != "none":
        for key in ("contact_stiffness", "contact_exponent", "contact_damping", "contact_friction"):
            sim[key] = draw(valid_number(SIM.fields[key]))
    sensor = {}
    if draw(st.booleans()):
        sensor = {"rate": draw(st.sampled_from([0.0, 200.0, 1000.0])),
                  "latency": draw(st.sampled_from([0.0, 0.002])),
                  "noise": draw(valid_number(SENSOR.fields["noise"], scale=0.01)),
                  "seed": draw(st.integers(0, 2**31))}  # fmt: skip
    return sim, sensor


coordinate = st.floats(-1.0, 1.0)


@st.composite
def obstacles(draw: st.DrawFn, arm_points: np.ndarray, reach: float, files: dict[str, str],
              planar: bool) -> list[dict[str, Any]]:  # fmt: skip
    """0-4 obstacles of any shape: anywhere around the arm, or centred near a point of the arm (overlapping it)."""
    out = []
    size = st.floats(0.01, max(0.2 * reach, 0.05))
    for i in range(draw(st.integers(0, 4))):
        shape = draw(st.sampled_from(sorted(SHAPES)))
        if draw(st.booleans()):  # on the arm
            centre = arm_points[draw(st.integers(0, len(arm_points) - 1))] + 0.05 * np.array(draw(st.tuples(
                coordinate, coordinate, coordinate)))  # fmt: skip
        else:
            centre = reach * np.array(draw(st.tuples(coordinate, coordinate, coordinate)))
        if planar:
            centre[2] *= 0.1
        obstacle: dict[str, Any] = {"name": f"o{i}", "shape": shape}
        if shape == "halfspace":
            normal = draw(st.tuples(coordinate, coordinate, coordinate).filter(lambda n: np.linalg.norm(n) > 0.1))
            obstacle.update(normal=list(normal), offset=float(np.dot(normal, centre) / np.linalg.norm(normal)))
            out.append(obstacle)
            continue
        obstacle["position"] = centre.tolist()
        if draw(st.booleans()):
            obstacle["rpy"] = [draw(st.floats(-math.pi, math.pi)) for _ in range(3)]
        if shape == "sphere":
            obstacle["radius"] = draw(size)
        elif shape == "box":
            obstacle["size"] = [draw(size) for _ in range(3)]
        elif shape in ("cylinder", "capsule"):
            obstacle.update(radius=draw(size), length=draw(size))
        elif shape == "mesh":
            obstacle.update(file=files["mesh"], scale=draw(st.one_of(size.map(lambda s: 5 * s), st.just([1, 2, 0.5]))))
        elif shape == "points":
            obstacle.update(file=files["points"], radius=draw(size.map(lambda s: 0.1 * s)))
        if draw(st.integers(0, 3)) == 0:
            obstacle["motion"] = draw(motion(centre))
        out.append(obstacle)
    return out


@st.composite
def motion(draw: st.DrawFn, centre: np.ndarray) -> dict[str, Any]:
    kind = draw(st.sampled_from(sorted(MOTIONS)))
    vector = st.lists(coordinate, min_size=3, max_size=3)
    values: dict[str, Any] = {"kind": kind}
    if kind == "linear":
        values["velocity"] = draw(vector)
    elif kind == "circle":
        values.update(center=(centre + 0.3).tolist(), axis=draw(vector.filter(lambda a: np.linalg.norm(a) > 0.1)),
                      angular_speed=draw(st.floats(-5.0, 5.0)))  # fmt: skip
    else:
        values.update(points=[centre.tolist(), (centre + draw(vector)).tolist()], times=[0.0, draw(st.floats(0.01, 1))])
    if draw(st.booleans()):
        values["start"] = draw(st.floats(0.0, 0.02))
        values["stop"] = values["start"] + draw(st.floats(0.001, 1.0))
    if draw(st.booleans()):
        values["angular_velocity"] = draw(vector)
    return values


def planar_points(q: np.ndarray) -> np.ndarray:
    """The joints and tip of the planar arm (1 m links in the xy plane) at q, and each link's middle, (2n+1, 3)."""
    angles = np.cumsum(q)
    joints = np.vstack([np.zeros(2), np.cumsum(np.stack([np.cos(angles), np.sin(angles)], axis=1), axis=0)])
    middles = (joints[1:] + joints[:-1]) / 2
    return np.hstack([np.vstack([joints, middles]), np.zeros((2 * len(q) + 1, 1))])


@st.composite
def planar_scenes(draw: st.DrawFn, files: dict[str, str]) -> tuple[dict[str, Any], str]:
    """A planar N-R arm's scene (2 <= N <= 30) and the strategy to run it with."""
    n = draw(st.integers(2, 30))
    q0 = draw(st.lists(st.floats(-2.5, 2.5), min_size=n, max_size=n))
    task = draw(st.sampled_from(["xy", "xy", "x", "y"]))
    robot = {
        "urdf": f"planar{n}",
        "task_frame": "tip",
        "task": task,
        "q0": q0,
        "gravity": draw(st.sampled_from([[0.0, -9.81, 0.0], [0.0, 0.0, -9.81], [0.0, 0.0, 0.0]])),
        "friction": draw(scalar_or_vector(ROBOT.fields["friction"], n)),
        "collision": draw(st.sampled_from(ROBOT.fields["collision"].choices)),
        "capsules": draw(st.booleans()),
        "self_collision": draw(st.booleans()),
    }
    if draw(st.booleans()):
        robot["saturate"] = draw(st.booleans())
    width = len(task)
    waypoints = draw(st.lists(st.lists(st.floats(-n, n), min_size=width, max_size=width), min_size=1, max_size=3))
    control = draw(control_values(len(task), n))
    dt = control["dt"]
    sim, sensor = draw(sim_and_sensor(dt))
    document = {
        "name": "random-planar",
        "robot": robot,
        "path": {"waypoints": waypoints, "duration": draw(st.floats(0.01, 2.0))},
        "obstacles": draw(obstacles(planar_points(np.array(q0)), float(n), files, planar=True)),
        "sensor": sensor,
        "control": control,
        "sim": sim,
    }
    strategy = draw(st.sampled_from(STRATEGY_NAMES))
    if draw(st.booleans()):  # a [tuning] table for the strategy run (and one for another)
        for name in {strategy, draw(st.sampled_from(STRATEGY_NAMES))}:
            document.setdefault("tuning", {})[name] = draw(control_values(len(task), n, ["Kn", "Ks", "Kprox", "dt"]))
        document["sim"]["duration"] = max(document["sim"]["duration"], DT_RANGE[1])
    if draw(st.integers(0, 3)) == 0:
        start = draw(st.floats(0.0, 0.5 * sim["duration"]))
        document["disturbances"] = [{"frame": draw(st.sampled_from(["tip", "link1", f"link{n}"])),
                                     "force": draw(st.lists(st.floats(-50, 50), min_size=3, max_size=3)),
                                     "start": start, "stop": start + draw(st.floats(0.001, 0.1))}]  # fmt: skip
    return document, strategy


_ROBOTS: dict[tuple, Any] = {}


def cached_example_robot(name: str, **options: Any) -> Any:
    """load_example_robot, memoised (a Robot is not modified by the simulations built on it)."""
    key = (name, *sorted((k, repr(v)) for k, v in options.items()))
    if key not in _ROBOTS:
        _ROBOTS[key] = load_example_robot(name, **options)
    return _ROBOTS[key]


#: the 3-D arms drawn: every one `pinavoid robots` lists
ARMS = tuple(example_robot_names())


@st.composite
def arm_scenes(draw: st.DrawFn, files: dict[str, str]) -> tuple[dict[str, Any], str]:
    """A scene of an example-robot-data arm and the strategy to run it with."""
    name = draw(st.sampled_from(ARMS))
    collision = draw(st.sampled_from(["convex", "capsules"]))
    model = cached_example_robot(name, locked_joints=None, collision=collision, gravity=[0.0, 0.0, -9.81],
                                 capsules=True, lock_reference=None)  # fmt: skip
    entry = get_example_robot(name)
    default = entry.default_q0(model)
    choice = draw(st.sampled_from(["default", "list", *sorted(model.reference_configurations)]))
    if choice == "default":
        q0: Any = None
        q = default
    elif choice == "list":
        lower, upper = np.maximum(model.lower, default - 1.0), np.minimum(model.upper, default + 1.0)
        q = np.array([draw(st.floats(lo, hi)) for lo, hi in zip(lower, upper, strict=True)])
        q0 = q.tolist()
    else:
        q0, q = choice, model.reference_configurations[choice]
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q)
    points = np.array([data.oMi[j].translation for j in range(1, model.model.njoints)])
    tool = data.oMf[model.frame_id(entry.task_frame)].translation
    task = draw(st.sampled_from(["xyz", "pose", "xy"]))
    robot: dict[str, Any] = {"model": name, "task": task, "collision": collision,
                             "self_collision": draw(st.booleans())}  # fmt: skip
    if q0 is not None:
        robot["q0"] = q0
    if draw(st.booleans()):
        robot["saturate"] = draw(st.booleans())
    axes = [0, 1, 2] if task != "xy" else [0, 1]
    count = draw(st.integers(1, 2))
    waypoints = [(tool[axes] + 0.2 * np.array(draw(st.tuples(*[coordinate] * len(axes))))).tolist()
                 for _ in range(count)]  # fmt: skip
    path: dict[str, Any] = {"waypoints": waypoints, "duration": draw(st.floats(0.05, 2.0))}
    if task == "pose" and draw(st.booleans()):
        path["orientations"] = [[draw(st.floats(-math.pi, math.pi)) for _ in range(3)] for _ in range(count)]
    control = draw(control_values(6 if task == "pose" else len(axes), model.nv))
    sim, sensor = draw(sim_and_sensor(control["dt"]))
    document = {
        "name": f"random-{name}",
        "robot": robot,
        "path": path,
        "obstacles": draw(obstacles(points, 1.0, files, planar=False)),
        "sensor": sensor,
        "control": control,
        "sim": sim,
    }
    return document, draw(st.sampled_from(STRATEGY_NAMES))


# ---------------------------------------------------------------------------------------------------------------
# the property of a valid scene


def schema_has(path: str) -> bool:
    """Whether a ConfigError's dotted field (``obstacles[2].radius``, ``control.Kp[1]``) is a field of the schema."""
    node: Field | Table = SCHEMA
    for part in re.sub(r"\[\d+\]", "", path).split("."):
        if not isinstance(node, Table) or part not in node.fields:
            return False
        node = node.fields[part]
    return True


def check_finite_metrics(metrics: dict[str, Any]) -> None:
    for key, value in metrics.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert math.isfinite(value), f"{key} = {value}"


def run_scene(document: dict[str, Any], strategy: str) -> str:
    """Build and run; check the outcome. Returns "ok", "diverged" or the PinavoidError raised."""
    try:
        sim = build_simulation(scenario_from_dict(copy.deepcopy(document)), strategy)
        result = sim.run()
    except SimulationDiverged as exc:
        partial = exc.result
        assert partial is not None and partial.steps == exc.step
        metrics = partial.metrics()
        assert metrics["status"] == "diverged" and metrics["error"] == str(exc) and str(exc)
        assert metrics["strategy"] == strategy
        check_finite_metrics(metrics)  # the steps kept are the ones completed before the divergence
        for name in ("q", "dq", "tau"):
            assert np.all(np.isfinite(getattr(partial, name))), name
        return "diverged"
    except ConfigError as exc:  # found only with the robot model (a task row no joint moves at q0, ...)
        assert exc.field and str(exc).startswith(f"{exc.field}: ") and schema_has(exc.field), str(exc)
        return f"ConfigError({exc.field})"
    except PinavoidError as exc:
        assert str(exc)
        return type(exc).__name__
    metrics = result.metrics()
    assert metrics["status"] == "ok" and metrics["error"] is None
    assert metrics["strategy"] == strategy
    assert result.steps == sim.steps > 0
    check_finite_metrics(metrics)
    for name in ("q", "dq", "tau", "x", "xd", "manipulability", "kinetic_energy"):
        values = getattr(result, name)
        assert np.all(np.isfinite(values)), name
    assert np.all(np.isfinite(result.clearance) | (result.clearance == np.inf))  # inf: no pair
    return "ok"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """A small point cloud and a mesh (a Panda link of example-robot-data, installed offline)."""
    folder = tmp_path_factory.mktemp("property-files")
    cloud = folder / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).uniform(-0.1, 0.1, (40, 3)))
    mesh = get_example_robot("panda").robots_dir() / "panda_description" / "meshes" / "collision" / "link4.stl"
    assert mesh.is_file()
    return {"points": str(cloud), "mesh": str(mesh)}


@pytest.fixture(scope="module")
def cached_arms():
    """The loader loads each example-robot-data arm once (the same options give the same Robot)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loader, "load_example_robot", cached_example_robot)
        yield


def test_random_planar_scenes_run_finite_or_raise_a_pinavoid_error(files):
    outcomes: Counter[str] = Counter()

    @settings(max_examples=120, **SETTINGS)
    @given(planar_scenes(files))
    def check(scene: tuple[dict[str, Any], str]) -> None:
        outcomes[run_scene(*scene)] += 1

    check()
    # not vacuous: most random scenes are run to their end
    assert outcomes["ok"] >= 0.5 * sum(outcomes.values()), outcomes


def test_random_arm_scenes_run_finite_or_raise_a_pinavoid_error(files, cached_arms):
    outcomes: Counter[str] = Counter()

    @settings(max_examples=30, **SETTINGS)
    @given(arm_scenes(files))
    def check(scene: tuple[dict[str, Any], str]) -> None:
        outcomes[run_scene(*scene)] += 1

    check()
    assert outcomes["ok"] >= 0.5 * sum(outcomes.values()), outcomes


def test_a_state_going_non_finite_in_cloud_contact_is_a_divergence(files):
    """A state that goes non-finite inside an integration stage never reaches the cloud's k-d tree (scipy's
    ValueError): the contact torque is non-finite and the run ends as diverged."""
    scene = {
        "name": "cloud-contact-blow-up",  # found by the planar property (2000 examples), shrunk
        "robot": {"urdf": "planar5", "task_frame": "tip", "q0": [0.0, 0.0, 0.0, 1.0, 0.0], "capsules": False},
        "path": {"waypoints": [[0.0, 0.0]], "duration": 1.0},
        "obstacles": [{"name": "cloud", "shape": "points", "file": files["points"], "position": [1.0, 0.05, 0.0],
                       "radius": 0.1}],
        "control": {"dt": 0.004},
        "sim": {"duration": 0.016, "contact": "compliant", "substeps": 3, "contact_stiffness": 2.4e7,
                "contact_exponent": 1.0, "contact_damping": 0.0},
    }  # fmt: skip
    assert run_scene(scene, "force") == "diverged"


# ---------------------------------------------------------------------------------------------------------------
# invalid values: each field of the schema, by its kind and bounds

#: a valid scene in which every table of the schema is present (planar 3-R arm, a moving obstacle, a push)
BASE: dict[str, Any] = {
    "name": "base",
    "description": "every table present",
    "robot": {"urdf": "planar3", "task_frame": "tip", "task": "xy", "q0": [0.5, 0.5, 0.5], "friction": 0.5},
    "path": {"waypoints": [[1.0, 1.5]], "duration": 0.5},
    "obstacles": [{"name": "ball", "shape": "sphere", "position": [1.0, 1.5, 0.0], "radius": 0.2,
                   "motion": {"kind": "linear", "velocity": [0.1, 0.0, 0.0], "start": 0.0, "stop": 0.5}}],
    "disturbances": [{"frame": "tip", "force": [1.0, 0.0, 0.0], "start": 0.0, "stop": 0.01}],
    "sensor": {"rate": 0.0},
    "control": {"K_limits": 0.0},
    "tuning": {name: {"Kn": 50.0} for name in STRATEGY_NAMES},
    "safety": {"enabled": True, "distance": 0.01},
    "sim": {"duration": 0.02},
}  # fmt: skip


def schema_fields(table: Table = SCHEMA, prefix: str = "", required: bool = False) -> list[tuple[str, Field]]:
    """Every value of the schema by dotted path (the first item of an array of tables); ``required``: only those
    the schema itself requires (a partial table requires none)."""
    out = []
    for key, spec in table.fields.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(spec, Table):
            if not (required and spec.partial):
                out += schema_fields(spec, f"{path}[0]" if spec.many else path, required)
        elif spec.required or not required:
            out.append((path, spec))
    return out


FIELDS = schema_fields()
REQUIRED = [path for path, _ in schema_fields(required=True)]
TABLES = ["", *sorted({path.rsplit(".", 1)[0] for path, _ in FIELDS if "." in path})]


def _parts(path: str) -> list[str | int]:
    return [int(p) if p.isdigit() else p for p in re.findall(r"[^.\[\]]+", path)]


def with_value(document: dict[str, Any], path: str, value: Any = ..., delete: bool = False) -> dict[str, Any]:
    out = copy.deepcopy(document)
    *parents, last = _parts(path)
    node: Any = out
    for part in parents:
        node = node.setdefault(part, {}) if isinstance(part, str) else node[part]
    if delete:
        node.pop(last, None)
    else:
        node[last] = value
    return out


not_a_number = st.one_of(st.text(max_size=5), st.booleans(), st.dictionaries(st.text(max_size=2), st.integers()))
bad_number = st.sampled_from([math.nan, math.inf, -math.inf])


def below(field: Field) -> st.SearchStrategy[float]:
    lo, inclusive = lower_bound(field)
    return st.floats(max_value=lo, exclude_max=inclusive, allow_nan=False, allow_infinity=False, min_value=lo - 1e6)


def invalid_number(field: Field) -> st.SearchStrategy[Any]:
    options = [not_a_number, bad_number]
    if lower_bound(field)[0] > -math.inf:
        options.append(below(field))
    return st.one_of(*options)


def invalid_vector(field: Field) -> st.SearchStrategy[Any]:
    """A list that is not a valid vector of the field: an element not a number, NaN or out of bounds, or (when the
    field has one) the wrong length; empty."""
    n = field.length or 2
    bad = invalid_number(field)
    options = [
        st.tuples(st.integers(0, n - 1), bad).map(lambda ib: [ib[1] if i == ib[0] else 1.0 for i in range(n)]),
        st.just([]),
    ]
    if field.length is not None:
        options.append(st.integers(1, 5).filter(lambda k: k != field.length).map(lambda k: [1.0] * k))
    return st.one_of(*options)


def invalid_value(field: Field) -> st.SearchStrategy[Any]:
    """Values the schema must reject for ``field``, by its kind."""
    kind = field.kind
    if kind == "str":
        wrong_type = st.one_of(st.integers(), st.floats(), st.booleans(), st.lists(st.text(max_size=3), max_size=2))
        if field.choices:
            return st.one_of(wrong_type, st.text(max_size=12).filter(lambda s: s not in field.choices))
        return wrong_type
    if kind == "bool":
        return st.one_of(st.integers(), st.floats(), st.text(max_size=5), st.just([True]))
    if kind == "int":
        options = [st.floats(allow_nan=True), st.text(max_size=3), st.booleans(), st.just([1])]
        if lower_bound(field)[0] > -math.inf:
            options.append(st.integers(max_value=math.ceil(lower_bound(field)[0]) - 1))
        return st.one_of(*options)
    if kind == "number":
        return st.one_of(invalid_number(field), st.just([1.0]))
    if kind == "scalar_or_vector":
        return st.one_of(invalid_number(field), invalid_vector(field))
    if kind == "vector":
        return st.one_of(not_a_number, st.floats(allow_nan=False), invalid_vector(field))
    if kind == "vector_or_str":
        return st.one_of(st.integers(), st.floats(), st.booleans(), invalid_vector(field).filter(bool))
    if kind == "matrix":
        n = field.length or 2
        return st.one_of(
            not_a_number,
            st.just([]),
            st.just([1.0, 2.0]),  # a vector, not rows
            invalid_vector(field).map(lambda row: [[1.0] * n, row]),
            st.just([[1.0] * n, [1.0] * (n + 1)]),  # ragged
        )
    if kind == "str_list":
        return st.one_of(st.text(max_size=3), st.integers(), st.lists(st.integers(), min_size=1, max_size=2))
    raise AssertionError(f"a field kind the test does not know: {kind}")


def expect_config_error(document: dict[str, Any], path: str) -> ConfigError:
    """Validation (and, if it passes, building the simulation) must raise a ConfigError naming ``path`` (or one of
    its items, ``path[i]``)."""
    with pytest.raises(ConfigError) as info:
        build_simulation(scenario_from_dict(document))
    exc = info.value
    assert exc.field == path or exc.field.startswith(f"{path}["), f"expected {path}, got: {exc}"
    assert str(exc).startswith(f"{exc.field}: ")
    return exc


def test_the_base_scene_is_valid_and_covers_every_table():
    assert build_simulation(scenario_from_dict(copy.deepcopy(BASE))).run().metrics()["status"] == "ok"
    for path, _ in FIELDS:  # every field sits in a table the base scene has, so an invalid value is looked at
        *parents, _last = _parts(path)
        node: Any = BASE
        for part in parents:
            assert part in node if isinstance(part, str) else part < len(node), path
            node = node[part]


@pytest.mark.parametrize(("path", "field"), FIELDS, ids=[p for p, _ in FIELDS])
def test_an_invalid_value_is_a_config_error_naming_the_field(path, field):
    @settings(max_examples=6, **SETTINGS)
    @given(invalid_value(field))
    def check(value: Any) -> None:
        expect_config_error(with_value(BASE, path, value), path)

    check()


@pytest.mark.parametrize("path", REQUIRED, ids=str)
def test_a_missing_required_field_is_a_config_error_naming_it(path):
    exc = expect_config_error(with_value(BASE, path, delete=True), path)
    assert "missing required" in str(exc)


def test_required_fields_of_an_obstacle_and_its_motion_are_named():
    assert {"name", "obstacles[0].name", "obstacles[0].shape", "path.waypoints", "sim.duration"} <= set(REQUIRED)
    expect_config_error(with_value(BASE, "obstacles[0].radius", delete=True), "obstacles[0].radius")  # a sphere's
    expect_config_error(with_value(BASE, "obstacles[0].motion.kind", delete=True), "obstacles[0].motion.kind")
    expect_config_error(with_value(BASE, "obstacles[0].motion.velocity", delete=True), "obstacles[0].motion.velocity")


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t or "top")
def test_an_unknown_key_is_a_config_error_naming_it(table):
    @settings(max_examples=3, **SETTINGS)
    @given(st.from_regex(r"[a-z_]{1,10}", fullmatch=True), st.one_of(st.integers(), st.text(max_size=3)))
    def check(key: str, value: Any) -> None:
        known = SCHEMA
        for part in _parts(table):
            if isinstance(part, str):
                known = known.fields[part]
        assume(key not in known.fields)
        path = f"{table}.{key}" if table else key
        expect_config_error(with_value(BASE, path, value), path)

    check()


#: string fields whose allowed values depend on the robot (not choices of the schema): a name that is not there
ROBOT_NAMES = {
    "robot.task_frame": "no_such_frame",
    "robot.task": "xq",
    "robot.q0": "no_such_configuration",
    "robot.urdf": "no_such_robot",
    "robot.locked_joints": ["no_such_joint"],
    "robot.srdf": "no_such_file.srdf",
    "disturbances[0].frame": "no_such_frame",
}


@pytest.mark.parametrize(("path", "value"), ROBOT_NAMES.items(), ids=list(ROBOT_NAMES))
def test_an_unknown_name_is_a_config_error_naming_the_field(path, value):
    expect_config_error(with_value(BASE, path, value), path)


def test_an_unknown_robot_model_is_a_config_error_naming_it():
    document = with_value(with_value(BASE, "robot.urdf", delete=True), "robot.model", "no_such_arm")
    for key in ("task_frame", "q0", "task"):
        document = with_value(document, f"robot.{key}", delete=True)
    document["path"]["waypoints"] = [[0.3, 0.0, 0.5]]
    expect_config_error(document, "robot.model")


def test_wrong_lengths_found_with_the_robot_name_the_field():
    """Per-joint and per-row lists are checked against the robot and the task, in [control] and in every [tuning]
    table (the force strategy is run: another strategy's table is checked too)."""
    tuned = [f"tuning.{name}.{key}" for name in STRATEGY_NAMES for key in ("Kp", "Kv", "Kn", "K_posture")]
    for path in ("robot.q0", "robot.friction", "control.Kn", "control.K_posture", "control.Kp", "control.Kv", *tuned):
        expect_config_error(with_value(BASE, path, [0.1] * 5), path)
    expect_config_error(with_value(BASE, "path.waypoints", [[1.0, 1.0, 1.0]]), "path.waypoints")
    expect_config_error(with_value(BASE, "robot.q0", [9.0, 0.0, 0.0]), "robot.q0")  # outside the joint limits
    expect_config_error(with_value(BASE, "sim.duration", 1e-4), "sim.duration")  # shorter than control.dt


def test_cross_field_obstacle_errors_name_the_field():
    cases = {
        "obstacles[0].size": [0.1, 0.1, 0.1],  # not a sphere's
        "obstacles[0].motion.center": [0.0, 0.0, 0.0],  # not a linear motion's
        "obstacles[0].motion.stop": 0.0,  # before its start... at it
    }
    for path, value in cases.items():
        expect_config_error(with_value(BASE, path, value), path)
    # a circle needs its center (the first of its fields missing)
    expect_config_error(with_value(BASE, "obstacles[0].motion.kind", "circle"), "obstacles[0].motion.center")
    document = copy.deepcopy(BASE)
    document["obstacles"].append(copy.deepcopy(BASE["obstacles"][0]))
    expect_config_error(document, "obstacles[1].name")  # a duplicate name
