"""What the controller node does with each input, without ROS.

:class:`Supervisor` owns the :class:`TrackingController`, the reference
buffer, the flip and the failsafe. The node converts each message into the
plain values taken here and publishes what comes back; every decision
(which law runs, what is rejected, when the failsafe engages) is made here
so that it is testable without DDS.

Modes:

``waiting``   no valid odometry yet: nothing is published.
``hold``      odometry but no reference: hold the position and yaw of the
              first valid odometry (a hover reference).
``tracking``  the full law (13)–(19), (45)–(48) on the buffered reference.
``flip``      the attitude loop alone on a 360° Rd (see :mod:`.flip`).
``failsafe_hover``  odometry older than ``odom_timeout``: hover thrust
              ``m g`` with zero torque (the attitude loop cannot close
              without attitude feedback; level flight needs the vehicle to be
              level when the odometry stops). After ``cut_timeout`` more:
``failsafe_cut``    zero thrust.
``disarmed``  zero thrust and zero rotor commands; the integral and hybrid
              states are cleared when arming again.

One command per stamp: every command produced here carries a stamp later than
every command before it (the simulator in lockstep and the analysis match
commands to odometry by stamp; the simulator drops a command older than the
one it holds). The answer to odometry ``t`` is stamped ``t``; the commands
:meth:`Supervisor.on_tick` makes while no odometry comes (failsafe, disarm)
are stamped after the last odometry, and are never repeated at one stamp.

Times are seconds on the node's clock (sim time under ``use_sim_time``).
Frames: world ENU, body FLU (REP-103).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from .certifier import Certificate, certify
from .controller import Command, InputError, TrackingController, VehicleState
from .flip import Flip
from .reference_buffer import ReferenceBuffer, ReferencePoints, check_points
from .rotation import quat_to_rot, rot_z
from .trajectory import Reference, certified_envelope

FAILSAFES = ("hover_then_cut", "cut")
_QUAT_NORM_TOL = 1e-3


def state_from_odometry(position, quaternion_wxyz, linear_body, angular_body) -> VehicleState:
    """A :class:`VehicleState` from nav_msgs/Odometry content.

    ``position`` world; ``quaternion_wxyz`` body → world (scalar first);
    ``linear_body``, ``angular_body`` the twist in the child (body) frame,
    as nav_msgs/Odometry defines it: the world velocity is ``R v_body``.
    Raises :class:`InputError` naming the message field.
    """
    fields = (("pose.pose.position", position, 3), ("pose.pose.orientation", quaternion_wxyz, 4),
              ("twist.twist.linear", linear_body, 3), ("twist.twist.angular", angular_body, 3))
    arrs = [np.asarray(x, dtype=float) for _, x, _ in fields]
    shapes_ok = all(a.shape == (n,) for a, (_, _, n) in zip(arrs, fields))
    if not (shapes_ok and np.isfinite(np.concatenate(arrs)).all()):   # one test on every odometry
        for a, (name, x, n) in zip(arrs, fields):
            if a.shape != (n,) or not np.isfinite(a).all():
                raise InputError(f"{name} must be {n} finite numbers, got {np.asarray(x).tolist()}",
                                 field=name)
    p, q, v_b, w_b = arrs
    nq = math.sqrt(float(q @ q))
    if abs(nq - 1.0) > _QUAT_NORM_TOL:
        raise InputError(f"pose.pose.orientation must be a unit quaternion, got norm {nq:.6g}",
                         field="pose.pose.orientation")
    R = quat_to_rot(q / nq)
    return VehicleState(p, R @ v_b, R, w_b)


def hold_reference(state: VehicleState) -> Reference:
    """Hover at the position and yaw of ``state`` (Rr = Rz(ψ), all derivatives zero)."""
    R = state.rotation
    z = np.zeros(3)
    return Reference(state.position.copy(), z, z.copy(), z.copy(), z.copy(),
                     rot_z(math.atan2(R[1, 0], R[0, 0])), z.copy(), z.copy())


@dataclass(frozen=True)
class SupervisorParams:
    odom_timeout: float = 0.2          # s: older odometry → failsafe
    cut_timeout: float = 1.0           # s after the failsafe engages: thrust cut
    failsafe: str = "hover_then_cut"   # or 'cut'
    envelope_tolerance: float = 0.05   # relative slack on the envelope checks of references
    start_enabled: bool = True

    def check(self) -> None:
        for name in ("odom_timeout", "cut_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0, got {v!r}", field=name)
        if self.failsafe not in FAILSAFES:
            raise InputError(f"failsafe must be one of {list(FAILSAFES)}, got {self.failsafe!r}",
                             field="failsafe")
        if not (math.isfinite(self.envelope_tolerance) and self.envelope_tolerance >= 0):
            raise InputError(f"envelope_tolerance must be >= 0, got {self.envelope_tolerance!r}",
                             field="envelope_tolerance")


class Supervisor:
    """Modes, input checks, flip and failsafe around one :class:`TrackingController`."""

    def __init__(self, cfg, params: SupervisorParams = SupervisorParams(),
                 certificate: Certificate | None = None):
        params.check()
        self.params = params
        self.cfg = cfg
        self.certificate = certify(cfg) if certificate is None else certificate
        self.ctrl = TrackingController(cfg)
        self.envelope = certified_envelope(cfg)
        self.buffer = ReferenceBuffer()
        self.enabled = params.start_enabled
        self.rejected: Counter = Counter()     # field → count
        self.duplicates = 0
        self.unanswered = 0                     # odometry stamped at or before a command sent (on_tick)
        self.flip: Flip | None = None
        self.flip_pending: float | None = None  # start time of a scheduled flip
        self.flips_done = 0
        self._hold: Reference | None = None
        self._t_odom: float | None = None      # stamp of the last accepted odometry
        self._t_recv: float | None = None      # node time it was received
        self._failsafe_since: float | None = None
        self._last_Rd: np.ndarray | None = None
        self.last_command: Command | None = None
        self.mode = "waiting" if self.enabled else "disarmed"

    # -- configuration -----------------------------------------------------
    def reconfigure(self, cfg, certificate: Certificate | None = None) -> None:
        """Swap in ``cfg`` (already validated and certified by the caller),
        keeping ζ, ϵ̃, the hybrid state and the time of the last update."""
        old = self.ctrl
        self.cfg = cfg
        self.certificate = certify(cfg) if certificate is None else certificate
        self.envelope = certified_envelope(cfg)
        self.ctrl = TrackingController(cfg)
        self.ctrl.zeta, self.ctrl.eps = old.zeta.copy(), old.eps.copy()
        self.ctrl._zeta_dot, self.ctrl._eps_dot = old._zeta_dot.copy(), old._eps_dot.copy()
        self.ctrl.t_last = old.t_last
        self.ctrl.hybrid.restore_state(old.hybrid.copy_state())

    def set_params(self, params: SupervisorParams) -> None:
        params.check()
        self.params = params

    # -- inputs --------------------------------------------------------------
    def reject(self, err: Exception, source: str) -> None:
        """Count a rejected ``source`` message ('odom', 'reference', ...) by the field it names."""
        self.rejected[f"{source}.{getattr(err, 'field', None) or type(err).__name__}"] += 1

    def on_reference(self, pts: ReferencePoints) -> None:
        """Check and buffer reference points; raises :class:`ReferenceError` (buffer
        unchanged; the caller counts it with :meth:`reject`)."""
        k = self.buffer.known_prefix(pts)
        n = np.asarray(pts.t).size
        if k == n:
            return                              # nothing new (a moving window's repeat)
        if k > 1:                               # keep one known point: the joining segment is checked
            pts = pts.select(slice(k - 1, None))
        self.buffer.insert(check_points(pts, self.envelope, self.params.envelope_tolerance))

    def on_odometry(self, t: float, state: VehicleState, t_received: float) -> Command | None:
        """Run the law for odometry stamped ``t``; None while disarmed-and-waiting.

        Raises :class:`InputError` (counted, nothing changed) for a stamp that
        does not increase; a repeated stamp is a duplicate: counted apart and
        answered with None. So is odometry stamped at or before a command
        :meth:`on_tick` already sent (counted in ``unanswered``): its state is
        taken (the failsafe ends, the law runs) but an answer would repeat that
        stamp or go back in time.
        """
        if not math.isfinite(t):
            err = InputError(f"header.stamp must be finite, got {t!r}", field="header.stamp")
            self.reject(err, "odom")
            raise err
        if self._t_odom is not None and t <= self._t_odom:
            if t == self._t_odom:
                self.duplicates += 1
                return None
            err = InputError(f"header.stamp {t:.9f} s goes backwards (previous {self._t_odom:.9f} s)",
                             field="header.stamp")
            self.reject(err, "odom")
            raise err
        recovering = self.mode.startswith("failsafe")
        self._t_odom, self._t_recv = t, t_received
        self._failsafe_since = None
        if not self.enabled:
            self.mode = "disarmed"
            return self._answer(self.disarmed_command(t))
        if recovering:
            self.ctrl.t_last = None            # do not integrate over the gap
            self.flip = self.flip_pending = None
        if self._hold is None:
            self._hold = hold_reference(state)
        if self.flip_pending is not None and t >= self.flip_pending - 1e-9 and self._last_Rd is not None:
            # as the core's closed loop does: Rd of the last tracking step, start at the set time
            self.flip = Flip(min(self.flip_pending, t), self.cfg.simulation.flip_duration, self._last_Rd.copy(),
                             self.cfg.simulation.flip_axis)
            self.flip_pending = None
        try:
            if self.flip is not None and self.flip.active(t):
                self.mode = "flip"
                ref = self.buffer.sample(t) if not self.buffer.empty() else self._hold
                Rd, wd, wdd, T = self.flip.sample(t, self.cfg.vehicle.mass, self.cfg.vehicle.gravity)
                cmd = self.ctrl.update_attitude(t, state, Rd, wd, wdd, T, ref)
            else:
                if self.flip is not None:
                    self.flip, self.flips_done = None, self.flips_done + 1
                if self.buffer.empty():
                    self.mode, ref = "hold", self._hold
                else:
                    self.mode, ref = "tracking", self.buffer.sample(t)
                cmd = self.ctrl.update(t, state, ref)
                self._last_Rd = cmd.R_d
        except InputError as e:
            self.reject(e, "odom")
            raise
        return self._answer(self._guard(cmd))

    def on_tick(self, now: float) -> Command | None:
        """The command to publish at node time ``now`` outside the odometry's answers, or None.

        Only while the odometry is older than ``odom_timeout``: armed, the failsafe;
        disarmed, one zero command if the last command sent was not zero already.
        Stamped ``t_odom + age`` (after the last odometry) and only when that stamp is
        later than the last command's: with the clock standing still (sim time),
        one command per clock value, never two at one stamp.

        While the odometry flows nothing is sent here: the next odometry's answer
        carries the change (zero thrust from the next stamp on after a disarm).
        """
        if self._t_recv is None:
            return None                         # nothing was ever answered: nothing to stop
        age = now - self._t_recv
        if age <= self.params.odom_timeout:
            return None
        t = self._t_odom + age                  # a stamp after the last odometry
        if not self.enabled:
            # Disarmed with the odometry stopped: no next odometry will answer with zero
            # and the rig holds the last command (maybe the hover failsafe), so a zero goes
            # out now, once, at an unanswered stamp after the last odometry.
            last = self.last_command
            if last is None or (last.thrust == 0.0 and not np.any(last.rotor_thrusts)
                                and not np.any(last.torque)):
                return None
            t = max(t, last.t + 1e-9)           # the clock stood still since that command: 1 ns on
            return self._send(self.disarmed_command(t))
        if self._failsafe_since is None:
            self._failsafe_since = now
            self.flip = self.flip_pending = None
        cut = (self.params.failsafe == "cut"
               or now - self._failsafe_since > self.params.cut_timeout)
        self.mode = "failsafe_cut" if cut else "failsafe_hover"
        v = self.cfg.vehicle
        return self._send(self._open_loop(t, self.mode, 0.0 if cut else v.mass * v.gravity))

    # -- services --------------------------------------------------------------
    def request_flip(self, start: float | None = None) -> tuple[bool, str]:
        """A 360° flip (position loop bypassed) from the next odometry, or, with ``start``
        later than the last odometry, from the first odometry stamped ``start`` or later
        (so that a lockstep run flips at the same step whenever the request arrived)."""
        s = self.cfg.simulation
        if self.mode not in ("tracking", "hold") or self._last_Rd is None:
            return False, f"flip refused: mode is '{self.mode}' (needs 'tracking' or 'hold')"
        if self.flip is not None or self.flip_pending is not None:
            return False, "flip refused: a flip is already running or scheduled"
        peak = Flip.peak_rate(s.flip_duration)
        lam = self.certificate.lambdas["Lambda_omega"]
        if peak > lam:
            return False, (f"flip refused: peak rate {peak:.3g} rad/s of a {s.flip_duration} s flip "
                           f"exceeds the certified Λω = {lam:.3g} rad/s (raise simulation.flip_duration)")
        if start is not None and math.isfinite(start) and start > self._t_odom:
            self.flip_pending = float(start)
            return True, f"{s.flip_axis} flip of {s.flip_duration} s scheduled at t = {start:.3f} s"
        t0 = self._t_odom + 1e-9
        self.flip = Flip(t0, s.flip_duration, self._last_Rd.copy(), s.flip_axis)
        return True, f"{s.flip_axis} flip of {s.flip_duration} s started at t = {t0:.3f} s"

    def set_enabled(self, enabled: bool) -> str:
        """Arm or disarm. Publishes nothing by itself: disarmed, the next odometry is
        answered with zero (its stamp is new); should no odometry come, :meth:`on_tick`
        sends the zero (the node calls it right after a disarm)."""
        if enabled and not self.enabled:
            self.reset()
        self.enabled = bool(enabled)
        if not enabled:
            self.flip = self.flip_pending = None
            self.mode = "disarmed"
        else:
            self.mode = "waiting" if self._t_odom is None else self.mode
        return "armed" if enabled else "disarmed: zero thrust"

    def reset(self) -> None:
        """Clear ζ, ϵ̃ and the hybrid state; hold the next odometry's pose until a reference."""
        self.ctrl.reset()
        self.flip = self.flip_pending = None
        self._hold = None

    # -- internals ---------------------------------------------------------------
    def _open_loop(self, t: float, mode: str, thrust: float) -> Command:
        c = self.ctrl
        z = np.zeros(3)
        rotors = c.allocation.saturate(c.allocation.rotors_from_wrench(thrust, z))
        R = np.eye(3) if self._last_Rd is None else self._last_Rd
        return Command(float(t), mode, float(thrust), z, rotors, False, z, z, z, z, z, z, z, z, z, z,
                       c.hybrid.m, c.hybrid.jumps, R, z, z, thrust / self.cfg.vehicle.mass * np.array([0, 0, 1.0]),
                       c.zeta.copy(), c.eps.copy())

    def disarmed_command(self, t: float) -> Command:
        """Zero thrust, zero torque, zero rotor commands at ``t``: a stamp not answered yet
        (the odometry's, in :meth:`on_odometry`; one after it in :meth:`on_tick`)."""
        return self._open_loop(t, "disarmed", 0.0)

    def _guard(self, cmd: Command) -> Command:
        """Last line: finite, inside the certified bounds and the rotor limits."""
        cert = self.certificate
        T = float(min(max(cmd.thrust, 0.0), cert.thrust_max))
        tmax = np.asarray(cert.torque_max, float)
        tau = np.clip(cmd.torque, -tmax, tmax)
        rot = self.ctrl.allocation.saturate(cmd.rotor_thrusts)
        if not (math.isfinite(T) and np.isfinite(tau).all() and np.isfinite(rot).all()):
            self.rejected["non_finite_command"] += 1
            return self._open_loop(cmd.t, "failsafe_hover", self.cfg.vehicle.mass * self.cfg.vehicle.gravity)
        if T != cmd.thrust or np.any(tau != cmd.torque):
            self.rejected["command_clipped"] += 1
            cmd = replace(cmd, thrust=T, torque=tau)
        return cmd

    def _store(self, cmd: Command) -> Command:
        self.last_command = cmd
        return cmd

    def _after_last(self, t: float) -> bool:
        """``t`` is later than the last command's stamp, to the nanosecond of the messages."""
        last = self.last_command
        return last is None or round(t * 1e9) > round(last.t * 1e9)

    def _answer(self, cmd: Command) -> Command | None:
        """The answer to the odometry stamped ``cmd.t``, unless on_tick sent a command at that
        stamp or later (the simulator drops it as late; the analysis would see two)."""
        if not self._after_last(cmd.t):
            self.unanswered += 1
            return None
        return self._store(cmd)

    def _send(self, cmd: Command) -> Command | None:
        """An on_tick command, if its stamp is new (a clock standing still gives one)."""
        return self._store(cmd) if self._after_last(cmd.t) else None

    def odometry_age(self, now: float) -> float | None:
        return None if self._t_recv is None else now - self._t_recv
