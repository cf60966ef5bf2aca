"""µs per control step, split into dynamics, distances, controller algebra and integration.

Runs the default scene with N = 1, 5, 20, 100 sphere obstacles (the paper's three plus extra spheres placed away
from the arm's sweep, then the first N), and the realtime factor of full `Simulation.run` calls for the force and
none strategies on `paper-fig2`, all in one process so the figures compare side by side.

    python benchmarks/step_cost.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pinavoid import build_simulation, load_scenario, scenario_from_dict


def scene_with(n_obstacles: int, steps: int, dt: float):
    base = load_scenario()
    rng = np.random.default_rng(0)
    obstacles = list(base.config["obstacles"])[:n_obstacles]
    while len(obstacles) < n_obstacles:
        # spheres in a ring of radius 10..14 m around the base: outside the 10 m arm's reach, never critical,
        # but every pair is still evaluated by coal each step
        angle, radius = rng.uniform(0, 2 * np.pi), rng.uniform(10.5, 14.0)
        position = [radius * np.cos(angle), radius * np.sin(angle), 0.0]
        obstacles.append({"name": f"extra{len(obstacles)}", "shape": "sphere", "position": position, "radius": 0.25})
    document = {**base.config, "obstacles": obstacles, "sim": {**base.config["sim"], "duration": steps * dt}}
    return scenario_from_dict(document, base_dir=base.base_dir)


def split_costs(n_obstacles: int, steps: int) -> dict[str, float]:
    """Re-run the closed loop of `Simulation.run` with a timer around each phase."""
    scenario = load_scenario()
    dt = scenario.config["control"]["dt"]
    sim = build_simulation(scene_with(n_obstacles, steps, dt))
    state, distances, controller, plant, path = sim.state, sim.distances, sim.controller, sim.plant, sim.path
    reference = path.evaluate(np.arange(steps) * dt)
    q, dq = sim.q0.copy(), np.zeros(state.nv)
    totals = dict.fromkeys(("dynamics", "distances", "controller", "integration"), 0.0)
    clock = time.perf_counter
    for k in range(steps):
        t0 = clock()
        state.update(q, dq)
        t1 = clock()
        query = distances.compute(state.data)
        t2 = clock()
        target = type(reference)(*(None if a is None else a[k] for a in reference))
        out = controller.compute(k * dt, state, query, target)
        t3 = clock()
        q, dq = plant.step(q, dq, out.tau, dt)
        t4 = clock()
        totals["dynamics"] += t1 - t0
        totals["distances"] += t2 - t1
        totals["controller"] += t3 - t2
        totals["integration"] += t4 - t3
    return {k: v / steps * 1e6 for k, v in totals.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="control steps per measurement [-]")
    args = parser.parse_args()
    split_costs(1, 200)  # warm-up: loads (or compiles, on a first run) the numba kernels
    header = ("obstacles", "pairs", "dynamics", "distances", "controller", "integration", "total")
    print(" ".join(f"{h:>11}" for h in header), " [µs/step]")
    for n in (1, 5, 20, 100):
        cost = split_costs(n, args.steps)
        total = sum(cost.values())
        row = (cost["dynamics"], cost["distances"], cost["controller"], cost["integration"], total)
        print(f"{n:11d} {10 * n:11d} " + " ".join(f"{v:11.1f}" for v in row))
    print()
    scenario = load_scenario()
    for strategy in ("force", "none"):
        result = build_simulation(scenario, strategy).run()
        m = result.metrics()
        print(
            f"paper-fig2 --strategy {strategy:5s}: {m['steps']} steps, sim {m['sim_time_s']:.1f} s in "
            f"{m['wall_time_s']:.2f} s wall, realtime factor {m['realtime_factor']:.1f}, "
            f"{m['wall_time_s'] / m['steps'] * 1e6:.0f} µs/step"
        )


if __name__ == "__main__":
    main()
