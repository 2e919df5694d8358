"""Hybrid MRP extraction (Appendix), after Mayhew, Sanfelice and Teel.

The attitude error arrives as a rotation matrix ``R̃`` (or a quaternion of
either sign). The extractor keeps

- a memory quaternion ``q̂`` (path lifting): the quaternion of ``R̃``
  nearest to ``q̂`` is ``Φ(q̂, R̃)``, the one of ``±q`` with ``q̂ᵀq ≥ 0``;
  ``dist(q̂, Q(R̃)) = 1 - q̂ᵀΦ(q̂, R̃)``. Jump ``Dl``: when ``dist ≥ αl``,
  ``q̂ ← Φ(q̂, R̃)``.
- a sign ``m ∈ {-1, +1}`` that selects the original or the shadow MRP set.
  Jump ``Dm`` (the controller's jump (49), ``ϑ̃ ← Υ(ϑ̃)``): when
  ``‖ϕ(m Φ(q̂, R̃))‖ ≥ 1 + δ``, ``m ← -m``.

Output ``ϑ̃ = ϕ(m Φ(q̂, R̃))``, always ``‖ϑ̃‖ ≤ 1 + δ`` (after a jump
``‖ϑ̃‖ ≤ 1/(1+δ)``). δ > 0 is the hysteresis that stops measurement noise
from chattering between the sets near a 180° error.
"""

from __future__ import annotations

import math

import numpy as np

from .rotation import quat_to_mrp, rot_to_quat


class HybridMRP:
    """Stateful hybrid extraction of the MRP error; see the module docstring."""

    def __init__(self, delta: float, alpha_l: float = 0.5):
        if not delta > 0.0:
            raise ValueError(f"delta must be > 0, got {delta!r}")
        if not 0.0 < alpha_l < 1.0:
            raise ValueError(f"alpha_l must be in (0, 1), got {alpha_l!r}")
        self.delta = float(delta)
        self.alpha_l = float(alpha_l)
        self.reset()

    def reset(self) -> None:
        """Forget the memory quaternion and the set: the next call starts afresh."""
        self.q_hat: np.ndarray | None = None
        self.m = 1
        self.jumps = 0

    def copy_state(self):
        return (None if self.q_hat is None else self.q_hat.copy(), self.m, self.jumps)

    def restore_state(self, state) -> None:
        q_hat, self.m, self.jumps = state
        self.q_hat = None if q_hat is None else q_hat.copy()

    def lift(self, q) -> np.ndarray:
        """Φ(q̂, ·): the sign of ``q`` nearest the memory quaternion."""
        q = np.asarray(q, dtype=float)
        if self.q_hat is not None and self.q_hat @ q < 0.0:
            return -q
        return q

    def update_quat(self, q) -> np.ndarray:
        """Advance with the error quaternion ``q`` (either sign); return ϑ̃."""
        q = np.asarray(q, dtype=float)
        if self.q_hat is None:
            # start on the shortest rotation: the sign with q0 ≥ 0, m = +1
            q = q if q[0] >= 0.0 else -q
            self.q_hat = q.copy()
            self.m = 1
        q = self.lift(q)
        if 1.0 - self.q_hat @ q >= self.alpha_l:  # jump Dl
            self.q_hat = q.copy()
        limit = 1.0 + self.delta
        mq = self.m * q
        if mq[0] <= -1.0 + 1e-12 or math.sqrt(float(mq[1:] @ mq[1:])) >= limit * (1.0 + mq[0]):
            self.m = -self.m  # jump Dm, (49c)
            self.jumps += 1
            mq = -mq
        return quat_to_mrp(mq)

    def update(self, R) -> np.ndarray:
        """Advance with the error rotation ``R̃``; return ϑ̃ with ‖ϑ̃‖ ≤ 1+δ."""
        return self.update_quat(rot_to_quat(R))
