"""The closed loop of `Simulation.run` with a timer around each phase, shared by the benchmarks."""

from __future__ import annotations

import time

import numpy as np

from pinavoid import Simulation
from pinavoid._jit import warm_up


def phase_costs(sim: Simulation, steps: int) -> dict[str, float]:
    """µs per control step spent in dynamics, distances, controller and integration over ``steps`` steps of ``sim``
    (the target is read from the reference evaluated in advance, as `Simulation.run` does)."""
    warm_up()  # every kernel loaded (or compiled) before the clock starts, as `Simulation.run` does
    state, distances, controller, plant, dt = sim.state, sim.distances, sim.controller, sim.plant, sim.dt
    reference = sim.path.evaluate(np.arange(steps) * dt)
    q, dq = sim.q0.copy(), np.zeros(state.nv)
    totals = dict.fromkeys(("dynamics", "distances", "controller", "integration"), 0.0)
    clock = time.perf_counter
    for k in range(steps):
        target = type(reference)(*(None if a is None else a[k] for a in reference))
        t0 = clock()
        state.update(q, dq)
        t1 = clock()
        proximity = distances.compute(state.data, k * dt, q=q)
        t2 = clock()
        out = controller.compute(k * dt, state, proximity, target)
        t3 = clock()
        q, dq = plant.step(q, dq, out.tau, dt)
        t4 = clock()
        totals["dynamics"] += t1 - t0
        totals["distances"] += t2 - t1
        totals["controller"] += t3 - t2
        totals["integration"] += t4 - t3
    return {k: v / steps * 1e6 for k, v in totals.items()}
