"""Comparing computed figures with stored or expected ones: round-off passes, a change does not.

The same wheels give other last bits on another CPU (BLAS/LAPACK kernels: NumPy's SVD in the velocity strategies, its
matrix products), and a closed loop carries those bits on. A figure therefore agrees with its expected value when

    |value − expected| ≤ max(REL · |expected|, floor)

with the absolute floor at the quantity's scale, read off its unit suffix (:data:`FLOORS`): a final tracking error of
4e-14 m is round-off whatever its relative change. Step counts (``contact_steps``, ``saturated_steps``, ...) may move
by :data:`STEP_SLACK` (a clearance that round-off puts on either side of a threshold at one step), and the oscillation
index, a count of reversals per second near obstacles, by one reversal and that step.

Measured (``tests/test_regression.py``, the 16 stored planar runs with q0 changed by ±1e-15 and 3e-15 rad on the
Pinocchio path): relative changes up to 1.1e-11 where the figure is not near zero, absolute ones up to 7e-14 m for the
tracking errors and 1.2e-12 m for a clearance; no count moved. REL and the floors leave two to three orders of
magnitude above that, and a relative change of 1e-6 of a gain is caught (``test_the_tolerance_sees_a_change``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

#: relative tolerance of every float figure
REL = 1e-9
#: absolute floors, by the figure's unit suffix (the longest matching suffix wins)
FLOORS = {
    "_m": 1e-12,  # lengths: clearances, tracking errors, K_prox, penetration
    "_m_s": 1e-12,  # speeds of points
    "_rad": 1e-12,
    "_rad_s": 1e-12,
    "_deg": 1e-10,
    "_Nm": 1e-9,
    "_N": 1e-9,
    "_Ns": 1e-12,
    "_s": 1e-12,  # times
    "manipulability": 1e-12,  # √det(JJᵀ), in the task's units
    "_value": 1e-12,  # singular values
    "_ratio": 1e-12,  # |q̇|/q̇_max, |τ|/τ_max
}
#: how many steps round-off may move a count of steps by
STEP_SLACK = 1
#: figures not compared: they time the machine, or describe it
UNCOMPARED = frozenset({"wall_time_s", "realtime_factor", "build"})


def floor(name: str) -> float:
    """The absolute floor of figure ``name``; a name with no known unit has none (0: relative only)."""
    matches = [suffix for suffix in FLOORS if name.endswith(suffix)]
    return FLOORS[max(matches, key=len)] if matches else 0.0


def close(name: str, value: Any, expected: Any, metrics: Mapping[str, Any] | None = None) -> bool:
    """Whether ``value`` of figure ``name`` is ``expected`` to round-off; ``metrics`` (the expected run's figures)
    gives the oscillation index its scale. Exact for strings, None, booleans and the integers that are not counts
    of steps."""
    if isinstance(expected, bool) or expected is None or isinstance(expected, str):
        return value == expected
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return False
    if name.endswith("_steps"):
        return abs(value - expected) <= STEP_SLACK
    if isinstance(expected, int):  # the run's length, indices: exact
        return value == expected
    if math.isnan(expected) or math.isnan(value):
        return math.isnan(expected) and math.isnan(value)
    if name == "oscillation_index_per_s" and metrics is not None:
        return abs(value - expected) <= _reversal(expected, metrics) + REL * abs(expected)
    return math.isclose(value, expected, rel_tol=REL, abs_tol=floor(name))


def _reversal(index: float, metrics: Mapping[str, Any]) -> float:
    """How much one reversal more or less, and a proximity step more or less, change the oscillation index
    R / (P·dt) [1/s]."""
    steps, dt = metrics.get("proximity_steps") or 0, float(metrics.get("dt_s") or 0.0)
    if steps <= STEP_SLACK or dt <= 0.0:
        return math.inf if steps else 0.0
    return (1.0 / dt + index * STEP_SLACK) / (steps - STEP_SLACK)


def differences(metrics: Mapping[str, Any], expected: Mapping[str, Any],
                names: Iterable[str] | None = None) -> list[tuple[str, Any, Any]]:  # fmt: skip
    """The figures of ``expected`` (or of ``names``) that ``metrics`` does not reproduce to round-off, as
    (name, value, expected); the machine-dependent ones (:data:`UNCOMPARED`) are left out."""
    wrong = []
    for name in expected if names is None else names:
        if name in UNCOMPARED:
            continue
        if name not in metrics or not close(name, metrics[name], expected[name], expected):
            wrong.append((name, metrics.get(name), expected[name]))
    return wrong
