"""µs per control step and realtime factor of a 3-D arm: the Panda (7 joints) with 5 obstacles and self-collision on,
its collision meshes as convex hulls and as bounding capsules (and the capsules on the compiled dynamics,
``sim.dynamics = "compiled"``, whose `Simulation.run` is the compiled loop of ``sim/fused.py``: the pole's and the
crate's pairs go to coal between its calls), side by side in one run.

Each configuration is the built-in ``panda-pole`` scene with four more obstacles around the arm (a ball, a box, a
capsule and a table top), the force strategy and self-collision on (44 robot–robot pairs), run for 5 s simulated at
1 kHz; the step is split into dynamics, distances, controller and integration as in ``step_cost.py``.

    python benchmarks/arm3d.py [--repeat 3]
"""

from __future__ import annotations

import argparse

import numpy as np

from phases import phase_costs
from pinavoid import build_simulation, load_scenario, scenario_from_dict

EXTRA = [
    {"name": "ball", "shape": "sphere", "position": [0.45, -0.30, 0.55], "radius": 0.06},
    {"name": "crate", "shape": "box", "position": [0.55, 0.45, 0.15], "size": [0.2, 0.2, 0.3]},
    {"name": "bar", "shape": "capsule", "position": [-0.35, 0.0, 0.9], "rpy": [1.5708, 0.0, 0.0], "radius": 0.03,
     "length": 0.8},
    {"name": "table", "shape": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.0},
]  # fmt: skip


#: the configurations compared: collision model, dynamics
CONFIGURATIONS = {"convex": ("convex", "pinocchio"), "capsules": ("capsules", "pinocchio"),
                  "caps+compiled": ("capsules", "compiled")}  # fmt: skip


def scene(configuration: str):
    collision, dynamics = CONFIGURATIONS[configuration]
    base = load_scenario("panda-pole")
    config = base.config
    document = {
        **config,
        "robot": {**config["robot"], "collision": collision, "self_collision": True},
        "obstacles": [*config["obstacles"], *EXTRA],
        "sim": {**config["sim"], "dynamics": dynamics},
    }
    return scenario_from_dict(document, base_dir=base.base_dir)


def split_costs(collision: str, steps: int) -> dict[str, float]:
    """µs per step of each phase of the closed loop (see `phases.phase_costs`)."""
    return phase_costs(build_simulation(scene(collision)), steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per configuration, interleaved [-]")
    args = parser.parse_args()
    split_costs("capsules", 200)  # warm-up: loads (or compiles) the numba kernels
    sims = {c: build_simulation(scene(c)) for c in CONFIGURATIONS}
    for collision, sim in sims.items():
        d = sim.distances
        print(f"{collision}: {d.n_obstacle_pairs} robot–obstacle pairs, {d.n_self_pairs} robot–robot pairs")
    factors: dict[str, list[float]] = {c: [] for c in sims}
    run_costs: dict[str, list[float]] = {c: [] for c in sims}
    metrics, loops = {}, {}
    for _ in range(args.repeat):  # round-robin, so both see the same machine load
        for collision in sims:
            result = build_simulation(scene(collision)).run()
            m = result.metrics()
            factors[collision].append(m["realtime_factor"])
            run_costs[collision].append(m["wall_time_s"] / m["steps"] * 1e6)
            metrics[collision], loops[collision] = m, result.meta["loop"]
    header = ("config", "dynamics", "distances", "controller", "integration", "total", "run", "realtime ×")
    print(
        f"{header[0]:>13} " + " ".join(f"{h:>11}" for h in header[1:]),
        " [µs/step]: the per-step loop's phases; `run`: Simulation.run (its loop: see below), median; its realtime "
        "factor: median (min–max)",
    )
    for collision in sims:
        cost = split_costs(collision, 2000)
        f = np.array(factors[collision])
        row = (cost["dynamics"], cost["distances"], cost["controller"], cost["integration"], sum(cost.values()),
               float(np.median(run_costs[collision])))  # fmt: skip
        print(f"{collision:>13} " + " ".join(f"{v:11.1f}" for v in row)
              + f" {np.median(f):7.1f} ({f.min():.1f}–{f.max():.1f})")  # fmt: skip
    print("Simulation.run's loop: " + ", ".join(f"{c} {loop}" for c, loop in loops.items()))
    for collision, m in metrics.items():
        error = m["max_tracking_error_m"] * 1e3
        print(f"{collision}: min clearance {m['min_clearance_m']:+.4f} m, min self-clearance "
              f"{m['min_self_clearance_m']:+.4f} m, max tracking error {error:.3f} mm")  # fmt: skip


if __name__ == "__main__":
    main()
