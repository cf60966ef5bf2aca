"""Gain sweeps on Dask: a grid of scenario parameters × strategies, one run per point.

The grid runs on a ``dask.distributed`` cluster — by default a :class:`~distributed.LocalCluster` with one
single-threaded worker process per core of this machine, on loopback, or any running scheduler given by
address. Every finished point is written to ``points/<id>.json`` as soon as it completes (a temporary file renamed
over it, so a killed sweep never leaves half a record), so an interrupted sweep keeps its results and ``resume=True``
skips the points already on disk. A point's file name holds its strategy, its exact values and a hash of the whole
scenario, so an edited scenario never reuses old points.

Faults: a point whose worker process dies is run again on another worker by the scheduler (up to
``distributed.scheduler.allowed-failures`` times, 3 by default; then it is recorded as failed with dask's
``KilledWorker``). A point that raises is recorded as failed (``status = "failed"``, ``error`` its exception, the
traceback in the record) and the sweep goes on; ``resume=True`` runs failed points again.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError, SimulationDiverged
from ..results.io import flat_row, json_safe
from ..scenarios import Scenario, build_simulation, check_strategies, lookup, scenario_from_dict
from ..scenarios.schema import check_field

#: metrics drawn as heat maps: (metrics key, label, scale to the plotted unit)
HEATMAPS = (
    ("min_clearance_m", "min clearance [m]", 1.0),
    ("max_tracking_error_m", "max tracking error [mm]", 1e3),
    ("oscillation_index_per_s", "oscillation index [1/s]", 1.0),
    ("rms_null_velocity_error_rad_s", "rms null-space velocity error near obstacles [rad/s]", 1.0),
)


@dataclass(frozen=True)
class Param:
    """One swept parameter: a dotted scenario path and its values (validated against the schema)."""

    path: str
    values: tuple[Any, ...]


def parse_param(text: str) -> Param:
    """Parse ``section.key=v1,v2,...``; each value is checked against the schema field at that path."""
    if "=" not in text:
        raise ConfigError("--param", f"expected PATH=V1,V2,... (e.g. control.Kn=3,10,30), got {text!r}")
    path, raw = text.split("=", 1)
    path = path.strip()
    field = lookup(path)
    if path == "control.strategy" or (path.startswith("tuning.") and path.endswith(".strategy")):
        raise ConfigError("--param", "control.strategy is chosen with --strategies, not swept with --param")
    if (
        path in ("name", "description")
        or path.startswith("obstacles")
        or field.kind in ("vector", "matrix", "vector_or_str", "str_list")
    ):
        raise ConfigError("--param", f"{path} cannot be swept; sweep scalar fields such as control.Kn or sim.duration")
    values = []
    for item in raw.split(","):
        item = item.strip()
        if not item:
            raise ConfigError(path, f"empty value in {raw!r}")
        values.append(check_field(field, path, _literal(field.kind, item)))
    return Param(path, tuple(values))


def _literal(kind: str, item: str) -> Any:
    if kind in ("number", "scalar_or_vector"):
        try:
            return float(item)
        except ValueError:
            return item  # check_field names the field and the expected type
    if kind == "int":
        try:
            return int(item)
        except ValueError:
            return item
    if kind == "bool":
        return {"true": True, "false": False}.get(item.lower(), item)
    return item


def apply_param(document: dict[str, Any], path: str, value: Any) -> None:
    """Set the dotted ``path`` (``control.Kn``, ``tuning.force.Ks``) in a scenario document; a ``control.*`` value
    then wins over every ``[tuning.*]`` entry of the same key."""
    *parents, key = path.split(".")
    node = document
    for part in parents:
        node = node.setdefault(part, {})
    node[key] = value
    if parents == ["control"]:
        for tuning in document.get("tuning", {}).values():
            tuning.pop(key, None)


def scenario_digest(scenario: Scenario) -> str:
    """A short hash of the validated scenario, so results of an edited scenario are never reused."""
    return hashlib.sha1(json.dumps(scenario.config, sort_keys=True, default=str).encode()).hexdigest()[:10]


def point_id(strategy: str, values: dict[str, Any], scenario_hash: str = "") -> str:
    """A stable file name for one grid point of one scenario (exact values: ``repr``, not a rounded format)."""
    label = "__".join(f"{k}={v!r}" for k, v in values.items())
    digest = hashlib.sha1(f"{scenario_hash}|{strategy}|{label}".encode()).hexdigest()[:10]
    return f"{strategy}__{label}__{digest}".replace("/", "_").replace("'", "")


def run_point(config: dict[str, Any], base_dir: str, strategy: str, values: dict[str, Any]) -> dict[str, Any]:
    """Run one grid point (on a Dask worker) and return its record: the point, its metrics and status."""
    document = copy.deepcopy(config)
    for path, value in values.items():
        apply_param(document, path, value)
    scenario = scenario_from_dict(document, base_dir=base_dir)
    sim = build_simulation(scenario, strategy)
    sim.log_every = max(sim.steps, 1)  # only the metrics are kept, and they are of every step: no log in memory
    try:
        result = sim.run()
    except SimulationDiverged as exc:
        result = exc.result
    return {"strategy": strategy, "params": values, "scenario": scenario.name, "metrics": json_safe(result.metrics())}


def failed_record(strategy: str, values: dict[str, Any], scenario: str, error: str, trace: str) -> dict[str, Any]:
    """The record of a point that raised (or whose workers kept dying): its error in place of the metrics."""
    return {"strategy": strategy, "params": values, "scenario": scenario,
            "metrics": {"scenario": scenario, "strategy": strategy, "status": "failed", "error": error},
            "traceback": trace}  # fmt: skip


def _run_recorded(run: Callable[..., dict[str, Any]], config: dict[str, Any], base_dir: str, strategy: str,
                  values: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """``run(config, base_dir, strategy, values)`` on a worker, an exception turned into a failed record (so the
    sweep goes on, and the error is formatted where its type is known)."""
    try:
        return run(config, base_dir, strategy, values)
    except Exception as exc:
        return failed_record(strategy, values, str(config.get("name")), f"{type(exc).__name__}: {exc}",
                             traceback.format_exc())  # fmt: skip


def grid(params: Sequence[Param], strategies: Sequence[str]) -> list[tuple[str, dict[str, Any]]]:
    """Every (strategy, {path: value}) of the grid, strategies outermost."""
    combos = itertools.product(*(p.values for p in params))
    points = [dict(zip([p.path for p in params], combo, strict=True)) for combo in combos]
    return [(s, point) for s in strategies for point in points]


def _write_json(path: Path, record: dict[str, Any]) -> None:
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)


def load_points(folder: Path) -> dict[str, dict[str, Any]]:
    """The finished records already written under ``folder/points``; unreadable files and failed points are left
    out, and so run again."""
    records = {}
    for path in sorted((folder / "points").glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        metrics = record.get("metrics") if isinstance(record, dict) else None
        if isinstance(metrics, dict) and metrics.get("status") != "failed":
            records[path.stem] = record
    return records


def sweep(
    scenario: Scenario,
    params: Sequence[Param],
    strategies: Sequence[str],
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the grid on Dask and write ``points/*.json`` as they finish, then ``sweep.csv``, ``sweep.md`` and plots.

    Args:
        scenario: the base scenario.
        params: swept parameters (their product is the grid).
        strategies: strategies to run at every point.
        out_dir: output folder.
        scheduler: address of a running Dask scheduler; default: a LocalCluster on this machine.
        workers: worker processes of the LocalCluster (default: this machine's cores).
        resume: skip points whose record is already in ``out_dir/points``.
        progress: called as ``progress(done, total)`` after each point.

    Returns:
        The records of every point of the grid, in grid order (a failed point's is :func:`failed_record`'s).
    """
    strategies = check_strategies(strategies)
    points = grid(params, strategies)
    for strategy, values in points:  # validate every point before starting any worker
        document = copy.deepcopy(scenario.config)
        for path, value in values.items():
            apply_param(document, path, value)
        scenario_from_dict(document, base_dir=scenario.base_dir).control(strategy)
    out_dir = Path(out_dir)
    done = load_points(out_dir) if resume else {}
    digest = scenario_digest(scenario)
    ids = [point_id(s, v, digest) for s, v in points]
    todo = [(i, p) for i, p in zip(ids, points, strict=True) if i not in done]
    total, finished = len(points), len(points) - len(todo)
    if progress is not None:
        progress(finished, total)
    if todo:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            import logging

            cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.ERROR,
            )  # fmt: skip
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout=10)
            except (OSError, ValueError, TypeError) as exc:
                raise ConfigError("--scheduler", f"cannot connect to {scheduler!r}: {exc}") from None
        (out_dir / "points").mkdir(parents=True, exist_ok=True)
        for stale in (out_dir / "points").glob("*.tmp"):  # a record being written when a sweep was killed
            stale.unlink(missing_ok=True)
        try:
            futures: dict[Any, tuple[str, str, dict[str, Any]]] = {}
            waiting = iter(todo)
            running = as_completed()

            def top_up() -> None:
                """As many points in flight as the cluster has threads now (at least one)."""
                slots = max(1, sum(client.nthreads().values()))
                for i, (strategy, values) in itertools.islice(waiting, max(0, slots - len(futures))):
                    # run_point is looked up here, at call time, so a test can replace it (e.g. to kill its worker)
                    future = client.submit(_run_recorded, run_point, scenario.config, str(scenario.base_dir),
                                           strategy, values, key=f"pinavoid-{i}", pure=False)  # fmt: skip
                    futures[future] = (i, strategy, values)
                    running.add(future)

            # the next point is submitted as one ends: none waits on a worker behind another, so a worker that dies
            # costs (and counts against allowed-failures) only the point it was running (Dask's own queuing does
            # not hold these tasks back: each is a task group of its own)
            top_up()
            for future in running:
                i, strategy, values = futures.pop(future)
                top_up()
                if future.status == "error":  # raised outside the point: KilledWorker (its workers kept dying), ...
                    error = future.exception()
                    trace = "".join(traceback.format_tb(future.traceback()))
                    record = failed_record(strategy, values, scenario.name, f"{type(error).__name__}: {error}", trace)
                else:
                    record = future.result()  # a cancelled future (the scheduler went away) ends the sweep
                done[i] = record
                _write_json(out_dir / "points" / f"{i}.json", record)
                future.release()
                finished += 1
                if progress is not None:
                    progress(finished, total)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    (out_dir / "points").mkdir(parents=True, exist_ok=True)
    records = [done[i] for i in ids]
    write_tables(records, params, out_dir, scenario.name)
    write_heatmaps(records, params, strategies, out_dir, scenario.name)
    return records


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_tables(records: Sequence[dict[str, Any]], params: Sequence[Param], out_dir: Path, name: str) -> None:
    """``sweep.csv`` (every metric) and ``sweep.md`` (the main ones) of the grid."""
    import csv

    keys = ["min_clearance_m", "contact_steps", "max_tracking_error_m", "rms_tracking_error_m",
            "oscillation_index_per_s", "rms_null_velocity_error_rad_s", "max_joint_speed_rad_s", "max_abs_torque_Nm",
            "max_force_N", "max_avoid_speed_m_s", "mean_manipulability", "status"]  # fmt: skip
    flat = [flat_row(r["metrics"]) for r in records]
    all_keys = list(dict.fromkeys(k for m in flat for k in m))
    with (out_dir / "sweep.csv").open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(["strategy", *(p.path for p in params), *all_keys])
        for r, m in zip(records, flat, strict=True):
            writer.writerow([r["strategy"], *(r["params"][p.path] for p in params),
                             *("" if m.get(k) is None else m[k] for k in all_keys)])  # fmt: skip
    header = ["strategy", *(p.path for p in params), *keys]
    lines = [f"# {name}: sweep of {', '.join(p.path for p in params)}", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]  # fmt: skip
    for r in records:
        cells = [
            r["strategy"],
            *(_fmt(r["params"][p.path]) for p in params),
            *(_fmt(r["metrics"].get(k)) for k in keys),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    (out_dir / "sweep.md").write_text("\n".join(lines) + "\n")


def write_heatmaps(records: Sequence[dict[str, Any]], params: Sequence[Param], strategies: Sequence[str],
                   out_dir: Path, name: str) -> None:  # fmt: skip
    """One PNG per metric of :data:`HEATMAPS`: a heat map per strategy over the first two parameters (a line per
    strategy for a one-parameter sweep). Further parameters are fixed at their first value."""
    import numpy as np
    from matplotlib.figure import Figure

    if not params:
        return
    first = {p.path: p.values[0] for p in params[2:]}
    for key, label, scale in HEATMAPS:
        if len(params) == 1:
            fig = Figure(figsize=(6, 3.8))
            ax = fig.subplots()
            p = params[0]
            for strategy in strategies:
                ys = [_metric(records, strategy, {p.path: v}, key, scale) for v in p.values]
                ax.plot(p.values, ys, "-o", label=strategy)
            ax.set_xscale("log" if all(isinstance(v, float) and v > 0 for v in p.values) else "linear")
            ax.set_xlabel(p.path)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        else:
            px, py = params[0], params[1]
            fig = Figure(figsize=(4.4 * len(strategies), 3.9))
            axes = fig.subplots(1, len(strategies), squeeze=False)
            for ax, strategy in zip(axes[0], strategies, strict=True):
                grid_values = np.array([[_metric(records, strategy, {px.path: x, py.path: y, **first}, key, scale)
                                         for x in px.values] for y in py.values], dtype=float)  # fmt: skip
                image = ax.imshow(grid_values, origin="lower", aspect="auto", cmap="viridis")
                ax.set_xticks(range(len(px.values)), [_fmt(v) for v in px.values])
                ax.set_yticks(range(len(py.values)), [_fmt(v) for v in py.values])
                ax.set_xlabel(px.path)
                ax.set_ylabel(py.path)
                ax.set_title(strategy)
                for (iy, ix), value in np.ndenumerate(grid_values):
                    ax.text(ix, iy, _fmt(float(value)), ha="center", va="center", fontsize=7, color="w")
                fig.colorbar(image, ax=ax)
        fig.suptitle(f"{name}: {label}")
        fig.tight_layout()
        fig.savefig(out_dir / f"sweep_{key}.png", dpi=100)


def _metric(records: Sequence[dict[str, Any]], strategy: str, where: dict[str, Any], key: str, scale: float) -> float:
    for r in records:
        if r["strategy"] == strategy and all(r["params"].get(k) == v for k, v in where.items()):
            value = r["metrics"].get(key)
            return float("nan") if value is None else float(value) * scale
    return float("nan")
