"""Saturated hybrid MRP attitude law (Section 5), body frame (FLU).

Error (45): ``R̃ = Rdᵀ R``, MRP error ``ϑ̃`` from :class:`HybridMRP`;
(46): ``ω̄ = R̃ᵀ ωd``, ``ω̃ = ω - ω̄``.
Control (47): ``τ = -T(ϑ̃)ᵀ σϑ(kϑ ϑ̃) - σω(kω ω̃) - σϵ(kϵ ϵ̃) - τf``,
feed-forward (48): ``τf = [Jω̄]× ω̄ - J R̃ᵀ ω̇d``,
integral state: ``ϵ̃̇ = kϑ ω̃`` (the paper's, ``attitude_integral='rate'``).

Remedy option ``attitude_integral='rate_mrp'``: ``ϵ̃̇ = kϑ (ω̃ + c_ϵ ϑ̃)``.
The paper's integral remembers the rotation travelled, not the attitude
error, so any (ϑ̃, ϵ̃) with ``T(ϑ̃)ᵀσϑ(kϑϑ̃) + σϵ(kϵϵ̃) = dϑ`` is at rest on
``{ω̃ = 0}`` and the attitude can settle with an offset; the added
``c_ϵ ϑ̃`` term makes ``ϑ̃ = 0`` the only rest point. Option
``attitude_integral='mrp'``: ``ϵ̃̇ = kϑ c_ϵ ϑ̃``, an integral of the attitude
error alone, which neither remembers rotations (flips) nor integrates the
mismatch between ωd and the true rate of Rd. Both keep the same
``σϵ`` saturation, so the torque bound ``ι`` of (60) is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rotation import cross, mrp_kinematics
from .saturation import Saturation

ATTITUDE_INTEGRALS = ("rate", "rate_mrp", "mrp")


@dataclass(frozen=True)
class AttitudeOutput:
    torque: np.ndarray  # τ (47), N m, body frame
    sigma_theta: np.ndarray  # σϑ(kϑ ϑ̃)
    sigma_omega: np.ndarray  # σω(kω ω̃)
    sigma_eps: np.ndarray  # σϵ(kϵ ϵ̃)
    tau_f: np.ndarray  # τf (48)
    omega_err: np.ndarray  # ω̃ (46), rad/s
    omega_bar: np.ndarray  # ω̄ = R̃ᵀωd, rad/s
    eps_dot: np.ndarray  # ϵ̃̇


def attitude_law(
    theta,
    R_tilde,
    omega,
    omega_d,
    omega_d_dot,
    eps,
    J,
    k_theta,
    k_omega,
    k_eps,
    sat_theta: Saturation,
    sat_omega: Saturation,
    sat_eps: Saturation,
    attitude_integral: str = "rate",
    c_eps: float = 0.0,
) -> AttitudeOutput:
    """Evaluate (46)–(48) for the MRP error ``theta`` of ``R_tilde = Rdᵀ R``."""
    omega_bar = R_tilde.T @ omega_d  # (46)
    omega_err = omega - omega_bar  # (46)
    Jd = np.diag(J)
    tau_f = cross(Jd @ omega_bar, omega_bar) - Jd @ (R_tilde.T @ omega_d_dot)  # (48)
    s_th = sat_theta(k_theta * theta)
    s_om = sat_omega(k_omega * omega_err)
    s_ep = sat_eps(k_eps * eps)
    torque = -mrp_kinematics(theta).T @ s_th - s_om - s_ep - tau_f  # (47)
    eps_dot = attitude_integral_rate(attitude_integral, k_theta, c_eps, omega_err, theta)
    return AttitudeOutput(torque, s_th, s_om, s_ep, tau_f, omega_err, omega_bar, eps_dot)


def attitude_integral_rate(attitude_integral: str, k_theta, c_eps, omega_err, theta):
    """ϵ̃̇ of the chosen integral (see the module docstring); elementwise, so ``omega_err``
    and ``theta`` may be one vehicle's (3,) or a batch's (N, 3)."""
    if attitude_integral == "rate":
        return k_theta * omega_err  # paper: ϵ̃̇ = kϑ ω̃
    if attitude_integral == "rate_mrp":
        return k_theta * (omega_err + c_eps * theta)
    if attitude_integral == "mrp":
        return k_theta * c_eps * theta
    raise ValueError(f"unknown attitude_integral {attitude_integral!r}; choose one of {ATTITUDE_INTEGRALS}")
