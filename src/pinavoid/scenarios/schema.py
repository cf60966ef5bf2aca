"""The scenario schema: every key a scenario file may hold, its type, bounds, default and unit.

:func:`validate` checks a parsed TOML document against :data:`SCHEMA` and returns a copy with the defaults filled
in, or raises :class:`~pinavoid.errors.ConfigError` naming the dotted field and what it allows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..distance import MOTION_FIELDS, MOTIONS, SHAPES
from ..dynamics import DYNAMICS
from ..errors import ConfigError
from ..model import COLLISION_MODELS
from ..sim import CONTACT_MODELS, ENGINES, INTEGRATORS
from ..strategies import INVERSES, STRATEGIES

_MISSING = object()


@dataclass(frozen=True)
class Field:
    """One scalar or array value of the schema.

    Attributes:
        kind: ``str`` | ``number`` | ``int`` | ``bool`` | ``vector`` (list of numbers) | ``scalar_or_vector`` |
            ``matrix`` (list of equal-length lists of numbers) | ``str_list`` (list of strings) |
            ``vector_or_str`` (a list of numbers or a name).
        default: value when absent; ``_MISSING`` makes the field required.
        minimum: inclusive lower bound of every number.
        exclusive_minimum: exclusive lower bound of every number.
        maximum: inclusive upper bound of every number.
        length: required length of a vector (or row length of a matrix).
        choices: allowed values of a string.
        unit: unit, for messages and documentation.
        doc: one-line description.
    """

    kind: str
    default: Any = _MISSING
    minimum: float | None = None
    exclusive_minimum: float | None = None
    maximum: float | None = None
    length: int | None = None
    choices: tuple[str, ...] = ()
    unit: str = ""
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is _MISSING


@dataclass(frozen=True)
class Table:
    """A TOML table; ``many`` makes it an array of tables (``[[obstacles]]``)."""

    fields: dict[str, Field | Table]
    many: bool = False
    required: bool = True
    doc: str = ""
    #: only the keys given are kept (no defaults filled in, none required)
    partial: bool = False


def _num(field: Field, path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"expected a number{_unit(field)}, got {_show(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(path, f"expected a finite number{_unit(field)}, got {value!r}")
    if field.minimum is not None and value < field.minimum:
        raise ConfigError(path, f"must be >= {field.minimum:g}{_unit(field)}, got {value:g}")
    if field.exclusive_minimum is not None and value <= field.exclusive_minimum:
        raise ConfigError(path, f"must be > {field.exclusive_minimum:g}{_unit(field)}, got {value:g}")
    if field.maximum is not None and value > field.maximum:
        raise ConfigError(path, f"must be <= {field.maximum:g}{_unit(field)}, got {value:g}")
    return value


def _unit(field: Field) -> str:
    return f" [{field.unit}]" if field.unit else ""


def _show(value: Any) -> str:
    kind = {bool: "boolean", str: "string", list: "array", dict: "table", int: "integer", float: "number"}
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{kind.get(type(value), type(value).__name__)} {text}"


def _vector(field: Field, path: str, value: Any, length: int | None) -> list[float]:
    if not isinstance(value, list):
        raise ConfigError(path, f"expected an array of numbers{_unit(field)}, got {_show(value)}")
    if length is not None and len(value) != length:
        raise ConfigError(path, f"expected {length} numbers, got {len(value)}")
    if not value:
        raise ConfigError(path, "expected a non-empty array of numbers")
    return [_num(field, f"{path}[{i}]", v) for i, v in enumerate(value)]


def check_field(field: Field, path: str, value: Any) -> Any:
    """Validate one value; return it normalised (numbers as float, vectors as lists of float)."""
    kind = field.kind
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {_show(value)}")
        if field.choices and value not in field.choices:
            raise ConfigError(path, f"unknown value {value!r}; allowed: {', '.join(field.choices)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {_show(value)}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"expected an integer, got {_show(value)}")
        _num(field, path, value)
        return value
    if kind == "number":
        return _num(field, path, value)
    if kind == "str_list":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(path, f"expected an array of strings, got {_show(value)}")
        return list(value)
    if kind == "vector_or_str":
        if isinstance(value, str):
            return value
        if not isinstance(value, list):
            raise ConfigError(path, f"expected an array of numbers{_unit(field)} or a name, got {_show(value)}")
        return _vector(field, path, value, field.length)
    if kind == "vector":
        return _vector(field, path, value, field.length)
    if kind == "scalar_or_vector":
        if isinstance(value, list):
            return _vector(field, path, value, field.length)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"expected a number or an array of numbers{_unit(field)}, got {_show(value)}")
        return _num(field, path, value)
    if kind == "matrix":
        if not isinstance(value, list) or not value:
            raise ConfigError(
                path, f"expected a non-empty array of arrays of numbers{_unit(field)}, got {_show(value)}"
            )
        rows = [_vector(field, f"{path}[{i}]", row, field.length) for i, row in enumerate(value)]
        if len({len(r) for r in rows}) != 1:
            raise ConfigError(path, "every row must have the same number of coordinates")
        return rows
    raise ConfigError(path, f"schema error: unknown kind {kind!r}")  # pragma: no cover


def _table(table: Table, path: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(path or "scenario", f"expected a table, got {_show(value)}")
    out: dict[str, Any] = {}
    for key in value:
        if key not in table.fields:
            where = f"{path}.{key}" if path else key
            raise ConfigError(where, f"unknown key; allowed here: {', '.join(table.fields)}")
    for key, spec in table.fields.items():
        where = f"{path}.{key}" if path else key
        if isinstance(spec, Table):
            if key not in value:
                if spec.required:
                    raise ConfigError(
                        where, f"missing required {'array of tables' if spec.many else 'table'} [{where}]"
                    )
                out[key] = [] if spec.many else _table(spec, where, {})
            elif spec.many:
                items = value[key]
                if not isinstance(items, list):
                    raise ConfigError(where, f"expected an array of tables ([[{where}]]), got {_show(items)}")
                out[key] = [_table(spec, f"{where}[{i}]", item) for i, item in enumerate(items)]
            else:
                out[key] = _table(spec, where, value[key])
        elif key in value and not (value[key] is None and spec.default is None):
            out[key] = check_field(spec, where, value[key])
        elif table.partial:
            continue
        elif spec.required:
            raise ConfigError(where, f"missing required field ({spec.doc or spec.kind}{_unit(spec)})")
        else:
            out[key] = spec.default
    return out


def validate(document: dict[str, Any]) -> dict[str, Any]:
    """Check ``document`` against :data:`SCHEMA`; return it with defaults filled in."""
    return _table(SCHEMA, "", document)


def lookup(path: str) -> Field:
    """The :class:`Field` at dotted ``path`` (``control.Kn``); raises ConfigError listing what exists."""
    node: Field | Table = SCHEMA
    parts = path.split(".")
    for i, part in enumerate(parts):
        if not isinstance(node, Table) or part not in node.fields:
            here = ".".join(parts[:i]) or "scenario"
            allowed = ", ".join(node.fields) if isinstance(node, Table) else "(a value, no sub-keys)"
            raise ConfigError(path, f"no such field in the scenario schema; {here} has: {allowed}")
        node = node.fields[part]
    if not isinstance(node, Field):
        raise ConfigError(path, "is a table, not a value")
    return node


STRATEGY_NAMES = tuple(STRATEGIES)


def check_strategies(names: Sequence[str] | str, field: str = "--strategies") -> list[str]:
    """Strategy names (a list, or comma-separated text) without repeats, in order; every one must be known."""
    items = names.split(",") if isinstance(names, str) else names
    strategies = list(dict.fromkeys(n.strip() for n in items if n.strip()))
    unknown = [n for n in strategies if n not in STRATEGY_NAMES]
    if unknown or not strategies:
        raise ConfigError(field, f"unknown strategy {', '.join(unknown) or '(none given)'}; "
                          f"allowed: {', '.join(STRATEGY_NAMES)}")  # fmt: skip
    return strategies


def _shape_fields() -> dict[str, Field]:
    """The union of every obstacle shape's fields (which shape takes which is checked when the obstacle is made)."""
    fields: dict[str, Field] = {}
    for cls in SHAPES.values():
        for key, spec in cls.fields.items():
            if key in fields:
                continue
            positive = (spec.unit == "m" and key not in ("position", "offset")) or key == "scale"
            fields[key] = Field(spec.kind, default=None, length=spec.length, unit=spec.unit, doc=spec.doc,
                                exclusive_minimum=0.0 if positive else None)  # fmt: skip
    return fields


CONTROL = Table(
    {
        "strategy": Field("str", default="force", choices=STRATEGY_NAMES, doc="obstacle-avoidance strategy"),
        "Kp": Field("scalar_or_vector", default=1000.0, minimum=0.0, unit="1/s^2", doc="task position gain"),
        "Kv": Field("scalar_or_vector", default=80.0, minimum=0.0, unit="1/s", doc="task velocity gain"),
        "Kn": Field("scalar_or_vector", default=30.0, minimum=0.0, unit="1/s", doc="null-space gain"),
        "Km": Field("number", default=0.1, minimum=0.0, doc="manipulability criterion scale"),
        "Kprox": Field("number", default=0.2, exclusive_minimum=0.0, unit="m", doc="critical distance"),
        "Ks": Field("number", default=1000.0, minimum=0.0, unit="N/m^p", doc="artificial-force gain"),
        "p": Field("number", default=1.0, exclusive_minimum=0.0, doc="artificial-force exponent"),
        "v_max": Field(
            "number", default=1.0, minimum=0.0, unit="m/s", doc="velocity strategies: avoidance speed at contact"
        ),
        "damping": Field(
            "number", default=0.05, minimum=0.0, unit="m", doc="velocity strategies: damping λ of the pseudoinverses"
        ),
        "inverse": Field("str", default="consistent", choices=INVERSES, doc="velocity strategies: J# of Eq. 3-8"),
        "Kd_o": Field(
            "number",
            default=0.0,
            minimum=0.0,
            unit="N s/m",
            doc="force strategy: damping on the approach speed of a critical point (0: the paper's Eq. 9)",
        ),
        "obstacle_velocity": Field(
            "bool",
            default=True,
            doc="velocity strategies: add a moving obstacle's approach speed along n to x_o",
        ),
        "skin": Field("number", default=0.002, minimum=0.0, unit="m", doc="tactile: touched below this distance"),
        "tactile_rate": Field(
            "number",
            default=5.0,
            exclusive_minimum=0.0,
            unit="m/s^2",
            doc="tactile: growth of the avoidance speed with the contact's duration",
        ),
        "tactile_cap": Field(
            "number", default=1.0, exclusive_minimum=0.0, unit="m/s", doc="tactile: the largest avoidance speed"
        ),
        "hold": Field(
            "number",
            default=0.3,
            minimum=0.0,
            unit="s",
            doc="tactile: how long the reached speed is kept after the contact",
        ),
        "tactile_decay": Field(
            "number", default=0.2, minimum=0.0, unit="s", doc="tactile: time constant of the decay after the hold"
        ),
        "Kprox_self": Field(
            "number", default=0.05, exclusive_minimum=0.0, unit="m", doc="critical distance of robot–robot pairs"
        ),
        "K_posture": Field(
            "scalar_or_vector", default=0.0, minimum=0.0, unit="1/s", doc="null-space pull toward q0 (0: off)"
        ),
        "K_range": Field("number", default=0.0, minimum=0.0, unit="rad/s", doc="joint-range criterion gain (0: off)"),
        "K_limits": Field(
            "number", default=100.0, minimum=0.0, unit="N m/rad", doc="joint-limit torque stiffness (0: off)"
        ),
        "limit_margin": Field(
            "number",
            default=0.1,
            exclusive_minimum=0.0,
            unit="rad",
            doc="distance to a joint limit where its torque starts",
        ),
        "task_singular": Field(
            "number",
            default=0.005,
            minimum=0.0,
            doc="damped task-space inertia below this kinematic conditioning of J J^T",
        ),
        "criterion_singular": Field(
            "number", default=0.005, minimum=0.0, doc="manipulability criterion: (J J^T)^-1 damped below this"
        ),
        "dt": Field("number", default=0.001, exclusive_minimum=0.0, unit="s", doc="control period"),
    },
    required=False,
)

SCHEMA = Table(
    {
        "name": Field("str", doc="scenario name"),
        "description": Field("str", default="", doc="what the scene shows"),
        "robot": Table(
            {
                "urdf": Field(
                    "str", default=None, doc="a shipped URDF by name, planarN, or a path relative to this file"
                ),
                "model": Field("str", default=None, doc="an example-robot-data robot by name (see pinavoid robots)"),
                "package_dirs": Field(
                    "str_list", default=None, doc="folders package:// URIs resolve against, relative to this file"
                ),
                "srdf": Field("str", default=None, doc="SRDF file (reference configurations, disabled pairs)"),
                "task_frame": Field("str", default=None, doc="operational frame of the task (model: its default)"),
                "task": Field(
                    "str", default=None, doc="pose, or position axes from 'xyz' (default xy; xyz for a model)"
                ),
                "q0": Field(
                    "vector_or_str",
                    default=None,
                    unit="rad",
                    doc="initial joint positions, one per joint, or an SRDF configuration's name",
                ),
                "locked_joints": Field(
                    "str_list",
                    default=None,
                    doc="joints held fixed, at their q0 value (q0 a name or a full list); replaces a model's default",
                ),
                "collision": Field("str", default="convex", choices=COLLISION_MODELS, doc="collision meshes as"),
                "self_collision": Field(
                    "bool", default=False, doc="robot–robot pairs (except SRDF-disabled, adjacent)"
                ),
                "saturate": Field("bool", default=None, doc="saturate torques at the effort limits (model: true)"),
                "gravity": Field("vector", default=[0.0, 0.0, -9.81], length=3, unit="m/s^2", doc="gravity"),
                "friction": Field(
                    "scalar_or_vector", default=0.0, minimum=0.0, unit="N m s/rad", doc="viscous joint friction B_v"
                ),
                "capsules": Field("bool", default=True, doc="turn URDF collision cylinders into capsules"),
            }
        ),
        "path": Table(
            {
                "waypoints": Field("matrix", unit="m", doc="points after the start, one row per point"),
                "orientations": Field(
                    "matrix",
                    default=None,
                    length=3,
                    unit="rad",
                    doc="pose task: roll, pitch, yaw (world frame) per waypoint; default: held at q0",
                ),
                "duration": Field("number", exclusive_minimum=0.0, unit="s", doc="time to the last point"),
            }
        ),
        "obstacles": Table(
            {
                "name": Field("str", doc="unique obstacle name"),
                "shape": Field("str", choices=tuple(SHAPES), doc="obstacle shape"),
                **_shape_fields(),
                "motion": Table(
                    {
                        key: Field(
                            kind,
                            choices=tuple(MOTIONS) if key == "kind" else (),
                            unit=unit,
                            doc=doc,
                            length=3 if kind == "vector" and key != "times" else None,
                            minimum=0.0 if key in ("start", "stop") else None,
                        )
                        for key, (kind, unit, doc) in MOTION_FIELDS.items()
                    },
                    required=False,
                    partial=True,
                    doc="how the obstacle moves (default: it does not)",
                ),
            },
            many=True,
            required=False,
        ),
        "disturbances": Table(
            {
                "frame": Field("str", doc="the frame pushed (its origin, world axes)"),
                "force": Field("vector", length=3, unit="N", doc="force, world frame"),
                "torque": Field("vector", default=[0.0, 0.0, 0.0], length=3, unit="N m", doc="torque, world frame"),
                "start": Field("number", minimum=0.0, unit="s", doc="when the push starts"),
                "stop": Field("number", minimum=0.0, unit="s", doc="when it stops"),
            },
            many=True,
            required=False,
            doc="pushes on the plant (the controller does not see them)",
        ),
        "sensor": Table(
            {
                "rate": Field(
                    "number",
                    default=0.0,
                    minimum=0.0,
                    unit="Hz",
                    doc="obstacle samples per second (0: every control step)",
                ),
                "latency": Field("number", default=0.0, minimum=0.0, unit="s", doc="delay of a sample"),
                "noise": Field(
                    "number",
                    default=0.0,
                    minimum=0.0,
                    unit="m",
                    doc="std of the position noise (of each point, for a cloud)",
                ),
                "seed": Field("int", default=0, minimum=0, doc="seed of the noise"),
            },
            required=False,
            doc="what the controller senses of the obstacles (default: perfect and instantaneous)",
        ),
        "control": CONTROL,
        "safety": Table(
            {
                "enabled": Field("bool", default=False, doc="run the safety filter after Eq. 15 (--safety)"),
                "distance": Field("number", default=0.01, minimum=0.0, unit="m", doc="safety distance d_s"),
                "gain": Field("number", default=20.0, exclusive_minimum=0.0, unit="1/s", doc="barrier rate lambda"),
                "range": Field(
                    "number",
                    default=0.15,
                    exclusive_minimum=0.0,
                    unit="m",
                    doc="pairs closer than this get a barrier (satisfiable on entry below "
                    "lambda (range - d_s) / 2 m/s of approach)",
                ),
                "braking": Field(
                    "scalar_or_vector",
                    default=None,
                    exclusive_minimum=0.0,
                    unit="rad/s^2",
                    doc="deceleration each joint counts on to stop inside its range (default: half its scaled "
                    "effort limit over its inertia H_ii at q0)",
                ),
                "margin": Field(
                    "number", default=0.02, minimum=0.0, unit="rad", doc="keep the positions this far inside the limits"
                ),
                "scale": Field(
                    "number",
                    default=0.95,
                    exclusive_minimum=0.0,
                    maximum=1.0,
                    doc="fraction of the speed and effort limits the filter allows",
                ),
                "joint_limits": Field(
                    "bool",
                    default=None,
                    doc="position and speed bounds (default: true where the robot has real limits; the planar arms' "
                    "are placeholders)",
                ),
                "efforts": Field(
                    "bool", default=None, doc="effort limits, hard (default: true where the robot has real limits)"
                ),
            },
            required=False,
            doc="the safety filter: effort limits, viable joint bounds and distance barriers in a QP after Eq. 15",
        ),
        "tuning": Table(
            {
                name: Table({k: f for k, f in CONTROL.fields.items() if k != "strategy"}, partial=True, required=False)
                for name in STRATEGY_NAMES
            },
            required=False,
            doc="per-strategy overrides of [control], used when that strategy runs (e.g. a higher Kn for velocity)",
        ),
        "sim": Table(
            {
                "duration": Field("number", exclusive_minimum=0.0, unit="s", doc="simulated time"),
                "integrator": Field("str", default="rk4", choices=INTEGRATORS, doc="integrator"),
                "dynamics": Field(
                    "str",
                    default="compiled",
                    choices=DYNAMICS,
                    doc="the dynamics of the plant and the controller: compiled (pinavoid's kernels, Pinocchio's to "
                    "1e-12, and the compiled loop where the scene allows it: several times faster; robots of "
                    "revolute and prismatic joints, others run on Pinocchio) | pinocchio (Pinocchio's calls and the "
                    "per-step loop: the reference)",
                ),
                "engine": Field(
                    "str",
                    default="pinocchio",
                    choices=ENGINES,
                    doc="the plant: pinocchio (ABA + pinavoid's contact) | mujoco (the optional extra)",
                ),
                "contact": Field(
                    "str",
                    default="none",
                    choices=CONTACT_MODELS,
                    doc="contact in the plant (the controller does "
                    "not see it): none | compliant (Hunt-Crossley with Coulomb friction)",
                ),
                "contact_stiffness": Field(
                    "number", default=1.0e7, exclusive_minimum=0.0, unit="N/m^e", doc="contact stiffness k"
                ),
                "contact_exponent": Field("number", default=1.5, minimum=1.0, doc="contact exponent e (1.5: Hertz)"),
                "contact_damping": Field("number", default=0.5, minimum=0.0, unit="s/m", doc="Hunt-Crossley damping c"),
                "contact_friction": Field("number", default=0.3, minimum=0.0, doc="Coulomb friction coefficient"),
                "contact_slip_speed": Field(
                    "number",
                    default=1.0e-3,
                    exclusive_minimum=0.0,
                    unit="m/s",
                    doc="friction regularised below this tangential speed",
                ),
                "substeps": Field("int", default=1, minimum=1, doc="integration substeps per control period"),
                "log_every": Field(
                    "int", default=1, minimum=1, doc="the log keeps every N-th control step (metrics: every step)"
                ),
                "max_kinetic_energy": Field(
                    "number", default=1.0e5, exclusive_minimum=0.0, unit="J", doc="divergence threshold"
                ),
            }
        ),
    }
)
