"""Nested-saturation position loop with saturated integral action (Section 4).

All vectors are in the world frame (ENU, z up, gravity ``-g e3``).

Errors (13), (17): ``p̃ = p - pd``, ``ṽ = v - ṗd``, ``z2 = ṽ + σp(kp p̃)``.
Control (19):      ``up = -σv(kv z2) - σζ(kζ ζ) + g e3 + p̈d``,
integral state:    ``ζ̇ = σv(kv z2)``.
Thrust (16):       ``T = m ‖up‖``, thrust direction ``α = up/‖up‖``.

The derivatives ``u̇p`` and ``üp`` (44) feed ``ωd`` and ``ω̇d``. They are
computed in closed form from the state along the *nominal* loop (``R = Rd``
and no unknown disturbance), which needs no acceleration measurement:
``ṽ̇ = up - g e3 - p̈d = -σv(kv z2) - σζ(kζ ζ)`` and
``ṽ̈ = -kv σ'v ⊙ ż2 - kζ σ'ζ ⊙ ζ̇``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rotation import E3
from .saturation import Saturation


@dataclass(frozen=True)
class PositionOutput:
    """Everything the position loop computes at one instant (world frame)."""

    p_err: np.ndarray  # p̃, m
    v_err: np.ndarray  # ṽ, m/s
    z2: np.ndarray  # z2 = ṽ + σp(kp p̃), m/s
    sigma_p: np.ndarray  # σp(kp p̃)
    sigma_v: np.ndarray  # σv(kv z2)
    sigma_zeta: np.ndarray  # σζ(kζ ζ)
    zeta_dot: np.ndarray  # ζ̇ = σv(kv z2)
    u_p: np.ndarray  # up (19), m/s²
    u_p_dot: np.ndarray  # u̇p (44), m/s³
    u_p_ddot: np.ndarray  # üp, m/s⁴
    thrust: float  # T = m‖up‖ (16), N


def position_law(
    p,
    v,
    zeta,
    pd,
    pd_dot,
    pd_ddot,
    pd_dddot,
    pd_ddddot,
    k_p,
    k_v,
    k_zeta,
    sat_p: Saturation,
    sat_v: Saturation,
    sat_zeta: Saturation,
    mass: float,
    g: float,
) -> PositionOutput:
    """Evaluate (13)–(19) and (44) for the current state and reference."""
    p_err = p - pd  # (13)
    v_err = v - pd_dot  # (13)
    s_p, dp1, dp2 = sat_p.with_derivatives(k_p * p_err)
    z2 = v_err + s_p  # (17)
    s_v, dv1, dv2 = sat_v.with_derivatives(k_v * z2)
    s_z, dz1, dz2 = sat_zeta.with_derivatives(k_zeta * zeta)
    u_p = -s_v - s_z + g * E3 + pd_ddot  # (19)
    zeta_dot = s_v  # (19) integral state
    thrust = mass * math.sqrt(float(u_p @ u_p))  # (16)

    # (44) along the nominal loop (σ', σ'' from the same pass as σ)
    v_err_dot = -s_v - s_z  # nominal ṽ̇
    z2_dot = v_err_dot + k_p * dp1 * v_err
    v_err_ddot = -k_v * dv1 * z2_dot - k_zeta * dz1 * zeta_dot
    z2_ddot = v_err_ddot + k_p**2 * dp2 * v_err * v_err + k_p * dp1 * v_err_dot
    zeta_ddot = k_v * dv1 * z2_dot
    u_p_dot = -k_v * dv1 * z2_dot - k_zeta * dz1 * zeta_dot + pd_dddot
    u_p_ddot = (
        -(k_v**2) * dv2 * z2_dot * z2_dot
        - k_v * dv1 * z2_ddot
        - k_zeta**2 * dz2 * zeta_dot * zeta_dot
        - k_zeta * dz1 * zeta_ddot
        + pd_ddddot
    )
    return PositionOutput(p_err, v_err, z2, s_p, s_v, s_z, zeta_dot, u_p, u_p_dot, u_p_ddot, thrust)
