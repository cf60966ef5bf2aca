"""Points per second of a sweep on a Dask LocalCluster with one worker and with two, side by side in one run.

The grid is K_n × K_s on `paper-fig2` (strategy force) with `sim.duration` shortened to --duration. Both clusters
are started first, as `pinavoid sweep` starts its own (one single-threaded worker process each, one point at a time
per worker), and each worker is warmed with a short point (imports, numba kernels loaded), so the clock measures
the grid alone: from the grid's submission to its last point written (the sweep's progress callback), not the
tables and plots written after. The two are measured in turn, --repeats times each; the best rate of each is kept
(and each turn's ratio shown: turns close in time see the same load).

s/point is a point's mean run time on its worker, busy the share of the workers' time spent running points: a
busy near 100 % with s/point higher on two workers than on one means other processes took the second core.

    python benchmarks/sweep_scaling.py [--kn 10,20,30,50,100,200] [--ks 300,1000,3000,10000] [--duration 3]
                                        [--repeats 2]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time

from distributed import Client, LocalCluster

from pinavoid import load_scenario
from pinavoid.experiments.sweep import parse_param, run_point, sweep


def start_cluster(workers: int) -> LocalCluster:
    """Single-threaded worker processes, as `pinavoid sweep`'s own LocalCluster."""
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip


def warm(cluster: LocalCluster, scenario) -> None:
    """One short point on every worker, so none loads its modules and kernels inside the measurement."""
    config = {**scenario.config, "sim": {**scenario.config["sim"], "duration": 0.05}}
    with Client(cluster) as client:
        futures = [client.submit(run_point, config, str(scenario.base_dir), "force", {}, workers=[w], pure=False)
                   for w in client.scheduler_info()["workers"]]  # fmt: skip
        client.gather(futures)


def timed_sweep(cluster: LocalCluster, scenario, params) -> tuple[int, float, float]:
    """(points, seconds from the grid's submission to its last point written, the points' summed run times)."""
    marks: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        records = sweep(scenario, params, ["force"], out, scheduler=cluster.scheduler_address,
                        progress=lambda done, total: marks.append(time.perf_counter()))  # fmt: skip
    bad = [r["params"] for r in records if r["metrics"]["status"] != "ok"]
    if bad:
        raise SystemExit(f"points not ok (choose other gains): {bad}")
    return len(records), marks[-1] - marks[0], sum(r["metrics"]["wall_time_s"] for r in records)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kn", default="10,20,30,50,100,200", help="control.Kn values [1/s]")
    parser.add_argument("--ks", default="300,1000,3000,10000", help="control.Ks values")
    parser.add_argument("--duration", type=float, default=3.0, help="sim.duration of each point [s]")
    parser.add_argument("--repeats", type=int, default=2, help="measurements of each cluster, taken in turn")
    args = parser.parse_args()
    base = load_scenario()
    scenario = base.with_overrides(sim={"duration": args.duration})
    params = [parse_param(f"control.Kn={args.kn}"), parse_param(f"control.Ks={args.ks}")]
    load = os.getloadavg()[0]
    clusters = {n: start_cluster(n) for n in (1, 2)}
    try:
        for cluster in clusters.values():
            warm(cluster, scenario)
        rates: dict[int, list[float]] = {1: [], 2: []}
        print(f"{'workers':>8} {'points':>7} {'wall [s]':>9} {'points/s':>9} {'s/point':>8} {'busy':>5}")
        for _ in range(args.repeats):
            for n, cluster in clusters.items():
                points, seconds, busy = timed_sweep(cluster, scenario, params)
                rates[n].append(points / seconds)
                print(f"{n:8d} {points:7d} {seconds:9.2f} {points / seconds:9.2f} {busy / points:8.3f} "
                      f"{busy / (n * seconds):5.0%}", flush=True)  # fmt: skip
    finally:
        for cluster in clusters.values():
            cluster.close()
    one, two = max(rates[1]), max(rates[2])
    turns = ", ".join(f"{b / a:.2f}" for a, b in zip(rates[1], rates[2], strict=True))
    print(f"\npaper-fig2, {args.duration:g} s a point, best of {args.repeats}: 1 worker {one:.2f} points/s, "
          f"2 workers {two:.2f} points/s, ratio {two / one:.2f} (each turn: {turns})")  # fmt: skip
    print(f"{os.cpu_count()} cores; load average {load:.2f} before, {os.getloadavg()[0]:.2f} after (what other "
          "processes run takes cores from the workers)")  # fmt: skip


if __name__ == "__main__":
    main()
