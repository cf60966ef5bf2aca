"""The result of a simulation: one row per control step, and the metrics computed from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: arrays of a :class:`Result`, their per-row shape and unit; nv joints, m task rows, p position rows of the task,
#: o = 3 orientation rows (pose tasks; 0 otherwise), K the most critical points of a step (the log of a step's
#: critical points: ``critical_pairs`` their pairs' indices in ``meta["pairs"]``, −1 past the step's k, and
#: ``critical_distances`` their distances, NaN past k; it does not grow with the number of pairs), C the plant's
#: contact pairs (0 without contact: ``contact_force`` is each one's normal force, ``penetration`` the deepest, at each
#: step's start). Besides these,
#: each controller term has its own array: ``tau_o_<name>`` (nv,) [N m] for a torque term (before N̄ᵀ) and
#: ``phi_dot_<name>`` (nv,) [rad/s] for a null-space term (:data:`TERM_ARRAYS`).
ARRAYS: dict[str, tuple[str, str]] = {
    "t": ("()", "s"),
    "q": ("(nv,)", "rad"),
    "dq": ("(nv,)", "rad/s"),
    "tau": ("(nv,)", "N m"),
    "tau_task": ("(nv,)", "N m"),
    "tau_null": ("(nv,)", "N m"),
    "tau_obstacle": ("(nv,)", "N m"),
    "tau_bias": ("(nv,)", "N m"),
    "x": ("(p,)", "m"),
    "xd": ("(p,)", "m"),
    "xd_dot": ("(m,)", "m/s, rad/s"),
    "xd_ddot": ("(m,)", "m/s^2, rad/s^2"),
    "orientation_error": ("(o,)", "rad"),
    "clearance": ("()", "m"),
    "self_clearance": ("()", "m"),
    "critical_pairs": ("(K,)", "-"),
    "critical_distances": ("(K,)", "m"),
    "manipulability": ("()", "-"),
    "n_critical": ("()", "-"),  # robot–obstacle critical points
    "n_self_critical": ("()", "-"),
    "max_force": ("()", "N"),
    "max_avoid_speed": ("()", "m/s"),
    "min_singular_value": ("()", "-"),
    "task_damped": ("()", "-"),
    "phi_dot": ("(nv,)", "rad/s"),
    "null_velocity_error": ("(nv,)", "rad/s"),
    "kinetic_energy": ("()", "J"),
    "sensed_clearance": ("()", "m"),
    "contact_force": ("(C,)", "N"),
    "penetration": ("()", "m"),
}

#: per-term arrays: prefix -> (shape, unit) (the term's name follows the prefix)
TERM_ARRAYS: dict[str, tuple[str, str]] = {"tau_o_": ("(nv,)", "N m"), "phi_dot_": ("(nv,)", "rad/s")}


def _rms_near(en_dot: np.ndarray, n_critical: np.ndarray) -> float | None:
    """RMS of ‖ė_n‖ over the steps with critical points (all steps if there are none) [rad/s]."""
    if not en_dot.size:
        return None
    near = n_critical > 0
    rows = en_dot[near] if np.any(near) else en_dot
    return float(np.sqrt(np.mean(np.sum(rows**2, axis=1))))


def _finite_min(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def _limit_metrics(a: dict[str, np.ndarray], meta: dict[str, Any]) -> dict[str, Any]:
    """Joint position, velocity and effort figures against the robot's limits (None when a limit is unknown)."""
    out: dict[str, Any] = dict.fromkeys(("max_joint_limit_violation_rad", "min_joint_limit_margin_rad",
                                         "max_velocity_ratio", "max_effort_ratio"))  # fmt: skip
    out["saturated_steps"] = 0
    q, dq, tau = a["q"], a["dq"], a["tau"]
    if not q.shape[0]:
        return out
    if meta.get("lower") is not None:
        lower, upper = np.asarray(meta["lower"]), np.asarray(meta["upper"])
        margin = np.minimum(q - lower, upper - q)  # negative outside the limits
        out["min_joint_limit_margin_rad"] = float(margin.min())
        out["max_joint_limit_violation_rad"] = float(max(-margin.min(), 0.0))
    if meta.get("velocity_limit") is not None:
        vmax = np.asarray(meta["velocity_limit"])
        with np.errstate(divide="ignore"):
            out["max_velocity_ratio"] = float(np.max(np.abs(dq) / np.where(vmax > 0, vmax, np.inf)))
    if meta.get("effort_limit") is not None:
        tmax = np.asarray(meta["effort_limit"])
        ratio = np.abs(tau) / np.where(tmax > 0, tmax, np.inf)
        out["max_effort_ratio"] = float(np.max(ratio))
        if meta.get("saturate"):  # steps at which the plant saturated some joint's torque
            out["saturated_steps"] = int(np.count_nonzero(np.any(ratio > 1.0, axis=1)))
    return out


def _contact_metrics(a: dict[str, np.ndarray], dt: float) -> dict[str, Any]:
    """Peak normal force [N], impulse ∫Σf_n dt [N s] and deepest penetration [m] of the plant's contacts."""
    forces = a["contact_force"]
    if not forces.size:
        return {"max_contact_force_N": 0.0, "contact_impulse_Ns": 0.0, "max_penetration_m": 0.0}
    return {
        "max_contact_force_N": float(np.max(forces)),
        "contact_impulse_Ns": float(np.sum(forces) * dt),
        "max_penetration_m": float(np.max(a["penetration"])),
    }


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
        orientation = np.degrees(np.linalg.norm(a["orientation_error"], axis=1)) if a["orientation_error"].shape[1] \
            else np.zeros(0)  # fmt: skip

        def fmax(v: np.ndarray) -> float | None:
            return float(np.max(v)) if v.size else None

        metrics = {
            "scenario": meta.get("scenario"),
            "strategy": meta.get("strategy"),
            "status": meta.get("status", "ok"),
            "error": meta.get("error"),
            "steps": steps,
            "dt_s": float(meta["dt_s"]),
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            "realtime_factor": sim_time / wall if wall > 0 else None,
            "robot": meta.get("robot"),
            "task": meta.get("task"),
            "min_clearance_m": float(finite_clear.min()) if finite_clear.size else None,
            "min_self_clearance_m": _finite_min(a["self_clearance"]),
            "self_contact_steps": int(np.count_nonzero(a["self_clearance"] < 0.0)),
            "self_proximity_steps": int(np.count_nonzero(a["n_self_critical"] > 0)),
            "contact_steps": int(np.count_nonzero(clearance < 0.0)),
            "proximity_steps": int(np.count_nonzero(a["n_critical"] > 0)),
            "max_tracking_error_m": fmax(err),
            "rms_tracking_error_m": float(np.sqrt(np.mean(err**2))) if steps else None,
            "final_tracking_error_m": float(err[-1]) if steps else None,
            "max_orientation_error_deg": fmax(orientation) if orientation.size else None,
            "rms_orientation_error_deg": float(np.sqrt(np.mean(orientation**2))) if orientation.size else None,
            "final_orientation_error_deg": float(orientation[-1]) if orientation.size else None,
            "mean_manipulability": float(np.mean(a["manipulability"])) if steps else None,
            "min_manipulability": float(np.min(a["manipulability"])) if steps else None,
            "max_abs_torque_Nm": fmax(np.abs(a["tau"])),
            "max_joint_speed_rad_s": fmax(np.abs(a["dq"])),
            "max_joint_displacement_rad": fmax(np.linalg.norm(a["q"] - a["q"][0], axis=1)) if steps else None,
            "max_force_N": fmax(a["max_force"]),
            "max_avoid_speed_m_s": fmax(a["max_avoid_speed"]),
            "min_singular_value": _finite_min(a["min_singular_value"]),
            "oscillation_index_per_s": oscillation_index(a["clearance"], a["n_critical"], float(meta["dt_s"])),
            "rms_null_velocity_error_rad_s": _rms_near(a["null_velocity_error"], a["n_critical"]),
            "Kprox_m": meta.get("Kprox_m"),
            **_limit_metrics(a, meta),
            "task_damped_steps": int(np.count_nonzero(a["task_damped"] > 0)),
            **_contact_metrics(a, float(meta["dt_s"])),
        }
        for name in meta.get("terms", ()):
            for prefix, unit in (("tau_o_", "Nm"), ("phi_dot_", "rad_s")):
                values = a.get(prefix + name)
                if values is not None:
                    norm = np.linalg.norm(values, axis=1) if values.size else values[:, 0]
                    metrics[f"max_norm_{prefix}{name}_{unit}"] = fmax(norm)
        return metrics

    def save_npz(self, path: str | Path) -> None:
        """Write every array (and the pair names) to a compressed ``.npz``."""
        pairs = np.array([f"{first}|{second}" for first, second in self.meta.get("pairs", ())], dtype=str)
        kinds = np.array(self.meta.get("pair_kinds", ()), dtype=str)
        np.savez_compressed(path, pairs=pairs, pair_kinds=kinds, **self.arrays)  # type: ignore[arg-type]
