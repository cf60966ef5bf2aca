"""The safety filter's QP (pinavoid.safety): DAQP and ProxQP side by side on the filter's own problems, the
formulations measured for it, and what the filter adds to a control step on the Panda with 16 barrier rows.

    .venv/bin/python benchmarks/safety_qp.py [--instances 1000] [--runs 5]

Part 1 solves the same instances with both solvers: the Panda's H and bias at random states, its viable joint
bounds and effort limits, 16 barrier rows (unit normals through the Jacobians of random points on its links, their
right-hand sides such that a safe acceleration keeps them all) and a nominal acceleration that breaks some of them;
one instance in ten has rows no acceleration keeps (the step relaxes). The filter solves the QP without slacks (7
variables, 7 + 16 rows and the joint bounds as a box) and, only where that one is infeasible or a multiplier is above
its penalty, the QP with a slack per row (30 variables, 7 + 14 + 16 = 37 rows and the slacks' bounds). DAQP (dual
active set, MIT) as the filter calls it; ProxQP (proximal ALM, BSD) initialised on each instance (its warm starts
failed here: see time_proxqp). Then the formulations tried for the relaxation order, each by DAQP: its time, how far
it lets a row give way where the hard problem is feasible, and how far its q̈ is from the slack-per-row optimum.

Part 2 times what the filter adds, side by side with it off in the same process: SafetyFilter.filter alone, a
control step (state, distances, Eq. 15, the filter) with the filter off and on at the same states, the same on
``AvoidanceController.step``'s compiled step (the filter's points within the range from the compiled distances;
"rows bind" there with the joints 60 times as fast, which relaxes the rows: the QP with slacks), and whole runs with
a callback each step off (the per-step loop) and on (the filtered loop: the compiled controller step, the filter,
the plant), their median step. Medians throughout: on a shared machine
a few steps take milliseconds of someone else's time. Scene: the Panda holding its hand among four balls, 16 pairs
within the range; "nothing binds" at rest, "rows bind" with the nominal torque pushing at 300 rad/s².

Figures only: nothing is asserted (the tests check behaviour, never speed).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import daqp
import numpy as np

from pinavoid.control import AvoidanceController
from pinavoid.safety.barriers import BarrierRows
from pinavoid.safety.filter import BARRIER_PENALTY, BARRIER_WEIGHT, JOINT_PENALTY, JOINT_WEIGHT
from pinavoid.scenarios import build_simulation, scenario_from_dict

try:
    from proxsuite import proxqp
except ImportError:  # a benchmark-only comparison
    proxqp = None

HAND = [0.307, 0.0, 0.487]
#: four balls about the Panda at its q0: 16 pairs within the default safety.range (0.15 m), none closer than 3 cm
BALLS = [{"name": f"ball{i}", "shape": "sphere", "position": p, "radius": 0.05}
         for i, p in enumerate([[-0.165, 0.2, 0.615], [0.3, 0.19, 0.55], [0.2, -0.15, 0.8],
                                [0.05, 0.2, 0.3]])]  # fmt: skip
#: a ball at 1 m/s into the elbow (the barrier binds, the efforts saturate)
FAST = {"name": "fast", "shape": "sphere", "position": [-0.165, 0.45, 0.615], "radius": 0.05,
        "motion": {"kind": "linear", "velocity": [0.0, -1.0, 0.0], "stop": 0.4}}  # fmt: skip


def panda(obstacles=(), enabled=True, duration=1.0):
    return scenario_from_dict({
        "name": "bench", "robot": {"model": "panda", "task": "xyz"}, "path": {"waypoints": [HAND], "duration": 1.0},
        "obstacles": list(obstacles), "control": {"strategy": "force", "Kp": 400.0, "Kv": 40.0, "Kprox": 0.1},
        "sim": {"duration": duration}, "safety": {"enabled": enabled},
    })  # fmt: skip


def instances(count: int, rows: int = 16, seed: int = 0) -> tuple[object, list[tuple]]:
    """The filter and its QPs' data (H, τ_bias, q̈_nom, barrier rows, q̈_min, q̈_max) at random Panda states."""
    sim = build_simulation(panda())
    safety, state, robot = sim.safety, sim.state, sim.state.robot
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        q = np.clip(sim.q0 + rng.normal(scale=0.4, size=robot.nv), robot.lower + 0.1, robot.upper - 0.1)
        st = state.update(q, rng.normal(scale=0.3, size=robot.nv))
        J = st.data.J
        joints = rng.integers(2, robot.nv + 1, size=rows)
        normals = rng.normal(size=(rows, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        A = np.zeros((rows, robot.nv))
        for r, joint in enumerate(joints.tolist()):
            p = st.data.oMi[joint].translation + rng.normal(scale=0.05, size=3)
            Jp = J[:3, :joint] - np.cross(p, J[3:, :joint].T).T  # the point's linear Jacobian, world frame
            A[r, :joint] = -normals[r] @ Jp
        lo, hi = safety.bounds.acceleration_bounds(st.q, st.dq)
        safe = np.clip(rng.normal(scale=3.0, size=robot.nv), lo, hi)  # an acceleration every row keeps
        b = A @ safe - np.abs(rng.normal(scale=2.0, size=rows))
        if i % 10 == 9:  # rows no acceleration keeps: two opposite ones
            b[1], A[1] = 5.0 - b[0], -A[0]
        ddq_nom = safe + rng.normal(scale=40.0, size=robot.nv)  # breaks some rows
        barrier = BarrierRows(A, b, np.full(rows, 0.05), np.zeros(rows), np.arange(rows))
        out.append((st.H.copy(), st.nle.copy(), ddq_nom, barrier, lo, hi))
    return safety, out


def hard_problem(safety, H, bias, ddq_nom, rows, lo, hi) -> tuple:
    """The QP without slacks in DAQP's layout (P, f, A, lower, upper): the box q̈_min ≤ q̈ ≤ q̈_max, then the rows."""
    e = safety.effort_rows
    A = np.vstack((H[e], rows.A))
    lower = np.concatenate((lo, -safety.effort[e] - bias[e], rows.b))
    upper = np.concatenate((hi, safety.effort[e] - bias[e], np.full(rows.b.size, np.inf)))
    return H, -(H @ ddq_nom), A, lower, upper


def class_problem(safety, H, bias, ddq_nom, rows, lo, hi) -> tuple:
    """One slack for all the barriers and one for all the joint bounds: x = (q̈, s_b, s_j), 9 variables."""
    nv, k, e = H.shape[0], rows.b.size, safety.effort_rows
    scale = float(np.trace(H)) / nv
    P = np.zeros((nv + 2, nv + 2))
    P[:nv, :nv] = H
    P[nv, nv], P[nv + 1, nv + 1] = BARRIER_WEIGHT * scale, JOINT_WEIGHT * scale
    f = np.concatenate((-(H @ ddq_nom), [BARRIER_PENALTY * scale, JOINT_PENALTY * scale]))
    eye = np.eye(nv)
    A = np.vstack((np.hstack((H[e], np.zeros((e.size, 2)))),
                   np.hstack((eye, np.zeros((nv, 1)), np.ones((nv, 1)))),
                   np.hstack((eye, np.zeros((nv, 1)), -np.ones((nv, 1)))),
                   np.hstack((rows.A, np.ones((k, 1)), np.zeros((k, 1))))))  # fmt: skip
    lower = np.concatenate(([-np.inf] * nv, [0.0, 0.0], -safety.effort[e] - bias[e], lo, [-np.inf] * nv, rows.b))
    upper = np.concatenate(([np.inf] * (nv + 2), safety.effort[e] - bias[e], [np.inf] * nv, hi, [np.inf] * k))
    return P, f, A, lower, upper


def daqp_call(problem: tuple, sense: np.ndarray | None = None, breaks: np.ndarray | None = None):
    P, f, A, lower, upper = problem
    sense = np.zeros(upper.size, dtype=np.intc) if sense is None else sense
    if breaks is None:
        return daqp.solve(P, f, A, upper, lower, sense)
    return daqp.solve(P, f, A, upper, lower, sense, breaks)


def timed(calls: list[Callable[[], object]]) -> tuple[list[float], list[object]]:
    """Each call timed (a first pass warms caches and lazy imports; the second is reported)."""
    for _ in range(2):
        times, results = [], []
        for call in calls:
            start = time.perf_counter()
            results.append(call())
            times.append(time.perf_counter() - start)
    return times, results


def time_proxqp(problems: list[tuple]) -> tuple[list[float], list[np.ndarray], list[int]]:
    """ProxQP initialised on each instance (its setup counted: the filter's data change every step). Its warm starts
    are left out: ``qp.update`` with box constraints crashed proxsuite 0.8.0 (a segmentation fault), and
    ``InitialGuess.WARM_START`` from the previous instance's solution did not return within 300 s on 5 instances."""
    big = 1e20  # ProxQP wants finite bounds

    def solve(problem: tuple) -> tuple:
        P, f, A, lower, upper = problem
        nx = f.size
        qp = proxqp.dense.QP(nx, 0, A.shape[0], True)
        qp.settings.eps_abs = 1e-9
        qp.init(P, f, None, None, A, np.maximum(lower[nx:], -big), np.minimum(upper[nx:], big),
                np.maximum(lower[:nx], -big), np.minimum(upper[:nx], big))  # fmt: skip
        qp.solve()
        return np.array(qp.results.x), int(qp.results.info.iter)

    times, results = timed([lambda p=p: solve(p) for p in problems])
    return times, [x for x, _ in results], [n for _, n in results]


def figures(times: list[float]) -> str:
    us = sorted(t * 1e6 for t in times)
    return f"median {statistics.median(us):7.1f} µs, p90 {us[int(0.9 * len(us))]:7.1f} µs"


def violation(problem: tuple, x: np.ndarray) -> float:
    """The largest amount by which x breaks a row of the hard problem (0: none)."""
    _, _, A, lower, upper = problem
    nv = x.size
    C = np.vstack((np.eye(nv), A))
    Cx = C @ x
    return float(max(np.max(lower - Cx), np.max(Cx - upper), 0.0))


def solvers(count: int) -> None:
    """Part 1."""
    safety, data = instances(count)
    nv = data[0][0].shape[0]
    hard = [hard_problem(safety, *d) for d in data]
    penalty = [safety.problem(*d) for d in data]
    t_hard, r_hard = timed([lambda p=p: daqp_call(p) for p in hard])
    feasible = [r[2] == 1 for r in r_hard]
    t_pen, r_pen = timed([lambda p=p: daqp_call(p) for p in penalty])
    best = [np.asarray(r[0])[:nv] for r in r_pen]  # the slack-per-row optimum: the reference
    _, f0, A0, _, _ = hard[0]
    _, f1, A1, _, _ = penalty[0]
    print(f"the filter's QPs on the Panda, {len(data)} instances ({sum(feasible)} where the hard problem is "
          f"feasible):")  # fmt: skip

    def objective_gap(problems: list[tuple], xs: list[np.ndarray], reference: list[np.ndarray]) -> float:
        gaps = []
        for (P, f, *_), x, r in zip(problems, xs, reference, strict=True):
            a, b = 0.5 * x @ P @ x + f @ x, 0.5 * r @ P @ r + f @ r
            gaps.append(abs(a - b) / max(abs(b), 1.0))
        return max(gaps)

    for label, problems, t_d, r_d, which in (
        (f"without slacks ({f0.size} variables, {A0.shape[0]} rows and a box), where it is feasible", hard, t_hard,
         r_hard, feasible),
        (f"with a slack per row ({f1.size} variables, {A1.shape[0]} rows and a box)", penalty, t_pen, r_pen,
         [True] * len(data)),
    ):  # fmt: skip
        print(f"  the QP {label}:")
        chosen = [p for p, w in zip(problems, which, strict=True) if w]
        t_d = [t for t, w in zip(t_d, which, strict=True) if w]
        x_d = [np.asarray(r[0]) for r, w in zip(r_d, which, strict=True) if w]
        print(f"    daqp               : {figures(t_d)}")
        if proxqp is None:
            print("    proxsuite (ProxQP) : skipped (not installed)")
            continue
        t_p, x_p, it_p = time_proxqp(chosen)
        print(f"    proxsuite (ProxQP) : {figures(t_p)}; {statistics.median(it_p):.0f} iterations (median); "
              f"objective vs daqp's: {objective_gap(chosen, x_p, x_d):.1e} (relative, worst)")  # fmt: skip

    print("  formulations for the relaxation order (DAQP; q̈ against the slack-per-row optimum's, relative, worst):")
    ne = safety.effort_rows.size
    soft = np.zeros(hard[0][4].size, dtype=np.intc)
    soft[:nv], soft[nv + ne :] = 8, 8  # the box (joint bounds) and the barriers soft, the efforts hard
    # a hierarchy (break_points): efforts hard (rows before the first break), then the joint bounds, then barriers
    tiers = [(H, f, np.vstack((A[:ne], np.eye(nv), A[ne:])), np.concatenate((lo[nv : nv + ne], lo[:nv], lo[nv + ne :])),
              np.concatenate((up[nv : nv + ne], up[:nv], up[nv + ne :]))) for H, f, A, lo, up in hard]  # fmt: skip
    breaks = np.array([ne, ne + nv, ne + nv + 16], dtype=np.intc)
    two_step = [lambda d=d: safety.solve(*d) for d in data]
    variants = [
        ("a slack per row (30 variables)", [lambda p=p: daqp_call(p) for p in penalty]),
        ("without slacks, then a slack per row where needed (the filter's solve)", two_step),
        ("one slack per class (9 variables)", [lambda d=d: daqp_call(class_problem(safety, *d)) for d in data]),
        ("DAQP's soft rows (7 variables, one rho_soft)", [lambda p=p: daqp_call(p, soft) for p in hard]),
        ("DAQP's hierarchy (break_points)", [lambda p=p: daqp_call(p, np.zeros(p[4].size, np.intc), breaks)
                                             for p in tiers]),
    ]  # fmt: skip
    for label, calls in variants:
        times, results = timed(calls)
        xs = [np.asarray(r.x if hasattr(r, "x") else r[0])[:nv] for r in results]
        gap_f = max(np.abs(x - r).max() / max(np.abs(r).max(), 1.0)
                    for x, r, w in zip(xs, best, feasible, strict=True) if w)  # fmt: skip
        gap_i = max((np.abs(x - r).max() / max(np.abs(r).max(), 1.0)
                     for x, r, w in zip(xs, best, feasible, strict=True) if not w), default=0.0)  # fmt: skip
        give = max(violation(p, x) for p, x, w in zip(hard, xs, feasible, strict=True) if w)
        print(f"    {label:72s}: {figures(times)}; where the hard QP is feasible: rows broken by up to {give:.1e}, "
              f"q̈ off by {gap_f:.1e}; where it is not, q̈ off by {gap_i:.1e}")  # fmt: skip


def per_step(count: int, runs: int) -> None:
    """Part 2: the filter's cost in a control step, side by side with it off."""
    on, off = build_simulation(panda(BALLS)), build_simulation(panda(BALLS, enabled=False))
    safety = on.safety
    rng = np.random.default_rng(1)
    states = [(on.q0 + rng.normal(scale=0.01, size=on.state.nv), rng.normal(scale=0.05, size=on.state.nv))
              for _ in range(count)]  # fmt: skip
    st = on.state.update(*states[0])
    proximity = on.distances.compute(st.data, 0.0, q=states[0][0])
    rows = safety.barriers(st, proximity).b.size
    print(f"what the filter adds to a step (the Panda, {rows} barrier rows, {safety.effort_rows.size} effort rows, "
          f"{safety.joint_rows.size} joint bounds):")  # fmt: skip
    bias = st.nle
    push = st.H @ np.full(st.nv, 300.0)
    for label, tau in (("nothing binds", bias.copy()), ("rows bind (the QP)", bias + push)):
        times, outs = timed([lambda t=tau: safety.filter(st, t, bias, proximity)] * count)
        print(f"  SafetyFilter.filter alone, {label:20s}: {figures(times)} ({outs[-1].active_rows} rows binding)")

    def step(sim, q, dq, extra) -> float:
        """One control step (state, distances, Eq. 15, the filter where the run has it); the filter's own time [s]."""
        state = sim.state.update(q, dq)
        prox = sim.distances.compute(state.data, 0.0, q=q)
        out = sim.controller.compute(0.0, state, prox)
        if extra is not None:
            out.tau[:] += extra(state)  # the strategy's torque pushed (both sides: the same work)
        if sim.safety is None:
            return 0.0
        start = time.perf_counter()
        sim.safety.apply(state, out, prox)
        return time.perf_counter() - start

    for label, extra in (("nothing binds", None), ("rows bind (the QP)", lambda s: s.H @ np.full(s.nv, 300.0))):
        for _ in range(2):  # side by side at each state, twice: the first pass warms caches
            t_off, t_on, t_filter = [], [], []
            for q, dq in states:
                for sim, times in ((off, t_off), (on, t_on)):
                    start = time.perf_counter()
                    own = step(sim, q, dq, extra)
                    times.append(time.perf_counter() - start)
                t_filter.append(own)
        m_off, m_on = statistics.median(t_off) * 1e6, statistics.median(t_on) * 1e6
        print(f"  a control step, {label:20s}: filter off {m_off:7.1f} µs, on {m_on:7.1f} µs: adds "
              f"{m_on - m_off:6.1f} µs, of which SafetyFilter.apply {statistics.median(t_filter) * 1e6:5.1f} µs and "
              "the pairs within safety.range the rest")  # fmt: skip
    # one's own 1 kHz loop: AvoidanceController.step on the compiled step, the filter's points from the compiled
    # distances (CompiledStep.range_points), side by side with the same controller without the filter
    controllers = {enabled: AvoidanceController.from_scenario(panda(BALLS, enabled=enabled))
                   for enabled in (False, True)}  # fmt: skip
    for label, spread in (("nothing binds", 0.0), ("rows bind (the QP)", 3.0)):
        times: dict[bool, list[float]] = {False: [], True: []}
        bound = 0
        for _ in range(2):  # side by side at each state, twice: the first pass warms caches
            for enabled in (False, True):
                times[enabled].clear()
            for q, dq in states:
                for enabled, controller in controllers.items():
                    start = time.perf_counter()
                    controller.step(0.0, q, dq * (1.0 + spread * 20.0))
                    times[enabled].append(time.perf_counter() - start)
                bound += controllers[True].last_safety.active_rows > 0
        m_off, m_on = (statistics.median(times[e]) * 1e6 for e in (False, True))
        compiled = all(c.compiled for c in controllers.values())
        print(f"  AvoidanceController.step ({'compiled' if compiled else 'per-step'}), {label:20s}: filter off "
              f"{m_off:7.1f} µs, on {m_on:7.1f} µs: adds {m_on - m_off:6.1f} µs ({bound // 2} of {len(states)} "
              "steps with a row binding)")  # fmt: skip
    # the steps where rows bind and the QP without slacks holds them (the filter's usual work when it acts): the joints
    # 16 times as fast, the median over those steps only, each beside the same step without the filter
    pairs: list[tuple[float, float]] = []
    for _ in range(3):
        for q, dq in states:
            times = {}
            for enabled, controller in controllers.items():
                start = time.perf_counter()
                controller.step(0.0, q, dq * 16.0)
                times[enabled] = time.perf_counter() - start
            out = controllers[True].last_safety
            if out.active_rows and not out.relaxed:
                pairs.append((times[False], times[True]))
    if pairs:
        m_off, m_on = (statistics.median(p[i] for p in pairs) * 1e6 for i in (0, 1))
        print(f"  AvoidanceController.step, {'rows bind, no slack':20s}: filter off {m_off:7.1f} µs, on "
              f"{m_on:7.1f} µs: adds {m_on - m_off:6.1f} µs ({len(pairs) // 3} of {len(states)} steps: the QP "
              "without slacks)")  # fmt: skip
    for obstacles, label in ((BALLS, "at rest"), ([*BALLS[:3], FAST], "a ball at 1 m/s into the elbow")):
        steps: dict[str, list[float]] = {"off": [], "on": []}
        active = 0
        for _ in range(runs):  # interleaved: the machine's load falls on both alike
            for enabled in (False, True):
                run = build_simulation(panda(obstacles, enabled=enabled))
                stamps: list[float] = []
                # each step timed from its start to the next's (the median: a loaded machine's pauses of several ms
                # fall on a few steps, and would dominate a mean); with a callback each step, the filter off runs the
                # per-step loop and on the filtered loop (pinavoid.sim.filtered: the compiled controller step, the
                # filter, the plant), so the two differ by more than the filter
                result = run.run(observe=lambda k, t, q, s=stamps: s.append(time.perf_counter()))
                steps["on" if enabled else "off"].append(statistics.median(np.diff(stamps)) * 1e6)
                if enabled:
                    active = result.metrics()["safety_active_steps"]
        off_us, on_us = statistics.median(steps["off"]), statistics.median(steps["on"])
        print(f"  a run with a callback each step, {label:30s}: filter off (the per-step loop) {off_us:7.1f} µs a "
              f"step, on (the filtered loop) {on_us:7.1f} µs ({active} of 1000 steps with a row binding; the median "
              f"step, median of {runs} runs)")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=1000)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    solvers(args.instances)
    per_step(max(200, args.instances // 2), args.runs)


if __name__ == "__main__":
    main()
