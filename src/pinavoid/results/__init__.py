"""Results on disk: a run's folder (``metrics.json``, ``trajectory.npz``, PNG plots), written file by file
atomically. The plots use matplotlib's Agg backend."""

from .io import write_run

__all__ = ["write_run"]
