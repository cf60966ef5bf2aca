"""Joint position and speed limits as bounds on the joint accelerations of one control period.

The torque is held over a period dt, so the acceleration q̈ chosen now moves the joint to

    q̇⁺ = q̇ + dt q̈,        q⁺ = q + dt q̇ + ½ dt² q̈.

Following Del Prete (2018), "Joint Position and Velocity Bounds in Discrete-Time Acceleration/Torque Control of
Robot Manipulators" (IEEE RA-L 3(1)), and the joint bounds of TSID, q̈ is bounded so that after the period

- the position stays in range:   q_min ≤ q⁺ ≤ q_max;
- the speed stays in range:      |q̇⁺| ≤ v_max;
- the joint can still stop inside its range with the braking deceleration M it has (viability): moving towards
  q_max, q̇⁺² ≤ 2 M (q_max − q⁺); towards q_min, q̇⁺² ≤ 2 M (q⁺ − q_min).

Substituting q⁺ and q̇⁺, the viability condition towards q_max is the quadratic

    dt² q̈² + (2 dt q̇ + M dt²) q̈ + q̇² − 2 M (q_max − q − dt q̇) ≤ 0,

whose larger root is the upper bound. The condition holds only while the joint still moves towards the limit
(q̇⁺ ≥ 0): an acceleration that stops it within the period, −q̇/dt, is viable whenever it leaves the joint in range,
so the bound is never below it (a joint moving away is not pushed on), and without a real root it is that
acceleration (the position bound, then tighter, decides). The bounds can cross (a joint that starts beyond its
range, or too fast to stop with M): the filter's joint slack takes the difference. The lower bound is the mirror
image (q → −q).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError


class JointBounds:
    """Viable acceleration bounds of the joints that have limits.

    Args:
        lower: lowest joint positions [rad] (or [m]), shape (nv,), the margin already taken; −inf: none.
        upper: highest joint positions [rad] (or [m]), shape (nv,); +inf: none.
        velocity: joint speed limits [rad/s] (or [m/s]), shape (nv,), the scale already taken; inf: none.
        braking: the deceleration M each joint can count on to stop [rad/s²] (or [m/s²]), shape (nv,), > 0.
        dt: control period [s].

    Raises:
        ConfigError: (``safety.braking``) a braking deceleration not positive, or a range empty.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, velocity: np.ndarray, braking: np.ndarray,
                 dt: float) -> None:  # fmt: skip
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        self.velocity = np.asarray(velocity, dtype=float).copy()
        self.braking = np.asarray(braking, dtype=float).copy()
        self.dt = float(dt)
        if not np.all(self.braking > 0.0):
            raise ConfigError("safety.braking", f"must be > 0 [rad/s^2] for every joint, got {self.braking.tolist()}")
        if np.any(self.lower >= self.upper):
            raise ConfigError("safety.margin", f"leaves an empty joint range: lower {self.lower.tolist()}, upper "
                              f"{self.upper.tolist()} [rad]")  # fmt: skip
        #: the joints with finite position limits (the position and viability bounds apply)
        self.ranged = np.isfinite(self.lower) & np.isfinite(self.upper)
        #: the joints with a finite speed limit
        self.limited = np.isfinite(self.velocity)
        self._all_ranged, self._all_limited = bool(self.ranged.all()), bool(self.limited.all())

    @property
    def active(self) -> np.ndarray:
        """The joints any bound applies to, shape (nv,) (bool)."""
        return self.ranged | self.limited

    def acceleration_bounds(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) joint acceleration [rad/s²] for this period at (q [rad], q̇ [rad/s]), shape (nv,)
        each (∓inf for the joints without limits). The lowest may exceed the highest: no acceleration keeps that
        joint within all its bounds (it starts beyond them, or too fast to stop with M)."""
        dt, M = self.dt, self.braking
        lo = np.full(q.shape, -np.inf)
        hi = np.full(q.shape, np.inf)
        r = slice(None) if self._all_ranged else self.ranged  # (a slice: no copies where every joint has a range)
        with np.errstate(invalid="ignore"):
            # position after the period
            hi[r] = 2.0 * (self.upper[r] - q[r] - dt * dq[r]) / dt**2
            lo[r] = 2.0 * (self.lower[r] - q[r] - dt * dq[r]) / dt**2
            # viability: the joint can still stop inside its range with M
            a = dt * dt
            b = 2.0 * dt * dq[r] + M[r] * a
            c = dq[r] ** 2 - 2.0 * M[r] * (self.upper[r] - q[r] - dt * dq[r])
            delta = b * b - 4.0 * a * c
            stop = -dq[r] / dt  # the acceleration that stops the joint in this period
            hi[r] = np.minimum(hi[r], np.where(delta >= 0.0, np.maximum((-b + np.sqrt(np.maximum(delta, 0.0)))
                                                                        / (2.0 * a), stop), stop))  # fmt: skip
            b = -2.0 * dt * dq[r] + M[r] * a  # the mirror image: q -> -q
            c = dq[r] ** 2 - 2.0 * M[r] * (q[r] + dt * dq[r] - self.lower[r])
            delta = b * b - 4.0 * a * c
            lo[r] = np.maximum(lo[r], np.where(delta >= 0.0, np.minimum(-(-b + np.sqrt(np.maximum(delta, 0.0)))
                                                                        / (2.0 * a), stop), stop))  # fmt: skip
        v = slice(None) if self._all_limited else self.limited
        hi[v] = np.minimum(hi[v], (self.velocity[v] - dq[v]) / dt)
        lo[v] = np.maximum(lo[v], (-self.velocity[v] - dq[v]) / dt)
        return lo, hi
