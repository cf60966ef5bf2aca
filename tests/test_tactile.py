"""The tactile strategy: its speed profile against time, and a touched arm that gets out and stays out."""

import numpy as np
import pytest

from pinavoid import build_simulation, load_scenario
from pinavoid.strategies import tactile_speed


def test_speed_grows_with_the_contact_then_is_held_then_decays():
    rate, cap, hold, decay = 5.0, 1.0, 0.3, 0.2
    assert tactile_speed(0.1, None, 0.0, rate, cap, hold, decay) == pytest.approx(0.5)  # 5 m/s² × 0.1 s
    assert tactile_speed(0.5, None, 0.0, rate, cap, hold, decay) == pytest.approx(1.0)  # capped
    assert tactile_speed(0.0, 0.2, 0.6, rate, cap, hold, decay) == pytest.approx(0.6)  # held after the release
    assert tactile_speed(0.0, 0.5, 0.6, rate, cap, hold, decay) == pytest.approx(0.6 * np.exp(-1.0))  # decays
    times = np.linspace(0.0, 3.0, 301)
    profile = [tactile_speed(0.0, t, 0.6, rate, cap, hold, decay) for t in times]
    assert np.all(np.diff(profile) <= 0.0) and profile[-1] < 1e-5


def test_a_touched_arm_gets_out_and_stays_out():
    """contact-start: link 3 begins inside an obstacle; the skin feels it, the speed ramps up, the link is out in
    0.3 s, and after the hold and the decay nothing brings it back (the skin senses nothing out there)."""
    result = build_simulation(load_scenario("contact-start"), "tactile").run()
    m = result.metrics()
    out = np.flatnonzero(result.clearance > 0.0)
    assert m["status"] == "ok" and out.size and out[0] * 1e-3 < 0.5
    assert np.all(result.clearance[out[0] :] > 0.0)  # stays out
    speed = result.max_avoid_speed
    touched = slice(0, out[0])
    assert np.all(np.diff(speed[touched][5:]) >= -1e-12)  # growing while touched (capped at 1 m/s)
    assert speed[out[0] + 100] == pytest.approx(speed[out[0]], rel=0.05)  # held 0.1 s after the release
    assert speed[out[0] + 2000] < 1e-3  # decayed
    assert m["max_tracking_error_m"] < 1e-3
    # the obstacle shrunk to 2 cm: 3 cm from the link, inside K_prox but not touching: the skin senses nothing
    import copy

    from pinavoid import scenario_from_dict

    document = copy.deepcopy(load_scenario("contact-start").config)
    document["obstacles"][0]["radius"] = 0.02
    near = build_simulation(scenario_from_dict(document), "tactile").run()
    assert near.metrics()["proximity_steps"] > 0 and np.all(near.max_avoid_speed == 0.0)
    assert np.all(near.arrays["phi_dot_tactile"] == 0.0)


def test_a_skin_thicker_than_kprox_is_refused():
    from pinavoid.errors import ConfigError

    scenario = load_scenario("contact-start").with_overrides(control={"skin": 0.5, "Kprox": 0.2})
    with pytest.raises(ConfigError, match=r"control\.skin: must be below control\.Kprox \(0\.2 m\)"):
        build_simulation(scenario, "tactile")


def test_the_skin_feels_the_arm_touching_itself():
    """panda-fold: the arm folds onto itself (13 mm into its own link without avoidance); the skin feels the
    robot–robot touch, remembers both links' points and moves them apart with their relative Jacobian."""
    without = build_simulation(load_scenario("panda-fold"), "none").run().metrics()
    sim = build_simulation(load_scenario("panda-fold"), "tactile")
    m = sim.run().metrics()
    assert without["min_self_clearance_m"] < -0.01 and without["self_contact_steps"] > 0
    assert m["status"] == "ok" and m["min_self_clearance_m"] > 0.0 and m["self_contact_steps"] == 0
    assert m["max_tracking_error_m"] < 1e-3
    term = next(t for t in sim.controller.null_terms if t.name == "tactile_self")
    assert term.remembered and all(other >= 0 for _, other in term.remembered.values())  # the second link's joint
