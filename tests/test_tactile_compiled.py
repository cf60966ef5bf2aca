"""The tactile skin on the compiled loop: its kernel against the NumPy law it replaced (the oracle below), whole runs
on both loops, its memory carried across the compiled loop's blocks and across AvoidanceController.step calls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinavoid import build_simulation, load_scenario
from pinavoid.control import AvoidanceController
from pinavoid.errors import ConfigError
from pinavoid.strategies import TactileVelocity
from pinavoid.strategies import _kernels as K  # noqa: N812
from pinavoid.terms import MEMORIES
from tolerance import differences

SKIN, RATE, CAP, HOLD, DECAY, DAMPING = 0.01, 5.0, 1.0, 0.05, 0.04, 0.05


def _noop(step: int, t: float, q: np.ndarray) -> None:
    pass


def _speed(touched_for, released_for, reached):
    if released_for is None:
        return min(RATE * touched_for, CAP)
    if released_for <= HOLD:
        return reached
    return reached * math.exp(-(released_for - HOLD) / DECAY) if DECAY > 0.0 else 0.0


def _dls(A, damping):
    U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
    keep = sigma > K.STRUCTURAL * sigma[0]
    return (Vt[keep].T * (sigma[keep] / (sigma[keep] ** 2 + damping**2))) @ U[:, keep].T


class Oracle:
    """The tactile law as the per-step NumPy code had it (a dict of remembered pairs), with the kernel's capacity
    rule: a new touch finding TACTILE_CAPACITY pairs remembered is not remembered."""

    def __init__(self, consistent: bool) -> None:
        self.memory: dict[int, list] = {}
        self.consistent, self.dropped = consistent, 0

    def speed(self, pair, t):
        memory = self.memory.get(pair)
        if memory is None:
            return 0.0
        if memory[1] is None:
            return _speed(t - memory[0], None, 0.0)
        return _speed(0.0, t - memory[1], memory[2])

    def step(self, t, points, placements, J, H_inv, xe_dot):
        distances, normals, pairs, p_robot, p_other, joints = points
        oR, op, J_world, support = placements
        touched = set()
        for k, pair in enumerate(pairs.tolist()):
            if distances[k] < SKIN:
                touched.add(pair)
                joint, other = joints[k]
                fixed = (joint, oR[joint].T @ (p_robot[k] - op[joint]), other,
                         oR[other].T @ (p_other[k] - op[other]) if other >= 0 else None)  # fmt: skip
                memory = self.memory.get(pair)
                if memory is None or memory[1] is not None:
                    if memory is None and len(self.memory) >= K.TACTILE_CAPACITY:
                        self.dropped += 1
                        continue
                    began = t - self.speed(pair, t) / RATE
                    self.memory[pair] = [began, None, 0.0, normals[k].copy(), fixed]
                else:
                    memory[3], memory[4] = normals[k].copy(), fixed
        for pair, memory in list(self.memory.items()):
            if pair not in touched and memory[1] is None:
                memory[2] = _speed(t - memory[0], None, 0.0)
                memory[1] = t
        phi = np.zeros(J.shape[1])
        active = []
        for pair, memory in list(self.memory.items()):
            v = self.speed(pair, t)
            if v > 1e-9:
                active.append((v, memory))
            elif memory[1] is not None:
                del self.memory[pair]
        if not active:
            return phi, 0.0
        W = H_inv if self.consistent else np.eye(J.shape[1])
        J_inv = W @ J.T @ np.linalg.inv(J @ W @ J.T)
        N = np.eye(J.shape[1]) - J_inv @ J

        def jacobian(joint, local):
            p = oR[joint] @ local + op[joint]
            return support[joint] * (J_world[:3] + np.cross(J_world[3:].T, p).T)

        for v, memory in active:
            joint, local, other, other_local = memory[4]
            J_F = jacobian(joint, local) - (jacobian(other, other_local) if other >= 0 else 0.0)
            phi += _dls(J_F @ N, DAMPING) @ (-v * memory[3] - J_F @ J_inv @ xe_dot)
        return phi, max(v for v, _ in active)


@pytest.mark.parametrize("seed", range(4))
def test_the_kernel_is_the_numpy_law_over_random_touch_histories(seed):
    """Random pairs touched, held, released, touched again (irregular times, robot–obstacle and robot–robot pairs,
    now and then more pairs than the memory holds): φ̇, the largest speed and what is remembered are the oracle's."""
    rng = np.random.default_rng(seed)
    nv, m, pairs_total = 6, 3, 24
    N = nv + 1
    oR = np.array([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(N)])
    op = rng.normal(size=(N, 3))
    support = np.tril(np.ones((N, nv)), -1)  # joint j moves with the velocities before it
    second = np.where(rng.random(pairs_total) < 0.3, rng.integers(1, N, pairs_total), -1)  # robot–robot pairs
    pair_joints = np.stack([rng.integers(1, N, pairs_total), second], axis=1)
    A = rng.normal(size=(nv, nv))
    H_inv = np.linalg.inv(A @ A.T + nv * np.eye(nv))
    consistent = bool(seed % 2)
    law = (SKIN, RATE, CAP, HOLD, DECAY, DAMPING, consistent)
    memory, oracle = K.tactile_memory(), Oracle(consistent)
    t, active_steps = 0.0, 0
    for step in range(160):
        t += rng.choice([0.001, 0.004, 0.02])
        crowd = step % 40 == 20  # more touched pairs than slots
        k = pairs_total if crowd else int(rng.integers(0, 6))
        pairs = np.sort(rng.choice(pairs_total, size=k, replace=False)).astype(np.int64)
        distances = rng.uniform(-0.005, 0.012, k) if not crowd else np.full(k, 0.0)
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        points = (distances, normals, pairs, rng.normal(size=(k, 3)), rng.normal(size=(k, 3)),
                  np.ascontiguousarray(pair_joints[pairs]))  # fmt: skip
        placements = (oR, op, rng.normal(size=(6, nv)), support)
        J, xe_dot = rng.normal(size=(m, nv)), rng.normal(size=m)
        phi = np.empty(nv)
        ok, speed = K.tactile_null_velocities(t, law, memory, points, placements, J, H_inv, xe_dot, phi)
        expected, expected_speed = oracle.step(t, points, placements, J, H_inv, xe_dot)
        assert ok
        np.testing.assert_allclose(phi, expected, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(expected).max()))
        assert speed == pytest.approx(expected_speed, rel=1e-12, abs=1e-15)
        remembered = {int(p) for p in memory[1:, K.PAIR] if p >= 0}
        assert remembered == set(oracle.memory)
        assert memory[0, K.DROPPED] == oracle.dropped and memory[0, K.LAST_T] == t
        active_steps += speed > 0.0
    assert oracle.dropped > 0 and active_steps > 40  # the capacity was reached, and the law acted


def test_the_memory_layout_is_the_tables():
    """The kernels' copy of the table's memory layout (they import no module above them)."""
    from pinavoid import terms

    assert (K.TACTILE_WIDTH, K.LAST_T, K.NEXT_T) == (terms.MEMORY_WIDTH, terms.LAST_T, terms.NEXT_T)
    assert K.tactile_memory().shape == (1 + K.TACTILE_CAPACITY, terms.MEMORY_WIDTH)


def test_reset_and_reading_the_table_again_keep_the_same_memory():
    """The term table holds the term's own memory array: a re-read (each AvoidanceController step) keeps what it
    remembers, reset() clears it in place, and two memories (obstacle and self skins) are two arrays."""
    from pinavoid.control.step import term_table

    scenario = load_scenario("panda-fold").with_overrides(sim={"dynamics": "compiled"})
    sim = build_simulation(scenario, "tactile")
    terms = [t for t in sim.controller.null_terms if isinstance(t, TactileVelocity)]
    table = term_table(sim.controller)
    assert table is not None and len(terms) == 2 <= MEMORIES
    assert all(any(memory is term.memory for memory in table.memories) for term in terms)
    terms[0].memory[1, K.PAIR], terms[0].memory[0, K.LAST_T] = 3.0, 0.5
    table.read()
    assert table.arrays()[4][0] is terms[0].memory and terms[0].memory[1, K.PAIR] == 3.0
    terms[0].reset()
    assert table.memories[0] is terms[0].memory and terms[0].remembered == {}
    assert math.isnan(terms[0].memory[0, K.LAST_T])


def _tactile(scene: str, duration: float, **sim):
    scenario = load_scenario(scene).with_overrides(sim={"duration": duration, **sim})
    return build_simulation(scenario, "tactile")


@pytest.mark.parametrize(("scene", "duration"), [("contact-start", 0.4), ("panda-fold-fast", 0.65)])
def test_a_tactile_run_is_the_same_on_both_loops(scene, duration):
    """contact-start (link 3 starts inside an obstacle: touched, released, held, decaying) and panda-fold-fast (robot–
    robot touches from 0.53 s); the compiled loop against the per-step one (the same compiled dynamics) and against the
    Pinocchio reference path: the same metrics, the same φ̇ and tactile logs within round-off."""
    sim = _tactile(scene, duration, dynamics="compiled")
    compiled, per_step = sim.run(), sim.run(observe=_noop)
    reference = _tactile(scene, duration, dynamics="pinocchio").run()
    assert compiled.meta["loop"] == "compiled" and compiled.meta["loop_reason"] == ""
    assert per_step.meta["loop"] == reference.meta["loop"] == "per-step"
    assert np.abs(compiled.arrays["max_avoid_speed"]).max() > 0.05  # the skin acted
    for other, q_tol in ((per_step, 1e-11), (reference, 1e-9)):
        assert differences(compiled.metrics(), other.metrics()) == []
        for name in [n for n in compiled.arrays if n.startswith("phi_dot")] + ["max_avoid_speed", "q"]:
            a, b = compiled.arrays[name], other.arrays[name]
            scale = max(1.0, float(np.abs(b).max()))
            assert float(np.abs(a - b).max()) <= (q_tol if name == "q" else 1e-9 * scale), name


def test_the_memory_is_carried_across_the_compiled_loops_blocks():
    """A run in blocks of 7 steps (a progress callback ends each) is the one-block run to the last bit."""
    sim = _tactile("contact-start", 0.4, dynamics="compiled")
    whole = sim.run()
    calls = []
    blocks = sim.run(progress=lambda k, n: calls.append(k), progress_every=7)
    assert blocks.meta["loop"] == "compiled" and len(calls) > 50
    for name, a in whole.arrays.items():
        np.testing.assert_array_equal(a, blocks.arrays[name], err_msg=name)


def test_the_compiled_controller_step_is_the_per_step_one_on_a_tactile_skin():
    """AvoidanceController.step compiled against its per-step path over 300 steps of a run that touches (the states
    of a per-step run of contact-start); `last` on demand now and then (the per-step path over the same inputs:
    the memory it updates again is the same)."""
    scenario = load_scenario("contact-start")
    run = build_simulation(scenario.with_overrides(sim={"duration": 0.3}), "tactile").run(observe=_noop)
    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}), "tactile")
    plain = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "pinocchio"}), "tactile")
    assert fast.compiled and not plain.compiled
    dt = float(scenario.config["control"]["dt"])
    speeds = []
    for k in range(run.arrays["q"].shape[0]):
        t, q, dq = k * dt, run.arrays["q"][k], run.arrays["dq"][k]
        tau_fast, tau_plain = fast.step(t, q, dq), plain.step(t, q, dq)
        np.testing.assert_allclose(tau_fast, tau_plain, rtol=0, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))
        if k % 17 == 0:
            np.testing.assert_allclose(fast.last.tau, tau_plain, rtol=0, atol=1e-9 * max(1.0, np.abs(tau_plain).max()))
        speeds.append(plain.last.diagnostics["max_avoid_speed"])
    assert max(speeds) > 0.05 and speeds[-1] > 0.0
    skin = next(t for t in fast.controller.null_terms if isinstance(t, TactileVelocity))
    assert skin.remembered
    fast.reset()
    assert skin.remembered == {}


def test_the_compiled_step_told_the_time_is_the_per_step_one_at_any_times():
    """CompiledStep.control_step(..., t=t): irregular step times, each step computed twice (a second call at the same
    time, as a user's loop may make, changes nothing): the per-step path's torques at those times; without the
    time, the compiled step's clock takes the control period (one step further at the second call)."""
    from pinavoid.control.compiled import CompiledStep

    scenario = load_scenario("contact-start")
    run = build_simulation(scenario.with_overrides(sim={"duration": 0.15}), "tactile").run(observe=_noop)
    fast = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "compiled"}), "tactile")
    plain = AvoidanceController.from_scenario(scenario.with_overrides(sim={"dynamics": "pinocchio"}), "tactile")
    step = CompiledStep(fast.state, fast.controller, fast.distances)
    skin = next(t for t in fast.controller.null_terms if isinstance(t, TactileVelocity))
    rng = np.random.default_rng(3)
    t = 0.0
    for k in range(run.arrays["q"].shape[0]):
        t += float(rng.choice([0.0005, 0.001, 0.003]))
        q, dq = run.arrays["q"][k], run.arrays["dq"][k]
        target = fast.controller.reference(t)
        first = step.control_step(q, dq, target, t=t)
        again = step.control_step(q, dq, target, t=t)
        expected = plain.step(t, q, dq)
        scale = max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(first, expected, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(again, expected, rtol=0, atol=1e-9 * scale)
    assert skin.memory[0, K.LAST_T] == t and plain.last.diagnostics["max_avoid_speed"] > 0.05
    held = skin.speed(next(iter(skin.remembered)), t)
    step.control_step(q, dq, target)  # no time: one control period on
    assert skin.memory[0, K.LAST_T] == pytest.approx(t + float(scenario.config["control"]["dt"]), abs=1e-15)
    assert held > 0.0


def test_what_the_compiled_step_cannot_carry_runs_per_step_and_says_why():
    """A skin built without its control period has no row; more than MEMORIES skins, no room: the per-step path,
    the reason naming them."""
    from pinavoid.control.compiled import unsupported

    sim = build_simulation(load_scenario("panda-fold").with_overrides(sim={"dynamics": "compiled"}), "tactile")
    controller, skins = sim.controller, [t for t in sim.controller.null_terms if isinstance(t, TactileVelocity)]
    assert unsupported(sim.state, controller, sim.distances) == ""
    others = tuple(t for t in controller.null_terms if not isinstance(t, TactileVelocity))
    bare = TactileVelocity(SKIN, RATE, CAP, HOLD, DECAY)  # (no period)
    bare.name = "bare_skin"
    controller.null_terms = (*others, bare)
    assert "bare_skin have no kernel" in unsupported(sim.state, controller, sim.distances)
    third = TactileVelocity(SKIN, RATE, CAP, HOLD, DECAY, period=0.001)
    third.name = "third_skin"
    controller.null_terms = (*others, *skins, third)
    why = unsupported(sim.state, controller, sim.distances)
    assert f"more than {MEMORIES} terms remember over time" in why and "third_skin" in why
    with pytest.raises(ConfigError, match=r"control\.dt"):
        TactileVelocity(SKIN, RATE, CAP, HOLD, DECAY, period=0.0)


def test_a_skin_whose_period_is_not_the_runs_runs_per_step():
    """The compiled loop advances a skin's time by its period: a simulation stepping at another dt (a hand-built one)
    takes the per-step loop, which tells the terms each step's time, and says why."""
    from pinavoid.sim.fused import fused_loop

    sim = build_simulation(load_scenario("contact-start").with_overrides(sim={"duration": 0.01}), "tactile")
    assert fused_loop(sim)[0] is not None
    sim.dt *= 2.0
    loop, why = fused_loop(sim)
    assert loop is None and "another control period than sim.dt" in why
    assert sim.run().meta["loop"] == "per-step"
