"""The compiled closed loop (pinavoid.sim.fused): its pieces against coal and Pinocchio, whole runs against the
per-step loop (the same simulation run with a no-op `observe`, which needs every step in Python)."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from pinavoid import SimulationDiverged, build_simulation, load_scenario, scenario_from_dict
from pinavoid.distance import compiled as compiled_tables
from pinavoid.dynamics import compile_chain
from pinavoid.dynamics._kernels import _motion
from pinavoid.model import load_example_robot
from pinavoid.scenarios import builtin_scenarios
from pinavoid.sim import _loop
from pinavoid.sim.fused import fused_loop
from pinavoid.tasks._kernels import log3
from tolerance import differences


@pytest.fixture(autouse=True)
def _every_coal_pair_compiled(request, monkeypatch):
    """The compiled loop whatever the count of the pairs only coal measures (their path between two kernel calls is
    what many tests here check); the test of what the loop does not cover keeps the shipped limit."""
    if "does_not_cover" not in request.node.name:
        monkeypatch.setattr(compiled_tables, "COAL_PAIRS_LIMIT", 10_000)


def _noop(step: int, t: float, q: np.ndarray) -> None:
    pass


def _compare(fused, per_step, q_tol: float = 1e-11, loops: tuple[str, str] = ("compiled", "per-step")) -> None:
    """Every logged array of the two runs (their ``loops``): the same shape, NaNs and integers; floats within
    round-off (positions to ``q_tol`` rad, the rest relative to each array's largest entry)."""
    assert (fused.meta["loop"], per_step.meta["loop"]) == loops
    assert fused.arrays.keys() == per_step.arrays.keys()
    for name, a in fused.arrays.items():
        b = per_step.arrays[name]
        assert a.shape == b.shape, name
        if a.dtype.kind != "f":
            np.testing.assert_array_equal(a, b, err_msg=name)
            continue
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        finite = np.isfinite(b)
        np.testing.assert_array_equal(a[~finite], b[~finite], err_msg=name)
        if finite.any():
            scale = max(1.0, float(np.abs(b[finite]).max()))
            tol = q_tol if name == "q" else 1e-10 * scale
            assert float(np.abs(a[finite] - b[finite]).max()) <= tol, name
    m1, m2 = fused.metrics(), per_step.metrics()
    for key, value in m2.items():
        if key in ("wall_time_s", "realtime_factor"):
            continue
        if isinstance(value, float):
            assert m1[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert m1[key] == value, key


def _diverge_both(sim) -> list[SimulationDiverged]:
    """The errors of a run that diverges, on the compiled loop and on the per-step loop (an observer of every
    step)."""
    errors = []
    for observe in (None, _noop):
        with pytest.raises(SimulationDiverged) as info:
            sim.run(observe=observe)
        errors.append(info.value)
    return errors


def _both(scenario, strategy: str | None = None, **run):
    sim = build_simulation(scenario, strategy)
    return sim.run(**run), sim.run(observe=_noop, **run)


def _coal_and_ours(shapes, placements) -> tuple[float, float, float]:
    """(coal's distance, ours, the largest difference of the distance, nearest points and normal) of a pair."""
    G = np.zeros((2, 20))
    for g, (shape, M) in enumerate(zip(shapes, placements, strict=True)):
        if isinstance(shape, coal.Halfspace):
            G[g, _loop.KIND] = _loop.HALFSPACE
            G[g, _loop.ROTATION : _loop.ROTATION + 3] = M.rotation @ shape.n
            G[g, _loop.TRANSLATION : _loop.TRANSLATION + 3] = M.translation
            G[g, _loop.HALF] = shape.d
            continue
        G[g, _loop.ROTATION : _loop.ROTATION + 9] = M.rotation.reshape(-1)
        G[g, _loop.TRANSLATION : _loop.TRANSLATION + 3] = M.translation
        G[g, _loop.HALF] = shape.halfLength if isinstance(shape, coal.Capsule) else 0.0
        G[g, _loop.RADIUS] = shape.radius
    ends = np.zeros((2, 2, 3))
    _loop.place(G, np.eye(3)[None], np.zeros((1, 3)), ends, np.zeros((2, 4, 3)))
    out = np.empty((3, 3))
    d = _loop.pair_distance(ends, G, 0, 1, out)
    result = coal.DistanceResult()
    transforms = [coal.Transform3s(M.rotation, M.translation) for M in placements]
    coal.distance(shapes[0], transforms[0], shapes[1], transforms[1], coal.DistanceRequest(), result)
    expected = np.array([result.getNearestPoint1(), result.getNearestPoint2(), result.normal])
    return result.min_distance, d, max(abs(d - result.min_distance), float(np.abs(out - expected).max()))


def _random_placement(rng, spread: float = 0.6) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3)), rng.uniform(-spread, spread, 3))


@pytest.mark.parametrize("kinds", ["capsule-sphere", "sphere-capsule", "sphere-sphere", "capsule-capsule",
                                   "capsule-halfspace", "sphere-halfspace"])  # fmt: skip
def test_closed_form_distances_are_coals(kinds):
    """Every pair kind of the compiled loop, apart and overlapping, the capsules also parallel (where the nearest
    points are not unique: coal's choice) and at right angles to a half-space's normal: the distance, both nearest
    points and the normal as coal's, to 1e-12 m (capsule–capsule: coal's own arithmetic of the same algorithm)."""
    rng = np.random.default_rng(7)
    make = {"capsule": lambda: coal.Capsule(rng.uniform(0.02, 0.2), rng.uniform(0.05, 1.0)),
            "sphere": lambda: coal.Sphere(rng.uniform(0.02, 0.3)),
            "halfspace": lambda: coal.Halfspace(_unit(rng), rng.uniform(-0.2, 0.2))}  # fmt: skip
    first, second = kinds.split("-")
    errors, overlapping = [], 0
    for trial in range(400):
        shapes = [make[first](), make[second]()]
        placements = [_random_placement(rng, 0.4), _random_placement(rng, 0.4)]
        if trial % 4 == 0 and kinds == "capsule-capsule":  # parallel axes
            placements[1] = pin.SE3(placements[0].rotation, placements[1].translation)
        if trial % 4 == 0 and second == "halfspace":  # the axis in the plane: coal takes the centre
            R = placements[0].rotation
            shapes[1] = coal.Halfspace(np.cross(R[:, 2], _unit(rng)) / 1.0, 0.05)
            shapes[1] = coal.Halfspace(shapes[1].n / np.linalg.norm(shapes[1].n), 0.05)
            placements[1] = pin.SE3.Identity()
        distance, _ours, error = _coal_and_ours(shapes, placements)
        overlapping += distance < 0.0
        errors.append(error)
    assert overlapping > 40  # the penetrating cases were exercised
    assert np.all(np.array(errors) < 1e-12), np.nanmax(errors)  # (a NaN fails too)


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def test_log3_is_pinocchios():
    """The SO(3) logarithm of the pose task's error: pin.log3's to 1e-12 up to π − 10⁻³; nearer π (where θu and −θu
    are nearly the same rotation and pin.log3 takes each component's sign apart) a logarithm of R to 1e-12."""
    rng = np.random.default_rng(3)
    out = np.empty(3)
    for angle in [0.0, 1e-9, 1e-5, 9e-5, 2e-4, 0.1, 1.0, 2.5, np.pi - 2e-3, np.pi - 2e-4, np.pi - 1e-6, np.pi]:
        for _ in range(20):
            R = pin.exp3(angle * _unit(rng))
            log3(R, out)
            if angle < np.pi - 1e-3:
                np.testing.assert_allclose(out, pin.log3(R), atol=1e-12)
            else:
                np.testing.assert_allclose(pin.exp3(out), R, atol=1e-12)
                assert np.linalg.norm(out) == pytest.approx(angle, abs=1e-9)


@pytest.mark.parametrize("name", ["planar10", "panda", "ur5"])
def test_frame_jacobians_are_pinocchios(name):
    """The task frame's position, LOCAL_WORLD_ALIGNED Jacobian and its time variation, as Pinocchio's, to 1e-12."""
    if name == "planar10":
        model = build_simulation(load_scenario("paper-fig2")).state.model
    else:
        model = load_example_robot(name).model
    data = model.createData()
    chain = compile_chain(model)
    assert chain is not None
    frame_id = model.nframes - 1
    frame = model.frames[frame_id]
    rng = np.random.default_rng(1)
    N, n = model.njoints, model.nv
    for _ in range(5):
        q, dq = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)
        oR, op, S, v, Sd, Y = (np.empty((N, 3, 3)), np.empty((N, 3)), np.empty((N, 6)), np.empty((N, 6)),
                               np.empty((N, 6)), np.empty((N, 6, 6)))  # fmt: skip
        _motion(chain.P, chain.T, q, dq, oR, op, S, v, Sd, Y)
        x, R, J6, dJ6 = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty((6, n))
        table = np.vstack([frame.placement.rotation, frame.placement.translation])
        _loop.frame_jacobians(chain.P, frame.parentJoint, table, op, oR, S, v, Sd, x, R, J6, dJ6)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        placement = pin.updateFramePlacement(model, data, frame_id)
        J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        dJ = pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(x, placement.translation, atol=1e-12)
        np.testing.assert_allclose(R, placement.rotation, atol=1e-12)
        np.testing.assert_allclose(J6, J, atol=1e-12 * max(1.0, np.abs(J).max()))
        np.testing.assert_allclose(dJ6, dJ, atol=1e-12 * max(1.0, np.abs(dJ).max()))


def test_paper_fig2_runs_as_the_per_step_loop():
    """paper-fig2, force strategy, compiled dynamics: every logged array and metric of the compiled loop as the
    per-step loop's, the joint trajectory to 1e-11 rad."""
    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled"})
    fused, per_step = _both(scenario)
    assert fused.metrics()["steps"] == 9000 and fused.meta["status"] == "ok"
    assert np.nanmax(fused.arrays["n_critical"]) > 0  # the obstacles were avoided, not far away
    _compare(fused, per_step)


def test_paper_fig2_on_the_compiled_loop_is_the_pinocchio_run_to_1e_12():
    """Issue 9's bound: the accelerated run of `paper-fig2` (compiled dynamics, compiled loop) against the
    unaccelerated one (Pinocchio's dynamics, the per-step loop): joint positions within 1e-12 rad at every step
    (measured: 5.5e-13), the same critical points."""
    scenario = load_scenario()
    fast = build_simulation(scenario.with_overrides(sim={"dynamics": "compiled"})).run()
    reference = build_simulation(scenario.with_overrides(sim={"dynamics": "pinocchio"})).run()
    assert fast.meta["loop"] == "compiled" and reference.meta["loop"] == "per-step"
    assert float(np.abs(fast.arrays["q"] - reference.arrays["q"]).max()) < 1e-12
    np.testing.assert_array_equal(fast.arrays["critical_pairs"], reference.arrays["critical_pairs"])


def test_many_critical_points_saturation_euler_and_no_criterion():
    """More critical points than the log's first columns (it widens), robot–obstacle pairs overlapping at the start,
    saturated torques, semi-implicit Euler with substeps and no manipulability term: as the per-step loop."""
    base = load_scenario()
    angles = np.cumsum(base.config["robot"]["q0"])  # a sphere beside each 1 m link at q0, the first overlapping it
    joints = np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.cos(angles), np.sin(angles)], axis=0)])
    obstacles = []
    for i, angle in enumerate(angles):
        centre = joints[i] + 0.5 * np.array([np.cos(angle), np.sin(angle)])
        centre += (0.1 if i == 0 else 0.22) * np.array([-np.sin(angle), np.cos(angle)])
        obstacles.append({"name": f"s{i}", "shape": "sphere", "radius": 0.1, "position": [*centre.tolist(), 0.0]})
    scenario = base.with_overrides(
        sim={"dynamics": "compiled", "duration": 0.6, "integrator": "semi-implicit-euler", "substeps": 2},
        control={"Km": 0.0, "Kprox": 0.3},
        robot={"saturate": True},
    )
    scenario = scenario_from_dict({**scenario.config, "obstacles": obstacles}, base_dir=scenario.base_dir)
    fused, per_step = _both(scenario)
    assert fused.arrays["critical_pairs"].shape[1] > 8
    assert np.nanmin(fused.arrays["clearance"]) < 0.0
    assert "phi_dot_manipulability" not in fused.arrays
    _compare(fused, per_step)


def test_streamed_decimated_run_and_progress(tmp_path):
    """A streamed, decimated run (blocks of the buffer, log_every) calls progress at the same steps and logs the
    same rows as the per-step loop."""
    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 1.3, "log_every": 3})
    sim = build_simulation(scenario)
    sim.chunk_steps = 400
    calls: dict[str, list] = {"fused": [], "per-step": []}
    fused = sim.run(progress=lambda k, n: calls["fused"].append(k), progress_every=170, log_dir=tmp_path / "a")
    per_step = sim.run(progress=lambda k, n: calls["per-step"].append(k), progress_every=170, observe=_noop,
                       log_dir=tmp_path / "b")  # fmt: skip
    assert calls["fused"] == calls["per-step"] and calls["fused"][-1] == 1300
    _compare(fused, per_step)


def test_divergence_and_interrupt_keep_the_same_steps():
    """A run stopped by its kinetic-energy bound raises the same error at the same step with the same completed
    rows; an interrupt from the progress callback keeps the steps done before it."""
    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 2.0,
                                                   "max_kinetic_energy": 12.0})  # fmt: skip
    errors = _diverge_both(build_simulation(scenario))
    assert str(errors[0]) == str(errors[1]) and errors[0].step == errors[1].step > 0
    _compare(errors[0].result, errors[1].result)

    def interrupt(k: int, n: int) -> None:
        if k == 500:
            raise KeyboardInterrupt

    sim = build_simulation(load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 1.0}))
    partials = []
    for observe in (None, _noop):
        with pytest.raises(KeyboardInterrupt):
            sim.run(progress=interrupt, progress_every=250, observe=observe)
        partials.append(sim.partial_result)
        assert partials[-1] is not None and partials[-1].meta["status"] == "interrupted"
        assert partials[-1].meta["error"] == "interrupted at t = 0.5000 s"  # the 500 steps done are kept
    _compare(*partials)


@pytest.mark.parametrize(
    ("overrides", "strategy", "reason"),
    [
        ({"sim": {"dynamics": "pinocchio"}}, None, "Pinocchio"),
        (
            {
                "scene": "panda-pole",
                "obstacles": [  # three cylinders: 48 pairs of a hull and a cylinder, coal's
                    {
                        "name": f"pole{i}",
                        "shape": "cylinder",
                        "position": [-0.05 + 0.3 * i, 0.15, 0.9],
                        "radius": 0.03,
                        "length": 0.7,
                    }
                    for i in range(3)
                ],
            },
            None,
            "48 pairs only coal measures",
        ),
        ({"scene": "pushed-away"}, None, "coal-only shapes in contact"),  # a box in contact: coal at every stage
        (
            {
                "scene": "panda-pose-ball",
                "obstacles": [  # the Panda's convex hulls against a cloud: coal's, culled by a k-d tree
                    {
                        "name": "cloud",
                        "shape": "points",
                        "file": "clouds/ball.npy",
                        "position": [0.45, 0.2, 0.55],
                        "radius": 0.01,
                    }
                ],
            },
            None,
            "a point cloud against a link that is not a capsule or sphere",
        ),
    ],
)
def test_what_the_compiled_loop_does_not_cover_runs_per_step(overrides, strategy, reason):
    """A scene with a part the compiled loop has no kernel for (or that it would run slower) runs the per-step loop,
    and says why."""
    base = load_scenario(overrides.get("scene", "paper-fig2"))
    document = {**base.config, "obstacles": overrides.get("obstacles", base.config["obstacles"])}
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    sections = {key: value for key, value in overrides.items() if key not in ("obstacles", "scene")}
    scenario = scenario.with_overrides(**{**sections, "sim": {**sections.get("sim", {}), "duration": 0.05}})
    sim = build_simulation(scenario, strategy)
    loop, why = fused_loop(sim)
    assert loop is None and reason in why
    assert sim.run().meta["loop"] == "per-step"


def test_a_task_frame_no_joint_moves_stops_both_loops_alike():
    """The task moved to the fixed base (the scenario loader refuses it up front): JH⁻¹Jᵀ is zero at the first step;
    both loops stop with the same error."""
    sim = build_simulation(load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 0.1}))
    sim.controller.task.frame_id = sim.state.model.getFrameId("base")
    sim.controller.null_terms[0].frame_id = sim.controller.task.frame_id  # the criterion on the same frame
    messages = []
    for observe in (None, _noop):
        with pytest.raises(SimulationDiverged, match="no joint moves the task frame") as info:
            sim.run(observe=observe)
        result = info.value.result
        messages.append((str(info.value), info.value.step, result.arrays["q"].shape[0]))
        assert result.meta["loop"] == ("compiled" if observe is None else "per-step")
    assert messages[0] == messages[1] == (messages[0][0], 0, 0)


def test_panda_pose_task_self_collision_and_half_space_run_as_the_per_step_loop():
    """The Panda as capsules, a pose task (orientation held then turned), posture, joint limits, self-collision
    (capsule–capsule pairs) and a ball, a bar and a table top (sphere, capsule, half-space): as the per-step loop."""
    base = load_scenario("panda-pose-ball")
    extra = [{"name": "bar", "shape": "capsule", "position": [0.3, 0.0, 0.75], "rpy": [1.5708, 0.0, 0.0],
              "radius": 0.03, "length": 0.8},
             {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.05}]  # fmt: skip
    document = {**base.config, "obstacles": [*base.config["obstacles"], *extra],
                "robot": {**base.config["robot"], "collision": "capsules", "self_collision": True},
                "control": {**base.config["control"], "Kprox_self": 0.1},
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 1.5}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    fused, per_step = _both(scenario)
    assert fused.meta["status"] == "ok"
    assert np.nanmax(fused.arrays["n_self_critical"]) > 0 and np.nanmax(fused.arrays["n_critical"]) > 0
    assert fused.arrays["orientation_error"].shape[1] == 3
    _compare(fused, per_step)


def test_shapes_only_coal_computes_go_to_coal_between_kernel_calls():
    """The arm3d benchmark's scene: the Panda as capsules with a hanging cylinder and a box beside its sphere, capsule
    and half-space, self-collision on. The cylinder pairs go to coal (the same calls as the per-step loop's, at poses
    equal to round-off; the box's, against capsules, are the compiled GJK's); GJK's tolerance turns that round-off
    into up to ~1e-8 m, so the runs agree to 5e-8 rad and the critical pairs step for step."""
    base = load_scenario("panda-pole")
    extra = [{"name": "ball", "shape": "sphere", "position": [0.45, -0.30, 0.55], "radius": 0.06},
             {"name": "crate", "shape": "box", "position": [0.55, 0.45, 0.15], "size": [0.2, 0.2, 0.3]},
             {"name": "bar", "shape": "capsule", "position": [-0.35, 0.0, 0.9], "rpy": [1.5708, 0.0, 0.0],
              "radius": 0.03, "length": 0.8},
             {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.0}]  # fmt: skip
    document = {**base.config, "obstacles": [*base.config["obstacles"], *extra],
                "robot": {**base.config["robot"], "collision": "capsules", "self_collision": True},
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 2.0}}  # fmt: skip
    sim = build_simulation(scenario_from_dict(document, base_dir=base.base_dir))
    loop, why = fused_loop(sim)
    assert loop is not None, why
    assert (
        loop.pairs[:, 2] == _loop.COAL
    ).sum() == 2 * sim.distances.n_obstacle_pairs // 5  # the pole and the crate, every link
    fused, per_step = sim.run(), sim.run(observe=_noop)
    assert np.nanmin(fused.arrays["clearance"]) < sim.distances.Kprox  # the pole was avoided
    np.testing.assert_array_equal(fused.arrays["critical_pairs"], per_step.arrays["critical_pairs"])
    assert np.abs(fused.arrays["q"] - per_step.arrays["q"]).max() < 5e-8
    assert fused.metrics()["min_clearance_m"] == pytest.approx(per_step.metrics()["min_clearance_m"], abs=1e-7)


@pytest.mark.parametrize(("strategy", "Kd"), [("force", 0.0), ("force", 30.0), ("velocity-mk", 0.0),
                                             ("velocity-pinv", 0.0)])  # fmt: skip
# (tactile: tests/test_tactile_compiled.py, its steps once per time: this test steps `fast` twice at some times)
def test_the_compiled_controller_step_is_the_per_step_one(strategy, Kd):
    """AvoidanceController.step on the compiled kernel (from_scenario with sim.dynamics = "compiled"): the torques
    of the per-step path to round-off with the obstacles as sensed (moved, a half-space turned, each with a twist:
    the damped forces' obstacle velocities with K_d, a velocity strategy's approach speed), from the scenario's
    motion (obstacles=None: a moving ball) and back where the scenario puts them; `last` and `proximity` on
    demand."""
    base = load_scenario("panda-pose-ball")
    obstacles = [*base.config["obstacles"],
                 {"name": "orbit", "shape": "sphere", "position": [0.3, -0.3, 0.5], "radius": 0.05,
                  "motion": {"kind": "linear", "velocity": [0.0, 0.3, 0.0]}},
                 {"name": "crate", "shape": "box", "position": [0.5, 0.3, 0.2], "size": [0.2, 0.2, 0.3]},
                 {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.02}]  # fmt: skip
    document = {**base.config, "obstacles": obstacles,
                "robot": {**base.config["robot"], "collision": "capsules", "self_collision": True},
                "control": {**base.config["control"], "strategy": strategy, "Kprox": 0.3, "Kprox_self": 0.1,
                            "Kd_o": Kd}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    from pinavoid.control import AvoidanceController

    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}))
    plain = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "pinocchio"}))
    still = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}))
    assert fast.compiled and not plain.compiled
    rng = np.random.default_rng(5)
    q0 = build_simulation(scenario).q0
    counts, damping = [], 0.0
    for k in range(40):
        t = 0.05 * k
        q, dq = q0 + rng.normal(0.0, 0.3, 7), rng.normal(0.0, 0.5, 7)
        sensed = None
        if k % 3 == 1:  # as sensed: every obstacle moved a little, the table tilted
            sensed = []
            for obstacle in fast.distances.obstacles:
                state = obstacle.state(t)
                tilt = pin.exp3(rng.normal(0.0, 0.05, 3))
                moves = rng.random() < 0.7  # (some at rest: the kernel gets the twists of a subset)
                sensed.append(state._replace(position=state.position + rng.normal(0.0, 0.02, 3),
                                             rotation=tilt @ state.rotation,
                                             velocity=rng.normal(0.0, 0.5, 3) * moves,
                                             angular_velocity=rng.normal(0.0, 2.0, 3) * moves))  # fmt: skip
            at_rest = [state._replace(velocity=np.zeros(3), angular_velocity=np.zeros(3)) for state in sensed]
            damping = max(damping, float(np.abs(still.step(t, q, dq, at_rest) - fast.step(t, q, dq, sensed)).max()))
        tau_fast = fast.step(t, q, dq, sensed)
        tau_plain = plain.step(t, q, dq, sensed)
        assert fast.n_critical == plain.n_critical
        counts.append(fast.n_critical)
        np.testing.assert_allclose(tau_fast, tau_plain, rtol=0, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))
        kernel = fast._fused.row[0]["critical_pairs"][0]  # the kernel's own critical pairs of the step
        np.testing.assert_array_equal(kernel[: fast.n_critical], plain.proximity.pair_index)
        if k % 5 == 0:  # `last` and `proximity` on demand: the per-step path's for the same inputs
            np.testing.assert_allclose(fast.last.tau, tau_fast, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))
            np.testing.assert_array_equal(fast.proximity.pair_index, plain.proximity.pair_index)
    assert max(counts) > 3 and min(counts) < max(counts)
    twists = Kd > 0.0 or strategy != "force"  # (the velocity strategies add an obstacle's approach speed)
    assert (damping > 1e-3) == twists  # the sensed twists matter with damping or a velocity strategy only
    assert (len(fast._fused.pairs.step_movers) > 2) == twists  # several subsets of obstacles with a twist
    fast.reset()
    assert fast.last is None and fast.proximity is None and fast.n_critical == 0


def test_the_compiled_controller_step_refuses_a_task_frame_no_joint_moves():
    """As PriorityController.compute: numpy.linalg.LinAlgError when JH⁻¹Jᵀ is zero."""
    from pinavoid.control import AvoidanceController
    from pinavoid.distance import Distances

    sim = build_simulation(load_scenario().with_overrides(sim={"dynamics": "compiled"}))
    sim.controller.task.frame_id = sim.state.model.getFrameId("base")
    sim.controller.null_terms[0].frame_id = sim.controller.task.frame_id  # the criterion on the same frame
    d = sim.distances
    for compiled in (True, False):
        own = Distances(d.robot, d.obstacles, d.Kprox, d.self_pairs, d.Kprox_self)
        controller = AvoidanceController(sim.controller, own, sim.state, compiled=compiled)
        assert controller.compiled is compiled
        with pytest.raises(np.linalg.LinAlgError, match="no joint moves the task frame"):
            controller.step(0.0, sim.q0, np.zeros(sim.state.nv))


def test_convex_links_and_a_half_space_go_to_coal_at_the_right_poses():
    """The Panda's convex hulls with a table top, a ball and the pole: coal's pairs of a hull and the half-space at
    the half-space's own pose (the ball's and the pole's by coal too; two hulls' would be the compiled GJK's);
    the run as the per-step loop's (critical pairs step for step). (The limit lifted: the compiled loop taken
    whatever the count of coal's pairs, to test it.)"""
    base = load_scenario("panda-pole")
    extra = [{"name": "ball", "shape": "sphere", "position": [0.45, -0.30, 0.55], "radius": 0.06},
             {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.05}]  # fmt: skip
    document = {**base.config, "obstacles": [*base.config["obstacles"], *extra],
                "control": {**base.config["control"], "Kprox": 0.2},
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 1.0}}  # fmt: skip
    sim = build_simulation(scenario_from_dict(document, base_dir=base.base_dir))
    loop, why = fused_loop(sim)
    assert loop is not None, why
    fused, per_step = sim.run(), sim.run(observe=_noop)
    table = [i for i, (_, other) in enumerate(sim.distances.pairs) if other == "table"]
    assert np.isin(fused.arrays["critical_pairs"], table).any()  # the table was within K_prox of a hull
    np.testing.assert_array_equal(fused.arrays["critical_pairs"], per_step.arrays["critical_pairs"])
    assert np.abs(fused.arrays["q"] - per_step.arrays["q"]).max() < 5e-8


def test_more_critical_points_than_the_log_has_columns_widen_it_as_the_per_step_loop():
    """K_prox of 2 m: nearly all 30 pairs critical from the first step; the log widens to the same width."""
    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 0.05}, control={"Kprox": 2.0})
    fused, per_step = _both(scenario)
    assert fused.arrays["critical_pairs"].shape[1] > 16
    _compare(fused, per_step)


def test_a_sphere_centred_on_a_link_axis_goes_to_coal():
    """The first link along x and a sphere centred on its axis: the nearest points coincide and the normal is coal's
    (the closed form has none but round-off's), and a box within K_prox of another link at the same steps; both
    loops run the same."""
    base = load_scenario()
    q0 = [0.0, *base.config["robot"]["q0"][1:]]
    angles = np.cumsum(q0)  # a box 0.1 m beside the fourth link's middle, within K_prox at the same steps
    joints = np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.cos(angles), np.sin(angles)], axis=0)])
    beside = joints[3] + 0.5 * np.array([np.cos(angles[3]), np.sin(angles[3])])
    beside += 0.2 * np.array([-np.sin(angles[3]), np.cos(angles[3])])
    obstacles = [
        {"name": "on-axis", "shape": "sphere", "position": [0.5, 0.0, 0.0], "radius": 0.1},
        {"name": "crate", "shape": "box", "position": [*beside.tolist(), 0.0], "size": [0.2, 0.2, 0.2]},
    ]
    document = {**base.config, "robot": {**base.config["robot"], "q0": q0}, "obstacles": obstacles,
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 0.05}}  # fmt: skip
    fused, per_step = _both(scenario_from_dict(document, base_dir=base.base_dir))
    assert fused.meta["status"] == "ok" and np.isfinite(fused.arrays["tau"]).all()
    pairs = fused.meta["pairs"]
    crate = [i for i, (_, other) in enumerate(pairs) if other == "crate"]
    on_axis = next(i for i, (_, other) in enumerate(pairs) if other == "on-axis")  # the first link's
    assert np.isin(fused.arrays["critical_pairs"][0], crate).any() and on_axis in fused.arrays["critical_pairs"][0]
    _compare(fused, per_step)


def test_a_non_finite_state_is_logged_alike():
    """Kp = 1e150: the plant's state goes non-finite; the same error and step, and the failed step's row (kept) with
    its term logs."""
    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 0.2}, control={"Kp": 1e150})
    sim = build_simulation(scenario)
    errors = []
    for observe in (None, _noop):
        with pytest.raises(SimulationDiverged, match="non-finite joint state") as info:
            sim.run(observe=observe)
        errors.append(info.value)
    assert str(errors[0]) == str(errors[1]) and errors[0].step == errors[1].step
    _compare(errors[0].result, errors[1].result)


def test_a_plant_the_kernel_does_not_know_is_not_replaced_by_it():
    """A Plant subclass or a replaced step runs the per-step loop; a plant on another model (model error: a heavier
    tip) runs compiled on the plant's own model, as the per-step loop."""
    from pinavoid.sim import Plant

    class Pushed(Plant):
        def step(self, q, dq, tau, dt, t=0.0):
            return super().step(q, dq, tau + 5.0, dt, t)

    scenario = load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 0.3})
    sim = build_simulation(scenario)
    plant = sim.plant
    sim.plant = Pushed(sim.state.robot, plant.friction, dynamics="compiled")
    assert fused_loop(sim)[0] is None and "subclass" in fused_loop(sim)[1]
    sim.plant = plant
    plant.step = lambda *args, **kwargs: Plant.step(plant, *args, **kwargs)
    assert fused_loop(sim)[0] is None
    del plant.step
    heavier = plant.model.copy()
    heavier.inertias[heavier.njoints - 1].mass *= 3.0
    plant.dynamics = compile_chain(heavier)
    fused, per_step = sim.run(), sim.run(observe=_noop)
    reference = build_simulation(scenario).run()
    assert np.abs(fused.arrays["q"] - reference.arrays["q"]).max() > 1e-3  # the plant's model acted
    _compare(fused, per_step)


def test_a_long_block_keeps_its_steps_on_ctrl_c():
    """SIGINT during a long in-memory run without a progress callback: the interrupt lands within a block of steps
    and the steps done are kept."""
    import os
    import signal
    import threading

    sim = build_simulation(load_scenario().with_overrides(sim={"dynamics": "compiled", "duration": 60.0}))
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run()
    finally:
        timer.cancel()
    partial = sim.partial_result
    assert partial is not None and partial.meta["loop"] == "compiled"
    rows = partial.arrays["q"].shape[0]
    assert 0 < rows < sim.steps and np.isfinite(partial.arrays["q"]).all()


def test_the_compiled_controller_step_uses_the_gains_as_they_are_now():
    """Gains retuned in place (the task's Kp, the forces' K_s, the posture's K, K_s back as it was) act at the next
    compiled step, as in the per-step path; a target of the wrong size is refused."""
    from pinavoid import ConfigError
    from pinavoid.control import AvoidanceController
    from pinavoid.tasks import Target

    base = load_scenario("panda-pose-ball")
    fast = AvoidanceController.from_scenario(base.with_overrides(sim={"dynamics": "compiled"}))
    plain = AvoidanceController.from_scenario(base)
    assert fast.compiled
    q, dq = build_simulation(base).q0, np.full(7, 0.1)
    before = fast.step(0.1, q, dq)
    for controller in (fast, plain):
        controller.controller.task.Kp[:] = 10.0
        for term in controller.controller.torque_terms:
            if hasattr(term, "Ks"):
                term.Ks = 0.0
    after, expected = fast.step(0.1, q, dq), plain.step(0.1, q, dq)
    assert np.abs(after - before).max() > 1.0
    np.testing.assert_allclose(after, expected, atol=1e-9 * np.abs(expected).max())
    # then a per-joint gain (a row's vectors), and a scalar back as it was (the table rewrites a row that changed)
    for controller in (fast, plain):
        posture = next(term for term in controller.controller.null_terms if term.name == "posture")
        posture.K = 4.0 * np.asarray(posture.K) + 1.0
    moved, expected = fast.step(0.1, q, dq), plain.step(0.1, q, dq)
    assert np.abs(moved - after).max() > 1e-3
    np.testing.assert_allclose(moved, expected, atol=1e-9 * np.abs(expected).max())
    for controller in (fast, plain):
        for term in controller.controller.torque_terms:
            if hasattr(term, "Ks"):
                term.Ks = base.config["control"]["Ks"]
    back, expected = fast.step(0.1, q, dq), plain.step(0.1, q, dq)
    assert np.abs(back - moved).max() > 1e-3
    np.testing.assert_allclose(back, expected, atol=1e-9 * np.abs(expected).max())
    target = fast.controller.reference(0.1)
    with pytest.raises(ConfigError, match="target"):
        fast.step(0.1, q, dq, target=Target(target.x[:2], target.dx, target.ddx, target.R))
    with pytest.raises(ConfigError, match="target"):
        fast.step(0.1, q, dq, target=Target(target.x, target.dx, target.ddx, None))


def test_moving_obstacles_run_compiled_as_the_per_step_loop():
    """`moving-obstacle` (a ball sweeping down across the arm; forces damped on the approach speed, which takes the
    ball's velocity) and a box circling and spinning near the tip (its pairs by coal, at its moving poses): the
    obstacles placed at each step by their motion, as the per-step loop places them."""
    base = load_scenario("moving-obstacle")
    turning = {"name": "crate", "shape": "box", "position": [5.2, -1.2, 0.0], "size": [0.3, 0.3, 0.3],
               "motion": {"kind": "circle", "center": [4.9, -1.0, 0.0], "axis": [0.0, 0.0, 1.0],
                          "angular_speed": 1.5, "angular_velocity": [0.0, 0.0, 2.0]}}  # fmt: skip
    assert base.config["control"]["Kd_o"] > 0.0
    document = {**base.config, "obstacles": [*base.config["obstacles"], turning],
                "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 3.0}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    fused, per_step = _both(scenario)
    undamped = build_simulation(scenario.with_overrides(control={"Kd_o": 0.0})).run()
    assert np.abs(undamped.arrays["q"] - fused.arrays["q"]).max() > 1e-4  # the damping acted
    for name in ("ball", "crate"):  # each came within K_prox
        pairs = [i for i, (_, other) in enumerate(fused.meta["pairs"]) if other == name]
        assert np.isin(fused.arrays["critical_pairs"], pairs).any(), name
    np.testing.assert_array_equal(fused.arrays["critical_pairs"], per_step.arrays["critical_pairs"])
    assert np.abs(fused.arrays["q"] - per_step.arrays["q"]).max() < 5e-8  # (the box: GJK's tolerance)


_WARMED_PIECES = r"""
import json
from numba import njit
from numba.core.registry import CPUDispatcher
from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.distance import _pairs
from pinavoid.sim import _contact, _loop

_loop.warm()
_contact.warm_world()
pieces = {name: f for name, f in vars(_pairs).items()
          if isinstance(f, CPUDispatcher) and f.__module__ == _pairs.__name__}
pieces.update(world_step=_contact.world_step, world_torque=_contact.world_torque)
warmed = {name: [str(s) for s in f.signatures] for name, f in pieces.items()}
_loop.run_steps = njit(error_model="numpy")(_loop.run_steps.py_func)  # compiled here, not loaded from the cache
base = load_scenario("paper-fig2")  # (the kernel's argument types are the same for any scene)
document = {**base.config, "sim": {**base.config["sim"], "dynamics": "compiled", "duration": 0.003}}
result = build_simulation(scenario_from_dict(document, base_dir=base.base_dir)).run()
after = {name: [str(s) for s in f.signatures] for name, f in pieces.items()}
print(json.dumps({"loop": result.meta["loop"], "compiled": len(_loop.run_steps.signatures), "warmed": warmed,
                  "after": after}))
"""


def test_the_loop_pieces_are_warmed_up_with_the_types_run_steps_calls_them_with():
    """`_loop.warm` and `_contact.warm_world` (run by the warm-up's second process on a cold cache) must compile the
    signatures `run_steps` uses, else the step compiles its pieces a second time: in a fresh process (its pieces only
    warmed up), a fresh `run_steps` (not from the cache) compiled on a real scene adds no signature to any of them."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _WARMED_PIECES], capture_output=True, text=True, check=True)
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found["loop"] == "compiled" and found["compiled"] == 1
    warmed = found["warmed"]
    assert all(warmed[name] for name in ("place", "pair_distance", "_lower_bound", "critical_points", "world_step"))
    assert found["after"] == warmed


def test_a_cold_start_on_the_compiled_dynamics_compiles_them_in_a_second_process(monkeypatch):
    """On a cold cache, `warm_up(dynamics=True)` hands the distances' kernels, the closed-form pairs' and the plant's
    in its world to a second process and then loads them (once a process; a helper that fails costs only time); none
    on a warm cache or with PINAVOID_COMPILE_PROCESS=0; the named warm-ups that process runs are called.
    (`_jit.warm_up`, which the simulator and the compiled dynamics call, runs `pinavoid.warmup`'s.)"""
    import os
    import subprocess
    import sys

    from pinavoid import _jit, warmup
    from pinavoid.dynamics import _kernels

    real_popen, env = subprocess.Popen, dict(os.environ)
    started, code = [], [0]
    warmup.warm_modules((*warmup.MODULES, "pairs", "world"))  # loaded here (or compiled: a new clone)

    class Helper:
        def __init__(self, argv, **kwargs):
            started.append(argv[-1])

        def wait(self, timeout=None):
            return code[0]

    monkeypatch.setattr(subprocess, "Popen", Helper)
    monkeypatch.delenv("PINAVOID_COMPILE_PROCESS", raising=False)
    monkeypatch.setattr(warmup, "_COMPILE_PROCESS_TRIED", False)
    _jit.warm_up(dynamics=True)  # this machine's cache: warm
    assert started == []
    from numba import njit

    def never_compiled(x):
        return x + 1

    # a dispatcher with nothing loaded yet: its index on disk decides
    assert warmup._cached(njit(cache=True)(_kernels.rk4.py_func))
    assert not warmup._cached(njit(cache=True)(never_compiled))
    monkeypatch.setattr(warmup, "_cached", lambda kernel: False)  # as on a new machine
    monkeypatch.setenv("PINAVOID_COMPILE_PROCESS", "0")
    _jit.warm_up(dynamics=True)
    assert started == []
    monkeypatch.delenv("PINAVOID_COMPILE_PROCESS")
    code[0] = 3  # the helper fails: this process loads (or compiles) its share itself
    _jit.warm_up(dynamics=True)
    assert len(started) == 1 and started[0].endswith("warm_modules(('distance', 'pairs', 'world'))")
    _jit.warm_up(dynamics=True)  # once a process
    assert len(started) == 1
    # the helper's program runs (here on a warm cache) on the kernel modules alone: no Pinocchio, no coal
    check = started[0] + "\nassert 'pinocchio' not in sys.modules and 'coal' not in sys.modules"
    monkeypatch.setattr(subprocess, "Popen", real_popen)
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    warmed = []
    monkeypatch.setitem(warmup._EXTRAS, "world", lambda: warmed.append("world"))
    warmup.warm_modules(("tasks", "world"))
    assert warmed == ["world"]


def test_a_compiled_step_that_raises_leaves_the_obstacles_as_the_per_step_path_does():
    """A step with the obstacles as sensed, then one that raises (a target of the wrong size), then one without
    sensed obstacles: they are back where the scenario puts them in both paths (the compiled one placed them before
    it could raise, as Distances.compute does)."""
    from pinavoid import ConfigError
    from pinavoid.control import AvoidanceController
    from pinavoid.tasks import Target

    base = load_scenario("panda-pose-ball")
    document = {**base.config, "robot": {**base.config["robot"], "collision": "capsules"},
                "control": {**base.config["control"], "Kprox": 0.3}}  # fmt: skip
    scenario = scenario_from_dict(document, base_dir=base.base_dir)
    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}))
    plain = AvoidanceController.from_scenario(scenario)
    q, dq = build_simulation(scenario).q0, np.zeros(7)
    np.testing.assert_allclose(fast.step(0.0, q, dq), plain.step(0.0, q, dq), atol=1e-9)
    near = fast.n_critical
    far = [s._replace(position=s.position + 5.0) for s in fast.distances.obstacle_states(0.0)]
    np.testing.assert_allclose(fast.step(0.0, q, dq, far), plain.step(0.0, q, dq, far), atol=1e-9)
    assert near > 0 and fast.n_critical == plain.n_critical < near
    good = fast.controller.reference(0.0)
    for controller in (fast, plain):
        with pytest.raises(ConfigError, match="target"):
            controller.step(0.0, q, dq, target=Target(good.x[:2], good.dx, good.ddx, good.R))
    tau_fast, tau_plain = fast.step(0.0, q, dq), plain.step(0.0, q, dq)
    assert fast.n_critical == plain.n_critical == near
    np.testing.assert_allclose(tau_fast, tau_plain, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))


@pytest.mark.filterwarnings("ignore:invalid value encountered")  # (NumPy's, on the infinite R, before the error)
def test_a_target_that_does_not_fit_the_task_is_refused_by_both_paths():
    """AvoidanceController.step with a target of the wrong size, without an orientation for a pose task or not
    finite: a ConfigError naming `target` from the compiled and the per-step path alike (not NumPy's ValueError)."""
    from pinavoid import ConfigError
    from pinavoid.control import AvoidanceController
    from pinavoid.tasks import Target

    base = load_scenario("panda-pose-ball")
    fast = AvoidanceController.from_scenario(base.with_overrides(sim={"dynamics": "compiled"}))
    plain = AvoidanceController.from_scenario(base)
    q, dq = build_simulation(base).q0, np.zeros(7)
    good = fast.controller.reference(0.0)
    bad = [Target(good.x[:2], good.dx, good.ddx, good.R), Target(good.x, good.dx[:3], good.ddx, good.R),
           Target(good.x, good.dx, good.ddx, None), Target(good.x * np.nan, good.dx, good.ddx, good.R),
           Target(good.x, good.dx, good.ddx, good.R * np.inf)]  # fmt: skip
    for controller in (fast, plain):
        for target in bad:
            with pytest.raises(ConfigError, match="target"):
                controller.step(0.0, q, dq, target=target)
        controller.step(0.0, q, dq, target=good)


def test_a_meshs_holding_capsule_is_fitted_once(monkeypatch):
    """A run builds the compiled loop's tables again (the scene may have changed), not the capsules fitted to its
    meshes: a second build fits none and gives the same geometry table."""
    from pinavoid.distance import compiled as fused

    sim = build_simulation(load_scenario("panda-pole").with_overrides(sim={"dynamics": "compiled"}))
    first = fused_loop(sim)[0]
    fits = []
    fit = fused.bounding_capsule
    monkeypatch.setattr(fused, "bounding_capsule", lambda shape: fits.append(shape) or fit(shape))
    second = fused_loop(sim)[0]
    assert first is not None and second is not None and fits == []
    assert (first.G[:, _loop.KIND] == _loop.COAL).sum() > 0
    np.testing.assert_array_equal(first.G, second.G)
    fused._HOLDING.clear()
    np.testing.assert_array_equal(fused_loop(sim)[0].G, first.G)
    assert fits


#: the strategies whose every built-in scene runs on both loops
LOOP_STRATEGIES = ("force", "velocity-mk", "velocity-pinv", "none", "tactile")
#: the scene × strategy runs whose short comparison round-off decides (as tests/test_regression.py lists them): a
#: singular configuration amplifies the last bits (none today)
LOOP_ROUND_OFF: tuple[str, ...] = ()


@pytest.mark.parametrize("scene", builtin_scenarios())
def test_every_builtin_scene_and_strategy_gives_the_same_metrics_on_both_loops(scene):
    """Issue 17's item 7: each built-in scene with each strategy, 0.25 s of it, on the compiled loop (where the scene
    allows it: else both are per-step and the reason is given) and on the per-step loop: the same metrics within
    round-off (tests/tolerance.py: relative 1e-9 with a floor at each figure's scale, counts within a step)."""
    base = load_scenario(scene)
    duration = min(0.25, float(base.config["sim"]["duration"]))
    for strategy in LOOP_STRATEGIES:
        scenario = base.with_overrides(sim={"duration": duration})
        sim = build_simulation(scenario, strategy)
        fused, why = fused_loop(sim)
        if fused is None:  # contact, a point cloud, sensing, many coal pairs: both runs would be the per-step loop's
            assert why and sim.run().meta["loop_reason"] == why, scene
            continue
        compiled, per_step = sim.run(), sim.run(observe=_noop)
        assert compiled.meta["loop"] == "compiled", f"{scene}/{strategy}"
        if f"{scene}/{strategy}" in LOOP_ROUND_OFF:
            continue
        assert differences(compiled.metrics(), per_step.metrics()) == [], f"{scene}/{strategy}"
