"""The JSON Schema of a scenario file (`pinavoid schema`) and the scenario reference page, both generated from
`pinavoid.scenarios.SCHEMA`: every built-in scene validates, malformed ones do not, and the committed page is the
schema's."""

import copy
import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from pinavoid.cli import main
from pinavoid.errors import ConfigError
from pinavoid.scenarios import SCHEMA, Field, Table, build_simulation, builtin_scenarios, scenario_from_dict
from pinavoid.scenarios.json_schema import DRAFT, json_schema, json_schema_text
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.scenarios.reference import PAGE, reference_markdown

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR = jsonschema.Draft7Validator(json_schema())


def builtin(name: str) -> dict:
    return tomllib.loads((BUILTIN_DIR / f"{name}.toml").read_text())


def errors(document: dict) -> list[str]:
    return [f"{'.'.join(map(str, e.absolute_path))}: {e.message}" for e in VALIDATOR.iter_errors(document)]


def test_the_schema_is_a_valid_draft7_schema():
    schema = json_schema()
    assert schema["$schema"] == DRAFT == "http://json-schema.org/draft-07/schema#"
    jsonschema.Draft7Validator.check_schema(schema)
    assert "necessary, not sufficient" in schema["description"].lower()
    assert "$defs" not in json_schema_text()  # draft 7 (taplo's) knows `definitions`, not 2019-09's `$defs`


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_builtin_scene_validates(name):
    assert errors(builtin(name)) == []


def _set(document: dict, path: str, value) -> dict:
    out = copy.deepcopy(document)
    node = out
    *parents, last = path.split(".")
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    node[last] = value
    return out


# (what, scene, dotted path, value): each refused by the schema AND by the loader (ConfigError)
MALFORMED = [
    ("unknown top-level key", "paper-fig2", "colour", "red"),
    ("unknown key in a table", "paper-fig2", "control.Kd", 3.0),
    ("unknown key in a tuning table", "paper-fig2", "tuning.force.Kx", 3.0),
    ("unknown strategy table", "paper-fig2", "tuning.magic", {}),
    ("wrong type", "paper-fig2", "control.Kp", "high"),
    ("boolean for a number", "paper-fig2", "sim.duration", True),
    ("unknown choice", "paper-fig2", "control.strategy", "magic"),
    ("negative gain", "paper-fig2", "control.Kn", -30.0),
    ("zero critical distance", "paper-fig2", "control.Kprox", 0.0),
    ("an integer field given a string", "paper-fig2", "sensor.seed", "0"),
    ("an integer field given a boolean", "paper-fig2", "sim.substeps", True),
    ("a 3-vector of 2", "paper-fig2", "robot.gravity", [0.0, -9.81]),
    ("negative radius", "paper-fig2", "obstacles.0.radius", -0.25),
    ("a field the shape does not take", "paper-fig2", "obstacles.0.size", [1.0, 1.0, 1.0]),
    ("unknown shape", "paper-fig2", "obstacles.0.shape", "torus"),
    ("a motion kind's field on another kind", "moving-obstacle", "obstacles.0.motion.center", [0.0, 0.0, 0.0]),
    ("unknown motion kind", "moving-obstacle", "obstacles.0.motion.kind", "teleport"),
    ("a half-space that moves", "xarm7-table-wall", "obstacles.0.motion", {"kind": "linear", "velocity": [1, 0, 0]}),
    ("both urdf and model", "panda-pole", "robot.urdf", "planar10"),
    ("empty waypoints", "paper-fig2", "path.waypoints", []),
    (
        "unknown key in a disturbance",
        "pushed-away",
        "disturbances",
        [{"frame": "tip", "force": [1, 0, 0], "start": 0, "stop": 1, "where": "here"}],
    ),
]


@pytest.mark.parametrize(("what", "scene", "path", "value"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_scenes_do_not_validate(what, scene, path, value):
    bad = _set(builtin(scene), path, value)
    assert errors(bad), f"{what}: the schema accepted it"
    with pytest.raises(ConfigError):  # the schema is necessary: the loader refuses every one of them too
        scenario_from_dict(bad, base_dir=BUILTIN_DIR)


def test_a_missing_required_field_does_not_validate():
    for path in (("name",), ("path", "duration"), ("sim", "duration"), ("obstacles", 0, "radius")):
        document = builtin("paper-fig2")
        node = document
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
        assert errors(document), path


def test_cross_field_rules_stay_the_loaders():
    """Necessary, not sufficient: q0's length against the robot passes the schema and is the loader's to refuse."""
    bad = _set(builtin("paper-fig2"), "robot.q0", [0.0, 0.0])
    assert errors(bad) == []
    with pytest.raises(ConfigError, match=r"robot\.q0"):
        build_simulation(scenario_from_dict(bad, base_dir=BUILTIN_DIR))


def test_every_field_of_the_schema_is_in_the_json_schema_with_its_bounds_and_default():
    schema = json_schema()

    def walk(table: Table, node: dict, path: str) -> None:
        for key, spec in table.fields.items():
            if key == "obstacles":
                continue  # per shape, below
            sub = node["properties"][key]
            if isinstance(spec, Table):
                walk(spec, sub["items"] if spec.many else sub, f"{path}{key}.")
                continue
            assert sub["description"].startswith(spec.doc), path + key
            if not spec.required and spec.default is not None:
                assert sub["default"] == spec.default, path + key
            text = json.dumps(sub)
            if spec.minimum is not None:
                assert '"minimum"' in text, path + key
            if spec.exclusive_minimum is not None:
                assert '"exclusiveMinimum"' in text, path + key
            for choice in spec.choices:
                assert f'"{choice}"' in text, path + key

    walk(SCHEMA, schema, "")
    shapes = {alt["properties"]["shape"]["enum"][0]: alt for alt in schema["definitions"]["obstacle"]["oneOf"]}
    from pinavoid.distance import SHAPES

    assert set(shapes) == set(SHAPES)
    for name, cls in SHAPES.items():
        assert set(shapes[name]["properties"]) == {"name", "shape", "motion", *cls.fields}
        assert set(shapes[name]["required"]) == {"name", "shape", *cls.required}


def test_the_cli_prints_the_schema_and_writes_it(tmp_path, capsys):
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json_schema()
    out = tmp_path / "scenario.schema.json"
    assert main(["schema", "-o", str(out)]) == 0
    assert json.loads(out.read_text()) == json_schema()
    assert main(["schema", "--markdown"]) == 0
    assert capsys.readouterr().out.startswith(f"{out}\n# Scenario reference")
    assert main(["schema", "-o", str(tmp_path)]) == 2  # a folder: one line, exit 2
    assert "--output" in capsys.readouterr().err


def test_the_committed_reference_page_is_the_schemas():
    page = ROOT / PAGE
    assert page.read_text() == reference_markdown(), (
        f"{PAGE} and the schema disagree: regenerate it with `pinavoid schema --markdown -o {PAGE}`"
    )


def test_the_reference_page_has_every_field_and_its_facts():
    page = reference_markdown()

    def walk(table: Table) -> None:
        for key, spec in table.fields.items():
            if isinstance(spec, Table):
                walk(spec)
            elif isinstance(spec, Field):
                rows = [line for line in page.splitlines() if line.startswith(f"| `{key}` |")]
                assert rows, key
                assert any(spec.doc.replace("|", "\\|") in r or key in ("radius", "position") for r in rows), key
                if spec.unit and spec.unit != "-":
                    assert any(f"| {spec.unit} |" in r for r in rows), key
                for choice in spec.choices:
                    assert any(f"`{choice}`" in r for r in rows), key

    walk(SCHEMA)
    assert "| `Kprox` | number | m | `0.2` | > 0 | critical distance |" in page
    assert "| `duration` | number | s | **required** | > 0 | simulated time |" in page
