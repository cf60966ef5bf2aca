"""How an obstacle moves: its pose and twist at time t, known to the controller every step (the "sensor").

A motion displaces the obstacle's centre from its scenario ``position`` and may turn it about that centre at a
constant world-frame ``angular_velocity`` [rad/s]; before ``start`` and after ``stop`` [s] it holds its pose (the
twist is then zero). :data:`MOTIONS` is the registry scenario files use (``[obstacles.motion] kind = "linear"``).

- ``linear``: the centre moves at a constant ``velocity`` [m/s].
- ``circle``: the centre turns about the line through ``center`` [m] along ``axis`` at ``angular_speed`` [rad/s]
  (right-handed about the axis).
- ``waypoints``: the centre follows ``points`` [m] at ``times`` [s] (from 0, increasing, relative to ``start``) along a
  clamped cubic spline (it starts and ends at rest), shifted so that the first point is the obstacle's
  ``position``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..linalg import ClampedCubic


class ObstacleState(NamedTuple):
    """An obstacle's pose and twist at one instant, world frame.

    Attributes:
        position: centre [m], shape (3,).
        rotation: orientation, shape (3, 3).
        velocity: the centre's velocity [m/s], shape (3,).
        angular_velocity: [rad/s], shape (3,).
        points: a point cloud's points as sensed, in its frame (position, rotation) [m], shape (N, 3); None: the
            obstacle's own points (and for every other shape).
        acceleration: the centre's acceleration [m/s²], shape (3,); None: unknown, taken as zero (the spin is
            constant: no angular acceleration).
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    points: np.ndarray | None = None
    acceleration: np.ndarray | None = None

    def point_velocity(self, points: np.ndarray) -> np.ndarray:
        """Velocity of world points fixed to the obstacle [m/s], shape (k, 3) (or (3,) for one point):
        v + ω × (p − c)."""
        d = np.asarray(points, dtype=float) - self.position
        wx, wy, wz = self.angular_velocity.tolist()
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        return self.velocity + np.stack((wy * z - wz * y, wz * x - wx * z, wx * y - wy * x), axis=-1)

    def point_acceleration(self, points: np.ndarray) -> np.ndarray:
        """Acceleration of world points fixed to the obstacle [m/s²], shape (k, 3): a + ω × (ω × (p − c)) (the spin
        constant; ``acceleration`` None counts as zero)."""
        d = np.asarray(points, dtype=float) - self.position
        w = self.angular_velocity
        a = np.zeros(3) if self.acceleration is None else self.acceleration
        return a + np.cross(w, np.cross(w, d))


class Motion(ABC):
    """A motion of an obstacle's centre (and a constant spin), active from ``start`` to ``stop`` [s]."""

    kind: str = ""

    def __init__(self, start: float = 0.0, stop: float = float("inf"), angular_velocity: Any = (0.0, 0.0, 0.0)) -> None:
        self.start = float(start)
        self.stop = float(stop)
        self.angular_velocity = np.asarray(angular_velocity, dtype=float)

    @abstractmethod
    def displacement(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """(displacement [m], velocity [m/s]) of the centre ``tau`` [s] after ``start``, shape (3,) each."""

    def acceleration(self, tau: float) -> np.ndarray:
        """The centre's acceleration [m/s²] ``tau`` [s] after ``start``, shape (3,) (zero: a constant velocity)."""
        return np.zeros(3)

    def state(self, t: float, position: np.ndarray, rotation: np.ndarray, acceleration: bool = False) -> ObstacleState:
        """The pose and twist at time ``t`` [s] of an obstacle at (``position``, ``rotation``) before it moves; with
        ``acceleration``, the centre's acceleration too (else None: a few µs the distances alone do not need)."""
        tau = min(max(t, self.start), self.stop) - self.start
        moving = self.start <= t < self.stop
        shift, velocity = self.displacement(tau)
        spin = self.angular_velocity
        R = pin.exp3(spin * tau) @ rotation if spin.any() else rotation  # ndarray.any: a third of np.any's cost
        if moving:
            return ObstacleState(position + shift, R, velocity, spin, None,
                                 self.acceleration(tau) if acceleration else None)  # fmt: skip
        zero = np.zeros(3)
        return ObstacleState(position + shift, R, zero, zero, None, zero)


class Linear(Motion):
    """The centre moves at a constant ``velocity`` [m/s]."""

    kind = "linear"

    def __init__(self, velocity: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.velocity = np.asarray(velocity, dtype=float)

    def displacement(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        return self.velocity * tau, self.velocity


class Circle(Motion):
    """The centre turns about the line through ``center`` along ``axis`` at ``angular_speed`` [rad/s]."""

    kind = "circle"

    def __init__(self, center: Any, axis: Any, angular_speed: float, origin: np.ndarray, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        axis = np.asarray(axis, dtype=float)
        if not np.linalg.norm(axis) > 1e-9:
            raise ConfigError("motion.axis", f"must be a non-zero vector, got {axis.tolist()}")
        self.center = np.asarray(center, dtype=float)
        self.omega = float(angular_speed) * axis / np.linalg.norm(axis)
        self.radius_vector = np.asarray(origin, dtype=float) - self.center

    def displacement(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        r = pin.exp3(self.omega * tau) @ self.radius_vector
        (w0, w1, w2), (r0, r1, r2) = self.omega.tolist(), r.tolist()
        # ω × r by hand: np.cross costs ~20 µs a call, the same products in floats ~1 µs (and the same bits)
        return r - self.radius_vector, np.array([w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0])

    def acceleration(self, tau: float) -> np.ndarray:
        """The centripetal acceleration ω × (ω × r) [m/s²]."""
        _, v = self.displacement(tau)
        (w0, w1, w2), (v0, v1, v2) = self.omega.tolist(), v.tolist()
        return np.array([w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0])


class Waypoints(Motion):
    """The centre through ``points`` [m] (world frame, the first the obstacle's position ``origin``) at ``times`` [s]
    (from ``start``) on a clamped cubic spline."""

    kind = "waypoints"

    def __init__(self, points: Any, times: Any, origin: np.ndarray, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        points = np.asarray(points, dtype=float)
        times = np.asarray(times, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
            raise ConfigError("motion.points", f"expected 2 or more [x, y, z] points [m], got shape {points.shape}")
        if times.shape != (len(points),):
            raise ConfigError("motion.times", f"expected one time per point ({len(points)}), got {times.size}")
        if times[0] != 0.0 or not np.all(np.diff(times) > 0.0):
            raise ConfigError("motion.times", f"must start at 0 and increase [s], got {times.tolist()}")
        self.origin = np.asarray(origin, dtype=float)
        if not np.allclose(points[0], self.origin, rtol=0.0, atol=1e-9):
            raise ConfigError("motion.points", f"the first point is where the obstacle starts: its position "
                              f"{self.origin.tolist()}, got {points[0].tolist()}")  # fmt: skip
        self.end = float(times[-1])
        self._spline = ClampedCubic(times, points - points[0])

    def displacement(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        tau = min(tau, self.end)
        velocity = self._spline(tau, 1) if tau < self.end else np.zeros(3)
        return np.asarray(self._spline(tau)), np.asarray(velocity)

    def acceleration(self, tau: float) -> np.ndarray:
        """The spline's second derivative [m/s²] (zero once it has ended)."""
        return np.asarray(self._spline(tau, 2)) if tau < self.end else np.zeros(3)


#: motion kinds by scenario name
MOTIONS: dict[str, type[Motion]] = {cls.kind: cls for cls in (Linear, Circle, Waypoints)}

#: the fields of an ``[obstacles.motion]`` table: name -> (kind, unit, description)
MOTION_FIELDS: dict[str, tuple[str, str, str]] = {
    "kind": ("str", "", "linear | circle | waypoints"),
    "velocity": ("vector", "m/s", "linear: velocity of the centre"),
    "center": ("vector", "m", "circle: a point of the axis"),
    "axis": ("vector", "-", "circle: direction of the axis (right-handed)"),
    "angular_speed": ("number", "rad/s", "circle: speed about the axis"),
    "points": ("matrix", "m", "waypoints: the centre's points (world), the first its position"),
    "times": ("vector", "s", "waypoints: a time per point, from 0, increasing"),
    "start": ("number", "s", "time the motion starts"),
    "stop": ("number", "s", "time the motion stops (the obstacle then holds its pose)"),
    "angular_velocity": ("vector", "rad/s", "constant spin about the centre, world frame"),
}

_NEEDS = {"linear": ("velocity",), "circle": ("center", "axis", "angular_speed"), "waypoints": ("points", "times")}


def make_motion(values: Mapping[str, Any], origin: np.ndarray, where: str) -> Motion:
    """A motion from a validated ``[obstacles.motion]`` table (unset fields None) for an obstacle at ``origin``."""
    kind = values.get("kind")
    if kind not in MOTIONS:
        raise ConfigError(f"{where}.kind", f"unknown motion {kind!r}; allowed: {', '.join(MOTIONS)}")
    for key in _NEEDS[kind]:
        if values.get(key) is None:
            raise ConfigError(f"{where}.{key}", f"required for motion {kind!r} (needs {', '.join(_NEEDS[kind])})")
    for key, value in values.items():
        if value is not None and key not in ("kind", "start", "stop", "angular_velocity", *_NEEDS[kind]):
            raise ConfigError(f"{where}.{key}", f"not used by motion {kind!r} (it takes {', '.join(_NEEDS[kind])}, "
                              "start, stop, angular_velocity)")  # fmt: skip
    start = float(values.get("start") or 0.0)
    stop = float("inf") if values.get("stop") is None else float(values["stop"])
    if stop <= start:
        raise ConfigError(f"{where}.stop", f"must be after start ({start:g} s), got {stop:g} s")
    spin = values.get("angular_velocity") or (0.0, 0.0, 0.0)
    specific: dict[str, Any] = {key: values[key] for key in _NEEDS[kind]}
    if kind in ("circle", "waypoints"):
        specific["origin"] = origin
    try:
        return MOTIONS[kind](**specific, start=start, stop=stop, angular_velocity=spin)
    except ConfigError as exc:  # re-anchor on the scenario's field
        raise ConfigError(f"{where}.{exc.field.split('.')[-1]}", str(exc).split(": ", 1)[1]) from None
