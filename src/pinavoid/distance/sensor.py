"""What the controller senses of the obstacles: measured, not true.

A :class:`Sensor` samples the obstacles' poses and twists at ``rate`` [Hz], delivers each sample ``latency`` [s]
later and adds Gaussian noise of standard deviation ``noise`` [m] to the positions (one draw per sample and obstacle,
from a seeded generator, so a run is reproducible) and, for a point cloud, to each of its points instead (one draw
per sample and point, as a depth camera's pixels; the cloud's pose is then not perturbed; each new sample of a cloud
is clustered anew, ~15 ms for 10,000 points, so a noisy cloud wants a camera-like ``rate``). The plant and the
metrics use the true world. A perfect sensor (rate 0 = every step, no latency, no noise) gives the true states.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .motion import ObstacleState
from .shapes import Obstacle, Points


class Sensor:
    """Obstacle states as measured.

    Args:
        obstacles: the true obstacles.
        rate: samples per second [Hz] (0: a fresh sample at every call).
        latency: delay of a sample [s].
        noise: standard deviation of the position noise [m].
        seed: seed of the noise.
    """

    def __init__(self, obstacles: Sequence[Obstacle], rate: float = 0.0, latency: float = 0.0, noise: float = 0.0,
                 seed: int = 0) -> None:  # fmt: skip
        self.obstacles = tuple(obstacles)
        self.rate = float(rate)
        self.latency = float(latency)
        self.noise = float(noise)
        self.seed = int(seed)
        self._cache: dict[int, list[ObstacleState]] = {}

    @property
    def perfect(self) -> bool:
        return self.rate == 0.0 and self.latency == 0.0 and self.noise == 0.0

    def sample_time(self, t: float) -> float:
        """The time [s] of the sample the controller has at ``t`` [s] (never before 0)."""
        seen = t - self.latency
        if self.rate > 0.0:
            seen = math.floor(seen * self.rate + 1e-9) / self.rate
        return max(seen, 0.0)

    def measure(self, t: float) -> list[ObstacleState]:
        """The obstacles' states as the controller has them at ``t`` [s], in obstacle order."""
        when = self.sample_time(t)
        key = round(when * 1e9)
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        states = [obstacle.state(when) for obstacle in self.obstacles]
        if self.noise > 0.0:
            rng = np.random.default_rng([self.seed, key])  # the same sample gets the same noise, whatever the order
            states = [s._replace(points=o.points + rng.normal(0.0, self.noise, o.points.shape)) if isinstance(o, Points)
                      else s._replace(position=s.position + rng.normal(0.0, self.noise, 3))
                      for o, s in zip(self.obstacles, states, strict=True)]  # fmt: skip
        self._cache = {key: states}
        return states
