"""The first compilation is visible (one line on stderr) and can be done ahead (``pinavoid warm-up``); a warmed
cache means a fresh process compiles nothing."""

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from numba import njit

from pinavoid import _jit
from pinavoid.cli import main


class Terminal(io.StringIO):
    def isatty(self):
        return True


def fresh_kernel():
    """A pinavoid kernel numba must compile now (a new dispatcher of one of pinavoid's functions: no cache)."""
    return njit(_jit.group_scale.py_func)


def test_the_notice_is_one_line_opened_by_a_compilation_and_closed_with_its_time():
    stream = io.StringIO()
    notice = _jit.CompileNotice(stream)
    from numba.core import event

    event.register("numba:compile", notice)
    try:
        assert notice.close() is None and stream.getvalue() == ""  # nothing compiled: nothing said
        kernel = fresh_kernel()
        kernel(_jit.np.eye(3), 2)
        assert notice.compilations == 1
        opened = stream.getvalue()
        assert opened.startswith("pinavoid: compiling its kernels for this CPU") and "\n" not in opened
        low, high = _jit.USUAL_COMPILE_S
        assert f"usually {low}-{high} s" in opened and "pinavoid warm-up" in opened
        kernel(_jit.np.eye(3), 2)  # the same types again: no second compilation, the line stays open
        assert notice.compilations == 1 and stream.getvalue() == opened
        elapsed = notice.close()
        assert elapsed is not None and elapsed >= 0.0
        assert stream.getvalue() == f"{opened}done in {elapsed:.1f} s\n" and stream.getvalue().count("\n") == 1
        assert notice.close() is None  # closed once
        njit(lambda x: x + 1)(1)  # not a pinavoid kernel: not counted, no line
        assert notice.compilations == 1 and stream.getvalue().count("\n") == 1
    finally:
        event.unregister("numba:compile", notice)


def test_on_a_terminal_the_line_counts_the_seconds_in_place():
    stream = Terminal()
    notice = _jit.CompileNotice(stream)
    notice.open()
    time.sleep(1.3)
    notice.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith(" s\n") and "\r" in text
    assert text.split("\r")[1].startswith(notice.message() + " 1 s")  # the second that passed, on the same line
    last = text.split("\r")[-1]
    assert last.startswith(notice.message()) and "done in 1." in last


def test_quiet_silences_the_notice(tmp_path):
    from test_cli import short, write_scene

    scene = write_scene(tmp_path, short(duration=0.01))
    try:
        assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(tmp_path / "q")]) == 0
        assert _jit.NOTICE.stream is None
        assert main(["run", str(scene), "--no-plots", "--out", str(tmp_path / "v")]) == 0
        assert _jit.NOTICE.stream == "stderr"
    finally:
        _jit.set_compile_notice("stderr")


_FRESH = """
import json, sys
import numpy as np
from pinavoid import _jit, build_simulation, load_scenario
from pinavoid.control import AvoidanceController

from pinavoid import warmup
from pinavoid.sim import _loop

cold = warmup.cache_cold(True)
first = build_simulation(load_scenario("paper-fig2").with_overrides(sim={"duration": 0.01})).run()
kernels = [value for module in list(sys.modules.values()) if module and module.__name__.startswith("pinavoid")
           for value in vars(module).values() if hasattr(value, "overloads") and hasattr(value, "py_func")]
loaded = sorted({k.py_func.__qualname__ for k in kernels if k.overloads})
runs = []
for name, strategy in (("paper-fig2", "force"), ("singular-stress", "velocity-pinv"), ("narrow-passage", "tactile"),
                       ("panda-fold", "force")):
    scenario = load_scenario(name).with_overrides(sim={"dynamics": "compiled", "duration": 0.01})
    result = build_simulation(scenario, strategy).run()
    runs.append(result.meta["loop"])
scenario = load_scenario("panda-fold").with_overrides(sim={"dynamics": "compiled"})
controller = AvoidanceController.from_scenario(scenario)
q = np.asarray(build_simulation(scenario).q0, dtype=float)
for obstacles in (None, [o.state(0.0) for o in controller.distances.obstacles]):
    controller.step(0.0, q, np.zeros_like(q), obstacles)
sensed = load_scenario("narrow-passage").with_overrides(sim={"dynamics": "compiled", "duration": 0.01},
                                                        sensor={"latency": 0.002, "noise": 0.001})
runs.append(build_simulation(sensed, "force").run().meta["loop"])
filtered = load_scenario("panda-pose-ball").with_overrides(sim={"dynamics": "compiled"}, safety={"enabled": True})
safe = AvoidanceController.from_scenario(filtered)
safe.step(0.0, q, np.zeros_like(q))
print(json.dumps({"compiled": _jit.NOTICE.compilations, "loops": runs, "cold": cold, "loaded": loaded,
                  "kernels": len({id(k) for k in kernels}), "first": first.meta["loop"],
                  "stepped": controller.compiled and safe.compiled and safe.last_safety is not None}))
"""


def test_a_warmed_cache_means_a_fresh_process_compiles_nothing(tmp_path):
    """On an empty cache (NUMBA_CACHE_DIR: a new folder, as on a new machine), `pinavoid warm-up` compiles, says so
    on stderr and prints where the cache is; a fresh process running every kind of step (the compiled loop on the
    planar arm and a Panda, the velocity and tactile strategies, a sensed run, the compiled controller step with and
    without sensed obstacles and with the safety filter) then compiles nothing and says nothing."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    warm = subprocess.run([sys.executable, "-m", "pinavoid", "warm-up"], capture_output=True, text=True, env=env)
    assert warm.returncode == 0, warm.stderr
    assert (
        warm.stdout.startswith("pinavoid: kernels ready in ") and " kernels compiled); numba's cache: " in warm.stdout
    )
    assert Path(warm.stdout.rsplit("numba's cache: ", 1)[1].strip()).is_relative_to(tmp_path / "cache")
    notice = [line for line in warm.stderr.splitlines() if "compiling its kernels" in line]
    assert len(notice) == 1 and " ... done in " in notice[0]
    env["PINAVOID_COMPILE_PROCESS"] = "0"
    out = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found["loops"][0] == "compiled" and found["loops"][-1] == "compiled" and found["stepped"]
    # on a warm cache nothing loads ahead: a run on the compiled loop loads the loop's kernel and the few the set-up
    # calls (each at its first call), not the ~100 every kernel module holds
    assert not found["cold"] and found["first"] == "compiled"
    assert "run_steps" in found["loaded"] and len(found["loaded"]) <= 12 < found["kernels"], found["loaded"]
    assert found["compiled"] == 0, out.stderr
    assert "compiling its kernels" not in out.stderr
