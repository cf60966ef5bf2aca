"""Results on disk: a run's folder (``metrics.json``, ``trajectory.npz``, PNG plots), written file by file
atomically. The plots use matplotlib's Agg backend."""

from .io import json_safe, write_run
from .plots import draw_configurations, plot_configurations, plot_series, save_plots

__all__ = ["draw_configurations", "json_safe", "plot_configurations", "plot_series", "save_plots", "write_run"]
