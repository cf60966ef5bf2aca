"""The safety filter's QP (pinavoid.safety): DAQP and ProxQP side by side on the filter's own problem, and what the
filter adds to a control step.

    .venv/bin/python benchmarks/safety_qp.py [--instances 2000]

Part 1 solves the same instances with both solvers: the Panda's H and bias at random states, its viable joint bounds
and effort limits, 16 barrier rows (random unit normals through the Jacobians of random points on its links, their
right-hand sides set so that a few rows bind) and a nominal acceleration that breaks some of them; x = (q̈, 16 barrier
slacks, 7 joint slacks): 30 variables, 7 + 14 + 16 = 37 rows and the slacks' bounds. DAQP (dual active set, MIT) as
the filter calls it; ProxQP (proximal ALM, BSD) initialised on each instance (its warm starts failed here: see
time_proxqp). Their optima are compared (the relative difference of the
objective). Part 2 times SafetyFilter.filter where nothing binds (the strategy's torque passes, no QP) and where rows
bind, and a whole per-step run of a Panda scene with the filter off and on.

Figures only: nothing is asserted (the tests check behaviour, never speed).
"""

from __future__ import annotations

import argparse
import statistics
import time

import daqp
import numpy as np
from proxsuite import proxqp

from pinavoid.safety.barriers import BarrierRows
from pinavoid.scenarios import build_simulation, scenario_from_dict

HAND = [0.307, 0.0, 0.487]


def panda(obstacles=(), enabled=True, duration=1.0):
    return scenario_from_dict({
        "name": "bench", "robot": {"model": "panda", "task": "xyz"}, "path": {"waypoints": [HAND], "duration": 1.0},
        "obstacles": list(obstacles), "control": {"strategy": "force", "Kp": 400.0, "Kv": 40.0, "Kprox": 0.1},
        "sim": {"duration": duration}, "safety": {"enabled": enabled},
    })  # fmt: skip


def instances(count: int, rows: int = 16, seed: int = 0) -> list[tuple]:
    """The filter's QPs (P, f, A, lower, upper) at random Panda states."""
    sim = build_simulation(panda())
    safety, state, robot = sim.safety, sim.state, sim.state.robot
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = np.clip(sim.q0 + rng.normal(scale=0.4, size=robot.nv), robot.lower + 0.05, robot.upper - 0.05)
        st = state.update(q, rng.normal(scale=0.5, size=robot.nv))
        J = st.data.J
        joints = rng.integers(1, robot.nv + 1, size=rows)
        normals = rng.normal(size=(rows, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        A = np.zeros((rows, robot.nv))
        for i, joint in enumerate(joints.tolist()):
            p = st.data.oMi[joint].translation + rng.normal(scale=0.05, size=3)
            Jp = J[:3, :joint] - np.cross(p, J[3:, :joint].T).T  # the point's linear Jacobian, world frame
            A[i, :joint] = -normals[i] @ Jp
        ddq_nom = rng.normal(scale=30.0, size=robot.nv)
        b = A @ ddq_nom + rng.normal(scale=2.0, size=rows) - 1.0  # a few rows broken by the nominal
        barrier = BarrierRows(A, b, np.full(rows, 0.05), np.zeros(rows), np.arange(rows))
        lo, hi = safety.bounds.acceleration_bounds(st.q, st.dq)
        out.append(safety.problem(st.H, st.nle, ddq_nom, barrier, lo, hi))
    return out


def objective(P: np.ndarray, f: np.ndarray, x: np.ndarray) -> float:
    return float(0.5 * x @ P @ x + f @ x)


def time_daqp(problems: list[tuple]) -> tuple[list[float], list[np.ndarray]]:
    times, solutions = [], []
    for P, f, A, lower, upper in problems:
        start = time.perf_counter()
        x, _, status, _ = daqp.solve(P, f, A, upper, lower)
        times.append(time.perf_counter() - start)
        solutions.append(np.asarray(x) if status >= 1 else np.full(f.size, np.nan))
    return times, solutions


def _proxqp_data(problem: tuple) -> tuple:
    P, f, A, lower, upper = problem
    nx = f.size
    big = 1e20  # ProxQP wants finite bounds
    box_l, box_u = np.maximum(lower[:nx], -big), np.minimum(upper[:nx], big)
    return P, f, A, np.maximum(lower[nx:], -big), np.minimum(upper[nx:], big), box_l, box_u


def time_proxqp(problems: list[tuple]) -> tuple[list[float], list[np.ndarray], list[int]]:
    """ProxQP initialised on each instance (its setup counted: the filter's data change every step). Its warm starts
    are left out: ``qp.update`` with box constraints crashed proxsuite 0.8.0 (a segmentation fault), and
    ``InitialGuess.WARM_START`` from the previous instance's solution did not return within 300 s on 5 instances."""
    times, solutions, iterations = [], [], []
    for problem in problems:
        P, f, A, l, u, box_l, box_u = _proxqp_data(problem)
        start = time.perf_counter()
        qp = proxqp.dense.QP(f.size, 0, A.shape[0], True)
        qp.settings.eps_abs = 1e-9
        qp.init(P, f, None, None, A, l, u, box_l, box_u)
        qp.solve()
        times.append(time.perf_counter() - start)
        solutions.append(np.array(qp.results.x))
        iterations.append(int(qp.results.info.iter))
    return times, solutions, iterations


def figures(times: list[float]) -> str:
    us = sorted(t * 1e6 for t in times)
    return f"median {statistics.median(us):7.1f} µs, p90 {us[int(0.9 * len(us))]:7.1f} µs, max {us[-1]:8.1f} µs"


def per_step(count: int) -> None:
    """Part 2: the filter's cost in a control step."""
    ball = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.2, 0.615], "radius": 0.05}  # within the range
    sim = build_simulation(panda([ball]))
    safety, state = sim.safety, sim.state.update(sim.q0, np.zeros(sim.state.nv))
    proximity = sim.distances.compute(state.data, 0.0, q=sim.q0)
    bias = state.nle
    rows = safety.barriers(state, proximity).b.size
    for label, tau in (("nothing binds (the strategy's torque passes)", bias.copy()),
                       ("rows bind (the QP)", bias + state.H @ np.full(state.nv, 300.0))):  # fmt: skip
        times = []
        for _ in range(count):
            start = time.perf_counter()
            out = safety.filter(state, tau, bias, proximity)
            times.append(time.perf_counter() - start)
        print(f"  SafetyFilter.filter, {label}: {figures(times)} ({rows} barrier rows, {out.active_rows} binding)")
    ball = {"name": "ball", "shape": "sphere", "position": [-0.165, 0.45, 0.615], "radius": 0.05,
            "motion": {"kind": "linear", "velocity": [0.0, -1.0, 0.0], "stop": 0.4}}  # fmt: skip
    for enabled in (False, True):
        run = build_simulation(panda([ball], enabled=enabled))
        result = run.run(observe=lambda k, t, q: None)  # both on the per-step loop, side by side
        wall = result.meta["wall_time_s"]
        m = result.metrics()
        extra = f", {m['safety_active_steps']} steps active" if enabled else ""
        label = "on " if enabled else "off"
        step = wall / result.steps * 1e6
        print(f"  a Panda run, a ball at 1 m/s into the elbow, per-step loop, filter {label}: {step:6.1f} µs a step "
              f"(min clearance {m['min_clearance_m']:+.4f} m{extra})")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=2000)
    args = parser.parse_args()
    problems = instances(args.instances)
    _, f, A, _, _ = problems[0]
    print(f"the filter's QP on the Panda: {f.size} variables, {A.shape[0]} rows and a box, {len(problems)} instances")
    for _ in range(2):  # the first pass warms caches and lazy imports; the second is reported
        t_daqp, x_daqp = time_daqp(problems)
        t_cold, x_cold, it_cold = time_proxqp(problems)
    reference = [objective(p[0], p[1], x) for p, x in zip(problems, x_daqp, strict=True)]

    def gap(xs: list[np.ndarray]) -> float:
        values = [objective(p[0], p[1], x) for p, x in zip(problems, xs, strict=True)]
        return max(abs(v - r) / max(abs(r), 1.0) for v, r in zip(values, reference, strict=True))

    print(f"  daqp                  : {figures(t_daqp)}")
    print(f"  proxsuite (ProxQP)    : {figures(t_cold)}; {statistics.median(it_cold):.0f} iterations (median); "
          f"objective vs daqp's: {gap(x_cold):.1e} (relative, worst)")  # fmt: skip
    print("what the filter adds to a step:")
    per_step(max(200, args.instances // 4))


if __name__ == "__main__":
    main()
