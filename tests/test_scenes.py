"""The built-in scenes that show the differences between the strategies, each run for real."""

import numpy as np
import pytest

from conftest import builtin_run
from pinavoid import builtin_scenarios, load_scenario

STRATEGIES = ("force", "velocity-mk", "velocity-pinv", "none")


@pytest.fixture(scope="module")
def runs():
    out = {}
    for scene in ("singular-stress", "narrow-passage", "contact-start"):
        out[scene] = {name: builtin_run(scene, name) for name in STRATEGIES}  # shared with test_regression
    return out


def test_builtin_scenes_are_listed():
    assert {"paper-fig2", "singular-stress", "narrow-passage", "contact-start"} <= set(builtin_scenarios())


def test_singular_stress_separates_velocity_from_force(runs):
    r = runs["singular-stress"]
    m = {name: r[name].metrics() for name in STRATEGIES}
    assert m["none"]["min_clearance_m"] < -0.05  # the scene really collides without avoidance
    assert m["force"]["min_clearance_m"] > 0.0  # the force strategy only needs J_Fᵀ
    assert m["velocity-mk"]["min_singular_value"] < 1e-3  # [J_F N] nearly singular on the stretched sub-chain
    # inverting it: joint speeds and torques several times the force strategy's
    assert m["velocity-mk"]["max_joint_speed_rad_s"] > 2 * m["force"]["max_joint_speed_rad_s"]
    assert m["velocity-mk"]["max_abs_torque_Nm"] > 10 * m["force"]["max_abs_torque_Nm"]
    assert all(np.all(np.isfinite(r[name].tau)) for name in STRATEGIES)


def test_narrow_passage_is_narrower_than_two_Kprox(runs):
    scenario = load_scenario("narrow-passage")
    a, b = scenario.obstacles
    gap = np.linalg.norm(np.subtract(a.position, b.position)) - a.radius - b.radius
    assert gap < 2 * scenario.config["control"]["Kprox"]
    r = runs["narrow-passage"]
    assert r["none"].metrics()["min_clearance_m"] < -0.1
    for name in ("force", "velocity-mk", "velocity-pinv"):
        m = r[name].metrics()
        assert m["min_clearance_m"] > 0.0 and m["max_tracking_error_m"] < 0.01
        # both obstacles act at once somewhere in the passage
        # pairs are link-major (link × obstacle): a critical pair's obstacle is its index mod 2
        pairs = r[name].critical_pairs
        both = np.any(pairs % 2 == 0, axis=1, where=pairs >= 0) & np.any(pairs % 2 == 1, axis=1, where=pairs >= 0)
        assert np.any(both)


@pytest.mark.parametrize("name", ["force", "velocity-mk", "velocity-pinv"])
def test_contact_start_pushes_the_link_out(runs, name):
    r = runs["contact-start"][name]
    assert r.clearance[0] < -0.1  # starts inside
    free = np.flatnonzero(r.clearance > 0.0)
    assert free.size and free[0] * 1e-3 < 0.5  # out within 0.5 s
    assert np.all(r.clearance[free[0] :] > 0.0)  # and stays out
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.q))
    assert r.metrics()["max_tracking_error_m"] < 0.01


def test_contact_start_without_avoidance_stays_inside(runs):
    assert np.all(runs["contact-start"]["none"].clearance < 0.0)
