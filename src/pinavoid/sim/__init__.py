"""Simulation: the plant (forward dynamics with viscous friction, zero-order hold of τ) and the closed loop
that records one :class:`Result` row per control step. Nothing here imports a viewer."""

from .contact import CONTACT_MODELS, ContactParameters, Disturbance, PlantWorld
from .plant import ENGINES, INTEGRATORS, Plant
from .result import ARRAYS, Result, load_result
from .simulator import Simulation

__all__ = [
    "ARRAYS",
    "CONTACT_MODELS",
    "ENGINES",
    "INTEGRATORS",
    "ContactParameters",
    "Disturbance",
    "Plant",
    "PlantWorld",
    "Result",
    "Simulation",
    "load_result",
]
