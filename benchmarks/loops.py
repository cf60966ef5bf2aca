"""The compiled default against the per-step reference path (``sim.dynamics = "pinocchio"``), side by side in one run:
issue 17's targets.

    .venv/bin/python benchmarks/loops.py [--repeat 3] [--calls 20000] [--skip-cli] [--part 1 --part 3 ...]

1. Every built-in scene but those that need MuJoCo, each strategy with a kernel (force, velocity-mk, velocity-pinv,
   none, tactile) for ``--duration`` simulated seconds: the wall time of ``Simulation.run`` as shipped (the
   compiled default; ``loop`` says which loop ran) and with ``sim.dynamics = "pinocchio"``, interleaved, the best
   of ``--repeat`` (targets: ≥ 4× where every pair has a closed form, ≥ 2× where coal must measure).
2. ``pinavoid run paper-fig2`` (warm cache; a process each, plots included) on the default and with
   ``--dynamics pinocchio``: wall time and the realtime factor it reports (target: ≥ 30× real time, warm run ≤ 3.5 s);
   ``pinavoid compare paper-fig2`` (five strategies, plots included) both ways (target: ≤ ⅓ of 22.3 s). With
   ``--reference SRC`` (another checkout's ``src``, e.g. f0e6c20's, against which issue 17 set the bounds) beside it,
   and the ratio to it against the bound's ratio: a slow day's figures put in proportion.
3. ``AvoidanceController.step`` on the built-in Panda scenes as shipped, compiled step and per-step (the scene with
   ``sim.dynamics = "pinocchio"``), over ``--calls`` calls on the states of the scene's own run: p50, p99, p99.9
   and max [µs] (targets: median ≤ ⅓ of the per-step one where every pair has a closed form, ≤ ½ where coal must
   measure; p99.9 ≤ 3× its own median).

Figures only: nothing is asserted (the tests check behaviour, never speed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pinavoid import build_simulation, load_scenario
from pinavoid.control import AvoidanceController
from pinavoid.distance.compiled import coal_pair_count
from pinavoid.scenarios import builtin_scenarios

STRATEGIES = ("force", "velocity-mk", "velocity-pinv", "none", "tactile")
PANDA_SCENES = ("panda-pole", "panda-pose-ball", "panda-fold", "panda-fast-ball", "panda-fold-fast")


def coal_pairs(sim) -> int:
    """How many of the scene's pairs only coal measures (neither a closed form nor the compiled GJK)."""
    return coal_pair_count(sim.distances)


def run_time(scene: str, strategy: str, dynamics: str | None, duration: float) -> tuple[float, str]:
    scenario = load_scenario(scene)
    over = {"sim": {"duration": min(duration, float(scenario.config["sim"]["duration"]))}}
    if dynamics:
        over["sim"]["dynamics"] = dynamics
    sim = build_simulation(scenario.with_overrides(**over), strategy)
    start = time.perf_counter()
    try:
        result = sim.run()
        loop = result.meta["loop"]
    except Exception as exc:  # a diverged run: its time is still the loop's
        loop = f"({type(exc).__name__})"
    return time.perf_counter() - start, loop


def scenes_table(repeat: int, duration: float) -> None:
    print(f"## 1. Simulation.run, {duration:g} s simulated, best of {repeat}: the default against sim.dynamics = "
          "'pinocchio'\n")  # fmt: skip
    print("| scene | strategy | coal pairs | loop | default [s] | pinocchio [s] | speed-up |")
    print("|---|---|---:|---|---:|---:|---:|")
    for scene in builtin_scenarios():
        scenario = load_scenario(scene)
        if scenario.config["sim"].get("engine", "pinavoid") == "mujoco":
            continue
        coal = coal_pairs(build_simulation(scenario.with_overrides(sim={"duration": 0.01})))
        for strategy in STRATEGIES:
            best = {"default": np.inf, "pinocchio": np.inf}
            loop = ""
            for _ in range(repeat):  # interleaved: the machine's load falls on both alike
                t, loop = run_time(scene, strategy, None, duration)
                best["default"] = min(best["default"], t)
                t, _ = run_time(scene, strategy, "pinocchio", duration)
                best["pinocchio"] = min(best["pinocchio"], t)
            print(f"| {scene} | {strategy} | {coal} | {loop} | {best['default']:.3f} | {best['pinocchio']:.3f} | "
                  f"{best['pinocchio'] / best['default']:.1f}× |", flush=True)  # fmt: skip


def cli(*args: str, source: str | None = None) -> tuple[float, dict]:
    """Wall time of ``python -m pinavoid <args>`` in a fresh process, and the metrics it wrote (run); with
    ``source``, another checkout's ``src`` folder first on the path (its own numba cache beside its sources)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    if source is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, (source, os.environ.get("PYTHONPATH"))))
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pinavoid", *args, "--quiet", "--out", out], check=True, env=env,
                       cwd=out if source is not None else None)  # fmt: skip
        wall = time.perf_counter() - start
        metrics = Path(out, "metrics.json")
        return wall, json.loads(metrics.read_text()) if metrics.exists() else {}


#: the CLI's bounds of issue 17 as ratios to f0e6c20's figures on the day it was written (run: its --dynamics
#: compiled 2.6–2.7 s warm against ≤ 3.5 s; compare: 22.3 s against ≤ ⅓ of it)
BOUNDS = {"run": 3.5 / 2.65, "compare": 1.0 / 3.0}


def cli_table(repeat: int, reference: str | None = None) -> None:
    print("\n## 2. The CLI on paper-fig2, warm cache, a fresh process each, best of", repeat, "\n")
    ref = "" if reference is None else " reference [s] | default / reference (bound) |"
    print(f"| command | default [s] | --dynamics pinocchio [s] | ratio | realtime × (default / pinocchio) |{ref}")
    print("|---|---:|---:|---:|---:|" + ("---:|---:|" if reference else ""))
    cli("run", "paper-fig2")  # the cache warm
    if reference is not None:
        cli("run", "paper-fig2", "--dynamics", "compiled", source=reference)
    for command in (("run", "paper-fig2"), ("compare", "paper-fig2")):
        best = {"default": np.inf, "pinocchio": np.inf, "reference": np.inf}
        rt = {"default": 0.0, "pinocchio": 0.0}
        for _ in range(repeat):  # interleaved: the machine's load falls on all alike
            for name, extra in (("default", ()), ("pinocchio", ("--dynamics", "pinocchio"))):
                wall, metrics = cli(*command, *extra)
                best[name] = min(best[name], wall)
                rt[name] = max(rt[name], float(metrics.get("realtime_factor", 0.0)))
            if reference is not None:  # the reference's run as issue 17 measured it: its compiled loop
                extra = ("--dynamics", "compiled") if command[0] == "run" else ()
                best["reference"] = min(best["reference"], cli(*command, *extra, source=reference)[0])
        factor = f"{rt['default']:.1f} / {rt['pinocchio']:.1f}" if rt["default"] else "—"
        row = (f"| pinavoid {' '.join(command)} | {best['default']:.2f} | {best['pinocchio']:.2f} | "
               f"{best['pinocchio'] / best['default']:.1f}× | {factor} |")  # fmt: skip
        if reference is not None:
            row += (f" {best['reference']:.2f} | {best['default'] / best['reference']:.2f} "
                    f"(≤ {BOUNDS[command[0]]:.2f}) |")  # fmt: skip
        print(row, flush=True)


def step_times(controller: AvoidanceController, states: list, calls: int) -> np.ndarray:
    times = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        t, q, dq = states[i % len(states)]
        start = clock()
        controller.step(t, q, dq)
        times[i] = clock() - start
    return times / 1e3


def step_table(calls: int) -> None:
    print(f"\n## 3. AvoidanceController.step on the Panda scenes as shipped, {calls} calls [µs]\n")
    print("| scene | coal pairs | step | p50 | p99 | p99.9 | max | p99.9/p50 | p50 / per-step p50 |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for scene in PANDA_SCENES:
        scenario = load_scenario(scene)
        sim = build_simulation(scenario.with_overrides(sim={"duration": 1.0}))
        result = sim.run()
        a = result.arrays
        states = [(float(t), q, dq) for t, q, dq in zip(a["t"], a["q"], a["dq"], strict=True)]
        coal = coal_pairs(sim)
        medians = {}
        for name, dynamics in (("per-step", "pinocchio"), ("compiled", None)):
            over = {"sim": {"dynamics": dynamics}} if dynamics else {}
            controller = AvoidanceController.from_scenario(scenario.with_overrides(**over))
            step_times(controller, states, 200)  # loaded and warm
            times = step_times(controller, states, calls)
            p50, p99, p999 = np.percentile(times, [50, 99, 99.9])
            medians[name] = p50
            reason = getattr(controller, "compiled_reason", "")
            label = name if name == "per-step" or not reason else f"{name} (not: {reason[:40]})"
            ratio = f"{p50 / medians['per-step']:.2f}" if name == "compiled" else "—"
            print(f"| {scene} | {coal} | {label} | {p50:.0f} | {p99:.0f} | {p999:.0f} | {times.max():.0f} | "
                  f"{p999 / p50:.1f} | {ratio} |", flush=True)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds of each run of part 1")
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--skip-cli", action="store_true", help="leave out part 2 (its processes take minutes)")
    parser.add_argument("--part", type=int, action="append", choices=(1, 2, 3), help="only these parts (default: all)")
    parser.add_argument(
        "--reference",
        metavar="SRC",
        help="part 2 beside another checkout's src folder (issue 17's "
        "bounds are against f0e6c20: `git worktree add /tmp/f0 f0e6c20`, then /tmp/f0/src)",
    )
    args = parser.parse_args()
    parts = set(args.part or (1, 2, 3))
    if 1 in parts:
        scenes_table(args.repeat, args.duration)
    if 2 in parts and not args.skip_cli:
        cli_table(args.repeat, args.reference)
    if 3 in parts:
        step_table(args.calls)


if __name__ == "__main__":
    main()
