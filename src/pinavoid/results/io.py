"""Writing a run's folder: ``metrics.json``, ``trajectory.npz`` and the plots, all or nothing per file.

Files are written into a staging folder beside the target and moved in only when each is complete, so a folder
never holds a half-written file, and a run that fails before it has results leaves no folder at all.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ..sim import Result


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by None (JSON has no NaN), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_run(result: Result, out_dir: str | Path, *, scene: Any = None, plots: bool = True) -> list[Path]:
    """Write ``metrics.json``, ``trajectory.npz`` and (if ``plots``) the PNG plots of ``result`` to ``out_dir``.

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
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        (staging / "metrics.json").write_text(json.dumps(json_safe(result.metrics()), indent=2) + "\n")
        result.save_npz(staging / "trajectory.npz")
        if plots:
            from .plots import save_plots

            save_plots(result, staging, scene=scene)
        out_dir.mkdir(exist_ok=True)
        written = []
        for path in sorted(staging.iterdir()):
            target = out_dir / path.name
            path.replace(target)
            written.append(target)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)
