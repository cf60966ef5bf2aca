"""Compile every kernel ahead (``pinavoid warm-up``): for container images, CI and cluster workers.

numba compiles pinavoid's kernels on the first run on a machine (once per CPU model and features, and again when the
sources change) and caches them: in the ``__pycache__`` folders beside the sources when those are writable, else in
the user's cache folder (``~/.cache/numba``), or where ``NUMBA_CACHE_DIR`` points. :func:`warm_up_all` runs what a
first run would compile — the shared kernels, the compiled dynamics, the compiled loop and the compiled controller
step, on a planar and a 3-D scene for a few steps — so that a later process on the same machine compiles nothing.
An image warmed on one CPU compiles again on another.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _jit, warmup
from ..control import AvoidanceController
from ..control.compiled import CompiledStep
from ..scenarios import build_simulation, load_scenario
from ..sim.fused import fused_loop

#: the scenes whose first steps a warm-up runs (strategy; the planar arm's compiled loop, and a 3-D arm with
#: self-collision and convex hulls, their pairs by the compiled GJK, through the compiled loop and the controller step)
SCENES = (("paper-fig2", "force"), ("paper-fig2", "velocity-mk"), ("paper-fig2", "tactile"),
          (str(Path(__file__).resolve().parents[1] / "safety" / "warm-up.toml"), "none"),  # the filter's kernels
          ("panda-fold", "force"))  # fmt: skip


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up_all` did: its wall time [s], the kernels it compiled (0: the cache had them all) and
    where numba keeps the cache of pinavoid's kernels."""

    seconds: float
    compiled: int
    cache: str


def cache_folder() -> str:
    """Where numba reads and writes the cache of pinavoid's kernels (a folder; its locator picks the first that is
    writable: ``NUMBA_CACHE_DIR``, the sources' ``__pycache__``, the user's cache folder)."""
    from ..sim import _loop

    cache = getattr(_loop.run_steps, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    return str(Path(path).resolve()) if isinstance(path, str) else "unknown (caching off)"


def warm_up_all() -> WarmUp:
    """Load or compile every kernel pinavoid's runs use (see the module); closes the compile notice's line."""
    start, before = time.perf_counter(), _jit.NOTICE.compilations
    warmup.warm_up(dynamics=True, safety=True)  # (the filter's too: one notice line, before a run closes it)
    # the compiled controller step of one's own loop, before a run closes the line (an AvoidanceController would too)
    name, strategy = SCENES[-1]
    scene = build_simulation(load_scenario(name).with_overrides(sim={"dynamics": "compiled"}), strategy)
    CompiledStep(scene.state, scene.controller, scene.distances)
    # the filter after the compiled controller step (its points within the range: CompiledStep.range_points), and a
    # sensed run's true world (its pass: sim._loop.true_rows), before a run closes the line
    filtered = build_simulation(load_scenario(SCENES[3][0]).with_overrides(sim={"dynamics": "compiled"}))
    CompiledStep(filtered.state, filtered.controller, filtered.distances).warm_range(filtered.safety)
    sensed = load_scenario(SCENES[0][0]).with_overrides(sim={"dynamics": "compiled"},
                                                        sensor={"rate": 100.0, "noise": 0.001})  # fmt: skip
    fused_loop(build_simulation(sensed, SCENES[0][1]))
    for name, strategy in SCENES:
        scenario = load_scenario(name).with_overrides(sim={"dynamics": "compiled", "duration": 0.003})
        sim = build_simulation(scenario, strategy)
        sim.run()
    # the compiled controller step, on the last scene (a Panda, its hull pairs by the compiled GJK), from its start
    controller = AvoidanceController.from_scenario(scenario)
    q = np.asarray(sim.q0, dtype=float)
    controller.step(0.0, q, np.zeros_like(q))
    _jit.compile_done()
    return WarmUp(time.perf_counter() - start, _jit.NOTICE.compilations - before, cache_folder())
