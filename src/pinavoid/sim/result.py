"""The result of a simulation: one row per control step, and the metrics computed from it; a streamed run's log
on disk (:class:`StreamedLog`, :func:`load_result`)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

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

#: the arrays of a run with the safety filter (:mod:`pinavoid.safety`; ``tau`` is then the torque commanded):
#: ``tau_safety`` its correction τ − τ_nom, ``safety_rows`` how many constraint rows bind (0: the strategy's torque
#: unchanged), ``safety_slack`` the largest slack (0: no barrier or joint bound gave way), ``safety_barriers`` 1 for
#: each robot collision geometry (G of them, ``meta["geometries"]``) with a binding barrier row at the step, else 0
SAFETY_ARRAYS: dict[str, tuple[str, str]] = {
    "tau_safety": ("(nv,)", "N m"),
    "safety_rows": ("()", "-"),
    "safety_slack": ("()", "m/s^2, rad/s^2"),
    "safety_barriers": ("(G,)", "-"),
}

#: per-term arrays: prefix -> (shape, unit) (the term's name follows the prefix)
TERM_ARRAYS: dict[str, tuple[str, str]] = {"tau_o_": ("(nv,)", "N m"), "phi_dot_": ("(nv,)", "rad/s")}


def _ratio(values: np.ndarray, limit: Any) -> np.ndarray:
    """|values| / limit per joint (a limit of 0 or less: no limit, ratio 0)."""
    limit = np.asarray(limit, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(values) / np.where(limit > 0, limit, np.inf)


def _limit_metrics(a: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> dict[str, Any]:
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
        out["max_velocity_ratio"] = float(np.max(_ratio(dq, meta["velocity_limit"])))
    if meta.get("effort_limit") is not None:
        ratio = _ratio(tau, meta["effort_limit"])
        out["max_effort_ratio"] = float(np.max(ratio))
        if meta.get("saturate"):  # steps at which the plant saturated some joint's torque
            out["saturated_steps"] = int(np.count_nonzero(np.any(ratio > 1.0, axis=1)))
    return out


def limit_excursions(result: Result) -> list[str]:
    """Where a run left the robot's limits: for the joint position range, the speed and the commanded effort, the
    worst joint, by how much and when ("joint j6 0.221 rad past its lower limit at t = 1.234 s"), from every logged
    step (read in blocks); empty when it kept them. The limits are ``meta``'s (``lower``, ``upper``,
    ``velocity_limit``, ``effort_limit``)."""
    meta = result.meta
    names = meta.get("joint_names") or [f"joint {i}" for i in range(result.arrays["q"].shape[1])]
    worst: dict[str, tuple[float, int, float, str]] = {}  # kind -> (amount, joint, t, side)

    def keep(kind: str, amount: np.ndarray, t: np.ndarray, side: str) -> None:
        if amount.size:
            row, joint = np.unravel_index(int(np.argmax(amount)), amount.shape)
            value = float(amount[row, joint])
            if value > worst.get(kind, (0.0,))[0]:
                worst[kind] = (value, int(joint), float(t[row]), side)

    lower, upper = meta.get("lower"), meta.get("upper")
    vmax, tmax = meta.get("velocity_limit"), meta.get("effort_limit")
    for block in result.blocks(names=("t", "q", "dq", "tau")):
        t = block["t"]
        if lower is not None and upper is not None:
            keep("position", np.asarray(lower) - block["q"], t, "lower")
            keep("position", block["q"] - np.asarray(upper), t, "upper")
        if vmax is not None:
            keep("speed", _ratio(block["dq"], vmax) - 1.0, t, "")
        if tmax is not None:
            keep("effort", _ratio(block["tau"], tmax) - 1.0, t, "")
    out = []
    if "position" in worst:
        value, joint, when, side = worst["position"]
        out.append(f"{names[joint]} {value:.3g} rad past its {side} limit at t = {when:.3f} s")
    if "speed" in worst:
        value, joint, when, _ = worst["speed"]
        out.append(f"{names[joint]} at {value + 1.0:.2f}x its speed limit at t = {when:.3f} s")
    if "effort" in worst:
        value, joint, when, _ = worst["effort"]
        out.append(f"{names[joint]} commanded {value + 1.0:.2f}x its effort limit at t = {when:.3f} s")
    return out


def _row_squares(a: np.ndarray) -> np.ndarray:
    """Σ a[:, i]² per row of a (rows, c) array, its columns added in order: a row gives the same bits whatever the
    rows around it and the array's layout (NumPy's pairwise reductions do not promise that)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[1]):
        out += a[:, i] * a[:, i]
    return out


def _row_norm(a: np.ndarray) -> np.ndarray:
    """‖row‖ of a (rows, c) array (:func:`_row_squares`)."""
    return np.sqrt(_row_squares(a))


class _ExactSum:
    """A sum of floats to the last bit whatever blocks it is given in: :func:`math.fsum` of each block with the
    rounded total and the residual so far (the two floats hold the exact sum of everything added, to ~1e-32)."""

    __slots__ = ("residual", "value")

    def __init__(self) -> None:
        self.value = self.residual = 0.0

    def add(self, values: np.ndarray) -> None:
        if not values.size:
            return
        items = [self.value, self.residual, *values.ravel().tolist()]
        try:
            total = math.fsum(items)
        except (OverflowError, ValueError):  # an overflowing sum, or +inf and -inf: as NumPy would give it
            total = float(np.sum(values)) + self.value
        if math.isfinite(total):
            items.append(-total)
            self.residual = math.fsum(items)
        else:
            self.residual = 0.0
        self.value = total


def _max(old: float | None, new: float) -> float:
    """max(old, new) propagating NaN (as ``np.max`` of both blocks); old None: nothing yet."""
    return new if old is None or new != new or (old == old and new > old) else old


def _min(old: float | None, new: float) -> float:
    """min(old, new) propagating NaN (as ``np.min`` of both blocks)."""
    return new if old is None or new != new or (old == old and new < old) else old


class RunningMetrics:
    """The figures of :meth:`Result.metrics`, accumulated over consecutive blocks of a run's rows.

    A decimated or streamed run feeds it every step as it goes, so its metrics are those of every step whatever its
    log keeps; :meth:`Result.metrics` feeds it a result's own rows. The figures do not depend on how the rows are cut
    into blocks: minima, maxima and counts combine exactly, sums are exact (:class:`_ExactSum`), row norms add their
    columns in order and the oscillation counter carries its state over; a streamed run and the same run in memory
    give the same bits.

    Args:
        meta: the run's meta (``dt_s``, ``terms`` and the joint limits are read).
        template: the log's arrays, any number of rows: which arrays there are and their columns.
    """

    def __init__(self, meta: Mapping[str, Any], template: Mapping[str, np.ndarray], hysteresis: float = 1e-3) -> None:
        self.meta = meta
        self.dt = float(meta["dt_s"])
        self.hysteresis = hysteresis
        self.steps = 0
        self.orientation = template["orientation_error"].shape[1] > 0
        self.contact = template["contact_force"].shape[1] > 0
        self.safety = "tau_safety" in template
        units = (("tau_o_", "Nm"), ("phi_dot_", "rad_s"))
        self.terms = [(f"max_norm_{prefix}{name}_{unit}", prefix + name) for name in meta.get("terms", ())
                      for prefix, unit in units if prefix + name in template]  # fmt: skip
        self.high: dict[str, float] = {}  # maxima, NaN propagating
        self.low: dict[str, float] = {}  # minima, NaN propagating
        self.finite_low: dict[str, float] = {}  # minima of the finite values
        self.last: dict[str, float] = {}
        self.counts = dict.fromkeys(("self_contact", "self_proximity", "contact", "proximity", "task_damped",
                                     "saturated", "safety_active", "safety_infeasible"), 0)  # fmt: skip
        self.sums = {name: _ExactSum() for name in ("tracking", "orientation", "manipulability", "null_near",
                                                     "null_all", "impulse")}  # fmt: skip
        self.q0: np.ndarray | None = None
        # the clearance's peak-valley counter (:meth:`_oscillation`) across blocks
        self.reversals, self.direction, self.extreme, self.open = 0, 0, 0.0, False

    def _high(self, name: str, values: np.ndarray) -> None:
        self.high[name] = _max(self.high.get(name), float(np.max(values)))

    def _low(self, name: str, values: np.ndarray) -> None:
        self.low[name] = _min(self.low.get(name), float(np.min(values)))

    def _finite_low(self, name: str, values: np.ndarray) -> None:
        finite = values[np.isfinite(values)]
        if finite.size:
            old = self.finite_low.get(name)
            self.finite_low[name] = float(finite.min()) if old is None else min(old, float(finite.min()))

    def update(self, a: Mapping[str, np.ndarray]) -> None:
        """Add the next rows (every array of the log, the same rows)."""
        rows = a["t"].shape[0]
        if not rows:
            return
        err = _row_norm(a["xd"] - a["x"])
        self._high("tracking", err)
        self.sums["tracking"].add(err * err)
        self.last["tracking"] = float(err[-1])
        if self.orientation:
            degrees = np.degrees(_row_norm(a["orientation_error"]))
            self._high("orientation", degrees)
            self.sums["orientation"].add(degrees * degrees)
            self.last["orientation"] = float(degrees[-1])
        clearance, self_clearance, near = a["clearance"], a["self_clearance"], a["n_critical"] > 0
        self._finite_low("clearance", clearance)
        self._finite_low("self_clearance", self_clearance)
        counts = self.counts
        counts["self_contact"] += int(np.count_nonzero(self_clearance < 0.0))
        counts["self_proximity"] += int(np.count_nonzero(a["n_self_critical"] > 0))
        counts["contact"] += int(np.count_nonzero(clearance < 0.0))
        counts["proximity"] += int(np.count_nonzero(near))
        counts["task_damped"] += int(np.count_nonzero(a["task_damped"] > 0))
        self.sums["manipulability"].add(a["manipulability"])
        self._low("manipulability", a["manipulability"])
        self._high("torque", np.abs(a["tau"]))
        self._high("speed", np.abs(a["dq"]))
        if self.q0 is None:
            self.q0 = np.array(a["q"][0])
        self._high("displacement", _row_norm(a["q"] - self.q0))
        self._high("force", a["max_force"])
        self._high("avoid_speed", a["max_avoid_speed"])
        self._finite_low("singular", a["min_singular_value"])
        self._oscillation(clearance, near)
        squares = _row_squares(a["null_velocity_error"])
        self.sums["null_near"].add(squares[near])
        self.sums["null_all"].add(squares)
        limits = _limit_metrics(a, self.meta)
        if limits["min_joint_limit_margin_rad"] is not None:
            self.low["margin"] = _min(self.low.get("margin"), limits["min_joint_limit_margin_rad"])
        for key, name in (("max_velocity_ratio", "velocity"), ("max_effort_ratio", "effort")):
            if limits[key] is not None:
                self.high[name] = _max(self.high.get(name), limits[key])
        counts["saturated"] += limits["saturated_steps"]
        if self.contact:
            self._high("contact_force", a["contact_force"])
            self.sums["impulse"].add(a["contact_force"])
            self._high("penetration", a["penetration"])
        for key, name in self.terms:
            self._high(key, _row_norm(a[name]))
        if self.safety:
            counts["safety_active"] += int(np.count_nonzero(a["safety_rows"] > 0))
            counts["safety_infeasible"] += int(np.count_nonzero(a["safety_slack"] > 0))
            self._high("safety_correction", np.abs(a["tau_safety"]))
        self.steps += rows

    def _oscillation(self, clearance: np.ndarray, near: np.ndarray) -> None:
        """Chattering near obstacles, the ``oscillation_index_per_s`` metric: over each stretch of steps with at least
        one critical point, a peak–valley counter with ``hysteresis`` [m] counts the reversals of the clearance (so
        ripple below 1 mm does not count); the total is divided by the time spent in proximity. A clean
        approach-and-retreat is one reversal per stretch (≈ 1/s or less); chattering in a narrow passage gives many.
        These rows go on the last block's stretch when both touch."""
        index = np.flatnonzero(near)
        hysteresis = self.hysteresis
        for n, stretch in enumerate(np.split(index, np.flatnonzero(np.diff(index) > 1) + 1) if index.size else ()):
            signal = clearance[stretch].tolist()
            if not (n == 0 and stretch[0] == 0 and self.open):  # a new stretch (not the last block's going on)
                self.direction, self.extreme = 0, signal[0]
                signal = signal[1:]
            direction, extreme = self.direction, self.extreme
            for value in signal:
                if direction == 0:
                    if abs(value - extreme) > hysteresis:
                        direction, extreme = (1 if value > extreme else -1), value
                elif direction * (value - extreme) > 0:
                    extreme = value
                elif abs(value - extreme) > hysteresis:
                    self.reversals += 1
                    direction, extreme = -direction, value
            self.direction, self.extreme = direction, extreme
        self.open = bool(index.size and index[-1] == near.size - 1)

    def metrics(self, meta: Mapping[str, Any]) -> dict[str, Any]:
        """The figures of the rows added so far (the content of ``metrics.json``), with ``meta``'s status, wall
        time and names."""
        steps, high, low, finite_low, last, counts, sums = (self.steps, self.high, self.low, self.finite_low,
                                                            self.last, self.counts, self.sums)  # fmt: skip
        wall = meta.get("wall_time_s")
        wall = float("nan") if wall is None else float(wall)
        sim_time = steps * float(meta["dt_s"])
        orientation = self.orientation and steps > 0
        contact = self.contact and steps > 0
        proximity = counts["proximity"]
        margin = low.get("margin")
        if not steps:
            null_rms = None
        elif proximity:
            null_rms = math.sqrt(sums["null_near"].value / proximity)
        else:
            null_rms = math.sqrt(sums["null_all"].value / steps)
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
            "min_clearance_m": finite_low.get("clearance"),
            "min_self_clearance_m": finite_low.get("self_clearance"),
            "self_contact_steps": counts["self_contact"],
            "self_proximity_steps": counts["self_proximity"],
            "contact_steps": counts["contact"],
            "proximity_steps": proximity,
            "max_tracking_error_m": high.get("tracking"),
            "rms_tracking_error_m": math.sqrt(sums["tracking"].value / steps) if steps else None,
            "final_tracking_error_m": last.get("tracking"),
            "max_orientation_error_deg": high.get("orientation"),
            "rms_orientation_error_deg": math.sqrt(sums["orientation"].value / steps) if orientation else None,
            "final_orientation_error_deg": last.get("orientation"),
            "mean_manipulability": sums["manipulability"].value / steps if steps else None,
            "min_manipulability": low.get("manipulability"),
            "max_abs_torque_Nm": high.get("torque"),
            "max_joint_speed_rad_s": high.get("speed"),
            "max_joint_displacement_rad": high.get("displacement"),
            "max_force_N": high.get("force"),
            "max_avoid_speed_m_s": high.get("avoid_speed"),
            "min_singular_value": finite_low.get("singular"),
            "oscillation_index_per_s": self.reversals / (proximity * self.dt) if proximity else 0.0,
            "rms_null_velocity_error_rad_s": null_rms,
            "Kprox_m": meta.get("Kprox_m"),
            "max_joint_limit_violation_rad": None if margin is None else float(max(-margin, 0.0)),
            "min_joint_limit_margin_rad": margin,
            "max_velocity_ratio": high.get("velocity"),
            "max_effort_ratio": high.get("effort"),
            "saturated_steps": counts["saturated"],
            "task_damped_steps": counts["task_damped"],
            "max_contact_force_N": high["contact_force"] if contact else 0.0,
            "contact_impulse_Ns": sums["impulse"].value * self.dt if contact else 0.0,
            "max_penetration_m": high["penetration"] if contact else 0.0,
            # the safety filter's (None without it): steps with a constraint row binding, steps where a barrier or
            # a joint bound gave way (slack), the largest |τ − τ_nom| over joints and steps
            "safety_active_steps": counts["safety_active"] if self.safety else None,
            "safety_infeasible_steps": counts["safety_infeasible"] if self.safety else None,
            "max_abs_safety_correction_Nm": high.get("safety_correction", 0.0) if self.safety else None,
        }
        for key, _name in self.terms:
            metrics[key] = high.get(key)
        metrics["build"] = meta.get("build")  # where it was computed: pinavoid.provenance.build_info()
        return metrics


@dataclass
class Result:
    """Arrays of a run, one row per logged control step (row k: the state at t_k and the torque held over
    [t_k, t_k + dt); every step, or every ``meta["log_every"]``-th one); see :data:`ARRAYS` for shapes and units.

    Attributes:
        arrays: name -> array with the run's rows (read-only memory maps of the files of a streamed run).
        meta: scenario name, strategy, dt, pairs, wall time, status and any error message.
        summary: the metrics of every step, computed while the run went (a decimated or streamed run); None: they
            are computed from the rows.
        source: the folder of ``.npy`` files the arrays map (a streamed run's log, :func:`load_result`), else None.
    """

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] | None = None
    source: Path | None = None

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
        return _row_norm(self.arrays["xd"] - self.arrays["x"])

    def metrics(self) -> dict[str, Any]:
        """Summary figures of the run (the content of ``metrics.json``): :attr:`summary` when the run computed them
        over every step, else those of the rows (:class:`RunningMetrics`, block by block)."""
        if self.summary is not None:
            return dict(self.summary)
        running = RunningMetrics(self.meta, self.arrays)
        for block in self.blocks():
            running.update(block)
        return running.metrics(self.meta)

    def blocks(self, rows: int = 1 << 16, names: tuple[str, ...] | None = None) -> Iterator[dict[str, np.ndarray]]:
        """The arrays (or only ``names``) in consecutive blocks of ``rows`` rows. A streamed run's blocks are read
        from its files, so going through a multi-GB log holds one block in memory (not the pages of its maps)."""
        arrays = self.arrays if names is None else {name: self.arrays[name] for name in names}
        for start in range(0, self.steps, rows):
            stop = min(start + rows, self.steps)
            yield {name: self._rows(a, start, stop) for name, a in arrays.items()}

    def _rows(self, a: np.ndarray, start: int, stop: int) -> np.ndarray:
        if self.source is None or not isinstance(a, np.memmap) or a.filename is None:
            return a[start:stop]
        row = a.dtype.itemsize * math.prod(a.shape[1:])
        data = np.fromfile(a.filename, a.dtype, (stop - start) * math.prod(a.shape[1:]), offset=a.offset + start * row)
        return data.reshape((stop - start, *a.shape[1:]))

    def save_npz(self, path: str | Path) -> None:
        """Write every array (and the pair names, and the meta and :attr:`summary` as JSON) to a compressed
        ``.npz`` (:func:`load_result` reads it back)."""
        doc = {"format": LOG_FORMAT, "meta": self.meta, "metrics": self.summary}
        np.savez_compressed(path, **_npz_extras(doc), **self.arrays)  # type: ignore[arg-type]


#: version of the on-disk log (``meta.json`` of a streamed log, the ``meta`` member of ``trajectory.npz``)
LOG_FORMAT = 1
#: bytes of a streamed ``.npy`` file's header, rewritten in place as its rows grow (data 64-byte aligned)
_HEADER = 128


def _jsonable(value: Any) -> Any:
    """JSON for what :func:`json.dumps` does not know in a meta: arrays, NumPy scalars, paths."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _dumps(doc: Mapping[str, Any]) -> str:
    """``doc`` as JSON (non-finite floats as Python's NaN / Infinity: joint limits can be infinite)."""
    return json.dumps(doc, default=_jsonable)


def _npz_extras(doc: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The members of ``trajectory.npz`` besides the arrays: the pair names, their kinds and ``doc`` as JSON."""
    meta = doc["meta"]
    return {
        "pairs": np.array([f"{first}|{second}" for first, second in meta.get("pairs", ())], dtype=str),
        "pair_kinds": np.array(meta.get("pair_kinds", ()), dtype=str),
        "meta": np.array(_dumps({k: v for k, v in doc.items() if k != "arrays"})),
    }


def _npy_header(dtype: np.dtype, shape: tuple[int, ...]) -> bytes:
    """A ``.npy`` (version 1.0) header of exactly :data:`_HEADER` bytes."""
    text = f"{{'descr': {np.lib.format.dtype_to_descr(dtype)!r}, 'fortran_order': False, 'shape': {shape!r}, }}"
    size = _HEADER - 10
    if len(text) >= size:  # pragma: no cover - 2-D shapes of any plausible size fit
        raise ValueError(f"shape {shape} does not fit a {_HEADER}-byte header")
    return b"\x93NUMPY\x01\x00" + size.to_bytes(2, "little") + (text.ljust(size - 1) + "\n").encode("latin1")


class StreamedLog:
    """A run's log written to ``folder`` while the run goes: one ``<name>.npy`` per array, rows appended block by
    block, and ``meta.json`` (the run's meta, ``status = "running"`` until :meth:`finish`; then the final meta and the
    metrics of every step). Each file's header is rewritten after each block, so each file is at any time a valid
    ``.npy`` of the rows flushed (a killed run leaves a loadable log). The folder is created at the first block;
    the files of an earlier log in it are replaced, nothing else there is touched.

    Args:
        folder: where the files go.
        template: the log's arrays (any number of rows): their names, dtypes and columns.
        meta: the run's meta, written at the first block.
    """

    def __init__(self, folder: str | Path, template: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
        self.folder = Path(folder)
        self.columns = {name: (a.dtype, a.shape[1:]) for name, a in template.items()}
        self.meta = dict(meta)
        self.rows = 0
        self._files: dict[str, IO[bytes]] = {}

    def _open(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        old = self.folder / "meta.json"
        if old.is_file():  # an earlier log here: its own files go
            names = json.loads(old.read_text()).get("arrays", ())
            old.unlink()
            for name in names:
                (self.folder / f"{name}.npy").unlink(missing_ok=True)
        for name, (dtype, columns) in self.columns.items():
            f = (self.folder / f"{name}.npy").open("wb+")
            f.write(_npy_header(dtype, (0, *columns)))
            self._files[name] = f
        self._write_meta(self.meta | {"status": "running", "error": None}, None)

    def _write_meta(self, meta: Mapping[str, Any], metrics: Mapping[str, Any] | None) -> None:
        doc = {"format": LOG_FORMAT, "arrays": list(self.columns), "meta": meta, "metrics": metrics}
        tmp = self.folder / ".meta.json.tmp"
        tmp.write_text(_dumps(doc) + "\n")
        os.replace(tmp, self.folder / "meta.json")

    def append(self, block: Mapping[str, np.ndarray]) -> None:
        """Append ``block``'s rows (every array of the log, the same rows; a wider critical-point log widens its
        file, padded as the log is)."""
        if not self._files:
            self._open()
        rows = block["t"].shape[0]
        if not rows:
            return
        for name, a in block.items():
            dtype, columns = self.columns[name]
            if a.shape[1:] != columns:
                if a.shape[1] > columns[0]:
                    self._widen(name, a.shape[1])
                    dtype, columns = self.columns[name]
                else:  # narrower than the file: padded
                    wide = np.full((rows, *columns), empty_slot(dtype), dtype)
                    wide[:, : a.shape[1]] = a
                    a = wide
            f = self._files[name]
            f.seek(0, os.SEEK_END)
            f.write(np.ascontiguousarray(a, dtype).reshape(-1).view(np.uint8).data)  # one copy at most
        self.rows += rows
        for name, f in self._files.items():  # the data first, then the headers that count it
            dtype, columns = self.columns[name]
            f.seek(0)
            f.write(_npy_header(dtype, (self.rows, *columns)))
            f.flush()

    def _widen(self, name: str, width: int) -> None:
        """Rewrite ``<name>.npy`` with ``width`` columns (the old rows padded), through a temporary file."""
        dtype, (columns,) = self.columns[name]
        path = self.folder / f"{name}.npy"
        old = self._files[name]
        old.flush()
        tmp = path.with_name(f".{name}.npy.tmp")
        with tmp.open("wb") as out:
            out.write(_npy_header(dtype, (self.rows, width)))
            for start in range(0, self.rows, 1 << 16):
                stop = min(start + (1 << 16), self.rows)
                old.seek(_HEADER + start * columns * dtype.itemsize)
                rows = np.frombuffer(old.read((stop - start) * columns * dtype.itemsize), dtype)
                wide = np.full((stop - start, width), empty_slot(dtype), dtype)
                wide[:, :columns] = rows.reshape(stop - start, columns)
                out.write(wide.tobytes())
        old.close()
        os.replace(tmp, path)
        self._files[name] = path.open("rb+")
        self.columns[name] = (dtype, (width,))

    def close(self) -> None:
        """Close the files (the log stays as flushed; ``meta.json`` unchanged)."""
        for f in self._files.values():
            f.close()

    def finish(self, meta: Mapping[str, Any], metrics: Mapping[str, Any] | None) -> Result:
        """Close the log, record ``meta`` (the final status) and ``metrics``; the :class:`Result` over the files."""
        if not self._files:
            self._open()
        self.close()
        self._write_meta(meta, metrics)
        loaded = load_result(self.folder)
        return Result(loaded.arrays, dict(meta), None if metrics is None else dict(metrics), loaded.source)


def empty_slot(dtype: np.dtype) -> Any:
    """The value of an empty slot of the log: −1 for pair indices, NaN for values."""
    return -1 if dtype.kind == "i" else np.nan


def widen_columns(arrays: dict[str, np.ndarray], name: str, columns: int) -> np.ndarray:
    """Replace ``arrays[name]`` (n, K) by a copy with at least ``columns`` columns (doubling), padded as it was."""
    old = arrays[name]
    wide = np.full((old.shape[0], max(columns, 2 * old.shape[1])), empty_slot(old.dtype), dtype=old.dtype)
    wide[:, : old.shape[1]] = old
    arrays[name] = wide
    return wide


def load_result(folder: str | Path) -> Result:
    """The :class:`Result` of a run folder written by ``pinavoid run`` or :func:`~pinavoid.results.write_run`: its
    ``trajectory/`` (a streamed log: one ``.npy`` per array and ``meta.json``) if it has one, else its
    ``trajectory.npz``. ``folder`` may also be a streamed log's folder itself or an ``.npz`` file.

    A streamed log's arrays are read-only memory maps, so loading costs no memory however long the run; a log
    whose run was killed (``status`` still ``"running"``) has the rows flushed before. ``metrics()`` gives the
    metrics of every step that the run recorded (from the rows when it recorded none: a killed run).

    Raises:
        FileNotFoundError: ``folder`` holds neither.
    """
    folder = Path(folder)
    for log in (folder / "trajectory", folder):
        if (log / "meta.json").is_file():
            return _load_streamed(log)
    npz = folder if folder.suffix == ".npz" else folder / "trajectory.npz"
    if npz.is_file():
        return _load_npz(npz)
    raise FileNotFoundError(f"{folder}: neither a trajectory/ log nor a trajectory.npz (not a pinavoid run folder)")


def _load_streamed(folder: Path) -> Result:
    doc = json.loads((folder / "meta.json").read_text())
    headers = {}
    for name in doc["arrays"]:
        path = folder / f"{name}.npy"
        with path.open("rb") as f:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _fortran, dtype = read(f)
            offset = f.tell()
        row = dtype.itemsize * math.prod(shape[1:])
        rows = shape[0] if not row else min(shape[0], (path.stat().st_size - offset) // row)
        headers[name] = (path, dtype, offset, shape[1:], rows)
    rows = min((header[4] for header in headers.values()), default=0)  # a run killed between two files' headers
    arrays: dict[str, np.ndarray] = {}
    for name, (path, dtype, offset, columns, _rows) in headers.items():
        shape = (rows, *columns)
        mapped = rows and math.prod(columns)
        arrays[name] = np.memmap(path, dtype, "r", offset, shape) if mapped else np.zeros(shape, dtype)
    return Result(arrays, doc["meta"], doc.get("metrics"), folder)


def _load_npz(path: Path) -> Result:
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files if name not in ("pairs", "pair_kinds", "meta")}
        doc = json.loads(str(data["meta"])) if "meta" in data.files else None
        pairs = [str(p).split("|") for p in data["pairs"]] if "pairs" in data.files else []
        kinds = [str(k) for k in data["pair_kinds"]] if "pair_kinds" in data.files else []
    if doc is None:  # an older pinavoid's: the meta it wrote in metrics.json beside it
        metrics = path.with_name("metrics.json")
        meta = json.loads(metrics.read_text()) if metrics.is_file() else {}
        meta.update(pairs=pairs, pair_kinds=kinds)
        doc = {"meta": meta, "metrics": None}
    return Result(arrays, doc["meta"], doc.get("metrics"))


def pack_log(folder: str | Path, path: str | Path) -> None:
    """Write the streamed log in ``folder`` as a compressed ``.npz`` at ``path`` (what :meth:`Result.save_npz`
    writes), copying each file through the compressor: memory stays flat whatever the log's size."""
    folder = Path(folder)
    doc = json.loads((folder / "meta.json").read_text())
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as archive:
        for name in doc["arrays"]:
            archive.write(folder / f"{name}.npy", f"{name}.npy")
        for name, value in _npz_extras(doc).items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, value)
            archive.writestr(f"{name}.npy", buffer.getvalue())


def log_size(folder: str | Path) -> int:
    """Bytes of the streamed log in ``folder`` (its ``.npy`` files)."""
    folder = Path(folder)
    names = json.loads((folder / "meta.json").read_text())["arrays"]
    return sum((folder / f"{name}.npy").stat().st_size for name in names)


def remove_log(folder: str | Path) -> None:
    """Delete the streamed log in ``folder`` (``meta.json`` first, so a half-deleted log is no log), and the
    folder if nothing else is in it."""
    folder = Path(folder)
    meta = folder / "meta.json"
    if not meta.is_file():
        return
    names = json.loads(meta.read_text()).get("arrays", ())
    meta.unlink()
    for name in names:
        (folder / f"{name}.npy").unlink(missing_ok=True)
    with contextlib.suppress(OSError):  # something else is in it
        folder.rmdir()
