"""The MuJoCo plant (``sim.engine = "mujoco"``): the same dynamics as the pinocchio plant without contact, the same
scene (every pair's distance as coal's), and contact results of the same order as pinavoid's own contact model;
and the example loop written with MuJoCo's own API."""

import importlib.util
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from pinavoid.distance import Box, Sphere  # noqa: E402
from pinavoid.model import Robot, resolve_urdf  # noqa: E402
from pinavoid.scenarios import build_simulation, load_scenario  # noqa: E402
from pinavoid.sim import Plant  # noqa: E402
from pinavoid.sim.contact import ContactParameters, Disturbance, PlantWorld  # noqa: E402
from pinavoid.sim.mujoco_engine import MujocoPlant, mujoco_solref  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mujoco_loop.py"


@pytest.fixture(scope="module")
def panda() -> Robot:
    return build_simulation(load_scenario("panda-pole")).distances.robot


@pytest.fixture(scope="module")
def pendulum() -> Robot:
    """One 1 m, 1 kg link with a 1 kg tip load, turning about z, gravity along −y (as in test_contact.py)."""
    return Robot(resolve_urdf("planar1"), gravity=[0.0, -9.81, 0.0])


@pytest.mark.parametrize("integrator", ["rk4", "semi-implicit-euler"])
@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("arm", ["planar10", "panda"])
def test_without_contact_the_plants_agree_per_step(arm, integrator, substeps, robot, panda, rng):
    """Same (q, q̇, τ) -> the same next state to rounding: ABA and MuJoCo's CRB + LDL differ by ~1e-13 relative in
    q̈ on the 10-R arm (as ABA and CRBA do within Pinocchio: cond(H) ≈ 3e4 there), times h."""
    model = robot if arm == "planar10" else panda
    nv = model.nv
    ours = Plant(model, 0.7, integrator, substeps, effort_limit=np.full(nv, 15.0))
    theirs = MujocoPlant(model, 0.7, integrator, substeps, effort_limit=np.full(nv, 15.0), dt=1e-3)
    worst = 0.0
    for _ in range(20):
        q, dq, tau = rng.uniform(-2.0, 2.0, nv), rng.uniform(-2.0, 2.0, nv), rng.uniform(-20.0, 20.0, nv)
        for a, b in zip(ours.step(q, dq, tau, 1e-3), theirs.step(q, dq, tau, 1e-3), strict=True):
            worst = max(worst, float(np.abs(a - b).max()))
    assert worst < 1e-12


def test_the_mujoco_scene_is_pinavoids_scene(rng):
    """Every pair's signed distance in MuJoCo (mj_geomDistance) is coal's: the Panda's convex hulls as mesh geoms,
    the pole, the self-collision pairs; a cylinder against hulls goes through two GJKs, hence 1e-5 m."""
    scenario = load_scenario("panda-pole").with_overrides(sim={"contact": "compliant"}, robot={"self_collision": True})
    sim = build_simulation(scenario)
    plant = MujocoPlant.from_simulation(sim)
    distances = sim.plant.world.distances
    robot = sim.distances.robot
    m, d = plant.mj_model, plant.mj_data
    assert plant.pairs == distances.pairs and distances.n_self_pairs > 0
    for q in (sim.q0, sim.q0 + rng.uniform(-0.4, 0.4, robot.nv)):
        data = robot.model.createData()
        pin.computeJointJacobians(robot.model, data, q)
        coal_distances = distances.compute(data, 0.0).distances
        plant.forward(q, np.zeros(robot.nv), np.zeros(robot.nv), 0.0)
        ours = [mujoco.mj_geomDistance(m, d, m.geom(a).id, m.geom(b).id, 10.0, None) for a, b in distances.pairs]
        np.testing.assert_allclose(ours, coal_distances, atol=1e-5)


def test_a_push_acts_at_the_frame_origin(robot, rng):
    """xfrc_applied at the body's COM with the moment (p − c) × F gives J_frameᵀ [F; M] (a frame off its joint),
    within the pushes' time window."""
    pushes = [Disturbance(robot.frame_id("tip"), (1.0, 5.0, 0.5), (0.1, 0.2, 0.3), 0.0, 1.0),
              Disturbance(robot.frame_id("link5"), (3.0, -2.0, 0.0), (0.0, 0.0, 0.7), 0.0, 1.0)]  # fmt: skip
    world = PlantWorld(robot, [], None, (), pushes)
    plant = MujocoPlant(robot, 0.5, world=world, dt=1e-3)
    q, dq, tau = rng.uniform(-1.0, 1.0, 10), rng.uniform(-1.0, 1.0, 10), rng.uniform(-5.0, 5.0, 10)
    data = robot.model.createData()
    for t in (0.5, 2.0):  # on, then off
        expected = pin.aba(robot.model, data, q, dq, tau - 0.5 * dq + world.torque(q, dq, t)).copy()
        np.testing.assert_allclose(plant.forward(q, dq, tau, t), expected, atol=1e-10)


def test_the_reference_impact_fixes_mujocos_contact():
    """solref = (−ω², −2ζω): pinavoid's defaults give a 479 rad/s contact with ζ = 0.13 (restitution 2/3); a
    plastic impact (c = 1.5 s/m) a critically damped one; a stiffer Hunt–Crossley contact a stiffer MuJoCo one."""

    def omega_zeta(contact: ContactParameters) -> tuple[float, float]:
        k, b = mujoco_solref(contact)
        return float(np.sqrt(-k)), float(-b / (2.0 * np.sqrt(-k)))

    omega, zeta = omega_zeta(ContactParameters())
    assert 470.0 < omega < 490.0 and 0.12 < zeta < 0.14
    assert omega_zeta(ContactParameters(damping=1.5))[1] == pytest.approx(1.0)
    assert omega_zeta(ContactParameters(stiffness=1e8))[0] > omega


def test_a_link_resting_on_a_box_balances_its_weight(pendulum):
    """MuJoCo carries the load: τ_c = g(q) at rest; on a ball under x = 0.75 m, the one normal force is the weight's
    moment over its lever, (m g l/2 + m_tip g l) / 0.75 m = 19.62 N. (With 2 or 4 substeps the box's two contacts
    keep ringing at ~1e-3 rad/s: MuJoCo's stick–slip at ζ = 0.13 and μ = 0.3; one substep settles.)"""
    data = pendulum.model.createData()
    table, ball = Box("table", (0.75, -0.15, 0.0), size=(0.5, 0.2, 0.5)), Sphere("ball", (0.75, -0.15, 0.0), radius=0.1)
    for obstacle in (table, ball):
        plant = MujocoPlant(pendulum, 2.0, world=PlantWorld(pendulum, [obstacle], ContactParameters()), dt=1e-3)
        q, dq = np.zeros(1), np.zeros(1)
        for k in range(3000):  # 3 s: it settles
            q, dq = plant.step(q, dq, np.zeros(1), 1e-3, k * 1e-3)
        assert abs(dq[0]) < 1e-6
        gravity = pin.computeGeneralizedGravity(pendulum.model, data, q)
        np.testing.assert_allclose(plant.contact_torque(q, np.zeros(1), 3.0), gravity, rtol=1e-6)
        load = gravity[0]  # [N m] about the hinge
        assert 0.0 < plant.penetration < 1e-4
        if obstacle.name == "ball":
            np.testing.assert_allclose(plant.normal_forces, [load / 0.75], rtol=1e-4)
        else:  # two contacts, at the box's edge (0.5 m) and the link's end (1.0 m)
            assert load / 1.0 < plant.normal_forces.sum() < load / 0.5


def _run(scene: str, engine: str, duration: float, contact: str = "compliant"):
    scenario = load_scenario(scene).with_overrides(sim={"engine": engine, "contact": contact, "duration": duration})
    sim = build_simulation(scenario, "none")
    return sim, sim.run()


def test_the_obstacles_stop_the_arm_as_pinavoids_contact_does():
    """paper-fig2 without avoidance: the arm runs into o1 and o2; MuJoCo stops it a few mm in, with peak forces of
    the same order as pinavoid's Hunt–Crossley contact (measured: 2.58 vs 2.75 mm, 1468 vs 1666 N)."""
    peaks, depths, touched = {}, {}, {}
    for engine in ("pinocchio", "mujoco"):
        sim, result = _run("paper-fig2", engine, 4.0)
        assert isinstance(sim.plant, MujocoPlant) == (engine == "mujoco")
        force = result.arrays["contact_force"]
        peaks[engine], depths[engine] = float(force.max()), float(result.arrays["penetration"].max())
        touched[engine] = {sim.distances.pairs[i] for i in np.nonzero(force.max(axis=0) > 0.0)[0]}
        assert result.arrays["clearance"].min() == pytest.approx(-depths[engine], abs=1e-4)
    assert touched["mujoco"] == touched["pinocchio"] == {("link3_0", "o1"), ("link5_0", "o2")}
    assert 1e-3 < depths["mujoco"] < 5e-3 and 1e-3 < depths["pinocchio"] < 5e-3
    assert 0.5 < peaks["mujoco"] / peaks["pinocchio"] < 2.0


def test_a_moving_obstacle_is_a_mocap_body_that_pushes_the_arm():
    """moving-obstacle without avoidance: the ball (a mocap body) comes down on link 4 and pushes the arm away a
    few mm in; without contact it passes through the arm."""
    sim, result = _run("moving-obstacle", "mujoco", 2.5)
    plant = sim.plant
    mocap = plant.mj_model.body("ball").mocapid[0]
    assert mocap >= 0
    ball = sim.distances.obstacles[0]
    np.testing.assert_allclose(plant.mj_data.mocap_pos[mocap], ball.state(2.5 - 1e-3).position)  # the last step's
    pair = sim.distances.pairs.index(("link4_0", "ball"))
    assert result.arrays["contact_force"][:, pair].max() > 100.0
    assert -5e-3 < result.arrays["clearance"].min() < 0.0
    _, through = _run("moving-obstacle", "mujoco", 2.5, contact="none")
    assert through.arrays["clearance"].min() < -0.1
    assert np.abs(result.arrays["q"][-1] - through.arrays["q"][-1]).max() > 0.05  # pushed


def test_a_step_is_a_function_of_its_arguments(pendulum):
    """Each step sets MuJoCo's whole state (and a cold solver start): the same call gives the same result and log,
    whatever was stepped before."""
    world = PlantWorld(pendulum, [Sphere("ball", (0.75, -0.15, 0.0), radius=0.1)], ContactParameters())
    plant = MujocoPlant(pendulum, 2.0, substeps=2, world=world, dt=1e-3)
    q, dq = np.array([-2e-3]), np.array([-0.1])  # 1.5 mm into the ball, going further
    first = plant.step(q, dq, np.zeros(1), 1e-3, 1.0)
    forces, depth = plant.normal_forces.copy(), plant.penetration
    assert forces[0] > 0.0 and depth == pytest.approx(1.5e-3, rel=1e-3)
    plant.step(np.array([-3e-3]), np.array([0.5]), np.ones(1), 1e-3, 0.0)
    again = plant.step(q, dq, np.zeros(1), 1e-3, 1.0)
    np.testing.assert_array_equal(np.concatenate(first), np.concatenate(again))
    np.testing.assert_array_equal(forces, plant.normal_forces)
    assert plant.penetration == depth


def test_the_example_loop_keeps_clear(capsys):
    """examples/mujoco_loop.py: mj_step and AvoidanceController.step on the moving-obstacle scene; the ball passes
    links 4-6 by 1.5 s, and the arm keeps clear (64 mm over the whole 4 s, as pinavoid's simulator)."""
    spec = importlib.util.spec_from_file_location("mujoco_loop", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    clearance = example.main(["--duration", "2.0"])
    assert 0.03 < clearance < 0.5
    assert "minimum clearance" in capsys.readouterr().out


def test_both_engines_find_a_soft_null_space_pushed_away_with_less_impulse():
    """pushed-away on MuJoCo: the same conclusion as pinavoid's own contact (tests/test_contact.py)."""
    from pinavoid import build_simulation, load_scenario

    scenario = load_scenario("pushed-away").with_overrides(sim={"engine": "mujoco"})
    soft, stiff = (build_simulation(scenario.with_overrides(control={"Kn": kn})).run().metrics() for kn in (3.0, 300.0))
    assert soft["status"] == stiff["status"] == "ok"
    assert stiff["contact_impulse_Ns"] > 10 * soft["contact_impulse_Ns"]
    assert soft["max_joint_displacement_rad"] > 2 * stiff["max_joint_displacement_rad"]
    assert soft["max_tracking_error_m"] < stiff["max_tracking_error_m"]
    assert max(soft["max_penetration_m"], stiff["max_penetration_m"]) < 5e-3


def test_a_point_cloud_is_refused_with_the_shapes_mujoco_takes():
    from pinavoid.errors import ConfigError

    scenario = load_scenario("point-cloud").with_overrides(sim={"engine": "mujoco", "contact": "compliant"})
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.shape.*no point cloud.*allowed with MuJoCo: sphere"):
        build_simulation(scenario)


def test_the_mujoco_engines_run_is_a_loop_of_avoidance_controller_steps():
    """Simulation with sim.engine = "mujoco" drives the controller only through AvoidanceController.step (its
    runtime): a user's loop of that step around MuJoCo gives the same run, step by step, through a contact
    (pushed-away: the pole pushes link 6 from 0.2 s)."""
    from pinavoid import build_simulation, load_scenario
    from pinavoid.control import AvoidanceController

    scenario = load_scenario("pushed-away").with_overrides(sim={"engine": "mujoco"})
    sim = build_simulation(scenario)
    assert sim.runtime is not None and build_simulation(load_scenario("pushed-away")).runtime is None
    sim.steps = 600
    reference = sim.run()
    assert reference.metrics()["max_contact_force_N"] > 0.0
    controller = AvoidanceController.from_scenario(scenario)
    q, dq = sim.q0.copy(), np.zeros(sim.state.nv)
    for k in range(600):
        t = k * sim.dt
        np.testing.assert_allclose(q, reference.q[k], rtol=0.0, atol=1e-9)
        tau = controller.step(t, q, dq)
        np.testing.assert_allclose(tau, reference.tau[k], rtol=1e-9, atol=1e-6)
        q, dq = sim.plant.step(q, dq, tau, sim.dt, t)


def test_the_scenarios_build_the_mujoco_plant_without_a_simulation(monkeypatch):
    """MujocoPlant.from_scenario asks the scenario (sim/ imports none), which builds the plant alone, whatever the
    scene's engine: the one a built simulation gives (robot, friction, integrator, limits, contact, pushes and the
    obstacles placed)."""
    from pinavoid.scenarios import build_mujoco_plant, loader

    scenario = load_scenario("pushed-away").with_overrides(sim={"contact": "compliant", "substeps": 2})
    sim = build_simulation(scenario)
    expected = MujocoPlant.from_simulation(sim)
    monkeypatch.setattr(loader, "Simulation", None)
    monkeypatch.setattr(loader, "_controlled", None)
    for plant in (MujocoPlant.from_scenario(scenario), scenario.mujoco_plant(), build_mujoco_plant(scenario)):
        assert isinstance(plant, MujocoPlant) and plant.xml == expected.xml and plant.pairs == expected.pairs
        assert plant.substeps == 2 and plant.mj_model.opt.timestep == expected.mj_model.opt.timestep
        np.testing.assert_array_equal(plant.friction, expected.friction)
        np.testing.assert_array_equal(plant.effort_limit, expected.effort_limit)
        q, dq, tau = sim.q0, np.full(sim.state.nv, 0.2), np.ones(sim.state.nv)
        for a, b in zip(plant.step(q, dq, tau, 1e-3, 0.25), expected.step(q, dq, tau, 1e-3, 0.25), strict=True):
            np.testing.assert_array_equal(a, b)
