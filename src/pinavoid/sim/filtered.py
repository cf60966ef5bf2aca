"""A run with the safety filter on the compiled controller step: one Python call a step, the filter between the
controller and the plant.

The filter solves a QP each step (DAQP, from Python), so a filtered run cannot be the compiled loop's blocks of steps
(:mod:`pinavoid.sim.fused`). Where the compiled loop would cover the scene without the filter, each step of the
per-step loop is instead the compiled controller step (:class:`~pinavoid.control.compiled.CompiledStep`: the state's
terms, the compiled distances, the term table, Eq. 15 and the log's row), the filter on the compiled distances'
points within ``safety.range`` (:meth:`~pinavoid.control.compiled.CompiledStep.range_points`,
:meth:`~pinavoid.safety.SafetyFilter.filter_points`) and the plant's step: the per-step path's to round-off
(tests/test_safety_compiled.py), at a fraction of its cost. ``loop_reason`` says so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..control.compiled import CompiledStep, unsupported
from ..control.step import N_CRITICAL, N_SELF_CRITICAL
from .result import widen_columns

if TYPE_CHECKING:
    from ..safety import SafetyFilter, SafetyOutput
    from ..tasks import Target
    from .simulator import Simulation

__all__ = ["FilteredStep", "filtered_step"]

#: the log's arrays of a step's row that the compiled step writes as they are
_ROW = ("q", "dq", "x", "orientation_error", "phi_dot")


def filtered_step(sim: Simulation) -> FilteredStep | None:
    """The :class:`FilteredStep` of a filtered run of ``sim``, or None where its steps are the per-step loop's (no
    filter, sensed obstacles, an external engine's loop, or a controller the compiled step does not cover)."""
    if sim.safety is None or sim.sensor is not None or sim.runtime is not None:
        return None
    if unsupported(sim.state, sim.controller, sim.distances):
        return None
    return FilteredStep(sim)


class FilteredStep:
    """The steps of a filtered run (build it where :func:`pinavoid.sim.fused.fused_loop`'s only objection is the
    filter: the controller, its distances and the state are the compiled step's; the obstacles perfectly sensed)."""

    def __init__(self, sim: Simulation) -> None:
        assert sim.safety is not None
        self.safety: SafetyFilter = sim.safety
        self.distances = sim.distances
        #: the compiled controller step (its term table, gains and the distances' tables)
        self.step = CompiledStep(sim.state, sim.controller, sim.distances)
        self.step.warm_range(self.safety)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, target: Target, j: int,
                 arrays: dict[str, np.ndarray], scalars: np.ndarray, terms: np.ndarray) -> SafetyOutput:  # fmt: skip
        """Step at time ``t`` [s] from (``q``, ``dq``) toward ``target``: row ``j`` of the simulator's log
        (``arrays``, ``scalars``, ``terms``; ``terms[j, 0]`` the commanded torque) and the filter's output. The
        critical pairs' columns widen as the per-step loop's (``arrays`` then holds the wider ones).

        Raises:
            numpy.linalg.LinAlgError: the task-space inertia is singular (no joint moves the task frame).
        """
        step = self.step
        states = self.distances.query_states(t)  # the moving obstacles (their accelerations too: the filter's range)
        for index, state in states.items():
            step.pairs.place_state(index, state)
        _, guard = step.filtered_step(q, dq, target, self.safety, states, t=t)
        row, row_scalars, row_terms = step.row  # type: ignore[misc]
        for name in _ROW:  # (x: the task's p rows of it)
            log = arrays[name]
            log[j] = row[name][0, : log.shape[1]]
        k = int(row_scalars[0, N_CRITICAL] + row_scalars[0, N_SELF_CRITICAL])
        if k:
            if k > arrays["critical_pairs"].shape[1]:
                widen_columns(arrays, "critical_pairs", k)
                widen_columns(arrays, "critical_distances", k)
            arrays["critical_pairs"][j, :k] = row["critical_pairs"][0, :k]
            arrays["critical_distances"][j, :k] = row["critical_distances"][0, :k]
        scalars[j] = row_scalars[0]
        terms[j] = row_terms[0]
        if guard.active_rows:  # the commanded torque: the strategy's four terms plus the correction
            terms[j, 0] = guard.tau
        for name, value in zip(step.table.names, step.term_values, strict=True):
            if name in arrays:
                arrays[name][j] = value
        return guard
