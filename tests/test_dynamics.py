"""The compiled dynamics (pinavoid.dynamics) against Pinocchio, their oracle: every quantity on every shipped robot and
on a hand-built tree, the Coriolis identities by finite differences, the plant's integration step, and whole
closed-loop trajectories against the Pinocchio path (``sim.dynamics = "pinocchio"``)."""

import numpy as np
import pinocchio as pin
import pytest

from pinavoid import ConfigError, build_simulation, load_scenario
from pinavoid.dynamics import compile_chain, dynamics_for
from pinavoid.model import load_example_robot
from pinavoid.sim import Plant
from pinavoid.state import RobotState

ARMS = ("panda", "ur5", "ur10", "xarm7", "z1", "talos_arm")


def tree_model() -> pin.Model:
    """A branched tree of every supported joint kind: principal and unaligned axes, revolute and prismatic, joint
    placements with rotations, random inertias, armature and a tilted gravity."""
    rng = np.random.default_rng(7)
    model = pin.Model()

    def placement():
        return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)

    def axis():
        a = rng.normal(size=3)
        return a / np.linalg.norm(a)

    joints = [  # depth first, as a URDF gives them (Pinocchio's CRBA expects every subtree contiguous)
        (0, pin.JointModelRZ()),
        (1, pin.JointModelRevoluteUnaligned(*axis())),
        (2, pin.JointModelPY()),
        (2, pin.JointModelRY()),  # a second branch from joint 2
        (1, pin.JointModelPrismaticUnaligned(*axis())),  # a second branch from joint 1
        (5, pin.JointModelRX()),
        (0, pin.JointModelPX()),  # a second root
    ]
    for parent, joint in joints:
        index = model.addJoint(parent, joint, placement(), f"j{model.njoints}")
        inertia = pin.Inertia.Random()
        model.appendBodyToJoint(index, inertia, pin.SE3.Identity())
    model.armature[:] = rng.uniform(0.0, 0.2, model.nv)
    model.gravity.linear = np.array([0.3, -0.2, -9.81])
    return model


@pytest.fixture(scope="module")
def models() -> dict:
    """Every shipped robot's model (the Panda with its prismatic fingers) and the hand-built tree."""
    out = {"planar10": build_simulation(load_scenario("paper-fig2"), "force").state.robot.model}
    for name in ARMS:
        out[name] = load_example_robot(name, locked_joints=[] if name == "panda" else None).model
    out["tree"] = tree_model()
    return out


NAMES = ("planar10", *ARMS, "tree")


def random_point(model, rng):
    q = rng.uniform(-np.pi, np.pi, model.nv)
    return q, rng.normal(size=model.nv) * 2.0, rng.normal(size=model.nv) * 20.0


def full(M):
    """Pinocchio's upper triangle as the symmetric matrix (crba and computeMinverse fill the upper one)."""
    return np.triu(M) + np.triu(M, 1).T


@pytest.mark.parametrize("name", NAMES)
def test_compiled_dynamics_match_pinocchio(models, name, rng):
    model = models[name].copy()
    model.armature[:] = rng.uniform(0.0, 0.3, model.nv)  # the rotor inertias enter ABA and CRBA
    chain = compile_chain(model)
    assert chain is not None
    data = model.createData()
    n = model.nv
    for _ in range(10):
        q, dq, tau = random_point(model, rng)
        terms, energy = chain.state_terms(q, dq)
        H = full(pin.crba(model, data, q))
        scale = 1.0 + np.abs(H).max()
        np.testing.assert_allclose(terms[:n], H, rtol=0, atol=1e-12 * scale)
        Minv = full(pin.computeMinverse(model, data, q))
        np.testing.assert_allclose(terms[n : 2 * n], Minv, rtol=0, atol=1e-12 * (1.0 + np.abs(Minv).max()))
        C = pin.computeCoriolisMatrix(model, data, q, dq)
        np.testing.assert_allclose(terms[2 * n : 3 * n], C, rtol=0, atol=1e-12 * (1.0 + np.abs(C).max()))
        nle = pin.nonLinearEffects(model, data, q, dq)
        np.testing.assert_allclose(terms[3 * n], nle, rtol=0, atol=1e-12 * (1.0 + np.abs(nle).max()))
        assert energy == pytest.approx(0.5 * dq @ H @ dq, rel=1e-12)
        ddq = pin.aba(model, data, q, dq, tau)
        np.testing.assert_allclose(chain.acceleration(q, dq, tau), ddq, rtol=0,
                                   atol=1e-12 * (1.0 + np.abs(ddq).max()))  # fmt: skip


@pytest.mark.parametrize("name", ["planar10", "panda", "tree"])
def test_coriolis_identities_by_finite_differences(models, name, rng):
    """C q̇ = h (with g = nle at rest) and Ḣ = C + Cᵀ, Ḣ by central differences of H along q̇."""
    model = models[name]
    chain = compile_chain(model)
    n = model.nv
    for _ in range(5):
        q, dq, _ = random_point(model, rng)
        terms, _ = chain.state_terms(q, dq)
        C, nle = terms[2 * n : 3 * n], terms[3 * n]
        gravity = chain.state_terms(q, np.zeros(n))[0][3 * n]
        np.testing.assert_allclose(C @ dq, nle - gravity, atol=1e-10 * (1.0 + np.abs(nle).max()))
        eps = 1e-6
        dH = (chain.state_terms(q + eps * dq, dq)[0][:n] - chain.state_terms(q - eps * dq, dq)[0][:n]) / (2 * eps)
        np.testing.assert_allclose(C + C.T, dH, atol=1e-6 * (1.0 + np.abs(dH).max()))


@pytest.mark.parametrize("integrator", ["rk4", "semi-implicit-euler"])
@pytest.mark.parametrize("name", ["planar10", "panda", "tree"])
def test_compiled_integration_step_matches_the_pinocchio_plant(models, name, integrator, rng):
    """Plant.step with the compiled dynamics against the same Plant on pin.aba: one step to 1e-12, and 200 steps
    (friction, 3 substeps, saturated torques) to 1e-11."""

    class Model:  # the Plant's view of a robot
        def __init__(self, model):
            self.model, self.nv = model, model.nv

    robot = Model(models[name])
    friction = rng.uniform(0.0, 1.0, robot.nv)
    fast = Plant(robot, friction, integrator, 3, effort_limit=np.full(robot.nv, 30.0), dynamics="compiled")
    reference = Plant(robot, friction, integrator, 3, effort_limit=np.full(robot.nv, 30.0))
    assert fast.dynamics is not None and reference.dynamics is None
    q, dq, _ = random_point(robot.model, rng)
    a, b = fast.step(q, dq, np.zeros(robot.nv), 1e-3), reference.step(q, dq, np.zeros(robot.nv), 1e-3)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-12 * (1.0 + np.abs(b[1]).max()))
    qa, va, qb, vb = q, dq, q, dq
    for k in range(200):
        tau = 40.0 * np.sin(0.05 * k + np.arange(robot.nv))  # beyond the ±30 N m limit at times
        qa, va = fast.step(qa, va, tau, 1e-3)
        qb, vb = reference.step(qb, vb, tau, 1e-3)
    np.testing.assert_allclose(qa, qb, rtol=0, atol=1e-11)
    np.testing.assert_allclose(va, vb, rtol=0, atol=1e-11 * (1.0 + np.abs(vb).max()))


def test_models_without_a_compiled_counterpart_run_on_pinocchio(models):
    """Joints with nq ≠ nv, 1-DoF joints of other kinds (helical), a 2-DoF one (universal) and a gravity with an
    angular part have no compiled dynamics; an unknown sim.dynamics is a ConfigError."""
    joints = (pin.JointModelFreeFlyer(), pin.JointModelSpherical(), pin.JointModelRUBZ(), pin.JointModelHX(0.1),
              pin.JointModelUniversal(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])))  # fmt: skip
    for joint in joints:
        model = pin.Model()
        index = model.addJoint(0, joint, pin.SE3.Identity(), "j")
        model.appendBodyToJoint(index, pin.Inertia.Random(), pin.SE3.Identity())
        assert compile_chain(model) is None, joint.shortname()
    spinning = models["tree"].copy()
    spinning.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.array([0.0, 0.0, 1.0]))
    assert compile_chain(spinning) is None and compile_chain(models["tree"]) is not None
    with pytest.raises(ConfigError, match=r"sim.dynamics.*pinocchio, compiled"):
        dynamics_for(models["tree"], "fast")
    assert dynamics_for(models["tree"], "pinocchio") is None
    with pytest.raises(ConfigError, match=r"sim\.integrator"):
        compile_chain(models["tree"]).integrate(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), 1e-3, 1, "rk45")


def test_state_on_either_dynamics_gives_the_same_terms(robot, rng):
    fast, reference = RobotState(robot, "compiled"), RobotState(robot)
    q, dq = rng.uniform(-1, 1, robot.nv), rng.uniform(-1, 1, robot.nv)
    fast.update(q, dq)
    reference.update(q, dq)
    for name in ("H", "H_inv", "C", "nle", "dH"):
        np.testing.assert_allclose(getattr(fast, name), full(getattr(reference, name)) if name in ("H", "H_inv")
                                   else getattr(reference, name), rtol=1e-12, atol=1e-12)  # fmt: skip
    assert fast.kinetic_energy() == pytest.approx(reference.kinetic_energy(), rel=1e-12)
    # the kinematics the tasks and distances read are Pinocchio's either way
    np.testing.assert_array_equal(fast.data.J, reference.data.J)


@pytest.mark.parametrize("strategy", ["force", "velocity-mk"])
def test_closed_loop_trajectory_matches_the_pinocchio_path(strategy):
    """paper-fig2 (9 s, 9000 steps) on the compiled dynamics and on Pinocchio's: the joint trajectories agree to
    1e-11 rad. That is the closed loop's own round-off floor: a 1-ulp change of q0 on the Pinocchio path alone moves
    the same run by ~2e-13 (force) and ~1.4e-12 rad (velocity-mk), so no path but a bit-identical one does better."""
    scenario = load_scenario("paper-fig2")
    fast = build_simulation(scenario.with_overrides(sim={"dynamics": "compiled"}), strategy)
    reference = build_simulation(scenario.with_overrides(sim={"dynamics": "pinocchio"}), strategy)
    assert fast.meta["dynamics"] == "compiled" and reference.meta["dynamics"] == "pinocchio"
    a, b = fast.run(), reference.run()
    assert a.metrics()["status"] == b.metrics()["status"] == "ok"
    np.testing.assert_allclose(a.arrays["q"], b.arrays["q"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.arrays["dq"], b.arrays["dq"], rtol=0, atol=1e-9)
    assert np.abs(a.arrays["q"] - b.arrays["q"]).max() > 0.0  # two paths indeed: not the same arithmetic


def test_the_runtime_controller_of_a_scenario_uses_its_dynamics():
    from pinavoid.control import AvoidanceController

    scenario = load_scenario("paper-fig2")
    assert AvoidanceController.from_scenario(scenario).compiled  # the default: the compiled dynamics and step
    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}))
    reference = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "pinocchio"}))
    assert reference.state.dynamics is None and not reference.compiled
    q, dq = np.full(fast.nv, 0.3), np.full(fast.nv, 0.2)
    assert fast.state.dynamics is not None
    np.testing.assert_allclose(fast.step(0.1, q, dq), reference.step(0.1, q, dq), rtol=1e-10, atol=1e-9)
