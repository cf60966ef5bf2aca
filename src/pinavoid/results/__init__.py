"""Results on disk: a run's folder (``metrics.json``, ``trajectory.npz``, PNG plots), written file by file
atomically. The plots draw on matplotlib figures without pyplot, so they never change a notebook's backend."""

from .io import json_safe, write_run
from .plots import draw_configurations, draw_projections, plot_configurations, plot_series, save_plots

__all__ = [
    "draw_configurations",
    "draw_projections",
    "json_safe",
    "plot_configurations",
    "plot_series",
    "save_plots",
    "write_run",
]
