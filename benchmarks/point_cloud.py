"""µs per control step with a sensed point cloud against the same scene with spheres, side by side in one run.

`paper-fig2` with 5 spheres (its three and two far away), then with its first sphere replaced by N points sampled on
that sphere's surface (1 cm balls), for N = 1,000 and 10,000; the issue's target is 10,000 points ≤ 3× the step of
5 spheres.

    python benchmarks/point_cloud.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from phases import phase_costs
from pinavoid import build_simulation, load_scenario, scenario_from_dict

FAR = [{"name": f"far{i}", "shape": "sphere", "position": [12.0 + i, 0.0, 0.0], "radius": 0.25} for i in range(2)]


def scene(points: int, folder: Path):
    base = load_scenario("paper-fig2")
    obstacles = list(base.config["obstacles"])
    if points:
        first = obstacles[0]
        unit = np.random.default_rng(0).normal(size=(points, 3))
        np.save(folder / f"cloud{points}.npy", first["radius"] * unit / np.linalg.norm(unit, axis=1)[:, None])
        obstacles[0] = {"name": "o1", "shape": "points", "file": str(folder / f"cloud{points}.npy"), "radius": 0.01,
                        "position": first["position"]}  # fmt: skip
    return scenario_from_dict({**base.config, "obstacles": obstacles + FAR}, base_dir=base.base_dir)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per measurement [-]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        phase_costs(build_simulation(scene(0, folder)), 200)  # warm-up
        header = ("obstacles", "dynamics", "distances", "controller", "integration", "total", "× 5 spheres")
        print(" ".join(f"{h:>12}" for h in header), " [µs/step]")
        reference = None
        for points, label in ((0, "5 spheres"), (1000, "1k points"), (10000, "10k points")):
            cost = phase_costs(build_simulation(scene(points, folder)), args.steps)
            total = sum(cost.values())
            reference = reference or total
            row = (cost["dynamics"], cost["distances"], cost["controller"], cost["integration"], total)
            print(f"{label:>12} " + " ".join(f"{v:12.1f}" for v in row) + f" {total / reference:12.2f}")


if __name__ == "__main__":
    main()
