"""The planar scenes give the metrics they gave before the 3-D design step (tasks, term lists, pair kinds), to 1e-9
relative: tests/data/planar_baseline.json was written by pinavoid 0.1 (every built-in planar scene x strategy).

On Pinocchio's dynamics (``sim.dynamics = "pinocchio"``, the default: 0.1's arithmetic) every scene; on the compiled
dynamics (Pinocchio's to 1e-12) every scene but those whose metrics round-off decides, which a test shows as such."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pinavoid import SimulationDiverged, build_simulation, load_scenario

BASELINE = json.loads((Path(__file__).parent / "data" / "planar_baseline.json").read_text())
#: scene/strategy runs whose metrics move with round-off: the damped task at its singularity (torques of 9e4 N m)
#: turns a 1e-15 rad change of q0 into a different run (test_round_off_decides_these_runs)
ROUND_OFF = ("singular-stress/velocity-mk",)


def run(key: str, dynamics: str, q0_change: float = 0.0) -> dict:
    scene, strategy = key.split("/")
    sim = build_simulation(load_scenario(scene).with_overrides(sim={"dynamics": dynamics}), strategy)
    sim.q0 = sim.q0 + q0_change
    try:
        result = sim.run()
    except SimulationDiverged as exc:
        result = exc.result
    return result.metrics()


def differences(metrics: dict, expected: dict, abs_tol: float) -> list:
    """The baseline's figures ``metrics`` does not reproduce (all but the wall-clock ones)."""
    wrong, compared = [], 0
    for name, value in expected.items():
        if isinstance(value, float) and not isinstance(value, bool):
            compared += 1
            if metrics[name] is None or not math.isclose(metrics[name], value, rel_tol=1e-9, abs_tol=abs_tol):
                wrong.append((name, metrics[name], value))
        elif metrics[name] != value:
            wrong.append((name, metrics[name], value))
    assert compared >= 15  # every figure of 0.1's metrics.json but the wall-clock ones
    return wrong


@pytest.mark.parametrize("key", sorted(BASELINE))
def test_planar_scene_metrics_unchanged(key):
    assert differences(run(key, "pinocchio"), BASELINE[key], abs_tol=0.0) == []


@pytest.mark.parametrize("key", sorted(set(BASELINE) - set(ROUND_OFF)))
def test_compiled_dynamics_keep_the_metrics(key):
    # a figure at round-off level (a final tracking error of 4e-14 m) is compared to 1e-12 absolute
    assert differences(run(key, "compiled"), BASELINE[key], abs_tol=1e-12) == []


@pytest.mark.parametrize("key", ROUND_OFF)
def test_round_off_decides_these_runs(key):
    """On Pinocchio's own dynamics a 1e-15 rad change of q0 moves these runs' tracking and torque figures by more
    than 1e-6 relative: no arithmetic but 0.1's own reproduces them. The compiled dynamics' run ends as the baseline
    did, with finite figures."""
    expected = BASELINE[key]
    perturbed = run(key, "pinocchio", 1e-15)
    for name in ("max_tracking_error_m", "max_abs_torque_Nm"):
        assert not math.isclose(perturbed[name], expected[name], rel_tol=1e-6), name
    compiled = run(key, "compiled")
    assert compiled["status"] == expected["status"]
    assert all(np.isfinite(compiled[name]) for name, value in expected.items() if isinstance(value, float))
