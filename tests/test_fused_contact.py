"""Compliant contact and pushes on the compiled loop (issue 17, item 5): the contact law's kernel against its NumPy
oracle, the compiled world's torque at a stage against the per-step plant's (coal's points, Pinocchio's Jacobians),
and whole runs of contact scenes on the compiled loop against the Pinocchio reference's per-step run
(``sim.dynamics = "pinocchio"``)."""

from __future__ import annotations

import numpy as np
import pytest

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.sim import _contact, _loop
from pinavoid.sim.contact import CompiledWorld
from pinavoid.sim.fused import fused_loop
from tolerance import differences


def _law(J, normals, depth, dq, v_other, params):
    """The contact law in NumPy (the per-step plant's before its kernel): normal forces (k,) and τ_c (n,)."""
    k_c, e, c_d, mu, slip = params
    v_rel = np.einsum("kin,n->ki", J, dq) - v_other
    rate = np.einsum("ki,ki->k", normals, v_rel)
    f_n = np.maximum(k_c * depth**e * (1.0 + c_d * rate), 0.0)
    tangential = v_rel - rate[:, None] * normals
    drag = mu * f_n / np.sqrt((tangential**2).sum(axis=1) + slip**2)
    forces = -f_n[:, None] * normals - drag[:, None] * tangential
    return f_n, np.einsum("kin,ki->n", J, forces)


def test_the_contact_kernel_is_the_numpy_law():
    """Random points (pressing in, withdrawing fast enough that the damping cancels the force, sliding and nearly
    sticking, with and without a moving other body): the kernel's normal forces and τ_c are the oracle's."""
    rng = np.random.default_rng(7)
    for trial in range(40):
        k, n = int(rng.integers(1, 6)), int(rng.integers(2, 11))
        J = rng.normal(size=(k, 3, n))
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        depth = rng.uniform(1e-6, 0.05, k)
        dq = rng.normal(scale=3.0 if trial % 2 else 1e-4, size=n)
        v_other = rng.normal(size=(k, 3)) if trial % 3 else np.zeros((k, 3))
        params = np.array([10.0 ** rng.uniform(4, 8), rng.uniform(1.0, 2.0), rng.uniform(0.0, 3.0),
                           rng.uniform(0.0, 1.0), 1e-3])  # fmt: skip
        f_n, tau = np.full(k, np.nan), np.zeros(n)
        _contact.contact_torque(J, normals, depth, dq, v_other, params, f_n, tau)
        f_ref, tau_ref = _law(J, normals, depth, dq, v_other, params)
        np.testing.assert_allclose(f_n, f_ref, rtol=1e-12, atol=1e-9 * max(1.0, f_ref.max()))
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(tau_ref).max()))
    f_n, tau = np.empty(1), np.zeros(2)  # withdrawing faster than 1/c: no pull
    _contact.contact_torque(np.ones((1, 3, 2)), np.array([[1.0, 0.0, 0.0]]), np.array([0.01]),
                            np.array([-10.0, 0.0]), np.zeros((1, 3)), np.array([1e6, 1.5, 0.5, 0.3, 1e-3]), f_n,
                            tau)  # fmt: skip
    assert f_n[0] == 0.0 and not tau.any()


def _planar_world_scene(**sim):
    """contact-start (link 3 inside a ball) with compliant contact (k = 1e6 N/m^1.5), self-collision, a ball driven
    into link 10 and a floor (a half-space) that the tip presses and slides on."""
    base = load_scenario("contact-start")
    ball = {"name": "falling", "shape": "sphere", "position": [5.1, -0.6, 0.0], "radius": 0.15,
            "motion": {"kind": "linear", "velocity": [-2.0, 0.0, 0.0], "start": 0.0, "stop": 0.15}}  # fmt: skip
    floor = {"name": "floor", "shape": "halfspace", "normal": [0.0, 1.0, 0.0], "offset": -1.08}
    document = {**base.config, "obstacles": [*base.config["obstacles"], ball, floor],
                "robot": {**base.config["robot"], "self_collision": True},
                "sim": {**base.config["sim"], "contact": "compliant", "contact_stiffness": 1e6, "duration": 0.3,
                        **sim}}  # fmt: skip
    return scenario_from_dict(document, base_dir=base.base_dir)


def test_the_compiled_world_torque_is_the_per_step_worlds():
    """At random states near contact-start's and at random times (a static ball in link 3, the moving ball, the
    floor, folds that press links into each other): τ_c at a stage from the closed-form distances and the compiled
    kinematics is the per-step plant's from coal's points and Pinocchio's Jacobians, and so are the normal forces and
    the penetration; two links crossing in the plane (coincident nearest points) are left to coal."""
    sim = build_simulation(_planar_world_scene(contact_stiffness=1e5))
    world, chain = sim.plant.world, sim.plant.dynamics
    compiled = CompiledWorld(world, "semi-implicit-euler", 1, sim.dt)
    rng = np.random.default_rng(3)
    n, pairs = sim.state.nv, world.n_pairs
    kinds = world.distances.kinds
    touched, moved = np.zeros(2, dtype=bool), False
    falling = [i for i, (_, other) in enumerate(world.distances.pairs) if other == "falling"]
    coincident = 0
    for trial in range(60):
        q = sim.q0 + rng.normal(scale=0.15 if trial % 2 else 0.6, size=n)
        dq = rng.normal(size=n)
        t = rng.uniform(0.0, 0.3)
        rows = {"contact_force": np.full((1, pairs), np.nan), "penetration": np.full(1, np.nan)}
        tables = compiled.tables(np.array([t]), 0, 1, 1, rows)
        kin = (np.empty((n + 1, 3, 3)), np.empty((n + 1, 3)), np.empty((n + 1, 6)), np.empty((6, n)))
        tau = np.empty(n)
        resolved = _contact.world_torque(chain.P, chain.T, q, dq, tables, 0, 0, True, kin, tau)
        expected = world.torque(q, dq, t)
        if not resolved:  # two links crossing in the plane: coal's normal (the step's plant is then coal's)
            coincident += 1
            crossing = world.last_contacts.pair_index
            assert np.any(np.abs(world.last_contacts.point_distances + 0.1) < 1e-12) and crossing.max() >= 30
            continue
        scale = max(1.0, float(np.abs(expected).max()))
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(rows["contact_force"][0], world.normal_forces, rtol=1e-9,
                                   atol=1e-9 * max(1.0, world.normal_forces.max()))  # fmt: skip
        assert rows["penetration"][0] == pytest.approx(world.penetration, rel=1e-9, abs=1e-12)
        touched |= [np.any((world.normal_forces > 0) & (kinds == k)) for k in (0, 1)]
        moved |= bool(np.any(world.normal_forces[falling] > 0.0))
    assert touched.all() and moved  # robot–obstacle, robot–robot and moving-ball contacts were among them
    assert 0 < coincident < 10


def _compiled_and_reference(scenario, strategy=None):
    """The run on the compiled loop and the reference's (Pinocchio, per step)."""
    compiled = build_simulation(scenario.with_overrides(sim={"dynamics": "compiled"}), strategy).run()
    reference = build_simulation(scenario.with_overrides(sim={"dynamics": "pinocchio"}), strategy).run()
    assert compiled.meta["loop"] == "compiled", compiled.meta["loop_reason"]
    assert reference.meta["loop"] == "per-step"
    return compiled, reference


def _agree(compiled, reference, q_tol, force_rel):
    """The logs and the metrics within round-off: q to ``q_tol`` [rad], the contact forces to ``force_rel`` of their
    largest (a stiff contact amplifies round-off), the metrics as tests/tolerance.py compares them."""
    a, b = compiled.arrays, reference.arrays
    assert np.abs(a["q"] - b["q"]).max() <= q_tol
    scale = max(1.0, float(np.abs(b["contact_force"]).max(initial=0.0)))
    assert np.abs(a["contact_force"] - b["contact_force"]).max(initial=0.0) <= force_rel * scale
    np.testing.assert_allclose(a["penetration"], b["penetration"], rtol=1e-9, atol=q_tol)
    assert differences(compiled.metrics(), reference.metrics()) == []


@pytest.mark.parametrize("sim", [{}, {"integrator": "semi-implicit-euler", "substeps": 2}])
def test_contact_scenes_run_compiled_as_the_pinocchio_reference(sim):
    """contact-start with compliant contact, self-collision, a moving ball and a floor, 0.3 s (rk4, and Euler with
    two substeps): the compiled loop's joints, contact forces, penetration and metrics are the reference's."""
    compiled, reference = _compiled_and_reference(_planar_world_scene(**sim))
    forces, pairs = reference.arrays["contact_force"], reference.meta["pairs"]
    touched = {pairs[i][1] for i in np.flatnonzero((forces > 0.0).any(axis=0))}
    assert touched == {"overlap", "falling", "floor"} and compiled.metrics()["contact_steps"] > 200
    _agree(compiled, reference, q_tol=1e-10, force_rel=1e-8)


def test_a_ball_driven_into_a_link_runs_compiled_at_its_pose_at_each_stage():
    """pushed-away with a ball for its box (closed form): the pusher moves during the integration's stages, so its
    contact is evaluated where its motion puts it at each stage's time, as the per-step plant does."""
    base = load_scenario("pushed-away")
    ball = {**base.config["obstacles"][0], "shape": "sphere", "radius": 0.15, "position": [2.55, 3.2, 0.0]}
    ball.pop("size")
    ball["motion"] = {**ball["motion"], "start": 0.0, "stop": 0.25}
    document = {**base.config, "obstacles": [ball], "sim": {**base.config["sim"], "duration": 0.25}}
    compiled, reference = _compiled_and_reference(scenario_from_dict(document, base_dir=base.base_dir))
    assert compiled.metrics()["max_penetration_m"] > 1e-4
    _agree(compiled, reference, q_tol=1e-10, force_rel=1e-8)


def test_a_push_alone_runs_compiled_as_the_pinocchio_reference():
    """paper-fig2 with two pushes (a force on the tip, then a force and a torque on link 5) and no contact: the
    compiled loop's run is the reference's."""
    base = load_scenario("paper-fig2")
    pushes = [
        {"frame": "tip", "force": [0.0, -40.0, 0.0], "start": 0.05, "stop": 0.15},
        {"frame": "link5", "force": [20.0, 0.0, 0.0], "torque": [0.0, 0.0, 5.0], "start": 0.1, "stop": 0.3},
    ]
    document = {**base.config, "disturbances": pushes, "sim": {**base.config["sim"], "duration": 0.3}}
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    compiled, reference = _compiled_and_reference(scenario)
    still = build_simulation(scenario_from_dict({**document, "disturbances": []}, base_dir=base.base_dir)).run()
    assert np.abs(still.arrays["q"] - compiled.arrays["q"]).max() > 1e-3  # the pushes acted
    assert len(_loop.run_steps.signatures) == 1  # a plant with a world and one without: one compilation of the loop
    _agree(compiled, reference, q_tol=1e-11, force_rel=0.0)


def test_compliant_contact_without_a_pair_writes_no_contact_log():
    """A planar arm with compliant contact, no obstacle and a push, at two substeps (a scene the property test drew):
    the world's contact is off, so the kernel writes no contact row (it wrote each step's penetration into a
    one-row placeholder, past its end, and the process crashed later); the run is the reference's."""
    base = load_scenario("paper-fig2")
    document = {**base.config, "obstacles": [],
                "disturbances": [{"frame": "tip", "force": [0.0, 3.0, 0.0], "start": 0.0, "stop": 0.001}],
                "sim": {**base.config["sim"], "duration": 0.02, "contact": "compliant", "substeps": 2}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    sim = build_simulation(scenario)
    world = CompiledWorld(sim.plant.world, sim.plant.integrator, sim.plant.substeps, sim.dt)
    tables = world.tables(np.zeros(5), 0, 5, 5, {})
    assert tables[1][0] is False  # contact off: no pair
    touching = build_simulation(_planar_world_scene()).plant  # with pairs: contact on, its log the run's arrays
    on = CompiledWorld(touching.world, touching.integrator, 2, sim.dt)
    arrays = {"contact_force": np.zeros((50, on.n_pairs)), "penetration": np.zeros(50)}
    tables = on.tables(np.zeros(50), 0, 50, 50, arrays)
    assert tables[1][0] is True and tables[5][0] is arrays["contact_force"] and tables[5][1] is arrays["penetration"]
    compiled, reference = _compiled_and_reference(scenario)
    _agree(compiled, reference, q_tol=1e-11, force_rel=0.0)


def test_a_shape_only_coal_measures_in_contact_keeps_the_per_step_loop():
    """pushed-away's box against the arm's capsules: coal at every integration stage, so the run is per step and
    says why."""
    scenario = load_scenario("pushed-away").with_overrides(sim={"duration": 0.01, "dynamics": "compiled"})
    sim = build_simulation(scenario)
    loop, why = fused_loop(sim)
    assert loop is None and "coal-only shapes in contact" in why and "'pusher'" in why
    result = sim.run()
    assert result.meta["loop"] == "per-step" and result.meta["loop_reason"] == why


def test_a_contact_without_a_normal_takes_coals_for_its_step(monkeypatch):
    """A ball centred on link 3's axis: the nearest points coincide, so the normal is coal's choice; the compiled
    loop hands that step's plant to Python (coal's contact, as the per-step plant's) and goes on compiled."""
    import pinocchio as pin

    from pinavoid.sim.fused import FusedLoop

    base = load_scenario("contact-start")
    model = build_simulation(base).state.robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, np.asarray(base.config["robot"]["q0"], dtype=float))
    centre = data.oMi[3].act(np.array([0.5, 0.0, 0.0]))  # mid-link, on its axis
    ball = {**base.config["obstacles"][0], "position": centre.tolist()}
    document = {**base.config, "obstacles": [ball],
                "sim": {**base.config["sim"], "contact": "compliant", "duration": 0.002}}  # fmt: skip
    handed = []
    plant_step = FusedLoop._plant_step
    monkeypatch.setattr(FusedLoop, "_plant_step", lambda self, *a: handed.append(a[2]) or plant_step(self, *a))
    compiled, reference = _compiled_and_reference(scenario_from_dict(document, base_dir=base.base_dir))
    assert handed == [0]
    np.testing.assert_allclose(compiled.arrays["q"][1], reference.arrays["q"][1], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(compiled.arrays["contact_force"][0], reference.arrays["contact_force"][0], rtol=1e-9)
    assert compiled.arrays["contact_force"][0].max() > 1e4


def test_a_streamed_decimated_contact_run_has_the_same_metrics(tmp_path):
    """The contact log rows the kernel writes go through the buffer's chunks to the metrics (every step) and the
    log (every third): the same metrics as the run kept whole in memory, the log's rows every third of its."""
    scenario = _planar_world_scene(duration=0.1)
    whole = build_simulation(scenario).run()
    sim = build_simulation(scenario.with_overrides(sim={"log_every": 3}))
    sim.chunk_steps = 32
    streamed = sim.run(log_dir=tmp_path / "log")
    assert streamed.meta["loop"] == whole.meta["loop"] == "compiled"
    assert differences(streamed.metrics(), whole.metrics()) == []
    np.testing.assert_array_equal(streamed.arrays["contact_force"], whole.arrays["contact_force"][::3])
    np.testing.assert_array_equal(streamed.arrays["penetration"], whole.arrays["penetration"][::3])
