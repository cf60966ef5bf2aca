"""The JSON Schema of a scenario file, generated from :data:`~pinavoid.scenarios.SCHEMA` (``pinavoid schema``).

It is written in JSON Schema **draft 7**: the newest draft that taplo (the TOML language server behind the Even
Better TOML editor extension) validates with; its validator (the Rust ``jsonschema`` crate, built without the
2019-09 and 2020-12 features) reads drafts 4, 6 and 7, and its completion follows ``$ref``, ``oneOf``, ``anyOf``,
``allOf``, ``properties`` and ``items``. So the schema uses ``definitions`` (not ``$defs``), ``enum`` for the
shape and motion keys, and ``oneOf`` for the per-shape and per-motion alternatives.

The schema is necessary, not sufficient: every scenario the loader accepts validates against it, but rules that
join fields (q0's length and the frames against the robot model, the waypoints' width against the task, one
orientation per waypoint, a motion's ``stop`` after its ``start``, unique obstacle names, files that exist) stay
the loader's (:func:`~pinavoid.scenarios.load_scenario`).
"""

from __future__ import annotations

import json
from typing import Any, cast

from ..distance import MOTIONS, SHAPES
from ..distance.motion import _NEEDS as MOTION_NEEDS
from .schema import SCHEMA, Field, Table

#: the ``$schema`` URI of the draft the schema is written in
DRAFT = "http://json-schema.org/draft-07/schema#"

_OBSTACLES = cast(Table, SCHEMA.fields["obstacles"])

#: the fields of an ``[obstacles.motion]`` table that every motion kind takes
_MOTION_COMMON = ("start", "stop", "angular_velocity")

NOTE = (
    "Necessary, not sufficient: a scenario the loader accepts validates against this schema, but the rules that "
    "join fields (q0's length and the frames against the robot model, the waypoints' width against the task, one "
    "orientation per waypoint, a motion's stop after its start, unique obstacle names, files that exist) are "
    "checked by the loader only: `pinavoid run` gives the final word."
)


def describe(field: Field) -> str:
    """A field's doc line with its unit in brackets (``critical distance [m]``)."""
    unit = f" [{field.unit}]" if field.unit and field.unit != "-" else ""
    return f"{field.doc}{unit}"


def _number(field: Field, integer: bool = False) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "integer" if integer else "number"}
    if field.minimum is not None:
        out["minimum"] = int(field.minimum) if integer else field.minimum
    if field.exclusive_minimum is not None:
        out["exclusiveMinimum"] = field.exclusive_minimum
    if field.maximum is not None:
        out["maximum"] = int(field.maximum) if integer else field.maximum
    return out


def _vector(field: Field, length: int | None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": _number(field), "minItems": length or 1}
    if length:
        out["maxItems"] = length
    return out


def field_schema(field: Field, doc: str | None = None) -> dict[str, Any]:
    """The JSON Schema of one :class:`~pinavoid.scenarios.Field` (its type, bounds, choices, default, doc line)."""
    kind = field.kind
    out: dict[str, Any]
    if kind == "str":
        out = {"type": "string"}
        if field.choices:
            out["enum"] = list(field.choices)
    elif kind == "bool":
        out = {"type": "boolean"}
    elif kind in ("int", "number"):
        out = _number(field, integer=kind == "int")
    elif kind == "vector":
        out = _vector(field, field.length)
    elif kind == "scalar_or_vector":
        out = {"anyOf": [_number(field), _vector(field, field.length)]}
    elif kind == "matrix":
        out = {"type": "array", "items": _vector(field, field.length), "minItems": 1}
    elif kind == "str_list":
        out = {"type": "array", "items": {"type": "string"}}
    elif kind == "vector_or_str":
        out = {"anyOf": [{"type": "string"}, _vector(field, field.length)]}
    else:  # pragma: no cover - the schema's own kinds are all above
        raise ValueError(f"unknown field kind {kind!r}")
    out["description"] = doc if doc is not None else describe(field)
    if not field.required and field.default is not None:
        out["default"] = field.default
    return out


def table_schema(table: Table) -> dict[str, Any]:
    """The JSON Schema of a :class:`~pinavoid.scenarios.Table`: its keys and nothing else, the required ones
    required (none in a partial table)."""
    properties: dict[str, Any] = {}
    required: list[str] = []
    for key, spec in table.fields.items():
        if isinstance(spec, Table):
            item = table_schema(spec)
            properties[key] = {"type": "array", "items": item, "description": spec.doc} if spec.many else item
        else:
            properties[key] = field_schema(spec)
        if not table.partial and spec.required:
            required.append(key)
    out: dict[str, Any] = {"type": "object"}
    if table.doc:
        out["description"] = table.doc
    out |= {"properties": properties, "additionalProperties": False}
    if required:
        out["required"] = required
    return out


def _alternative(title: str, key: str, value: str, properties: dict[str, Any], required: list[str]) -> dict:
    """One ``oneOf`` branch: the table of one shape or motion kind, ``key`` fixed to ``value``."""
    fixed = dict(properties[key], enum=[value])
    return {
        "title": title,
        "type": "object",
        "properties": {**properties, key: fixed},
        "required": required,
        "additionalProperties": False,
    }


def motion_schema() -> dict[str, Any]:
    """``[obstacles.motion]``: empty (no motion) or one motion kind's fields (``kind`` selects them)."""
    motion = cast(Table, _OBSTACLES.fields["motion"])
    fields = {key: field_schema(f) for key, f in motion.fields.items() if isinstance(f, Field)}
    kinds = [{"title": "no motion", "type": "object", "maxProperties": 0}]
    for kind in MOTIONS:
        keys = ["kind", *MOTION_NEEDS[kind], *_MOTION_COMMON]
        kinds.append(_alternative(f"motion {kind}", "kind", kind, {k: fields[k] for k in keys},
                                  ["kind", *MOTION_NEEDS[kind]]))  # fmt: skip
    return {"description": motion.doc, "type": "object", "oneOf": kinds}


def obstacle_schema() -> dict[str, Any]:
    """One ``[[obstacles]]`` table: ``shape`` selects one alternative, each with that shape's fields only."""
    fields = {key: f for key, f in _OBSTACLES.fields.items() if isinstance(f, Field)}
    shapes = []
    for name, cls in SHAPES.items():
        properties = {"name": field_schema(fields["name"]), "shape": field_schema(fields["shape"])}
        for key, own in cls.fields.items():  # the loader's bounds, the shape's own doc line and unit
            properties[key] = field_schema(fields[key], describe(Field(own.kind, unit=own.unit, doc=own.doc)))
        # a half-space does not move (an empty motion table is allowed, as the loader allows it)
        properties["motion"] = {"$ref": "#/definitions/motion"} if name != "halfspace" else {
            "description": "a half-space does not move", "type": "object", "maxProperties": 0}  # fmt: skip
        shapes.append(_alternative(f"shape {name}", "shape", name, properties, ["name", "shape", *cls.required]))
    return {
        "description": "an obstacle; `shape` selects its fields",
        "type": "object",
        "properties": {"shape": field_schema(fields["shape"]), "name": field_schema(fields["name"])},
        "required": ["name", "shape"],
        "oneOf": shapes,
    }


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 7) of a scenario file, from :data:`~pinavoid.scenarios.SCHEMA` and the obstacle
    shapes' and motions' registries."""
    root = table_schema(SCHEMA)
    properties = root["properties"]
    properties["obstacles"] = {
        "type": "array",
        "description": "the obstacles ([[obstacles]] tables)",
        "items": {"$ref": "#/definitions/obstacle"},
    }
    # exactly one of robot.urdf and robot.model (the loader's rule, written here as the schema can)
    properties["robot"]["oneOf"] = [
        {"title": "a URDF robot", "required": ["urdf"], "not": {"required": ["model"]}},
        {"title": "an example-robot-data robot", "required": ["model"], "not": {"required": ["urdf"]}},
    ]
    return {
        "$schema": DRAFT,
        "title": "pinavoid scenario",
        "description": f"A pinavoid scenario file (TOML). {NOTE}",
        **{k: v for k, v in root.items() if k != "description"},
        "definitions": {"obstacle": obstacle_schema(), "motion": motion_schema()},
    }


def json_schema_text() -> str:
    """:func:`json_schema` as the text ``pinavoid schema`` prints (indented JSON, keys in the schema's order)."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
