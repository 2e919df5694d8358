"""One named inequality of a certificate, with both sides (the certifier's, the margins',
the robust conditions')."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Condition:
    """One inequality ``lhs <relation> rhs``."""

    name: str
    lhs: float
    rhs: float
    relation: str  # '<' or '<='
    description: str

    @property
    def holds(self) -> bool:
        if not (math.isfinite(self.lhs) and math.isfinite(self.rhs)):
            return False
        return self.lhs < self.rhs if self.relation == "<" else self.lhs <= self.rhs * (1 + 1e-12)

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "lhs": self.lhs,
            "rhs": self.rhs,
            "relation": self.relation,
            "holds": self.holds,
            "description": self.description,
        }
