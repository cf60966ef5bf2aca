"""Side-by-side comparison of strategies on one scene: a Markdown and a CSV table, and overlay plots; with
``safety=True`` each strategy without and with the safety filter (runs ``<strategy>`` and ``<strategy>+safety``)."""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..errors import SimulationDiverged
from ..results.io import flat_row, json_safe
from ..results.plots import configuration_planes, draw_configurations, draw_projections, plot_series
from ..scenarios import Scenario, build_simulation
from ..sim import Result, Simulation
from ..sim.result import limit_excursions

#: the suffix of a run with the safety filter in a comparison with and without it (its row and its folder)
SAFETY_SUFFIX = "+safety"

#: columns of the comparison table: (metrics key, header, format)
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run", "strategy", "{}"),
    ("status", "status", "{}"),
    ("Kn", "K_n [1/s]", "{:g}"),
    ("min_clearance_m", "min clearance [m]", "{:+.4f}"),
    ("min_self_clearance_m", "min self-clearance [m]", "{:+.4f}"),
    ("contact_steps", "contact steps", "{:d}"),
    ("max_tracking_error_m", "max track. err. [mm]", "mm"),
    ("rms_tracking_error_m", "rms track. err. [mm]", "mm"),
    ("max_orientation_error_deg", "max orient. err. [°]", "{:.3f}"),
    ("min_joint_limit_margin_rad", "min joint margin [rad]", "{:+.3f}"),
    ("max_velocity_ratio", "max \\|q̇\\|/q̇_max", "{:.2f}"),
    ("max_effort_ratio", "max \\|τ\\|/τ_max", "{:.2f}"),
    ("saturated_steps", "saturated steps", "{:d}"),
    ("limits_left", "limits left", "{}"),
    ("safety_active_steps", "safety: active steps", "{:d}"),
    ("safety_infeasible_steps", "safety: relaxed steps", "{:d}"),
    ("max_abs_safety_correction_Nm", "safety: max \\|τ − τ_nom\\| [N m]", "{:.1f}"),
    ("mean_manipulability", "mean manip.", "{:.2f}"),
    ("max_joint_speed_rad_s", "max ‖q̇‖∞ [rad/s]", "{:.2f}"),
    ("max_abs_torque_Nm", "max \\|τ\\| [N m]", "{:.0f}"),
    ("max_force_N", "max ‖F_o‖ [N]", "{:.1f}"),
    ("max_avoid_speed_m_s", "max ‖ẋ_o‖ [m/s]", "{:.3f}"),
    ("min_singular_value", "min σ (J_F N or J_F)", "{:.4f}"),
    ("oscillation_index_per_s", "oscillation [1/s]", "{:.2f}"),
    ("rms_null_velocity_error_rad_s", "rms ‖ė_n‖ near [rad/s]", "{:.3f}"),
    ("realtime_factor", "realtime ×", "{:.1f}"),
)


def _cell(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if fmt == "mm":
        return f"{value * 1e3:.2f}"
    return fmt.format(value)


#: columns shown only when they apply (a pose task, self-collision pairs, real joint and effort limits, the safety
#: filter in some run)
OPTIONAL = ("min_self_clearance_m", "max_orientation_error_deg", "min_joint_limit_margin_rad", "max_velocity_ratio",
            "max_effort_ratio", "saturated_steps", "limits_left", "safety_active_steps", "safety_infeasible_steps",
            "max_abs_safety_correction_Nm")  # fmt: skip
#: the columns of a robot's real limits (not the planar arms' placeholders: ``meta["real_limits"]``)
LIMIT_COLUMNS = ("min_joint_limit_margin_rad", "max_velocity_ratio", "max_effort_ratio", "saturated_steps",
                 "limits_left")  # fmt: skip


def _applies(key: str, rows: Sequence[dict[str, Any]]) -> bool:
    if key not in OPTIONAL:
        return True
    if key in LIMIT_COLUMNS:
        return any(row.get("real_limits") for row in rows)
    return any(row.get(key) is not None for row in rows)


def limits_left(metrics: dict[str, Any]) -> list[str]:
    """Which of the robot's limits a run left, from its metrics: ``position`` (a joint outside its range),
    ``speed`` (|q̇| above its limit), ``effort`` (a commanded |τ| above its limit); empty when it kept them."""
    left = []
    if metrics.get("max_joint_limit_violation_rad"):
        left.append("position")
    for key, kind in (("max_velocity_ratio", "speed"), ("max_effort_ratio", "effort")):
        if (metrics.get(key) or 0.0) > 1.0:
            left.append(kind)
    return left


def markdown_table(rows: Sequence[dict[str, Any]], title: str) -> str:
    """The comparison as a Markdown table (one row per run; columns that apply to the scene); the runs that left the
    robot's real limits are marked in its ``limits left`` column and listed below it (which joint, by how much and
    when: each row's ``limit_excursions``)."""
    columns = [c for c in COLUMNS if _applies(c[0], rows)]
    lines = [f"# {title}", "", "| " + " | ".join(h for _, h, _ in columns) + " |",
             "|" + "---|" * len(columns)]  # fmt: skip
    for row in rows:
        cells = []
        for key, _, fmt in columns:
            value = row.get(key)
            if key == "limits_left" and value is not None:
                value = f"**{value.replace(';', ', ')}**" if value else "none"
            cells.append(_cell(value, fmt))
        lines.append("| " + " | ".join(cells) + " |")
    left = [row for row in rows if row.get("limit_excursions")]
    if left:
        lines += ["", "Runs that left the robot's limits (the worst joint of each kind; the safety filter holds them):",
                  ""]  # fmt: skip
        lines += [f"- `{row['run']}`: {row['limit_excursions']}" for row in left]
    return "\n".join(lines) + "\n"


def csv_table(rows: Sequence[dict[str, Any]]) -> str:
    """The comparison as CSV, every metric of each run (SI units, as in ``metrics.json``)."""
    rows = [flat_row(row) for row in rows]
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in keys})
    return out.getvalue()


def run_strategies(
    scenario: Scenario,
    strategies: Sequence[str],
    progress: Callable[[str, int, int], None] | None = None,
    safety: bool = False,
) -> list[tuple[str, Simulation, Result]]:
    """Run ``scenario`` once per strategy (each with its ``[tuning]``); a diverged run keeps its partial result.

    With ``safety`` each strategy runs twice, without the safety filter (run ``<strategy>``) and with it (run
    ``<strategy>+safety``, :data:`SAFETY_SUFFIX`), whatever the scenario's ``safety.enabled``; without, as the
    scenario says. Returns (run name, simulation, result) in that order."""
    variants: list[tuple[str, Scenario, str]] = [(name, scenario, name) for name in strategies]
    if safety:
        off, on = scenario.with_overrides(safety={"enabled": False}), scenario.with_overrides(safety={"enabled": True})
        variants = [v for name in strategies for v in ((name, off, name), (name + SAFETY_SUFFIX, on, name))]
    sims = [(run, build_simulation(scene, name)) for run, scene, name in variants]  # validate all before running any
    runs = []
    for name, sim in sims:
        callback = None if progress is None else (lambda done, total, name=name: progress(name, done, total))
        try:
            result = sim.run(progress=callback)
        except SimulationDiverged as exc:
            result = exc.result
        runs.append((name, sim, result))
    return runs


def _overlay(path: Path, runs: Sequence[tuple[str, Simulation, Result]], series: Callable[[Result], np.ndarray],
             ylabel: str, title: str, hlines: tuple[tuple[float, str], ...] = ()) -> None:  # fmt: skip
    plot_series(path, [(r.arrays["t"], series(r), name) for name, _, r in runs], ylabel, title, hlines)


def save_comparison_plots(runs: Sequence[tuple[str, Simulation, Result]], folder: Path, title: str) -> None:
    """Overlays of clearance, tracking error, manipulability and max |τ|, and the configurations side by side."""
    kprox = runs[0][1].distances.Kprox
    _overlay(folder / "clearance.png", runs, lambda r: r.arrays["clearance"], "clearance [m]",
             f"Clearance — {title}", ((kprox, "K_prox"), (0.0, "contact")))  # fmt: skip
    if runs[0][1].distances.n_self_pairs:
        references = ((runs[0][1].distances.Kprox_self, "K_prox,self"), (0.0, "contact"))
        _overlay(folder / "self_clearance.png", runs, lambda r: r.arrays["self_clearance"], "self-clearance [m]",
                 f"Self-clearance — {title}", references)  # fmt: skip
    _overlay(folder / "tracking_error.png", runs, lambda r: r.tracking_error * 1e3, "tracking error [mm]",
             f"Tracking error — {title}")  # fmt: skip
    if runs[0][1].task.m > runs[0][1].task.p:  # a pose task
        _overlay(folder / "orientation_error.png", runs,
                 lambda r: np.degrees(np.linalg.norm(r.arrays["orientation_error"], axis=1)),
                 "orientation error [°]", f"Orientation error — {title}")  # fmt: skip
    _overlay(folder / "manipulability.png", runs, lambda r: r.arrays["manipulability"], "√det(J Jᵀ) [-]",
             f"Manipulability — {title}")  # fmt: skip
    _overlay(folder / "torques.png", runs, lambda r: np.abs(r.arrays["tau"]).max(axis=1) if r.steps else r.arrays["t"],
             "max_i |τ_i| [N m]", f"Largest joint torque — {title}")  # fmt: skip
    planes = configuration_planes(runs[0][2], runs[0][1])
    if len(planes) == 1:  # planar: the strategies side by side, the Fig. 2 view each
        fig = Figure(figsize=(4.2 * len(runs), 4.4))
        axes = fig.subplots(1, len(runs), squeeze=False)
        for ax, (name, sim, result) in zip(axes[0], runs, strict=True):
            draw_configurations(ax, result, sim, instants=10, colorbar=False)
            ax.set_title(name)
    else:  # 3-D: one row per strategy, the x–y, x–z and y–z projections
        fig = Figure(figsize=(4.0 * len(planes), 3.4 * len(runs)))
        axes = fig.subplots(len(runs), len(planes), squeeze=False)
        for row, (name, sim, result) in zip(axes, runs, strict=True):
            draw_projections(row, result, sim, instants=8, colorbar=False, planes=planes)
            row[0].set_title(name, fontsize=10, loc="left")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(folder / "configurations.png", dpi=100)


def write_comparison(runs: Sequence[tuple[str, Simulation, Result]], out_dir: str | Path, scenario: Scenario) -> Path:
    """Write ``comparison.md``, ``comparison.csv``, the overlay plots and ``<run>/metrics.json`` + trajectory (a run:
    a strategy, or ``<strategy>+safety``). Each row adds to the run's metrics its name (``run``), whether the safety
    filter ran (``safety``), ``Kn``, whether the robot's limits are real (``real_limits``) and, if so, which it left
    (``limits_left``: ``position``, ``speed``, ``effort``, joined by ``;``; empty: none) and where
    (``limit_excursions``)."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    pool = ThreadPoolExecutor(1)  # the logs compressed on a thread while the plots draw (zlib lets go of the GIL)
    try:
        rows, logs = [], []
        with_safety = any(name.endswith(SAFETY_SUFFIX) for name, _, _ in runs)
        for name, _, result in runs:
            metrics = result.metrics()
            real = bool(result.meta.get("real_limits"))
            left = limits_left(metrics) if real else []
            row = {"run": name, **metrics, "safety": result.meta.get("safety") is not None,
                   "Kn": float(np.atleast_1d(scenario.control(metrics["strategy"])["Kn"])[0]),
                   "robot_model": scenario.config["robot"]["model"], "real_limits": real,
                   "limits_left": ";".join(left) if real else None,
                   "limit_excursions": "; ".join(limit_excursions(result)) if left else None}  # fmt: skip
            rows.append(row)
            sub = staging / name
            sub.mkdir()
            (sub / "metrics.json").write_text(json.dumps(json_safe(row), indent=2) + "\n")
            logs.append(pool.submit(result.save_npz, sub / "trajectory.npz"))
        title = f"{scenario.name}: strategies compared{', without and with the safety filter' if with_safety else ''}"
        (staging / "comparison.md").write_text(markdown_table(rows, title))
        (staging / "comparison.csv").write_text(csv_table(rows))
        save_comparison_plots(runs, staging, scenario.name)
        for log in logs:
            log.result()
        out_dir.mkdir(exist_ok=True)
        for path in sorted(staging.iterdir()):
            target = out_dir / path.name
            if target.is_dir():
                shutil.rmtree(target)
            path.replace(target)
        return out_dir
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(staging, ignore_errors=True)
