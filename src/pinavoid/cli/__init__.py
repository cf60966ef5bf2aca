"""The ``pinavoid`` command line: ``run``, ``scenarios``, ``planar-urdf``."""

from .main import main

__all__ = ["main"]
