"""The certifier's two readings of the paper, and the thrust the law can command under each.

``sound``: Lemma 5's Λü ``complete`` and ι ``sound`` (the bounds that hold) and the exact
largest thrust over the box ``up`` ranges in; ``paper``: the printed forms (docs/certifier.md,
"A proof, or the paper's reading"). Plain functions of a config's sections, below both the
certifier and the robust conditions.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..reference.trajectory import Envelope

SOUND_READINGS = {"lambda_ddot": "complete", "iota": "sound"}  # the readings that are bounds


def sound(cfg):
    """``cfg`` under the sound readings (not validated again: a config that breaks a cross-key
    rule is still certified, and refused by name)."""
    return replace(cfg, controller=replace(cfg.controller, **SOUND_READINGS))


def reading_of(controller, lambda_ddot: str | None = None) -> str:
    """``sound`` when the readings of Λü and ι are the ones that are bounds (Λü ``complete``,
    ι ``sound``), else ``paper`` (the paper's printed forms, or a mix)."""
    ld = lambda_ddot or controller.lambda_ddot
    return "sound" if ld == "complete" and controller.iota == "sound" else "paper"


def thrust_of_levels(veh, env: Envelope, S: float, reading: str) -> float:
    """The thrust the law can command at most, N, with the levels' sum ``S = Mv + Mζ`` (m/s²)
    and the envelope ``env``: under the paper's reading (40), ``m(g + √3 S + (Ka12² + Ka3²)^½)``;
    under the sound one the exact largest ``m‖up‖`` over the box ``up = g e3 + p̈d − σv − σζ``
    (19) ranges in (each component of ``σv + σζ`` below ``S``, ``‖p̈d,12‖ ≤ Ka12``,
    ``|p̈d,3| ≤ Ka3``), ``m((Ka12 + √2 S)² + (g + Ka3 + S)²)^½``, which (40) bounds by the
    triangle inequality and ``‖·‖ ≤ √3 ‖·‖∞``."""
    if reading == "sound":
        return veh.mass * math.hypot(env.K_a12 + math.sqrt(2) * S, veh.gravity + env.K_a3 + S)
    return veh.mass * (veh.gravity + math.sqrt(3) * S + math.hypot(env.K_a12, env.K_a3))
