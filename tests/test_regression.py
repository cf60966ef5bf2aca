"""The planar scenes give the metrics they gave before the 3-D design step (tasks, term lists, pair kinds), to
round-off (``tests/tolerance.py``: 1e-9 relative with an absolute floor at each figure's scale, counts of steps
within one step): tests/data/planar_baseline.json was written by pinavoid 0.1 (every built-in planar scene x
strategy) on an Intel CPU; another CPU's BLAS/LAPACK round differently, and the comparison must not tell that from
a change.

On Pinocchio's dynamics (``sim.dynamics = "pinocchio"``: 0.1's arithmetic) every scene; on the compiled dynamics
(Pinocchio's to 1e-12) every scene but those whose metrics round-off decides, which a test shows as such. The guard:
a sample of the stored runs still agrees with q0 changed by 1e-15 rad (a few ulps), so a tolerance that only one
CPU's last bits meet fails on every machine."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import builtin_run
from pinavoid import SimulationDiverged, build_simulation, load_scenario
from pinavoid.scenarios.schema import SCHEMA
from tolerance import differences

#: the shipped runs' dynamics: their runs are the ones other tests read too (conftest.builtin_run)
DEFAULT_DYNAMICS = SCHEMA.fields["sim"].fields["dynamics"].default  # type: ignore[union-attr]
BASELINE = json.loads((Path(__file__).parent / "data" / "planar_baseline.json").read_text())
#: scene/strategy runs whose metrics move with round-off: the damped task at its singularity (torques of 9e4 N m)
#: turns a 1e-15 rad change of q0 into a different run (test_round_off_decides_these_runs); they are not compared
#: with the stored figures (no arithmetic but 0.1's own reproduces them)
ROUND_OFF = ("singular-stress/velocity-mk",)
#: the stored runs that must hold with q0 changed by 1e-15 rad: each strategy once, each scene once
GUARDED = ("contact-start/force", "narrow-passage/velocity-mk", "singular-stress/velocity-pinv", "paper-fig2/none")


def run(key: str, dynamics: str, q0_change: float = 0.0, **control) -> dict:
    scene, strategy = key.split("/")
    if dynamics == DEFAULT_DYNAMICS and not q0_change and not control:  # the shipped run, shared with other tests
        return builtin_run(scene, strategy).metrics()
    scenario = load_scenario(scene).with_overrides(
        sim={"dynamics": dynamics}, **({"control": control} if control else {})
    )
    sim = build_simulation(scenario, strategy)
    sim.q0 = sim.q0 + q0_change
    try:
        result = sim.run()
    except SimulationDiverged as exc:
        result = exc.result
    return result.metrics()


def test_every_stored_figure_is_compared():
    for key, expected in BASELINE.items():
        floats = [name for name, value in expected.items() if isinstance(value, float)]
        assert len(floats) >= 15, key  # every figure of 0.1's metrics.json but the wall-clock ones
        assert "wall_time_s" not in expected and "realtime_factor" not in expected


@pytest.mark.parametrize("key", sorted(set(BASELINE) - set(ROUND_OFF)))
def test_planar_scene_metrics_unchanged(key):
    assert differences(run(key, "pinocchio"), BASELINE[key]) == []


@pytest.mark.parametrize("key", GUARDED)
def test_the_stored_metrics_hold_under_a_few_ulps_of_q0(key):
    assert key not in ROUND_OFF
    assert differences(run(key, "pinocchio", 1e-15), BASELINE[key]) == []


def test_the_tolerance_sees_a_change():
    """A relative change of 1e-6 of the task's Kp (a real change, far below any tuning) fails the comparison: the
    tolerance is not so loose that the tests above cannot fail."""
    key = "singular-stress/velocity-pinv"
    kp = load_scenario("singular-stress").config["control"]["Kp"]
    wrong = differences(run(key, "pinocchio", Kp=kp * (1 + 1e-6)), BASELINE[key])
    assert {"max_tracking_error_m", "rms_tracking_error_m", "max_abs_torque_Nm"} <= {name for name, *_ in wrong}


@pytest.mark.parametrize("key", sorted(set(BASELINE) - set(ROUND_OFF)))
def test_compiled_dynamics_keep_the_metrics(key):
    assert differences(run(key, "compiled"), BASELINE[key]) == []


@pytest.mark.parametrize("key", ROUND_OFF)
def test_round_off_decides_these_runs(key):
    """On Pinocchio's own dynamics a 1e-15 rad change of q0 moves these runs' tracking and torque figures by more
    than 1e-6 relative: no arithmetic but 0.1's own reproduces them. The compiled dynamics' run ends as the baseline
    did, with finite figures."""
    expected = BASELINE[key]
    perturbed = run(key, "pinocchio", 1e-15)
    for name in ("max_tracking_error_m", "max_abs_torque_Nm"):
        assert not math.isclose(perturbed[name], expected[name], rel_tol=1e-6), name
    for dynamics in ("compiled", "pinocchio"):  # (the velocity law is the kernel's since 0.1: other last bits)
        now = run(key, dynamics)
        assert now["status"] == expected["status"], dynamics
        assert all(np.isfinite(now[name]) for name, value in expected.items() if isinstance(value, float)), dynamics
