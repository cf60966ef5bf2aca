"""Contact in the plant, validated by physics: static balance, no energy gained through an impact, a moving obstacle
pushing a free arm with a penetration of a few mm; pushes on a frame; what the plant feels the controller does not."""

import numpy as np
import pinocchio as pin
import pytest

from pinavoid.distance import Box, Linear, Sphere
from pinavoid.model import Robot, resolve_urdf
from pinavoid.sim import Plant
from pinavoid.sim.contact import ContactParameters, Disturbance, PlantWorld


@pytest.fixture(scope="module")
def pendulum() -> Robot:
    """One 1 m, 1 kg link (I = ml²/12 about its centre) with a 1 kg tip load, turning about z, gravity along −y."""
    return Robot(resolve_urdf("planar1"), gravity=[0.0, -9.81, 0.0])


def test_a_link_resting_on_a_box_balances_its_weight(pendulum):
    # the link lies along +x; a box under its outer half, its top at y = −0.05 m (the link's radius)
    box = Box("table", (0.75, -0.05 - 0.1, 0.0), size=(0.5, 0.2, 0.5))
    world = PlantWorld(pendulum, [box], ContactParameters())
    plant = Plant(pendulum, friction=2.0, substeps=4, world=world)
    q, dq = np.zeros(1), np.zeros(1)
    for k in range(3000):  # 3 s: it settles
        q, dq = plant.step(q, dq, np.zeros(1), 1e-3, k * 1e-3)
    assert abs(dq[0]) < 1e-6
    gravity = pin.computeGeneralizedGravity(pendulum.model, pendulum.model.createData(), q)
    contact = world.torque(q, np.zeros(1), 3.0)
    np.testing.assert_allclose(contact, gravity, rtol=1e-6)  # the contact carries the load: τ_c = g(q)
    # the normal forces: the link's weight about the hinge, m g l/2 + m_tip g l, over their lever
    assert world.normal_forces.sum() > 0.0 and 0.0 < world.penetration < 2e-3


def test_energy_never_grows_through_an_impact(pendulum):
    """The pendulum falls from 0.4 rad onto a box below the horizontal; no joint friction: only the contact's
    damping (and friction) can change the energy, and it only takes some away."""
    box = Box("floor", (0.8, -0.25 - 0.1, 0.0), size=(0.3, 0.2, 0.5))
    world = PlantWorld(pendulum, [box], ContactParameters(damping=0.5, friction=0.3))
    plant = Plant(pendulum, friction=0.0, substeps=4, world=world)
    q, dq = np.array([0.4]), np.zeros(1)

    def mechanical(q, dq, t):  # kinetic + gravity + what the contact stores, k δ^(e+1)/(e+1)
        return plant.energy(q, dq) + world.elastic_energy(q, t)

    energy, touched = [mechanical(q, dq, 0.0)], 0
    for k in range(1500):
        q, dq = plant.step(q, dq, np.zeros(1), 1e-3, k * 1e-3)
        energy.append(mechanical(q, dq, (k + 1) * 1e-3))
        touched += plant.penetration > 0.0
    assert touched > 10  # it bounced, then rests on the box
    steps = np.diff(energy)
    assert steps.max() < 1e-6 * abs(energy[0])  # never grows (to the integrator's accuracy)
    assert energy[-1] < energy[0] - 1.0  # and the impacts took some away
    undamped = PlantWorld(pendulum, [box], ContactParameters(damping=0.0, friction=0.0))
    plant, world = Plant(pendulum, friction=0.0, substeps=4, world=undamped), undamped
    q, dq = np.array([0.4]), np.zeros(1)
    start = mechanical(q, dq, 0.0)
    for k in range(400):  # the first impact, without damping or friction: nearly conserved (coal's EPA moves the
        q, dq = plant.step(q, dq, np.zeros(1), 1e-3, k * 1e-3)  # contact point a little within the overlap)
    change = mechanical(q, dq, 0.4) - start
    assert -1e-3 * abs(start) < change < 1e-6 * abs(start)


def test_a_moving_obstacle_pushes_a_free_arm(pendulum):
    """Gravity off: a ball comes down at 1 m/s on the resting link at x = 0.6 m and pushes it round."""
    free = Robot(resolve_urdf("planar1"), gravity=[0.0, 0.0, 0.0])
    ball = Sphere("ball", (0.6, 0.5, 0.0), radius=0.1, motion=Linear([0.0, -1.0, 0.0]))
    world = PlantWorld(free, [ball], ContactParameters())
    plant = Plant(free, substeps=1, world=world)  # the defaults are stable at dt = 1 ms without substeps
    q, dq = np.zeros(1), np.zeros(1)
    deepest = 0.0
    for k in range(600):
        q, dq = plant.step(q, dq, np.zeros(1), 1e-3, k * 1e-3)
        deepest = max(deepest, plant.penetration)
    assert dq[0] < -0.5  # pushed down (clockwise about z), as fast as the ball about the contact point
    assert 0.0 < deepest < 5e-3  # a few mm at the default stiffness


def test_a_push_on_a_frame_is_its_jacobian_transpose(pendulum):
    push = Disturbance(pendulum.frame_id("tip"), force=(0.0, 10.0, 0.0), start=0.1, stop=0.2)
    world = PlantWorld(pendulum, [], None, disturbances=[push])
    q = np.array([0.3])
    assert world.torque(q, np.zeros(1), 0.05)[0] == 0.0  # outside its window
    np.testing.assert_allclose(world.torque(q, np.zeros(1), 0.15), [10.0 * np.cos(0.3)])  # F_y × x_tip


def test_contact_in_a_scenario_blocks_what_avoidance_does_not():
    """paper-fig2 without avoidance: with contact in the plant the obstacles stop the arm a few mm in."""
    from pinavoid import build_simulation, load_scenario

    scenario = load_scenario("paper-fig2").with_overrides(sim={"contact": "compliant"})
    result = build_simulation(scenario, "none").run()
    m = result.metrics()
    assert m["status"] == "ok" and -5e-3 < m["min_clearance_m"] < 0.0
    assert 0.0 < m["max_penetration_m"] < 5e-3 and m["max_contact_force_N"] > 100.0 and m["contact_impulse_Ns"] > 10.0
    assert result.contact_force.shape == (9000, 30) and np.all(result.contact_force >= 0.0)
    # the contact log is the plant's view: a pair presses only while it penetrates
    steps, pairs = np.nonzero(result.contact_force > 0.0)
    logged = result.critical_pairs[steps] == pairs[:, None]  # each pressing pair is among its step's critical points
    assert steps.size and np.all(logged.sum(axis=1) == 1)
    assert np.all(result.critical_distances[steps][logged] < 1e-3)
    assert build_simulation(load_scenario("paper-fig2"), "none").run().metrics()["max_contact_force_N"] == 0.0


def test_a_push_in_a_scenario_disturbs_the_task_and_the_controller_recovers():
    import tomllib

    from pinavoid import build_simulation, scenario_from_dict
    from pinavoid.scenarios.loader import BUILTIN_DIR

    document = tomllib.loads((BUILTIN_DIR / "panda-pole.toml").read_text())
    document["sim"]["duration"] = 2.0
    calm = build_simulation(scenario_from_dict(document)).run().metrics()
    document["disturbances"] = [{"frame": "panda_hand_tcp", "force": [0.0, 0.0, -30.0], "start": 0.5, "stop": 0.6}]
    pushed = build_simulation(scenario_from_dict(document)).run()
    m = pushed.metrics()
    assert m["max_tracking_error_m"] > 10 * calm["max_tracking_error_m"] and m["max_tracking_error_m"] > 1e-3
    assert m["final_tracking_error_m"] < 1e-4  # it recovers
    error = pushed.tracking_error
    assert error[:450].max() < 1e-4 and error[500:700].max() > 1e-3  # from the push on


BAD = [
    ("negative stiffness", {"sim": {"contact": "compliant", "contact_stiffness": -1.0}},
     "sim.contact_stiffness: must be > 0"),
    ("unknown contact", {"sim": {"contact": "rigid"}}, "sim.contact: unknown value 'rigid'; allowed: none, compliant"),
    ("unknown frame", {"disturbances": [{"frame": "wrist", "force": [1.0, 0.0, 0.0], "start": 0.1, "stop": 0.2}]},
     "disturbances[0].frame: frame 'wrist' not in the model"),
    ("outside the run", {"disturbances": [{"frame": "tip", "force": [1.0, 0.0, 0.0], "start": 20.0, "stop": 21.0}]},
     "disturbances[0].start: must be within the run (sim.duration = 9 s), got 20 s"),
    ("stop before start", {"disturbances": [{"frame": "tip", "force": [1.0, 0.0, 0.0], "start": 0.5, "stop": 0.2}]},
     "disturbances[0].stop: must be after start (0.5 s), got 0.2 s"),
]  # fmt: skip


@pytest.mark.parametrize("label, change, message", BAD, ids=[b[0] for b in BAD])
def test_bad_contact_and_push_input(label, change, message):
    import copy

    from pinavoid import PinavoidError, build_simulation, load_scenario, scenario_from_dict

    document = copy.deepcopy(load_scenario("paper-fig2").config)
    for key, value in change.items():
        document[key] = {**document[key], **value} if isinstance(value, dict) else value
    with pytest.raises(PinavoidError, match=message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")
                       .replace(")", r"\)")):  # fmt: skip
        build_simulation(scenario_from_dict(document))


def test_a_soft_null_space_is_pushed_away_with_less_force():
    """The paper's claim on pushed-away: low K_n lets the contact push the arm away; the impulse it takes grows with
    K_n (the arm resists), the impact's peak does not change much, the arm yields more and the tip holds better."""
    from pinavoid import build_simulation, load_scenario

    scenario = load_scenario("pushed-away")
    soft, stiff = (build_simulation(scenario.with_overrides(control={"Kn": kn})).run().metrics() for kn in (3.0, 300.0))
    assert soft["status"] == stiff["status"] == "ok"
    assert stiff["contact_impulse_Ns"] > 10 * soft["contact_impulse_Ns"]
    assert soft["max_joint_displacement_rad"] > 2 * stiff["max_joint_displacement_rad"]
    assert soft["max_tracking_error_m"] < stiff["max_tracking_error_m"]
    assert 0.5 < soft["max_contact_force_N"] / stiff["max_contact_force_N"] <= 1.0
    assert max(soft["max_penetration_m"], stiff["max_penetration_m"]) < 5e-3


def test_the_viewer_draws_the_plants_contact_forces():
    from pinavoid import build_simulation, load_scenario
    from pinavoid.viz import SceneViewer

    sim = build_simulation(load_scenario("paper-fig2").with_overrides(sim={"contact": "compliant", "duration": 4.0}),
                           "none")  # fmt: skip
    result = sim.run()
    viewer = SceneViewer(sim)
    touching = int(np.argmax(result.contact_force.sum(axis=1)))

    def arrows(k):
        frame = viewer._frame(*viewer._instant(result.q[k], k * sim.dt, result.dq[k]))
        return {p: T for p, T in frame.items() if p.endswith("/contact") and abs(np.linalg.det(T[:3, :3])) > 1e-12}

    shown = arrows(touching)
    pressed = np.flatnonzero(result.contact_force[touching] > 0.0)
    assert len(shown) == len(pressed) > 0  # one arrow per pressing pair
    assert not arrows(0)  # none before the arm touches

    def glowing(k):  # the touched links' highlights: shown at the link's collision placement
        frame = viewer._frame(*viewer._instant(result.q[k], k * sim.dt, result.dq[k]))
        return {p: T for p, T in frame.items() if p.startswith("touched/") and abs(np.linalg.det(T[:3, :3])) > 1e-12}

    links = {sim.distances.pairs[i][0] for i in pressed}
    lit = glowing(touching)
    ids = {sim.state.robot.collision_model.getGeometryId(name) for name in links}
    assert set(lit) == {viewer._touched_nodes[gid] for gid in ids}
    for gid in ids:
        np.testing.assert_allclose(lit[viewer._touched_nodes[gid]], viewer._collision_data.oMg[gid].homogeneous,
                                   atol=1e-12)  # fmt: skip
    movable = [o for o in sim.state.robot.collision_model.geometryObjects if o.parentJoint != 0]
    assert not glowing(0) and len(viewer._touched_nodes) == len(movable) == 10  # every link of the 10-R arm


def test_a_touched_links_highlight_wraps_its_shape():
    """The highlight is the hull of the link's collision shape grown by the margin, whatever the shape."""
    import coal

    from pinavoid.viz.scene import _hull_mesh

    margin = 0.01
    shapes = [
        (coal.Capsule(0.05, 0.4), [0.06, 0.06, 0.26]),
        (coal.Sphere(0.1), [0.11, 0.11, 0.11]),
        (coal.Cylinder(0.05, 0.4), [0.06, 0.06, 0.21]),
        (coal.Box(0.2, 0.4, 0.6), [0.11, 0.21, 0.31]),
    ]
    for shape, extent in shapes:
        mesh = _hull_mesh(shape, margin)
        vertices = np.asarray(mesh.vertices, dtype=float)
        np.testing.assert_allclose(np.abs(vertices).max(axis=0), extent, rtol=0.02)
        assert np.asarray(mesh.faces).shape[1] == 3 and np.asarray(mesh.faces).max() < len(vertices)
    assert _hull_mesh(coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0), margin) is None  # unbounded: not drawn
