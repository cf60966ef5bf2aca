"""A strategy is a recipe of controller terms: the force strategy adds torque terms τ_o (Eq. 9, 16), the
velocity strategies add null-space terms φ̇ (Eq. 5–8, 14), one per pair kind the scene has (robot–obstacle and,
with self-collision on, robot–robot), so each is reported separately."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

from ..terms import Term


class Strategy(ABC):
    """Builds the controller terms of one obstacle-avoidance strategy."""

    #: name used in scenario files and on the command line
    name: str = ""
    #: one line for ``pinavoid --help`` and the README
    doc: str = ""

    @abstractmethod
    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        """The terms for the validated ``[control]`` table and the pair kinds present (``OBSTACLE``, ``SELF``)."""
