"""The geometric SE(3) tracking law of Lee, Leok and McClamroch (CDC 2010): the baseline.

It is the law most users would fly instead of the paper's, in the form RotorPy's
``SE3Control`` made common (no feed-forward of the desired attitude's rates beyond
the yaw rate). Nothing here bounds the thrust or the torque: the campaign shows how
far it goes past the MRP law's certified bounds and the actuator limits.

Frames: world ENU (z up, gravity ``-g e3``), body FLU (REP-103); ``R`` body → world,
``ω`` in the body frame. Every array may carry leading batch axes (``(..., 3)``,
``(..., 3, 3)``): one home for the single vehicle and the batch engine.

Position:  ``e_p = p - pd``, ``e_v = v - ṗd``,
           ``f = m (-k_x e_p - k_v e_v + p̈d + g e3)``            (desired force, world)
Thrust:    ``T = f · R e3``
Attitude:  ``b3d = f/‖f‖``, ``b2d = b3d × b1r / ‖b3d × b1r‖`` (``b1r = Rr e1``, the
           reference's heading), ``b1d = b2d × b3d``, ``Rd = [b1d b2d b3d]``
Errors:    ``e_R = ½ (Rdᵀ R - Rᵀ Rd)^∨``, ``e_ω = ω - Rᵀ Rd ωd`` with
           ``ωd = ψ̇r Rdᵀ e3`` (``ψ̇r = e3 · Rr ωr``, the reference's yaw rate)
Torque:    ``τ = J (-k_R e_R - k_ω e_ω) + ω × J ω``

Gains are accelerations (``k_x`` 1/s², ``k_v`` 1/s, ``k_R`` 1/s², ``k_ω`` 1/s), the
attitude ones multiplied by the inertia, as in RotorPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .allocation import Allocation
from .controller import Actuation, Command, LawTerms, VehicleState, check_reference, check_state
from .rotation import E3


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _vee_antisym(S: np.ndarray) -> np.ndarray:
    """``½ (S - Sᵀ)^∨`` of (..., 3, 3) matrices."""
    return 0.5 * np.stack(
        (S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]), axis=-1
    )


@dataclass(frozen=True)
class SE3Output:
    """One evaluation of the law (leading axes as the inputs')."""

    thrust: np.ndarray  # T, N
    torque: np.ndarray  # τ, N m, body
    force: np.ndarray  # f, N, world
    R_d: np.ndarray  # Rd, body → world
    omega_d: np.ndarray  # ωd, rad/s, body of Rd
    e_p: np.ndarray  # m, world
    e_v: np.ndarray  # m/s, world
    e_R: np.ndarray  # attitude error (rad for small angles), body
    e_omega: np.ndarray  # rad/s, body


def se3_law(p, v, R, w, pd, vd, ad, Rr, wr, mass, g, J, k_x, k_v, k_R, k_omega) -> SE3Output:
    """The law at one instant; see the module docstring. ``J`` the diagonal (3,)."""
    J = np.asarray(J, float)
    e_p, e_v = p - pd, v - vd
    f = mass * (-k_x * e_p - k_v * e_v + ad + g * E3)
    b3 = R[..., :, 2]
    T = np.einsum("...i,...i->...", f, b3)
    b3d = _unit(f)
    b2d = _unit(np.cross(b3d, Rr[..., :, 0]))
    b1d = np.cross(b2d, b3d)
    R_d = np.stack((b1d, b2d, b3d), axis=-1)
    yaw_rate = np.einsum("...i,...i->...", Rr[..., 2, :], wr)  # e3 · Rr ωr
    omega_d = yaw_rate[..., None] * R_d[..., 2, :]  # ψ̇r Rdᵀ e3
    Rt_Rd = np.swapaxes(R, -1, -2) @ R_d
    e_R = _vee_antisym(np.swapaxes(Rt_Rd, -1, -2))  # ½ (Rdᵀ R - Rᵀ Rd)^∨
    e_w = w - np.einsum("...ij,...j->...i", Rt_Rd, omega_d)
    tau = J * (-k_R * e_R - k_omega * e_w) + np.cross(w, J * w)
    return SE3Output(T, tau, f, R_d, omega_d, e_p, e_v, e_R, e_w)


class SE3Controller:
    """The baseline for one vehicle, with the interface of ``TrackingController``:
    ``update(t, state, ref)`` returns a :class:`Command` (the law's terms it has no
    counterpart for, the σ and the MRP set, are zero and +1). It has no state: no integral,
    no hybrid set."""

    def __init__(self, cfg):
        self.cfg = cfg
        c, v = cfg.controller, cfg.vehicle
        self.gains = (c.se3_k_x, c.se3_k_v, c.se3_k_R, c.se3_k_omega)
        self.J = np.asarray(v.inertia, float)
        self.allocation = Allocation(v.arm_length, tuple(v.yaw_coefficients), tuple(v.rotor_thrust_max))

    def update(self, t: float, state: VehicleState, ref) -> Command:
        state, ref = check_state(state), check_reference(ref)
        v = self.cfg.vehicle
        out = se3_law(
            state.position, state.velocity, state.rotation, state.angular_velocity, ref.position,
            ref.velocity, ref.acceleration, ref.rotation, ref.angular_velocity, v.mass, v.gravity,
            self.J, *self.gains,
        )  # fmt: skip
        raw = self.allocation.rotors_from_wrench(float(out.thrust), out.torque)  # (9)
        rotors = self.allocation.saturate(raw)
        z = np.zeros(3)
        terms = LawTerms(
            sigma_p=z, sigma_v=z, sigma_zeta=z, sigma_theta=z, sigma_omega=z, sigma_eps=z,
            p_err=out.e_p, v_err=out.e_v, theta_err=out.e_R, omega_err=out.e_omega, mrp_set=1, jumps=0,
            R_d=out.R_d, omega_d=out.omega_d, omega_d_dot=z, u_p=out.force / v.mass, zeta=z, eps=z,
        )  # fmt: skip
        act = Actuation(float(out.thrust), out.torque, rotors, bool(np.any(np.abs(rotors - raw) > 1e-12)))
        return Command(float(t), "tracking", act, terms)
