"""The result of a simulation: one row per control step, and the metrics computed from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: arrays of a :class:`Result`, their per-row shape (in terms of nv, m = task rows, P = link–obstacle pairs)
#: and unit
ARRAYS: dict[str, tuple[str, str]] = {
    "t": ("()", "s"),
    "q": ("(nv,)", "rad"),
    "dq": ("(nv,)", "rad/s"),
    "tau": ("(nv,)", "N m"),
    "tau_task": ("(nv,)", "N m"),
    "tau_null": ("(nv,)", "N m"),
    "tau_obstacle": ("(nv,)", "N m"),
    "tau_bias": ("(nv,)", "N m"),
    "x": ("(m,)", "m"),
    "xd": ("(m,)", "m"),
    "xd_dot": ("(m,)", "m/s"),
    "xd_ddot": ("(m,)", "m/s^2"),
    "clearance": ("()", "m"),
    "distances": ("(P,)", "m"),
    "manipulability": ("()", "-"),
    "n_critical": ("()", "-"),
    "max_force": ("()", "N"),
    "max_avoid_speed": ("()", "m/s"),
    "min_singular_value": ("()", "-"),
    "phi_dot": ("(nv,)", "rad/s"),
    "null_velocity_error": ("(nv,)", "rad/s"),
    "kinetic_energy": ("()", "J"),
}


def _rms_near(en_dot: np.ndarray, n_critical: np.ndarray) -> float | None:
    """RMS of ‖ė_n‖ over the steps with critical points (all steps if there are none) [rad/s]."""
    if not en_dot.size:
        return None
    near = n_critical > 0
    rows = en_dot[near] if np.any(near) else en_dot
    return float(np.sqrt(np.mean(np.sum(rows**2, axis=1))))


def _nanmin(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def oscillation_index(clearance: np.ndarray, n_critical: np.ndarray, dt: float, hysteresis: float = 1e-3) -> float:
    """Chattering near obstacles: reversals of the clearance per second of proximity [1/s].

    Over each stretch of steps with at least one critical point, a peak–valley counter with ``hysteresis`` [m]
    counts the reversals of the clearance (so ripple below 1 mm does not count); the total is divided by the time
    spent in proximity. A clean approach-and-retreat is one reversal per stretch (≈ 1/s or less); chattering in a
    narrow passage gives many.
    """
    near = np.flatnonzero(n_critical > 0)
    if near.size == 0:
        return 0.0
    reversals = 0
    for stretch in np.split(near, np.flatnonzero(np.diff(near) > 1) + 1):
        signal = clearance[stretch]
        direction, extreme = 0, float(signal[0])
        for value in signal[1:].tolist():
            if direction == 0:
                if abs(value - extreme) > hysteresis:
                    direction, extreme = (1 if value > extreme else -1), value
            elif direction * (value - extreme) > 0:
                extreme = value
            elif abs(value - extreme) > hysteresis:
                reversals += 1
                direction, extreme = -direction, value
    return reversals / (near.size * dt)


@dataclass
class Result:
    """Arrays of a run, one row per control step (row k: the state at t_k and the torque held over
    [t_k, t_k + dt)); see :data:`ARRAYS` for shapes and units.

    Attributes:
        arrays: name -> array with the run's rows.
        meta: scenario name, strategy, dt, pairs, wall time, status and any error message.
    """

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def steps(self) -> int:
        return int(self.arrays["t"].shape[0])

    @property
    def tracking_error(self) -> np.ndarray:
        """‖x_d − x‖ per step [m]."""
        return np.linalg.norm(self.arrays["xd"] - self.arrays["x"], axis=1)

    def metrics(self) -> dict[str, Any]:
        """Summary figures of the run (the content of ``metrics.json``)."""
        a, meta = self.arrays, self.meta
        steps = self.steps
        err = self.tracking_error
        wall = float(meta.get("wall_time_s", float("nan")))
        sim_time = steps * float(meta["dt_s"])
        clearance = a["clearance"]
        finite_clear = clearance[np.isfinite(clearance)]

        def fmax(v: np.ndarray) -> float | None:
            return float(np.max(v)) if v.size else None

        return {
            "scenario": meta.get("scenario"),
            "strategy": meta.get("strategy"),
            "status": meta.get("status", "ok"),
            "error": meta.get("error"),
            "steps": steps,
            "dt_s": float(meta["dt_s"]),
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            "realtime_factor": sim_time / wall if wall > 0 else None,
            "min_clearance_m": float(finite_clear.min()) if finite_clear.size else None,
            "contact_steps": int(np.count_nonzero(clearance < 0.0)),
            "proximity_steps": int(np.count_nonzero(a["n_critical"] > 0)),
            "max_tracking_error_m": fmax(err),
            "rms_tracking_error_m": float(np.sqrt(np.mean(err**2))) if steps else None,
            "final_tracking_error_m": float(err[-1]) if steps else None,
            "mean_manipulability": float(np.mean(a["manipulability"])) if steps else None,
            "min_manipulability": float(np.min(a["manipulability"])) if steps else None,
            "max_abs_torque_Nm": fmax(np.abs(a["tau"])),
            "max_joint_speed_rad_s": fmax(np.abs(a["dq"])),
            "max_force_N": fmax(a["max_force"]),
            "max_avoid_speed_m_s": fmax(a["max_avoid_speed"]),
            "min_singular_value": _nanmin(a["min_singular_value"]),
            "oscillation_index_per_s": oscillation_index(a["clearance"], a["n_critical"], float(meta["dt_s"])),
            "rms_null_velocity_error_rad_s": _rms_near(a["null_velocity_error"], a["n_critical"]),
            "Kprox_m": meta.get("Kprox_m"),
        }

    def save_npz(self, path: str | Path) -> None:
        """Write every array (and the pair names) to a compressed ``.npz``."""
        pairs = np.array([f"{link}|{obstacle}" for link, obstacle in self.meta.get("pairs", ())], dtype=str)
        np.savez_compressed(path, pairs=pairs, **self.arrays)  # type: ignore[arg-type]
