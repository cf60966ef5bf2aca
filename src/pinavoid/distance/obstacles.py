"""Obstacles: coal shapes fixed in the world frame."""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError

#: Obstacle shapes and the size fields each one needs.
SHAPE_FIELDS: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
}


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle.

    Attributes:
        name: unique name.
        shape: ``sphere`` | ``box`` | ``cylinder`` | ``capsule``.
        position: centre in the world frame [m], shape (3,).
        rpy: roll-pitch-yaw of the shape in the world frame [rad], shape (3,); cylinder/capsule axes are local z.
        radius: sphere, cylinder or capsule radius [m].
        length: cylinder length or capsule segment length (full, between the centres of its caps) [m].
        size: box edge lengths along its local x, y, z [m], shape (3,).
    """

    name: str
    shape: str
    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float | None = None
    length: float | None = None
    size: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.shape not in SHAPE_FIELDS:
            raise ConfigError(
                f"obstacle {self.name}.shape", f"unknown shape {self.shape!r}; allowed: {', '.join(SHAPE_FIELDS)}"
            )
        for key in SHAPE_FIELDS[self.shape]:
            value = getattr(self, key)
            values = value if key == "size" else (value,)
            if value is None or not all(v is not None and float(v) > 0.0 for v in values):
                raise ConfigError(
                    f"obstacle {self.name}.{key}", f"shape {self.shape!r} needs {key} > 0 [m], got {value!r}"
                )

    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape, centred at its local origin."""
        r, length = float(self.radius or 0.0), float(self.length or 0.0)
        if self.shape == "sphere":
            return coal.Sphere(r)
        if self.shape == "box":
            return coal.Box(*map(float, self.size or (0.0, 0.0, 0.0)))
        if self.shape == "cylinder":
            return coal.Cylinder(r, length)
        return coal.Capsule(r, length)

    def placement(self) -> pin.SE3:
        """Pose of the shape in the world frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*map(float, self.rpy)), np.asarray(self.position, dtype=float))
