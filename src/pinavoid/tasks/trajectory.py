"""Desired task trajectories: the reference :class:`~pinavoid.tasks.Target` of a task at time t.

- :class:`SplinePath`: a clamped cubic spline of positions through waypoints at uniform knot times.
- :class:`OrientationPath`: orientations through one rotation per waypoint, at the same knots, as a clamped cubic
  spline in the exponential coordinates about the start orientation: R(t) = R₀ exp(φ(t)) with exp(φ(t_i)) = R₀ᵀR_i,
  each φ(t_i) the rotation vector of R₀ᵀR_i nearest φ(t_(i-1)) (so consecutive waypoints are joined the short way).
  Its world-frame angular velocity and acceleration are exact: ω = R₀ J_l(φ) φ̇, ω̇ = R₀ (J̇_l(φ) φ̇ + J_l(φ) φ̈),
  J_l the left Jacobian of SO(3). Zero at both ends, like the positions.
- :class:`PoseTrajectory`: both together, the reference of a pose task.

After ``duration`` each holds its last value with zero velocity and acceleration.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..linalg import ClampedCubic
from .base import Target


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
        self._spline = ClampedCubic(self.knots, self.points)
        self._poly = _power_basis(self._spline)
        self._m = self.points.shape[1]
        self._segment = self.duration / (len(self.points) - 1)
        self._end = self.points[-1].copy()
        self._zero = np.zeros_like(self._end)

    def __call__(self, t: float) -> Target:
        """(x_d [m], ẋ_d [m/s], ẍ_d [m/s²]) at time ``t`` [s]."""
        if t >= self.duration:
            return Target(self._end, self._zero, self._zero)
        out = _power_basis_at(self._poly, self._segment, t)
        m = self._m
        return Target(out[:m], out[m : 2 * m], out[2 * m :])

    def evaluate(self, t: np.ndarray) -> Target:
        """The target at every time of ``t`` [s], each field of shape (len(t), m); held at the end."""
        t = np.asarray(t, dtype=float)
        inside = t < self.duration
        tc = np.clip(t, 0.0, self.duration)
        x = self._spline(tc)
        v = np.where(inside[:, None], self._spline(tc, 1), 0.0)
        a = np.where(inside[:, None], self._spline(tc, 2), 0.0)
        x[~inside] = self._end
        return Target(x, v, a)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions x_d at times ``t`` [s], shape (len(t), m)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        return self._spline(t)


def _power_basis(spline: ClampedCubic) -> np.ndarray:
    """A cubic spline's segments in the power basis, shape (segments, 3m, 4): rows x (m), ẋ (m), ẍ (m), columns the
    coefficients of τ³, τ², τ, 1 (τ = t − t_s): evaluated by hand at one time (:func:`_power_basis_at`), a few µs
    cheaper per control step than three spline calls."""
    c = spline.c  # (4, segments, m), coefficient i of (t - t_s)^(3 - i)
    m = c.shape[2]
    poly = np.zeros((c.shape[1], 3 * m, 4))
    poly[:, :m, :] = c.transpose(1, 2, 0)
    poly[:, m : 2 * m, 1:] = (c[:3] * np.array([3.0, 2.0, 1.0])[:, None, None]).transpose(1, 2, 0)
    poly[:, 2 * m :, 2:] = (c[:2] * np.array([6.0, 2.0])[:, None, None]).transpose(1, 2, 0)
    return poly


def _power_basis_at(poly: np.ndarray, segment: float, t: float) -> np.ndarray:
    """(x, ẋ, ẍ) stacked (3m,) at time ``t`` [s] before the end (from 0 when earlier), uniform knots ``segment``
    [s] apart."""
    t = max(t, 0.0)
    s = min(int(t / segment), poly.shape[0] - 1)
    tau = t - s * segment
    return poly[s] @ np.array([tau * tau * tau, tau * tau, tau, 1.0])


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]×, shape (..., 3, 3)."""
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


def _left_jacobian_coefficients(theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """a = (1 − cos θ)/θ², b = (θ − sin θ)/θ³ and a'(θ)/θ, b'(θ)/θ, with series below θ = 0.1 (shape of θ)."""
    small = theta < 0.1
    t = np.where(small, 1.0, theta)  # placeholder where the series is used
    t2 = theta * theta
    a = np.where(small, 1 / 2 - t2 / 24 + t2**2 / 720 - t2**3 / 40320, (1 - np.cos(t)) / t**2)
    b = np.where(small, 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880, (t - np.sin(t)) / t**3)
    da = np.where(small, -1 / 12 + t2 / 180 - t2**2 / 6720 + t2**3 / 453600,
                  (t * np.sin(t) - 2 * (1 - np.cos(t))) / t**4)  # fmt: skip
    db = np.where(small, -1 / 60 + t2 / 1260 - t2**2 / 60480 + t2**3 / 4989600,
                  (1 - np.cos(t)) / t**4 - 3 * (t - np.sin(t)) / t**5)  # fmt: skip
    return a, b, da, db


def _coefficients(theta: float) -> tuple[float, float, float, float]:
    """:func:`_left_jacobian_coefficients` of one angle θ [rad] (floats: a controller step's one time)."""
    t2 = theta * theta
    if theta < 0.1:
        return (1 / 2 - t2 / 24 + t2**2 / 720 - t2**3 / 40320, 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880,
                -1 / 12 + t2 / 180 - t2**2 / 6720 + t2**3 / 453600,
                -1 / 60 + t2 / 1260 - t2**2 / 60480 + t2**3 / 4989600)  # fmt: skip
    c, s = math.cos(theta), math.sin(theta)
    return ((1 - c) / theta**2, (theta - s) / theta**3, (theta * s - 2 * (1 - c)) / theta**4,
            (1 - c) / theta**4 - 3 * (theta - s) / theta**5)  # fmt: skip


def _left_jacobian_and_rate_at(phi: np.ndarray, dphi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`left_jacobian_and_rate` at one φ, φ̇ (3,), shaped (1, 3, 3) each."""
    (x, y, z), (u, v, w) = phi.tolist(), dphi.tolist()
    a, b, da, db = _coefficients(math.sqrt(x * x + y * y + z * z))
    S = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    dS = np.array([[0.0, -w, v], [w, 0.0, -u], [-v, u, 0.0]])
    S2, rate = S @ S, x * u + y * v + z * w
    Jl = np.eye(3) + a * S + b * S2
    dJl = (da * rate) * S + a * dS + (db * rate) * S2 + b * (dS @ S + S @ dS)
    return Jl[None], dJl[None]


def left_jacobian_and_rate(phi: np.ndarray, dphi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J_l(φ) = I + a[φ]× + b[φ]×² and its time derivative along φ̇, for stacked φ, φ̇ of shape (n, 3)."""
    if phi.shape[0] == 1:  # one time (a controller's step): floats and 3 × 3 products, ~5× faster
        return _left_jacobian_and_rate_at(phi[0], dphi[0])
    theta = np.linalg.norm(phi, axis=-1)
    a, b, da, db = _left_jacobian_coefficients(theta)
    S, dS = _skew(phi), _skew(dphi)
    S2 = S @ S
    rate = np.einsum("...i,...i->...", phi, dphi)  # θ θ̇
    eye = np.eye(3)
    Jl = eye + a[..., None, None] * S + b[..., None, None] * S2
    dJl = ((da * rate)[..., None, None] * S + a[..., None, None] * dS + (db * rate)[..., None, None] * S2
           + b[..., None, None] * (dS @ S + S @ dS))  # fmt: skip
    return Jl, dJl


def _unwrap(phi: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Of the rotation vectors (θ + 2πk) u equivalent to ``phi`` = θ u (exp of each is the same rotation), the one
    nearest ``previous``: consecutive waypoints are joined the short way, and a path may turn by more than π."""
    theta = float(np.linalg.norm(phi))
    if theta < 1e-12:
        axis = previous / np.linalg.norm(previous) if np.linalg.norm(previous) > 1e-12 else np.array([0.0, 0.0, 1.0])
    else:
        axis = phi / theta
    candidates = [(theta + 2.0 * np.pi * k) * axis for k in range(-3, 4)]
    return min(candidates, key=lambda c: float(np.linalg.norm(c - previous)))


class OrientationPath:
    """Orientations through ``rotations`` at uniform knot times over ``duration``, starting at ``start``.

    Args:
        start: orientation at t = 0 (the task frame's at q0), world frame, shape (3, 3).
        rotations: one orientation per waypoint, world frame, shape (k, 3, 3); each is reached from the one before
            by the shorter rotation.
        duration: time to reach the last one [s].
    """

    def __init__(self, start: np.ndarray, rotations: np.ndarray, duration: float) -> None:
        self.start = np.asarray(start, dtype=float)
        rotations = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        phis = [np.zeros(3)]
        for R in rotations:
            phis.append(_unwrap(pin.log3(self.start.T @ R), phis[-1]))
        self.duration = float(duration)
        self.knots = np.linspace(0.0, self.duration, len(phis))
        self.phis = np.array(phis)
        self._spline = ClampedCubic(self.knots, self.phis)
        self.end = self.start @ pin.exp3(self.phis[-1])
        self._poly = _power_basis(self._spline)
        self._segment = self.duration / (len(phis) - 1)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`evaluate` at one time ``t`` [s] (floats and 3 × 3 products, what a controller's step asks for):
        R_d (3, 3), ω_d [rad/s] (3,), ω̇_d [rad/s²] (3,), world frame; held at the end after ``duration``."""
        if t >= self.duration:
            return self.end.copy(), np.zeros(3), np.zeros(3)
        out = _power_basis_at(self._poly, self._segment, t)
        phi, dphi, ddphi = out[:3], out[3:6], out[6:]
        Jl, dJl = _left_jacobian_and_rate_at(phi, dphi)
        return (self.start @ pin.exp3(phi), self.start @ (Jl[0] @ dphi),
                self.start @ (dJl[0] @ dphi + Jl[0] @ ddphi))  # fmt: skip

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R_d (n, 3, 3), ω_d [rad/s] (n, 3), ω̇_d [rad/s²] (n, 3)) at every time of ``t`` [s], world frame."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = (t < self.duration)[:, None]
        tc = np.clip(t, 0.0, self.duration)
        phi = self._spline(tc)
        dphi = np.where(inside, self._spline(tc, 1), 0.0)
        ddphi = np.where(inside, self._spline(tc, 2), 0.0)
        R = np.array([self.start @ pin.exp3(p) for p in phi])
        Jl, dJl = left_jacobian_and_rate(phi, dphi)
        omega = np.einsum("ij,njk,nk->ni", self.start, Jl, dphi)
        domega = np.einsum("ij,njk,nk->ni", self.start, dJl, dphi) + np.einsum("ij,njk,nk->ni", self.start, Jl,
                                                                              ddphi)  # fmt: skip
        return R, omega, domega


class PoseTrajectory:
    """The reference of a pose task: a :class:`SplinePath` of positions and an :class:`OrientationPath`."""

    def __init__(self, position: SplinePath, orientation: OrientationPath) -> None:
        self.position = position
        self.orientation = orientation
        self.duration = position.duration

    def __call__(self, t: float) -> Target:
        """The target at time ``t`` [s]: x_d [m] (3,), (ẋ_d, ω_d) (6,), (ẍ_d, ω̇_d) (6,) and R_d (3, 3)."""
        p = self.position(t)
        R, w, dw = self.orientation.at(t)
        return Target(p.x, np.concatenate([p.dx, w]), np.concatenate([p.ddx, dw]), R)

    def evaluate(self, t: np.ndarray) -> Target:
        """The target at every time of ``t``: fields of shape (n, 3), (n, 6), (n, 6) and (n, 3, 3)."""
        p = self.position.evaluate(t)
        R, w, dw = self.orientation.evaluate(t)
        return Target(p.x, np.hstack([p.dx, w]), np.hstack([p.ddx, dw]), R)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions x_d at times ``t`` [s], shape (len(t), 3)."""
        return self.position.sample(t)
