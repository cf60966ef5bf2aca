"""The scenario reference page (``docs/scenario-reference.md``), generated from :data:`~pinavoid.scenarios.SCHEMA`.

``pinavoid schema --markdown`` prints it; ``tests/test_schema.py`` fails when the committed page and the schema
disagree, so the page cannot fall behind the schema.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, cast

from ..distance import MOTIONS, SHAPES
from ..distance.motion import _NEEDS as MOTION_NEEDS
from .json_schema import NOTE
from .schema import SCHEMA, STRATEGY_NAMES, Field, Table

#: the page's path in the repository
PAGE = "docs/scenario-reference.md"

_OBSTACLES = cast(Table, SCHEMA.fields["obstacles"])
_MOTION = cast(Table, _OBSTACLES.fields["motion"])
_SECTIONS = (("robot", "the robot, its task and its plant"), ("path", "the task's desired path"),
             ("obstacles", "the obstacles, one table each"), ("obstacles.motion", "how an obstacle moves"),
             ("disturbances", "pushes on the plant"), ("sensor", "what the controller senses"),
             ("control", "the controller"), ("safety", "the safety filter after Eq. 15"),
             ("tuning.<strategy>", "per-strategy overrides of [control]"), ("sim", "the simulation"))  # fmt: skip


def type_name(field: Field) -> str:
    """A field's TOML type in words (``array of 3 numbers``)."""
    n = f"{field.length} " if field.length else ""
    return {
        "str": "string",
        "bool": "boolean",
        "int": "integer",
        "number": "number",
        "vector": f"array of {n}numbers",
        "scalar_or_vector": f"number or array of {n}numbers",
        "matrix": f"array of arrays of {n}numbers (one per row)",
        "str_list": "array of strings",
        "vector_or_str": f"name (string) or array of {n}numbers",
    }[field.kind]


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, float) and abs(value) >= 1e5:
        return f"{value:.0e}".replace("e+0", "e").replace("e+", "e")  # 1e7, not 10000000.0
    return repr(value)


def _doc(cls: type) -> str:
    """The first paragraph of a class's docstring on one line, its reST literals as Markdown ones."""
    text = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split()).replace("``", "`")
    return re.sub(r":\w+:`~?(?:[\w.]+\.)?(\w+)`", r"`\1`", text)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def allowed(field: Field) -> str:
    """The values a field allows: its choices, or the bounds of every number it holds."""
    if field.choices:
        return " \\| ".join(f"`{c}`" for c in field.choices)
    bounds = []
    if field.minimum is not None:
        bounds.append(f"≥ {field.minimum:g}")
    if field.exclusive_minimum is not None:
        bounds.append(f"> {field.exclusive_minimum:g}")
    if field.maximum is not None:
        bounds.append(f"≤ {field.maximum:g}")
    return ", ".join(bounds)


def default(field: Field, required: bool | None = None) -> str:
    """A field's default as TOML, **required**, or — (set by the loader, as its description says)."""
    if field.required if required is None else required:
        return "**required**"
    if field.default is None or field.required:  # (a field of a partial table: no default, not required)
        return "—"
    return f"`{_toml(field.default)}`"


def _unit(field: Field) -> str:
    return "" if field.unit in ("", "-") else field.unit


def _rows(fields: dict[str, Field], required: dict[str, bool] | None = None,
          defaults: dict[str, str] | None = None) -> list[str]:  # fmt: skip
    """A Markdown table of ``fields``, one row each; ``required`` overrides which are required, ``defaults`` the
    default shown (of a field the schema leaves unset and a class fills in)."""
    lines = ["| field | type | unit | default | allowed | description |", "| --- | --- | --- | --- | --- | --- |"]
    for key, field in fields.items():
        shown = default(field, (required or {}).get(key))
        if defaults and key in defaults and shown == "—":
            shown = defaults[key]
        lines.append(f"| `{key}` | {type_name(field)} | {_cell(_unit(field))} | {shown} | {allowed(field)} | "
                     f"{_cell(field.doc)} |")  # fmt: skip
    return lines


def _fields(table: Table) -> dict[str, Field]:
    return {key: spec for key, spec in table.fields.items() if isinstance(spec, Field)}


def _table_section(key: str, table: Table, many: bool = False) -> list[str]:
    head = f"[[{key}]]" if many else f"[{key}]"
    if table.required:
        what = "Required."
    elif many:
        what = f"Optional, any number of tables: {table.doc}."
    else:
        what = f"Optional: {table.doc or 'every field has a default'}."
    return [f"## `{head}`", "", what, "", *_rows(_fields(table)), ""]


def reference_markdown() -> str:
    """The whole scenario reference page, as committed in ``docs/scenario-reference.md``."""
    lines = [
        "# Scenario reference",
        "",
        "<!-- generated from src/pinavoid/scenarios/schema.py by `pinavoid schema --markdown > "
        f"{PAGE}`; do not edit by hand: tests/test_schema.py fails when this page and the schema disagree -->",
        "",
        "Every table and field a scenario file may hold, generated from the schema the loader validates against "
        "(`pinavoid.scenarios.SCHEMA`). A key the schema does not list is an error naming it; so is a value of the "
        "wrong type or out of its bounds, and a required field left out. A bound applies to every number of an "
        "array. A default of — means the loader sets it from other fields, as the description says. Units are in "
        "brackets in the scenario files' comments and here in their own column (`1/s^2` is s⁻²).",
        "",
        "The same schema, as JSON Schema for an editor, is what `pinavoid schema` prints "
        "([Scenario files](scenarios.md#editor-completion)). " + NOTE,
        "",
        "Tables: "
        + " · ".join(
            f"[`[{k}]`](#{k.replace('.', '').replace('<', '').replace('>', '')}) ({what})" for k, what in _SECTIONS
        ),
        "",
        "## Top level",
        "",
        *_rows({k: f for k, f in _fields(SCHEMA).items()}),
        "",
    ]
    lines += _table_section("robot", cast(Table, SCHEMA.fields["robot"]))
    lines += [
        "Give exactly one of `urdf` and `model`. A URDF robot needs `task_frame` and `q0`; a model has defaults for "
        "both (`pinavoid robots` lists them). `waypoints` rows have one coordinate per position row of the task "
        "(2 for `xy`, 3 for `xyz` or `pose`); `orientations`, for a pose task only, one row per waypoint.",
        "",
    ]
    lines += _table_section("path", cast(Table, SCHEMA.fields["path"]))
    # obstacles: the fields every shape takes, then each shape's own
    common = {k: f for k, f in _fields(_OBSTACLES).items() if k in ("name", "shape")}
    lines += ["## `[[obstacles]]`", "", "Optional: any number of obstacle tables. Every obstacle has:", "",
              *_rows(common), "", "`shape` selects the other fields the table may hold:", ""]  # fmt: skip
    union = _fields(_OBSTACLES)
    for name, cls in SHAPES.items():
        doc = _doc(cls)
        given = {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
        shown = {key: f"`{_toml(list(v) if isinstance(v, tuple) else v)}`" for key, v in given.items()}
        fields = {key: Field(union[key].kind, default=None, minimum=union[key].minimum,
                             exclusive_minimum=union[key].exclusive_minimum, length=own.length, unit=own.unit,
                             doc=own.doc) for key, own in cls.fields.items()}  # fmt: skip
        needs = {key: key in cls.required for key in fields}
        moves = "" if name == "halfspace" else " It may move: [`[obstacles.motion]`](#obstaclesmotion)."
        lines += [f"### Shape: {name}", "", f'`shape = "{name}"`: {doc}{moves}', "", *_rows(fields, needs, shown), ""]
    # motion: the fields every kind takes, then each kind's own
    motion = _fields(_MOTION)
    lines += ["## `[obstacles.motion]`", "", f"Optional: {_MOTION.doc}. `kind` selects the fields it needs; "
              f"every kind also takes {', '.join(f'`{k}`' for k in ('start', 'stop', 'angular_velocity'))}.", "",
              *_rows({k: motion[k] for k in ("kind", "start", "stop", "angular_velocity")},
                     {"kind": True, "start": False, "stop": False, "angular_velocity": False},
                     {"start": "`0.0`", "stop": "never", "angular_velocity": "`[0.0, 0.0, 0.0]`"}),
              "", "`stop` must come after `start`; the obstacle holds its pose after `stop`.", ""]  # fmt: skip
    for kind, motion_cls in MOTIONS.items():
        doc = _doc(motion_cls)
        needs = {k: True for k in MOTION_NEEDS[kind]}
        lines += [f"### Motion: {kind}", "", f"`kind = \"{kind}\"`: {doc}", "",
                  *_rows({k: motion[k] for k in MOTION_NEEDS[kind]}, needs), ""]  # fmt: skip
    lines += _table_section("disturbances", cast(Table, SCHEMA.fields["disturbances"]), many=True)
    lines += _table_section("sensor", cast(Table, SCHEMA.fields["sensor"]))
    lines += _table_section("control", cast(Table, SCHEMA.fields["control"]))
    lines += _table_section("safety", cast(Table, SCHEMA.fields["safety"]))
    tuning = cast(Table, SCHEMA.fields["tuning"])
    lines += [
        "## `[tuning.<strategy>]`",
        "",
        f"Optional: {tuning.doc}. One table per strategy ({', '.join(f'`{n}`' for n in STRATEGY_NAMES)}), each "
        "taking any field of [`[control]`](#control) but `strategy`; only the keys given override `[control]`. "
        "A `control` override (`Scenario.with_overrides`, a swept `control.*` field) drops the same key from "
        "every `[tuning.*]` table.",
        "",
    ]
    lines += _table_section("sim", cast(Table, SCHEMA.fields["sim"]))
    return "\n".join(lines).rstrip("\n") + "\n"
