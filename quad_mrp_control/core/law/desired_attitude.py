"""Desired attitude (11)–(12) and its exact body rate and acceleration (42)–(43).

``Rd = Rs Rr`` with ``Rs = I + [β]× + [β]×²/(1 + cos θ)``,
``β = (Rr e3) × α``, ``cos θ = (Rr e3)·α``, ``α = up/‖up‖`` (world frame).
Then ``Rd e3 = α`` and ``Rd`` is the rotation closest to ``Rr`` with that
thrust axis. ``ωd`` and ``ω̇d`` are body-frame (of ``Rd``) and satisfy
``Ṙd = Rd [ωd]×`` exactly.

With ``n = ‖up‖``, ``x = Rdᵀu̇p/n``, ``ṅ = n x3``, ``y = Rdᵀüp/n``:

- (42) ``(ωd1, ωd2) = (-x2, x1)``;
- (43), corrected (the printed form loses a sign and a term):
  ``(ω̇d1, ω̇d2) = (-w2, w1) - 2 (ṅ/n)(ωd1, ωd2)`` with ``w = y - [ωd]×² e3``;
- third components: the exact body z rate ``ωd3 = e3ᵀωr + (Rr e3)·Ωs`` with
  ``[Ωs]× = RsᵀṘs`` and its exact derivative. The paper prints
  ``ωd3 = e3ᵀωr``, ``ω̇d3 = e3ᵀω̇r``, which drops the twist of ``Rs``; that
  form is kept as the option ``exact_yaw_rate=False``.
"""

from __future__ import annotations

import math

import numpy as np

from .rotation import I3, cross, skew


class DesiredAttitudeError(ValueError):
    """Raised when the thrust direction is opposite to Rr e3 (Assumption 2)."""


def _unit_derivatives(u, u_dot, u_ddot):
    """α = u/‖u‖ with its first and second time derivatives."""
    n = math.sqrt(float(u @ u))
    a = u / n
    n_dot = a @ u_dot
    a_dot = u_dot / n - u * n_dot / n**2
    n_ddot = a_dot @ u_dot + a @ u_ddot
    a_ddot = u_ddot / n - 2.0 * u_dot * n_dot / n**2 - u * n_ddot / n**2 + 2.0 * u * n_dot**2 / n**3
    return n, n_dot, a, a_dot, a_ddot


def desired_attitude(u_p, u_p_dot, u_p_ddot, R_r, omega_r, omega_r_dot, exact_yaw_rate: bool = True):
    """Return ``(Rd, ωd, ω̇d)`` from up and its derivatives and the attitude reference.

    ``R_r`` is body→world, ``omega_r`` and ``omega_r_dot`` are in the body
    frame of ``Rr`` (``Ṙr = Rr[ωr]×``).
    """
    n, n_dot, a, a_dot, a_ddot = _unit_derivatives(
        np.asarray(u_p, float), np.asarray(u_p_dot, float), np.asarray(u_p_ddot, float)
    )
    R_r = np.asarray(R_r, float)
    w1, w2, w3 = (float(x) for x in omega_r)
    wd1, wd2 = float(omega_r_dot[0]), float(omega_r_dot[1])
    b = R_r[:, 2]  # Rr e3
    b_dot = R_r @ np.array([w2, -w1, 0.0])  # Rr (ωr × e3)
    b_ddot = R_r @ np.array([w1 * w3 + wd2, w2 * w3 - wd1, -(w1 * w1 + w2 * w2)])  # Rr (ωr×(ωr×e3) + ω̇r×e3)
    c = float(b @ a)  # cos θ
    if 1.0 + c < 1e-9:
        raise DesiredAttitudeError(
            f"thrust direction {a.tolist()} is opposite to Rr e3 {b.tolist()} (cos θ = {c:.3g})"
        )
    beta = cross(b, a)  # (12) rotation axis · sin θ
    beta_dot = cross(b_dot, a) + cross(b, a_dot)
    beta_ddot = cross(b_ddot, a) + 2.0 * cross(b_dot, a_dot) + cross(b, a_ddot)
    c_dot = float(b_dot @ a + b @ a_dot)
    c_ddot = float(b_ddot @ a + 2.0 * b_dot @ a_dot + b @ a_ddot)
    B = skew(beta)
    R_s = I3 + B + (B @ B) / (1.0 + c)  # (12) Rodrigues
    R_d = R_s @ R_r  # (12)

    # Exact rates of Rs from its unit quaternion q = (s, β/(2s)), s = cos(θ/2) = √((1+c)/2)
    # (the same Rs: 2s[β/2s]× = [β]×, 2[β/2s]×² = [β]×²/(1+c)): with q̄ the conjugate,
    # [Ωs]× = RsᵀṘs gives Ωs = 2 vec(q̄ ⊗ q̇), and Ω̇s = 2 vec(q̄ ⊗ q̈) (vec(q̄̇ ⊗ q̇) = 0)
    sq = math.sqrt(0.5 * (1.0 + c))
    s_dot = c_dot / (4.0 * sq)
    s_ddot = c_ddot / (4.0 * sq) - c_dot * c_dot / (16.0 * sq**3)
    qv = beta / (2.0 * sq)
    qv_dot = beta_dot / (2.0 * sq) - beta * (s_dot / (2.0 * sq * sq))
    qv_ddot = (
        beta_ddot / (2.0 * sq)
        - beta_dot * (s_dot / (sq * sq))
        - beta * (s_ddot / (2.0 * sq * sq) - s_dot * s_dot / sq**3)
    )
    Om_s = 2.0 * (sq * qv_dot - s_dot * qv - cross(qv, qv_dot))
    Om_s_dot = 2.0 * (sq * qv_ddot - s_ddot * qv - cross(qv, qv_ddot))
    # ωd = RrᵀΩs + ωr
    omega_tw = R_r.T @ Om_s
    omega_tw_dot = -cross(omega_r, omega_tw) + R_r.T @ Om_s_dot

    # third components: exact twist of Rs, or the printed e3ᵀωr, e3ᵀω̇r
    if exact_yaw_rate:
        wd3 = omega_r[2] + omega_tw[2]
        wd3_dot = omega_r_dot[2] + omega_tw_dot[2]
    else:
        wd3, wd3_dot = omega_r[2], omega_r_dot[2]

    x = R_d.T @ u_p_dot / n
    y = R_d.T @ u_p_ddot / n
    omega_d = np.array([-x[1], x[0], wd3])  # (42)
    od1, od2, od3 = float(omega_d[0]), float(omega_d[1]), float(omega_d[2])
    w = y - np.array([od1 * od3, od2 * od3, -(od1 * od1 + od2 * od2)])  # y - [ωd]×² e3
    omega_d_dot = np.array(
        [-w[1] - 2.0 * (n_dot / n) * omega_d[0], w[0] - 2.0 * (n_dot / n) * omega_d[1], wd3_dot]
    )  # (43), corrected
    return R_d, omega_d, omega_d_dot
