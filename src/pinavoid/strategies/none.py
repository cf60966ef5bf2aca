"""No avoidance: the controller of Eq. 15 with τ_o = 0 and only the criteria in the null space."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..terms import Term
from .base import Strategy


class NoAvoidance(Strategy):
    """Ignores the critical points (the baseline that shows what avoidance buys)."""

    name = "none"
    doc = "no avoidance: the baseline"

    def terms(self, control: Mapping[str, Any], kinds: Sequence[int]) -> list[Term]:
        return []
