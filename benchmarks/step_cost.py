"""µs per control step, split into dynamics, distances, controller algebra and integration.

Runs the default scene with N = 1, 5, 20, 100 sphere obstacles (the paper's three plus extra spheres placed away
from the arm's sweep, then the first N), and the realtime factor of full `Simulation.run` calls for the force and
none strategies on `paper-fig2`, all in one process so the figures compare side by side.

    python benchmarks/step_cost.py [--steps 3000]
"""

from __future__ import annotations

import argparse

import numpy as np

from phases import phase_costs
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
    """µs per step of each phase of the closed loop with ``n_obstacles`` spheres (see `phases.phase_costs`)."""
    dt = load_scenario().config["control"]["dt"]
    return phase_costs(build_simulation(scene_with(n_obstacles, steps, dt)), steps)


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
