"""Many obstacles: µs per control step with 5, 100 and 1000 sphere obstacles, far pairs culled and not.

The default scene (`paper-fig2`, force strategy) with its obstacles plus spheres scattered around the arm
(`step_cost.scene_with`: outside its reach, never critical, but every pair is a candidate), the culling on
(`Distances(cull=True)`, the default) and off, interleaved in one process so the ratios compare side by side.
Targets (issue 9): 100 spheres ≤ 1.5× the step with 5, 1000 spheres ≤ 3×. The last rows add one sphere orbiting the
arm at 12 m/s, outside its reach (``+1 moving``): the culling's bounds hold while an obstacle keeps moving.

    python benchmarks/culling.py [--steps 2000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import statistics

from phases import phase_costs
from pinavoid import build_simulation, load_scenario, scenario_from_dict
from step_cost import scene_with

#: a sphere orbiting the base at 12 m (the arm reaches 10 m) at 1 rad/s
ORBITER = {
    "name": "orbiter",
    "shape": "sphere",
    "radius": 0.25,
    "position": [0.0, 12.0, 0.0],
    "motion": {"kind": "circle", "center": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "angular_speed": 1.0},
}


def step_cost(n_obstacles: int, steps: int, cull: bool, moving: bool = False) -> tuple[float, float, float]:
    """(µs per step in all, µs of it in distances, mean coal pairs computed per step); ``moving``: the orbiter too."""
    dt = load_scenario().config["control"]["dt"]
    scene = scene_with(n_obstacles, steps, dt)
    if moving:
        scene = scenario_from_dict({**scene.config, "obstacles": [*scene.config["obstacles"], ORBITER]},
                                   base_dir=scene.base_dir)  # fmt: skip
    sim = build_simulation(scene)
    if not cull:
        sim.distances.reach = None  # every pair computed
    computed = []
    compute = sim.distances.compute

    def counted(*args, **kwargs):
        proximity = compute(*args, **kwargs)
        computed.append(sim.distances.computed_pairs)
        return proximity

    sim.distances.compute = counted  # type: ignore[method-assign]
    cost = phase_costs(sim, steps)
    return sum(cost.values()), cost["distances"], sum(computed) / len(computed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per measurement [-]")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the median is printed [-]")
    args = parser.parse_args()
    step_cost(5, 100, True)  # warm-up: loads (or compiles, on a first run) the numba kernels
    counts = (5, 100, 1000)
    figures: dict[tuple[int, bool], list[tuple[float, float, float]]] = {}
    moving: dict[int, list[tuple[float, float, float]]] = {}
    for _ in range(args.rounds):
        for n in counts:
            for cull in (True, False):
                figures.setdefault((n, cull), []).append(step_cost(n, args.steps, cull))
        for n in (5, 1000):
            moving.setdefault(n, []).append(step_cost(n, args.steps, True, moving=True))
    print(f"{'obstacles':>10} {'pairs':>6} {'culling':>8} {'computed':>9} {'distances':>10} {'step':>8} "
          f"{'× step(5)':>10}  [µs/step, median of {args.rounds}]")  # fmt: skip
    for cull in (True, False):
        base = statistics.median(f[0] for f in figures[(5, cull)])
        for n in counts:
            rows = figures[(n, cull)]
            total = statistics.median(f[0] for f in rows)
            dist = statistics.median(f[1] for f in rows)
            computed = statistics.median(f[2] for f in rows)
            print(f"{n:10d} {10 * n:6d} {'on' if cull else 'off':>8} {computed:9.1f} {dist:10.1f} {total:8.1f} "
                  f"{total / base:10.2f}")  # fmt: skip
    base = statistics.median(f[0] for f in moving[5])
    for n, rows in moving.items():
        total, dist, computed = (statistics.median(f[i] for f in rows) for i in range(3))
        print(f"{f'{n} +1 moving':>10} {10 * (n + 1):6d} {'on':>8} {computed:9.1f} {dist:10.1f} {total:8.1f} "
              f"{total / base:10.2f}  (× the step with 5 + 1 moving)")  # fmt: skip


if __name__ == "__main__":
    main()
