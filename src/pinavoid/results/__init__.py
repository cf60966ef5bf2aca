"""Results on disk: a run's folder (``metrics.json``, ``trajectory.npz``, PNG plots), written file by file
atomically. The plots draw on matplotlib figures without pyplot, so they never change a notebook's backend; the
plotting names load matplotlib (~0.6 s) when first used, so a run without plots never imports it."""

from __future__ import annotations

import importlib
from typing import Any

from .io import json_safe, write_run

#: the names of :mod:`pinavoid.results.plots` this package gives, imported when first asked for
_PLOTS = ("draw_configurations", "draw_projections", "plot_configurations", "plot_series", "save_plots")


def __getattr__(name: str) -> Any:
    if name in _PLOTS:
        return getattr(importlib.import_module(".plots", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "draw_configurations",
    "draw_projections",
    "json_safe",
    "plot_configurations",
    "plot_series",
    "save_plots",
    "write_run",
]
