"""Long runs: peak RSS and run-folder size of `pinavoid run paper-fig2` for 60 s, 600 s and 3600 s simulated.

Each run is its own process, `python -m pinavoid run <scene> --quiet --out <folder>` on `paper-fig2` with
`sim.duration` set (its path takes 8 s; after that the reference holds its last point, so the arm holds still among
the obstacles), which streams its log to the folder in blocks. Peak RSS is the child's `ru_maxrss` (`os.wait4`);
the folder's size is that of every file in it (`trajectory.npz` for a log of up to 256 MiB, else `trajectory/`,
one `.npy` per array). Each folder is then loaded with `pinavoid.load_result` (memory maps) and its metrics checked
against `metrics.json`. Target (issue 9): a 3600 s run at 1 kHz stays under 500 MB RSS.

    python benchmarks/long_runs.py [--durations 60 600 3600] [--log-every 1] [--no-plots] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pinavoid import load_result
from pinavoid.scenarios.loader import BUILTIN_DIR


def folder_bytes(folder: Path) -> int:
    return sum(path.stat().st_size for path in folder.rglob("*") if path.is_file())


def long_run(duration: float, log_every: int, root: Path, plots: bool) -> dict:
    """Run paper-fig2 for ``duration`` simulated seconds in a child process; its peak RSS, folder and timings."""
    text = (BUILTIN_DIR / "paper-fig2.toml").read_text()
    assert text.count("duration = 9.0") == 1
    scene = root / f"paper-fig2-{duration:g}s.toml"
    scene.write_text(text.replace("duration = 9.0", f"duration = {duration:g}\nlog_every = {log_every}"))
    out = root / f"run-{duration:g}s"
    command = [sys.executable, "-m", "pinavoid", "run", str(scene), "--quiet", "--out", str(out)]
    start = time.perf_counter()
    child = subprocess.Popen([*command, *([] if plots else ["--no-plots"])])
    _pid, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} exited with {os.waitstatus_to_exitcode(status)}")
    metrics = json.loads((out / "metrics.json").read_text())
    start = time.perf_counter()
    result = load_result(out)
    loaded = result.metrics()
    load = time.perf_counter() - start
    assert loaded == metrics or json.loads(json.dumps(loaded)) == metrics, "load_result's metrics differ"
    assert result.steps == -(-metrics["steps"] // log_every)
    return {
        "duration": duration,
        "steps": metrics["steps"],
        "log": "trajectory/" if (out / "trajectory").is_dir() else "trajectory.npz",
        "wall": wall,
        "loop": metrics["wall_time_s"] / metrics["steps"] * 1e6,
        "rss": usage.ru_maxrss / 1024,  # Linux: KiB
        "size": folder_bytes(out) / 2**20,
        "load": load,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0, 3600.0], help="[s] simulated")
    parser.add_argument("--log-every", type=int, default=1, help="sim.log_every (default 1: every step logged)")
    parser.add_argument("--no-plots", action="store_true", help="pinavoid run --no-plots")
    parser.add_argument("--keep", type=Path, help="keep the run folders here (default: deleted after measuring)")
    args = parser.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="pinavoid-long-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"paper-fig2, force strategy, dt = 1 ms, sim.log_every = {args.log_every}, plots "
          f"{'off' if args.no_plots else 'on'}; one process per run", flush=True)  # fmt: skip
    print("| simulated [s] | steps | log | wall [s] | loop [µs/step] | peak RSS [MiB] | run folder [MiB] | "
          "load_result + metrics [s] |\n| --- | --- | --- | --- | --- | --- | --- | --- |", flush=True)  # fmt: skip
    try:
        for duration in args.durations:
            row = long_run(duration, args.log_every, root, not args.no_plots)
            print(f"| {row['duration']:g} | {row['steps']} | {row['log']} | {row['wall']:.0f} | {row['loop']:.1f} | "
                  f"{row['rss']:.0f} | {row['size']:.0f} | {row['load']:.2f} |", flush=True)  # fmt: skip
            if args.keep is None:
                shutil.rmtree(root / f"run-{duration:g}s")
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
