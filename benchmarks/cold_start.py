"""Cold start of ``pinavoid run``: its wall time with an empty numba cache (a fresh install) and warm (the second run),
and the import time; ``--breakdown`` shows where a cold start's time goes.

The kernels are compiled with ``cache=True``: numba writes them next to the sources (``__pycache__``) unless
``NUMBA_CACHE_DIR`` is set, and then only there. Each cold run gets a fresh, empty ``NUMBA_CACHE_DIR`` (the repository's
caches are left alone) and a fresh ``MPLCONFIGDIR`` (matplotlib builds its font cache on a new machine); the warm run
reuses both. Every run is a separate process running ``python -m pinavoid run <args> --out <temp dir>``, the default
scene with its plots unless other arguments are given. Each time is the median of ``--repeat`` runs.

``--breakdown`` adds, in a fresh process with an empty cache: the import of ``pinavoid``, the compilation of each
kernel module (its warm-up from ``pinavoid._jit``) and of the slowest kernels (numba's compile events, inclusive of
what they inline or call), then the run itself (the control loop apart); and the heaviest imports of the run
(``python -X importtime``).

    python benchmarks/cold_start.py [--repeat 1] [--breakdown] [-- RUN_ARGS ...]
    PYTHONPATH=/some/checkout/src python benchmarks/cold_start.py   # another copy of the sources
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LIMIT = 10.0  # [s] the bound on a cold `pinavoid run`

# run in a child process with an empty numba cache: prints one JSON line
BREAKDOWN = r"""
import json, sys, time
from pathlib import Path
clock = time.perf_counter
out = {}
t0 = clock()
import pinavoid
out["import pinavoid"] = clock() - t0
t0 = clock()
import matplotlib.pyplot
out["import matplotlib.pyplot (font cache)"] = clock() - t0
from numba.core import event
from pinavoid import _jit
from pinavoid.control import _kernels as _c
from pinavoid.distance import _kernels as _d
from pinavoid.limits import _kernels as _l
from pinavoid.sim import _kernels as _s
from pinavoid.strategies import _kernels as _st
from pinavoid.tasks import _kernels as _t
modules = {}
with event.install_recorder("numba:compile") as recorder:
    for warm in _jit._WARM_UPS:
        t0 = clock()
        warm()
        modules[warm.__module__] = modules.get(warm.__module__, 0.0) + clock() - t0
starts, kernels = {}, {}
for stamp, ev in recorder.buffer:
    dispatcher = ev.data.get("dispatcher")
    if dispatcher is None:
        continue
    name = dispatcher.py_func.__module__ + "." + dispatcher.py_func.__qualname__
    if ev.is_start:
        starts[name] = stamp
    elif name in starts:
        kernels[name] = kernels.get(name, 0.0) + stamp - starts.pop(name)
from pinavoid.cli.main import main
t0 = clock()
code = main(["run", *sys.argv[2:], "--out", sys.argv[1], "--quiet"])
run = clock() - t0
loop = json.loads((Path(sys.argv[1]) / "metrics.json").read_text())["wall_time_s"]
print(json.dumps({"phases": out, "modules": modules, "kernels": kernels, "run": run, "loop": loop, "code": code}))
"""


def environment(root: Path, tag: str) -> dict[str, str]:
    """The process environment with its own (possibly fresh) numba and matplotlib cache folders under ``root``."""
    env = dict(os.environ)
    for key, name in (("NUMBA_CACHE_DIR", "numba"), ("MPLCONFIGDIR", "matplotlib")):
        folder = root / f"{name}-{tag}"
        folder.mkdir(exist_ok=True)
        env[key] = str(folder)
    return env


def timed(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU (user + system) time [s] of ``command``; its output is discarded, a failure raises with its
    stderr. The CPU time is what the process used, less sensitive than the wall time to a busy machine."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} exited {done.returncode}:\n{done.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run_once(root: Path, tag: str, run_args: list[str], out: str) -> tuple[float, float, float]:
    """Wall and CPU time of one ``pinavoid run`` [s] and its control loop's (``metrics.json``'s ``wall_time_s``)."""
    folder = root / out
    wall, cpu = timed([sys.executable, "-m", "pinavoid", "run", *run_args, "--out", str(folder)],
                      environment(root, tag))  # fmt: skip
    return wall, cpu, json.loads((folder / "metrics.json").read_text())["wall_time_s"]


def import_times(env: dict[str, str], top: int = 8) -> list[tuple[str, float]]:
    """The ``top`` distributions whose own modules take longest to import in ``pinavoid run`` [s]: the self time of
    every module (``python -X importtime``) summed by top-level package."""
    code = "import pinavoid.cli.main, pinavoid.results, pinavoid.results.plots, matplotlib.pyplot"
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", code], env=env, capture_output=True, text=True,
                          check=True)  # fmt: skip
    packages: dict[str, float] = {}
    for line in done.stderr.splitlines():
        fields = line.removeprefix("import time:").split("|")
        if not line.startswith("import time:") or len(fields) != 3 or not fields[0].strip().isdigit():
            continue
        package = fields[2].strip().split(".")[0]
        packages[package] = packages.get(package, 0.0) + int(fields[0]) * 1e-6
    return sorted(packages.items(), key=lambda kv: -kv[1])[:top]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="cold and warm runs each (median) [-]")
    parser.add_argument("--breakdown", action="store_true", help="where a cold start's time goes")
    parser.add_argument("run_args", nargs="*", help="arguments of `pinavoid run` (after --; default: none)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="pinavoid-cold-") as tmp:
        root = Path(tmp)
        warm_env = environment(root, "warm")

        def median(runs: list[tuple[float, ...]], column: int) -> float:
            return statistics.median(run[column] for run in runs)

        base = [timed([sys.executable, "-c", "pass"], warm_env) for _ in range(3)]
        timed([sys.executable, "-c", "import pinavoid"], warm_env)
        imports = [timed([sys.executable, "-c", "import pinavoid"], warm_env) for _ in range(3)]
        cold: list[tuple[float, ...]] = []
        warm: list[tuple[float, ...]] = []
        for i in range(args.repeat):  # a fresh cache per cold run, then a warm run on it
            cold.append(run_once(root, f"cold{i}", args.run_args, f"cold{i}"))
            warm.append(run_once(root, f"cold{i}", args.run_args, f"warm{i}"))
        command = " ".join(["pinavoid run", *args.run_args])
        print(f"{command}: time [s], median of {args.repeat}; cpu = user + system; loop = metrics.json's wall_time_s")
        print(f"{'':44} {'wall':>7} {'cpu':>7} {'loop':>7}")
        print(f"{'python -c pass':44} {median(base, 0):7.2f} {median(base, 1):7.2f}")
        print(f"{'python -c ' + repr('import pinavoid'):44} {median(imports, 0):7.2f} {median(imports, 1):7.2f}")
        for label, runs in (("cold (empty numba + matplotlib caches)", cold), ("warm (second run)", warm)):
            print(f"{label:44} {median(runs, 0):7.2f} {median(runs, 1):7.2f} {median(runs, 2):7.2f}")
        cold_wall, cold_cpu = median(cold, 0), median(cold, 1)
        verdict = "within" if cold_wall <= LIMIT else "OVER"
        print(f"cold start {cold_wall:.1f} s wall ({cold_cpu:.1f} s cpu): {verdict} the {LIMIT:g} s bound; the first "
              f"run pays {cold_wall - median(warm, 0):.1f} s wall ({cold_cpu - median(warm, 1):.1f} s cpu) more than "
              f"the second")  # fmt: skip
        if not args.breakdown:
            return
        env = environment(root, "breakdown")
        done = subprocess.run([sys.executable, "-c", BREAKDOWN, str(root / "breakdown"), *args.run_args], env=env,
                              capture_output=True, text=True, check=False)  # fmt: skip
        if done.returncode != 0:
            raise SystemExit(f"breakdown failed:\n{done.stderr[-2000:]}")
        report = json.loads(done.stdout.strip().splitlines()[-1])
        print("\ncold start, where the time goes [s] (one fresh process, empty caches):")
        for name, seconds in report["phases"].items():
            print(f"  {name:58} {seconds:6.2f}")
        total = sum(report["modules"].values())
        print(f"  {'numba compile, all kernel modules':58} {total:6.2f}")
        for name, seconds in sorted(report["modules"].items(), key=lambda kv: -kv[1]):
            print(f"    {name:56} {seconds:6.2f}")
        print("  slowest kernels (compile, inclusive):")
        for name, seconds in sorted(report["kernels"].items(), key=lambda kv: -kv[1])[:8]:
            print(f"    {name:56} {seconds:6.2f}")
        print(f"  {'the run (kernels compiled): build, loop, files, plots':58} {report['run']:6.2f}")
        print(f"    {'of which the control loop':56} {report['loop']:6.2f}")
        print("\nheaviest imports of `pinavoid run` (-X importtime: self time by top-level package, warm bytecode):")
        for name, seconds in import_times(warm_env):
            print(f"  {name:58} {seconds:6.2f}")


if __name__ == "__main__":
    main()
