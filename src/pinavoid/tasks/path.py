"""Desired task trajectories x_d(t)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import ConfigError


class SplinePath:
    """Clamped cubic spline through ``start`` and ``waypoints`` at uniform knot times over ``duration``.

    The spline has zero velocity at both ends ("clamped"); after ``duration`` the
    target stays at the last waypoint with zero velocity and acceleration.

    Args:
        start: first point (the task frame's position at q0) [m], shape (m,).
        waypoints: the points after the start [m], shape (k, m), k >= 1.
        duration: time to reach the last waypoint [s].
    """

    def __init__(self, start: np.ndarray, waypoints: np.ndarray, duration: float) -> None:
        start = np.asarray(start, dtype=float)
        waypoints = np.atleast_2d(np.asarray(waypoints, dtype=float))
        if waypoints.shape[1] != start.size:
            raise ConfigError(
                "path.waypoints",
                f"each waypoint needs {start.size} coordinates (the task's rows), got {waypoints.shape[1]}",
            )
        if not duration > 0.0:
            raise ConfigError("path.duration", f"must be > 0 [s], got {duration!r}")
        self.points = np.vstack([start, waypoints])
        self.duration = float(duration)
        self.knots = np.linspace(0.0, self.duration, len(self.points))
        self._spline = CubicSpline(self.knots, self.points, bc_type="clamped", axis=0)
        # per-segment power-basis coefficients c[i, s] of (t - t_s)^(3 - i): evaluated by hand in __call__,
        # a few µs cheaper per control step than three scipy calls
        c = self._spline.c  # (4, segments, m), coefficient i of (t - t_s)^(3 - i)
        m = c.shape[2]
        # rows: x (m), ẋ (m), ẍ (m); columns: τ³, τ², τ, 1
        poly = np.zeros((c.shape[1], 3 * m, 4))
        poly[:, :m, :] = c.transpose(1, 2, 0)
        poly[:, m : 2 * m, 1:] = (c[:3] * np.array([3.0, 2.0, 1.0])[:, None, None]).transpose(1, 2, 0)
        poly[:, 2 * m :, 2:] = (c[:2] * np.array([6.0, 2.0])[:, None, None]).transpose(1, 2, 0)
        self._poly = poly
        self._m = m
        self._segment = self.duration / (len(self.points) - 1)
        self._end = self.points[-1].copy()
        self._zero = np.zeros_like(self._end)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_d [m], ẋ_d [m/s], ẍ_d [m/s²]) at time ``t`` [s]."""
        if t >= self.duration:
            return self._end, self._zero, self._zero
        t = max(t, 0.0)
        s = min(int(t / self._segment), self._poly.shape[0] - 1)
        tau = t - s * self._segment
        out = self._poly[s] @ np.array([tau * tau * tau, tau * tau, tau, 1.0])
        m = self._m
        return out[:m], out[m : 2 * m], out[2 * m :]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_d, ẋ_d, ẍ_d) at every time of ``t`` [s], each of shape (len(t), m); held at the end after ``duration``."""
        t = np.asarray(t, dtype=float)
        inside = t < self.duration
        tc = np.clip(t, 0.0, self.duration)
        x = self._spline(tc)
        v = np.where(inside[:, None], self._spline(tc, 1), 0.0)
        a = np.where(inside[:, None], self._spline(tc, 2), 0.0)
        x[~inside] = self._end
        return x, v, a

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions x_d at times ``t`` [s], shape (len(t), m)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        return self._spline(t)
