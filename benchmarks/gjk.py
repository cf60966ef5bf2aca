"""The compiled GJK distance (``pinavoid.distance._gjk``) against coal's: µs per pair, side by side.

Each shape pair at ``--pairs`` random placements that do not intersect (coal says so); the kernel called in a
compiled loop over them (no dispatch counted: what the control loop would pay), coal's ``coal.distance`` in a Python
loop over prebuilt transforms (what ``CompiledPairs.coal`` pays a pair, its Python call included). Best of
``--rounds``. Figures only: nothing is asserted.

    python benchmarks/gjk.py [--pairs 2000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import coal
import numpy as np
from numba import njit

from pinavoid.distance import _gjk as G  # noqa: N812 (the kernel module, short)

EMPTY = np.zeros((0, 3))


def hull(points: np.ndarray) -> coal.ConvexBase:
    vertices = coal.StdVec_Vec3s()
    vertices.extend(list(points))
    return coal.Convex.convexHull(vertices, False, None)


def shape(name: str, rng: np.random.Generator) -> tuple[coal.CollisionGeometry, int, np.ndarray, np.ndarray]:
    """(coal's shape, the kernel's kind, params, verts)."""
    if name == "sphere":
        return coal.Sphere(0.1), G.POINT, np.array([0.0, 0.0, 0.0, 0.1]), EMPTY
    if name == "capsule":
        return coal.Capsule(0.08, 0.5), G.SEGMENT, np.array([0.25, 0.0, 0.0, 0.08]), EMPTY
    if name == "box":
        return coal.Box(0.4, 0.3, 0.2), G.BOX, np.array([0.2, 0.15, 0.1, 0.0]), EMPTY
    if name == "cylinder":
        return coal.Cylinder(0.15, 0.4), G.CYLINDER, np.array([0.15, 0.2, 0.0, 0.0]), EMPTY
    if name == "cone":
        return coal.Cone(0.15, 0.4), G.CONE, np.array([0.15, 0.2, 0.0, 0.0]), EMPTY
    count = int(name.removeprefix("hull"))
    c = hull(rng.normal(size=(count, 3)) * [0.2, 0.15, 0.1])
    return c, G.CONVEX, np.zeros(4), np.ascontiguousarray(np.array(c.points()))


def rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.ascontiguousarray(np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1))  # fmt: skip


@njit(cache=True, error_model="numpy")
def kernel_loop(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2, out, S) -> float:  # fmt: skip
    """Every placement's distance, summed (the kernel's work cannot be dropped)."""
    total = 0.0
    for i in range(R1.shape[0]):
        total += G.gjk_distance_into(k1, p1, v1, R1[i], t1[i], k2, p2, v2, R2[i], t2[i], out, S)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pairs", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    table = [("capsule", "box"), ("capsule", "cylinder"), ("capsule", "cone"), ("capsule", "hull30"),
             ("capsule", "hull150"), ("box", "box"), ("box", "cylinder"), ("cylinder", "cone"),
             ("hull30", "hull30"), ("hull150", "hull150"), ("sphere", "hull150")]  # fmt: skip
    out, S = np.zeros((3, 3)), G.workspace()
    print(f"{'pair':20s} {'kernel µs':>10s} {'coal µs':>10s} {'ratio':>7s} {'flagged':>8s}")
    for name1, name2 in table:
        s1, k1, p1, v1 = shape(name1, rng)
        s2, k2, p2, v2 = shape(name2, rng)
        R1, R2 = rotations(rng, 4 * args.pairs), rotations(rng, 4 * args.pairs)
        t1, t2 = rng.uniform(-0.6, 0.6, (4 * args.pairs, 3)), rng.uniform(-0.6, 0.6, (4 * args.pairs, 3))
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        T1 = [coal.Transform3s(R1[i], t1[i]) for i in range(len(t1))]
        T2 = [coal.Transform3s(R2[i], t2[i]) for i in range(len(t2))]
        apart = [i for i in range(len(t1)) if coal.distance(s1, T1[i], s2, T2[i], request, result.clear() or result)
                 > 1e-6]  # fmt: skip
        apart = np.array(apart[: args.pairs])
        R1, R2, t1, t2 = (np.ascontiguousarray(a[apart]) for a in (R1, R2, t1, t2))
        T1, T2 = [T1[i] for i in apart], [T2[i] for i in apart]
        n = len(apart)
        flagged = int(np.isnan([G.gjk_distance(k1, p1, v1, R1[i], t1[i], k2, p2, v2, R2[i], t2[i], out)
                                for i in range(n)]).sum())  # fmt: skip
        kernel_loop(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2, out, S)  # compiled, warm
        best_kernel = best_coal = np.inf
        for _ in range(args.rounds):
            start = time.perf_counter()
            kernel_loop(k1, p1, v1, R1, t1, k2, p2, v2, R2, t2, out, S)
            best_kernel = min(best_kernel, (time.perf_counter() - start) / n)
            start = time.perf_counter()
            for i in range(n):
                result.clear()  # (a result keeps the smallest distance of its calls)
                coal.distance(s1, T1[i], s2, T2[i], request, result)
            best_coal = min(best_coal, (time.perf_counter() - start) / n)
        print(f"{name1 + '–' + name2:20s} {1e6 * best_kernel:10.2f} {1e6 * best_coal:10.2f} "
              f"{best_coal / best_kernel:7.1f} {flagged:8d}")  # fmt: skip


if __name__ == "__main__":
    main()
