"""Writing a run's folder: ``metrics.json``, ``trajectory.npz`` (or a long streamed run's ``trajectory/``) and the
plots, all or nothing per file.

Files are written into a staging folder beside the target and moved in only when each is complete, so a folder
never holds a half-written file, and a run that fails before it has results leaves no folder at all. A streamed run
(``Simulation.run(log_dir=<folder>/trajectory)``, what ``pinavoid run`` does) has written its log there already, in
blocks, each file valid at any time; :func:`write_run` then packs a log of up to :data:`PACK_BYTES` into
``trajectory.npz`` (and removes ``trajectory/``) and leaves a longer one as it is: memory-mappable ``.npy`` files.
:func:`~pinavoid.sim.result.load_result` reads either.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ..sim import Result
from ..sim.result import _row_norm, log_size, pack_log, remove_log

#: a streamed log of up to this many bytes is packed into ``trajectory.npz`` when its run folder is written
PACK_BYTES = 256 * 2**20
#: a result of more rows than this is drawn from :func:`drawable` rows (an envelope of it)
DRAW_ROWS = 20_000


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by None (JSON has no NaN), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def flat_row(row: dict[str, Any]) -> dict[str, Any]:
    """A metrics row for a CSV table: a nested record (``build``) as one column per field (``build.cpu``, ...),
    a list as its items joined by "; "."""
    flat: dict[str, Any] = {}
    for key, value in row.items():
        if isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in flat_row(value).items()})
        elif isinstance(value, (list, tuple)):
            flat[key] = "; ".join(str(v) for v in value)
        else:
            flat[key] = value
    return flat


def write_run(result: Result, out_dir: str | Path, *, scene: Any = None, plots: bool = True) -> list[Path]:
    """Write ``metrics.json``, the log and (if ``plots``) the PNG plots of ``result`` to ``out_dir``.

    The log is ``trajectory.npz``, except for a streamed result (:attr:`~pinavoid.sim.Result.source`) of more than
    :data:`PACK_BYTES`: that stays (or, streamed elsewhere, is copied) as ``trajectory/``. A streamed log in
    ``out_dir/trajectory`` that is packed is removed (the result keeps its memory maps; its ``source`` becomes
    None). Plots of more than :data:`DRAW_ROWS` rows draw :func:`drawable` rows.

    Args:
        result: the (possibly partial) result of a run.
        out_dir: target folder, created if needed; files already there with the same names are replaced.
        scene: the :class:`~pinavoid.sim.Simulation` that produced the result, for the configuration plot.
        plots: write the PNG plots.

    Returns:
        The paths written.
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    log = out_dir / "trajectory"
    source = result.source
    in_place = source is not None and source.resolve() == log.resolve()
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        (staging / "metrics.json").write_text(json.dumps(json_safe(result.metrics()), indent=2) + "\n")

        def write_log() -> None:
            if source is None:
                result.save_npz(staging / "trajectory.npz")
            elif log_size(source) <= PACK_BYTES:
                pack_log(source, staging / "trajectory.npz")
            elif not in_place:
                _copy_log(source, staging / "trajectory")

        if plots:  # the log compressed on a thread meanwhile (zlib lets go of the GIL): ~0.5 s of a 9,000-step run
            from .plots import save_plots

            with ThreadPoolExecutor(1) as pool:
                pending = pool.submit(write_log)
                save_plots(drawable(result), staging, scene=scene)
                pending.result()
        else:
            write_log()
        out_dir.mkdir(exist_ok=True)
        written = []
        for path in sorted(staging.iterdir()):
            target = out_dir / path.name
            if path.is_dir():
                remove_log(target)
            path.replace(target)
            written.append(target)
        if (out_dir / "trajectory.npz") in written:  # the log is the .npz: no streamed one beside it
            remove_log(log)
            if in_place:
                result.source = None
        else:  # the log is trajectory/: an older .npz goes
            (out_dir / "trajectory.npz").unlink(missing_ok=True)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _copy_log(source: Path, target: Path) -> None:
    """Copy the streamed log in ``source`` (its files only) to the new folder ``target``."""
    target.mkdir()
    names = json.loads((source / "meta.json").read_text())["arrays"]
    for name in names:
        shutil.copyfile(source / f"{name}.npy", target / f"{name}.npy")
    shutil.copyfile(source / "meta.json", target / "meta.json")


def drawable(result: Result, rows: int = DRAW_ROWS, buckets: int = 500) -> Result:
    """``result`` itself if it has at most ``rows`` rows, else an in-memory Result of the rows a plot needs to look
    the same: in each of ``buckets`` runs of consecutive rows, the first one and those where each plotted series
    (clearance, self-clearance, manipulability, tracking error, each joint's position and torque, the orientation
    error, penetration and normal force) is smallest and largest. Read block by block, so a multi-GB streamed log
    is never in memory at once."""
    n = result.steps
    if n <= rows:
        return result
    width = -(-n // buckets)
    block = width * max(1, (1 << 16) // width)  # whole buckets per block
    names = ("t", "clearance", "self_clearance", "manipulability", "x", "xd", "q", "tau", "orientation_error",
             "penetration", "contact_force")  # fmt: skip
    picks = []
    for start, a in zip(range(0, n, block), result.blocks(block, names), strict=True):
        series = [a["clearance"], a["self_clearance"], a["manipulability"], _row_norm(a["xd"] - a["x"]), *a["q"].T,
                  *a["tau"].T, *a["orientation_error"].T, a["penetration"], a["contact_force"].sum(axis=1)]  # fmt: skip
        picks += [_extremes(np.asarray(v, dtype=float), start, width) for v in series]
    keep = np.unique(np.concatenate(picks))
    keep = keep[keep < n]
    parts: dict[str, list[np.ndarray]] = {name: [] for name in result.arrays}
    gather = width * max(1, (1 << 14) // width)
    for start, a in zip(range(0, n, gather), result.blocks(gather), strict=True):
        rows_here = keep[(keep >= start) & (keep < start + gather)] - start
        for name, values in a.items():
            parts[name].append(np.array(values[rows_here]))
    return Result({name: np.concatenate(chunks) for name, chunks in parts.items()}, result.meta)


def _extremes(values: np.ndarray, start: int, width: int) -> np.ndarray:
    """Rows (from ``start``) of each ``width``-row bucket's first value, smallest and largest (NaN skipped)."""
    buckets = -(-values.size // width)
    flat = np.full(buckets * width, np.nan)
    flat[: values.size] = values
    grid = flat.reshape(buckets, width)
    nan = np.isnan(grid)
    first = start + np.arange(buckets) * width
    low = np.argmin(np.where(nan, np.inf, grid), axis=1)
    high = np.argmax(np.where(nan, -np.inf, grid), axis=1)
    return np.concatenate([first, first + low, first + high])
