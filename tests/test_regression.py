"""The planar scenes give the metrics they gave before the 3-D design step (tasks, term lists, pair kinds), to 1e-9
relative: tests/data/planar_baseline.json was written by pinavoid 0.1 (every built-in planar scene x strategy)."""

import json
import math
from pathlib import Path

import pytest

from pinavoid import SimulationDiverged, build_simulation, load_scenario

BASELINE = json.loads((Path(__file__).parent / "data" / "planar_baseline.json").read_text())


@pytest.mark.parametrize("key", sorted(BASELINE))
def test_planar_scene_metrics_unchanged(key):
    scene, strategy = key.split("/")
    try:
        result = build_simulation(load_scenario(scene), strategy).run()
    except SimulationDiverged as exc:
        result = exc.result
    metrics = result.metrics()
    compared = 0
    for name, expected in BASELINE[key].items():
        value = metrics[name]
        if isinstance(expected, float) and not isinstance(expected, bool):
            assert value is not None and math.isclose(value, expected, rel_tol=1e-9, abs_tol=0.0), (
                name,
                value,
                expected,
            )
            compared += 1
        else:
            assert value == expected, (name, value, expected)
    assert compared >= 15  # every figure of 0.1's metrics.json but the wall-clock ones
