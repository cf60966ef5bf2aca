"""The safety filter: a stage after Eq. 15 that returns the torque closest to the strategy's, in the metric of the
robot's inertia, that keeps the effort limits, the joint position and speed limits (as viable acceleration bounds)
and second-order distance barriers d̈ + 2λḋ + λ²(d − d_s) ≥ 0 (:class:`SafetyFilter`, a small QP each step).

It rests on the model (inertia, bias, friction, the control period, sensing latency): it is not a certified safety
function and replaces no hardware stop.
"""

from .barriers import BarrierRows, barrier_rows, point_drifts
from .bounds import JointBounds
from .filter import QPSolution, SafetyFilter, SafetyOutput

__all__ = ["BarrierRows", "JointBounds", "QPSolution", "SafetyFilter", "SafetyOutput", "barrier_rows",
           "point_drifts"]  # fmt: skip
