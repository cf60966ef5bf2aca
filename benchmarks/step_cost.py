"""µs per control step, split into dynamics, distances, controller algebra and integration.

Runs the default scene with N = 1, 5, 20, 100 sphere obstacles (the paper's three plus extra spheres placed away
from the arm's sweep, then the first N), a 50-R chain (the paper's arm, 0.2 m links) among 20 spheres in its
workspace, and the realtime factor of full `Simulation.run` calls for the force and none strategies on
`paper-fig2`, all in one process so the figures compare side by side; the 5-sphere scene, the 50-R chain and
`paper-fig2` also on the compiled dynamics (``sim.dynamics = "compiled"``) beside Pinocchio's (the default): split
per phase in the per-step loop, and as whole runs of the compiled loop (``sim/fused.py``, "loop" rows), which the
compiled dynamics run where the scene allows it.
Targets (issue 9): ≤ 40 µs a step with 5 spheres, ≤ 300 µs for the 50-R chain, `paper-fig2` ≥ 30× real time.

    python benchmarks/step_cost.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from phases import phase_costs
from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.model import write_planar_urdf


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


def chain(n_links: int, n_obstacles: int, steps: int, folder: Path):
    """An n-R chain of the paper's arm (total length 10 m) curled like `paper-fig2`'s, following its path among
    ``n_obstacles`` spheres scattered over its workspace (some near the path, most not). Without the manipulability
    criterion (Km = 0: the null space holds q0's shape): with the paper's Km = 0.1 the null-space motion of a 20- or
    50-R chain diverges at dt = 1 ms."""
    base = load_scenario()
    urdf = write_planar_urdf(folder / f"planar{n_links}.urdf", n_links, link_length=10.0 / n_links,
                             link_mass=1.0)  # fmt: skip
    rng = np.random.default_rng(3)
    obstacles = list(base.config["obstacles"])
    q0 = [1.5707963] + [-0.4 * 9 / (n_links - 1)] * (n_links - 1)
    joints = np.vstack([[0.0, 0.0], np.cumsum(10.0 / n_links * np.c_[np.cos(np.cumsum(q0)), np.sin(np.cumsum(q0))],
                                              axis=0)])  # fmt: skip
    while len(obstacles) < n_obstacles:  # none within 0.5 m of the arm at q0
        angle, radius = rng.uniform(0.0, 2 * np.pi), rng.uniform(3.0, 9.5)
        centre = radius * np.array([np.cos(angle), np.sin(angle)])
        if np.min(np.linalg.norm(joints - centre, axis=1)) < 0.5 + 10.0 / n_links:
            continue
        obstacles.append({"name": f"extra{len(obstacles)}", "shape": "sphere", "radius": 0.15,
                          "position": [float(centre[0]), float(centre[1]), 0.0]})  # fmt: skip
    document = {**base.config, "robot": {**base.config["robot"], "urdf": str(urdf), "q0": q0},
                "control": {**base.config["control"], "Km": 0.0},
                "obstacles": obstacles, "sim": {**base.config["sim"], "duration": steps * 1e-3}}  # fmt: skip
    return scenario_from_dict(document, base_dir=base.base_dir)


def split_costs(n_obstacles: int, steps: int, dynamics: str = "pinocchio") -> dict[str, float]:
    """µs per step of each phase of the closed loop with ``n_obstacles`` spheres (see `phases.phase_costs`) on the
    compiled dynamics or Pinocchio's (``sim.dynamics``)."""
    dt = load_scenario().config["control"]["dt"]
    scene = scene_with(n_obstacles, steps, dt).with_overrides(sim={"dynamics": dynamics})
    return phase_costs(build_simulation(scene), steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="control steps per measurement [-]")
    args = parser.parse_args()
    split_costs(1, 200)  # warm-up: loads (or compiles, on a first run) the numba kernels
    header = ("obstacles", "pairs", "dynamics", "distances", "controller", "integration", "total")
    print(" ".join(f"{h:>11}" for h in header), " [µs/step]")
    for n, dynamics in ((1, "pinocchio"), (5, "pinocchio"), (5, "compiled"), (20, "pinocchio"), (100, "pinocchio")):
        cost = split_costs(n, args.steps, dynamics)
        total = sum(cost.values())
        row = (cost["dynamics"], cost["distances"], cost["controller"], cost["integration"], total)
        label = str(n) if dynamics == "pinocchio" else f"{n}, {dynamics}"
        print(f"{label:>11} {10 * n:11d} " + " ".join(f"{v:11.1f}" for v in row))
    with tempfile.TemporaryDirectory() as folder:
        scene = chain(50, 20, args.steps, Path(folder))
        for dynamics in ("pinocchio", "compiled"):
            sim = build_simulation(scene.with_overrides(sim={"dynamics": dynamics}))
            cost = phase_costs(sim, args.steps)
            row = (cost["dynamics"], cost["distances"], cost["controller"], cost["integration"], sum(cost.values()))
            label = "50-R, 20" if dynamics == "pinocchio" else "50-R, comp."
            print(f"{label:>11} {sim.distances.n_pairs:11d} " + " ".join(f"{v:11.1f}" for v in row))
        # the compiled loop (sim/fused.py): whole `Simulation.run` calls, the log included; its total only
        dt = load_scenario().config["control"]["dt"]
        for label, compiled in (("5, loop", scene_with(5, args.steps, dt)), ("50-R, loop", scene)):
            sim = build_simulation(compiled.with_overrides(sim={"dynamics": "compiled"}))
            result = sim.run()
            assert result.meta["loop"] == "compiled", label
            total = result.meta["wall_time_s"] / result.metrics()["steps"] * 1e6
            print(
                f"{label:>11} {sim.distances.n_pairs:11d} "
                + " ".join(f"{'':>11}" for _ in range(4))
                + f" {total:11.1f}"
            )
    print()
    scenario = load_scenario()
    for strategy, dynamics in (("force", "compiled"), ("force", "pinocchio"), ("none", "compiled"),
                               ("none", "pinocchio")):  # fmt: skip
        result = build_simulation(scenario.with_overrides(sim={"dynamics": dynamics}), strategy).run()
        m = result.metrics()
        print(
            f"paper-fig2 --strategy {strategy:5s} ({dynamics:9s}, {result.meta['loop']:8s} loop): {m['steps']} steps, "
            f"sim {m['sim_time_s']:.1f} s in {m['wall_time_s']:.2f} s wall, realtime {m['realtime_factor']:.1f}×, "
            f"{m['wall_time_s'] / m['steps'] * 1e6:.0f} µs/step"
        )


if __name__ == "__main__":
    main()
