"""What the controller node does with each input, without ROS.

:class:`Supervisor` owns the controller of ``controller.law`` (the paper's
:class:`TrackingController`, or the SE(3) baseline), the reference
buffer, the flip and the failsafe. The node converts each message into the
plain values taken here and publishes what comes back; every decision
(which law runs, what is rejected, when the failsafe engages) is made here
so that it is testable without DDS.

Modes:

``waiting``   no valid odometry yet: nothing is published.
``hold``      odometry but no reference: hold the position and yaw of the
              first valid odometry (a hover reference).
``tracking``  the full law (13)–(19), (45)–(48) on the buffered reference.
``flip``      the attitude loop alone on a 360° Rd (see :mod:`.sim.flip`).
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

Odometry checks (:meth:`Supervisor.on_odometry`), each rejected, counted by the
message field it names and leaving the law's state untouched: a stamp more than
``max_stamp_lead`` ahead of the node's clock (never taken as the last stamp, so
one future stamp cannot lock the controller out); a stamp that goes backwards,
unless ``resync_count`` consecutive backward stamps increase consistently with
each other and with the node's clock (a restarted mocap or simulator): then the
stamp history is started again from them (counted in ``resyncs``); implausible
values (``|ω| > max_angular_rate``, ``|v| > max_speed``, ``|p| > max_position``,
a position farther from the last accepted one than ``max_speed·dt +
position_jump_margin``), which are finite spikes that would wind the saturated
integrals up. :meth:`Supervisor.reset` clears the stamp and position history.

Times are seconds on the node's clock (sim time under ``use_sim_time``), plus,
optionally, a steady (wall) time: odometry not accepted for ``wall_timeout``
of steady time engages the failsafe too, whatever the node's clock says (a dead
``/clock``); its commands are stamped as above, or, with the node's clock
standing still, 1 ns after the last command and only when the mode changes.
Frames: world ENU, body FLU (REP-103).
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from .config import ConfigError, Flag, Integer, OneOf, Real, key, keys_of
from .law.certifier import Certificate, certify
from .law.controller import (
    Actuation,
    Command,
    InputError,
    LawTerms,
    VehicleState,
    check_state,
)
from .law.laws import make_controller
from .law.rotation import E3, rot_z
from .reference.reference_buffer import ReferenceBuffer, ReferencePoints
from .reference.trajectory import Reference, Trajectory, certified_envelope
from .sim.flip import Flip
from .stamp_gaps import StampGaps

FAILSAFES = ("hover_then_cut", "cut")


def hold_reference(state: VehicleState) -> Reference:
    """Hover at the position and yaw of ``state`` (Rr = Rz(ψ), all derivatives zero)."""
    R = state.rotation
    z = np.zeros(3)
    return Reference(
        state.position.copy(),
        z,
        z.copy(),
        z.copy(),
        z.copy(),
        rot_z(math.atan2(R[1, 0], R[0, 0])),
        z.copy(),
        z.copy(),
    )


ANGULAR_RATE_FACTOR = 4.0  # |ω| bound ≥ 4 Λω by default: paper_sim peaks at 1.15 Λω (upside-down start)


# fmt: off
@dataclass(frozen=True)
class SupervisorParams:
    """The controller node's safety parameters (undotted ROS parameter names), each with
    its default, unit, range and doc, refused out of range at start and at run time.
    Why these maxima: ``odom_timeout`` ≤ 1 s, since without odometry the torque is zero
    and 1 s of paper_sim's disturbance tilts the vehicle 66° (docs/reliability.md);
    ``cut_timeout`` ≤ 10 s, hover thrust without attitude feedback only drifts farther;
    ``envelope_tolerance`` ≤ 1, a reference twice the certified envelope is not certified
    at all; ``max_stamp_lead`` ≤ 5 s, more is a clock problem, not latency;
    ``wall_timeout`` ≤ 60 s, the backstop for a dead clock, not a way to turn it off; the
    plausibility bounds are generous physical maxima, far below a spike (1e300)."""

    odom_timeout: float = key(0.2, "s", Real(0.001, 1.0), "", "odometry older than this engages the failsafe")
    cut_timeout: float = key(1.0, "s", Real(0.01, 10.0), "",
        "time in the hover failsafe before the thrust is cut")
    failsafe: str = key("hover_then_cut", "", OneOf(FAILSAFES), "", "failsafe: hover_then_cut or cut")
    envelope_tolerance: float = key(0.05, "", Real(0.0, 1.0), "",
        "relative slack of the envelope checks of references")
    start_enabled: bool = key(True, "", Flag(), "", "armed at start; false: zero thrust until ~/enable")
    max_stamp_lead: float = key(0.5, "s", Real(0.001, 5.0), "",
        "odometry stamped more than this ahead of the node clock is rejected")
    resync_count: int = key(5, "", Integer(2, 100), "",
        "consecutive backward odometry stamps, consistent with each other and the node clock, that "
        "re-sync the stamp history (a restarted source)")
    wall_timeout: float = key(5.0, "s", Real(0.05, 60.0), "",
        "no odometry taken for this long on the steady (wall) clock engages the failsafe whatever "
        "the node clock says (a dead /clock)")
    max_angular_rate: float = key(0.0, "rad/s", Real(0.0, 1000.0), "",
        f"odometry |ω| above this is rejected; 0: the larger of {ANGULAR_RATE_FACTOR:g} × the certified "
        "Λω and the rate the certified torque bound (60) gives over a full turn from rest, "
        "max (4π τi/Ji)^½ (a gently tuned vehicle righting itself turns faster than 4 Λω)")
    max_speed: float = key(30.0, "m/s", Real(0.1, 1000.0), "",
        "odometry |v| above this is rejected; also bounds a position jump")
    max_position: float = key(1000.0, "m", Real(1.0, 1.0e6), "",
        "odometry |p| above this (from the world origin) is rejected")
    position_jump_margin: float = key(0.5, "m", Real(0.0, 100.0), "",
        "odometry farther than max_speed·dt + this from the last accepted position is rejected")
    expected_odom_rate: float = key(0.0, "Hz", Real(0.0, 10000.0), "",
        "the rig's odometry rate, for counting the odometry never seen from the gaps in the stamps; "
        "0: learned from the stamps")
    odom_loss_warn: float = key(0.05, "", Real(0.0, 1.0), "",
        "the status warns when more than this fraction of the odometry of a status period was never seen")
    # fmt: on

    def check(self) -> None:
        """:class:`InputError` naming the first parameter that breaks its rule."""
        for k in SUPERVISOR_KEYS:
            v = getattr(self, k.name)
            try:
                k.check(k.coerce(v))
            except ConfigError as e:
                raise InputError(f"{k.name} {e.rule}, got {v!r}", field=k.name) from None


SUPERVISOR_KEYS = keys_of(SupervisorParams)


@dataclass(frozen=True)
class _Staged:
    """A change waiting for the control thread: parameters, and/or (cfg, certificate,
    envelope, controller) built for a new config."""

    params: SupervisorParams | None
    built: tuple | None


class Supervisor:
    """Modes, input checks, flip and failsafe around one controller (``controller.law``)."""

    def __init__(self, cfg, params: SupervisorParams = SupervisorParams(),
                 certificate: Certificate | None = None, trajectory: Trajectory | None = None,
                 guard: bool = True):
        """``trajectory``: a reference in closed form (the core scenarios fly one), sampled
        exactly instead of the buffer of received reference points (the node's). ``guard``
        False passes the law's commands on as they are (a campaign's replay measures the law,
        as the batch engine does); the node always guards."""
        params.check()
        self.params = params
        self.cfg = cfg
        self.certificate = certify(cfg) if certificate is None else certificate
        self.ctrl = make_controller(cfg)
        self.guard = guard
        self.envelope = certified_envelope(cfg)
        self.buffer = ReferenceBuffer()
        self.trajectory = trajectory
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
        self._steady_recv: float | None = None  # steady time it was received (if given)
        self._failsafe_since: float | None = None         # node time the failsafe engaged
        self._failsafe_since_wall: float | None = None    # steady time, if wall_timeout engaged it
        self.failsafe_reason = ""
        # stamp history (cleared by reset and by a re-sync): the floor of the odometry stamps,
        # the floor of the command stamps, the last accepted position, the backward candidates
        self._stamp_floor: float | None = None
        self._cmd_floor: float | None = None
        self._p_last: np.ndarray | None = None
        self._resync: list = []                 # (stamp, node time) of consecutive backward odometry
        self.resyncs = 0
        self.last_resync = ""                   # what the last re-sync did (the node logs it)
        self._last_Rd: np.ndarray | None = None
        self.last_command: Command | None = None
        self.mode = "waiting" if self.enabled else "disarmed"
        # odometry never seen (gaps in the accepted stamps) and odometry processed late
        self.gaps = StampGaps(1.0 / params.expected_odom_rate if params.expected_odom_rate else 0.0)
        self._odom_rejects = self._odom_rejects_at_accept = 0  # odometry refused (seen, not lost)
        self.late_odometry = 0                  # accepted odometry older than odom_timeout when taken
        self.late_odometry_max = 0.0            # s: the oldest of them
        self.last_late = ""                     # what the last one was (the node logs it)
        # a change prepared off the control thread (stage), swapped in before the next update
        self._staged: _Staged | None = None
        self._staged_lock = threading.Lock()

    # -- configuration -----------------------------------------------------
    def reconfigure(self, cfg, certificate: Certificate | None = None) -> None:
        """Swap in ``cfg`` (already validated and certified by the caller),
        keeping ζ, ϵ̃, the hybrid state and the time of the last update; a change of
        ``controller.law`` starts the new law afresh (one law's state means nothing to the
        other)."""
        self.apply_staged()  # what was staged before comes first
        self.stage(cfg=cfg, certificate=certificate)
        self.apply_staged()

    def set_params(self, params: SupervisorParams) -> None:
        params.check()
        if params.expected_odom_rate != self.params.expected_odom_rate:
            rate = params.expected_odom_rate
            self.gaps.nominal = 1.0 / rate if rate else 0.0
            self.gaps.period = self.gaps.nominal or self.gaps.period
        self.params = params

    def stage(self, params: SupervisorParams | None = None, cfg=None,
              certificate: Certificate | None = None) -> None:
        """Prepare a change of the parameters and/or the config (already validated and
        certified by the caller) for the next :meth:`on_odometry` or :meth:`on_tick`, which
        swap it in before anything else: the costly part (the new law, its envelope) is
        built here, on the caller's thread, so that the control thread only swaps. Safe to
        call from another thread; a second change staged before the swap replaces the first
        (the caller builds each from everything accepted so far)."""
        if params is not None:
            params.check()
        built = None
        if cfg is not None:
            cert = certify(cfg) if certificate is None else certificate
            built = (cfg, cert, certified_envelope(cfg), make_controller(cfg))
        with self._staged_lock:
            self._staged = _Staged(params, built)

    @property
    def staged(self) -> bool:
        """A change waits to be swapped in."""
        return self._staged is not None

    def apply_staged(self) -> bool:
        """Swap in the staged change, if any (O(1) but for the law's state, carried over as
        :meth:`reconfigure` does); True if there was one. on_odometry and on_tick call this
        first."""
        if self._staged is None:
            return False
        with self._staged_lock:
            staged, self._staged = self._staged, None
        if staged is None:
            return False
        if staged.params is not None:
            self.set_params(staged.params)
        if staged.built is not None:
            old = self.ctrl
            self.cfg, self.certificate, self.envelope, self.ctrl = staged.built
            if type(self.ctrl) is type(old):
                self.ctrl.restore(old.snapshot())  # type: ignore[arg-type]  # same class, same state type
        return True

    # -- inputs --------------------------------------------------------------
    def reject(self, err: Exception, source: str) -> None:
        """Count a rejected ``source`` message ('odom', 'reference', ...) by the field it names."""
        self.rejected[f"{source}.{getattr(err, 'field', None) or type(err).__name__}"] += 1
        if source == "odom":
            self._odom_rejects += 1

    def on_reference(self, pts: ReferencePoints) -> None:
        """Check and buffer reference points; raises :class:`ReferenceError` (buffer
        unchanged; the caller counts it with :meth:`reject`)."""
        self.buffer = self.merged_reference(pts)

    def merged_reference(self, pts: ReferencePoints, base: ReferenceBuffer | None = None) -> ReferenceBuffer:
        """``base`` (default: the buffer in use) with ``pts`` checked against the certified
        envelope and merged in, as a new buffer (neither is changed: the node builds it off
        the control thread and swaps it in); raises :class:`ReferenceError`."""
        return (self.buffer if base is None else base).merged(pts, self.envelope,
                                                               self.params.envelope_tolerance)

    def on_odometry(self, t: float, state: VehicleState, t_received: float,
                    steady: float | None = None) -> Command | None:
        """Run the law for odometry stamped ``t``, received at node time ``t_received`` (and
        steady time ``steady``, for ``wall_timeout``); None while disarmed-and-waiting.

        Raises :class:`InputError` (counted, nothing changed) for a stamp that is not
        finite, more than ``max_stamp_lead`` ahead of ``t_received``, or that does not
        increase (unless it completes a re-sync, see the module docstring), and for
        implausible values (:meth:`check_plausible`). A repeated stamp is a duplicate:
        counted apart and answered with None. So is odometry stamped at or before a command
        :meth:`on_tick` already sent (counted in ``unanswered``): its state is taken (the
        failsafe ends, the law runs) but an answer would repeat that stamp or go back in time.
        """
        self.apply_staged()
        p = self.params
        if not math.isfinite(t):
            self._raise(InputError(f"header.stamp must be finite, got {t!r}", field="header.stamp"))
        try:
            state = check_state(state)          # once: a converted message comes checked
        except InputError as e:
            self._raise(e)
        if t - t_received > p.max_stamp_lead:
            self._raise(InputError(
                f"header.stamp {t:.9f} s is {t - t_received:.6g} s ahead of the node clock "
                f"({t_received:.9f} s; max_stamp_lead {p.max_stamp_lead:g} s)", field="header.stamp"))
        self.check_plausible(state)
        resync = False
        if self._stamp_floor is not None and t <= self._stamp_floor:
            if t == self._stamp_floor:
                self.duplicates += 1
                return None
            if not self._resync_candidate(t, t_received):
                n = len(self._resync)
                self._raise(InputError(
                    f"header.stamp {t:.9f} s goes backwards (previous {self._stamp_floor:.9f} s; "
                    f"{n} of {p.resync_count} consistent for a re-sync)", field="header.stamp"))
            resync = True
        else:
            self.check_jump(t, state, t_received)
        self._resync = []
        if resync:
            self._resync_to(t)
        self.gaps.note(t, self._odom_rejects - self._odom_rejects_at_accept)
        self._odom_rejects_at_accept = self._odom_rejects
        age = t_received - t
        if age > p.odom_timeout:
            self.late_odometry += 1
            self.late_odometry_max = max(self.late_odometry_max, age)
            self.last_late = (f"late: odometry stamped {t:.3f} s taken {age:.3f} s after its stamp "
                              f"(odom_timeout {p.odom_timeout:g} s; the node was stalled or "
                              "its clock is off)")
        self._stamp_floor = t
        self._p_last = state.position.copy()
        self._steady_recv = steady
        self._failsafe_since_wall = None
        recovering = self.mode.startswith("failsafe") or resync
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
            # Rd of the last tracking step; the flip starts at the set time
            self.flip = Flip(min(self.flip_pending, t), self.cfg.simulation.flip_duration, self._last_Rd.copy(),
                             self.cfg.simulation.flip_axis)
            self.flip_pending = None
        try:
            if self.flip is not None and self.flip.active(t):
                self.mode = "flip"
                ref = self._reference(t)[1]
                Rd, wd, wdd, T = self.flip.sample(t, self.cfg.vehicle.mass, self.cfg.vehicle.gravity)
                cmd = self.ctrl.update_attitude(t, state, Rd, wd, wdd, T, ref)
            else:
                if self.flip is not None:
                    self.flip, self.flips_done = None, self.flips_done + 1
                self.mode, ref = self._reference(t)
                cmd = self.ctrl.update(t, state, ref)
                self._last_Rd = cmd.terms.R_d
        except InputError as e:
            self.reject(e, "odom")
            self._odom_rejects_at_accept = self._odom_rejects  # its stamp was taken: not a gap
            raise
        return self._answer(self._guard(cmd))

    def on_tick(self, now: float, steady: float | None = None) -> Command | None:
        """The command to publish at node time ``now`` outside the odometry's answers, or None.

        Only while the odometry is older than ``odom_timeout`` on the node's clock, or than
        ``wall_timeout`` on the steady clock (``steady``, the same clock as on_odometry's):
        armed, the failsafe; disarmed, one zero command if the last command sent was not
        zero already. Stamped ``t_odom + age`` (after the last odometry) and only when that
        stamp is later than the last command's: with the clock standing still (sim time),
        one command per clock value, never two at one stamp. When the mode changes at a
        stamp already used (a dead clock: the wall timeout engages, or then cuts), the
        command goes out 1 ns after the last one.

        While the odometry flows nothing is sent here: the next odometry's answer
        carries the change (zero thrust from the next stamp on after a disarm).
        """
        self.apply_staged()
        if self._t_recv is None:
            return None                         # nothing was ever answered: nothing to stop
        p = self.params
        age = now - self._t_recv
        wall_age = None if steady is None else self.wall_age(steady)
        stale = age > p.odom_timeout
        stale_wall = wall_age is not None and wall_age > p.wall_timeout
        if not (stale or stale_wall):
            return None
        assert self._t_odom is not None         # set with _t_recv
        t = self._t_odom + max(age, 0.0)        # a stamp after the last odometry
        last = self.last_command
        if not self.enabled:
            # Disarmed with the odometry stopped: no next odometry will answer with zero
            # and the rig holds the last command (maybe the hover failsafe), so a zero goes
            # out now, once, at an unanswered stamp after the last odometry.
            if last is None or (last.thrust == 0.0 and not np.any(last.rotor_thrusts)
                                and not np.any(last.torque)):
                return None
            t = max(t, last.t + 1e-9)           # the clock stood still since that command: 1 ns on
            return self._send(self.disarmed_command(t))
        if self._failsafe_since is None and self._failsafe_since_wall is None:
            self.flip = self.flip_pending = None
        if stale and self._failsafe_since is None:
            self._failsafe_since = now
        if stale_wall and self._failsafe_since_wall is None:
            self._failsafe_since_wall = steady
        cut = (p.failsafe == "cut"
               or (self._failsafe_since is not None and now - self._failsafe_since > p.cut_timeout)
               or (self._failsafe_since_wall is not None
                   and steady is not None and steady - self._failsafe_since_wall > p.cut_timeout))
        mode = "failsafe_cut" if cut else "failsafe_hover"
        self.failsafe_reason = (f"odometry is {age:.2f} s old" if stale else
                                f"no odometry for {wall_age:.2f} s of wall time while the node "
                                f"clock moved {age:.2f} s (clock stalled?)")
        changed, self.mode = mode != self.mode, mode
        if changed and last is not None and not self._after_last(t):
            t = last.t + 1e-9      # the clock stands still: 1 ns after the last command
        v = self.cfg.vehicle
        return self._send(self._open_loop(t, self.mode, 0.0 if cut else v.mass * v.gravity))

    # -- services --------------------------------------------------------------
    def request_flip(self, start: float | None = None) -> tuple[bool, str]:
        """A 360° flip (position loop bypassed) from the next odometry, or, with ``start``
        later than the last odometry, from the first odometry stamped ``start`` or later
        (so that a lockstep run flips at the same step whenever the request arrived)."""
        s = self.cfg.simulation
        if self.mode not in ("tracking", "hold") or self._last_Rd is None or self._t_odom is None:
            return False, f"flip refused: mode is '{self.mode}' (needs 'tracking' or 'hold')"
        if self.flip is not None or self.flip_pending is not None:
            return False, "flip refused: a flip is already running or scheduled"
        too_fast = self.flip_too_fast()
        if too_fast:
            return False, f"flip refused: {too_fast}"
        if start is not None and math.isfinite(start) and start > self._t_odom:
            self.flip_pending = float(start)
            return True, f"{s.flip_axis} flip of {s.flip_duration} s scheduled at t = {start:.3f} s"
        t0 = self._t_odom + 1e-9
        self.flip = Flip(t0, s.flip_duration, self._last_Rd.copy(), s.flip_axis)
        return True, f"{s.flip_axis} flip of {s.flip_duration} s started at t = {t0:.3f} s"

    def flip_too_fast(self) -> str | None:
        """Why a flip of the configured duration is outside the certificate (its peak rate
        above the certified Λω), or None: the certifier's bounds hold only inside it."""
        D = self.cfg.simulation.flip_duration
        peak, lam = Flip.peak_rate(D), self.certificate.lambdas["Lambda_omega"]
        if peak <= lam:
            return None
        return (f"peak rate {peak:.3g} rad/s of a {D} s flip exceeds the certified Λω = {lam:.3g} rad/s "
                "(raise simulation.flip_duration)")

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
        """Clear ζ, ϵ̃ and the hybrid state; hold the next odometry's pose until a reference.
        Clears the stamp history too: the next odometry is taken whatever its stamp (and
        answered, even if stamped before the commands sent so far) and its position is not
        checked against the last one."""
        self.ctrl.reset()
        self.flip = self.flip_pending = None
        self._hold = None
        self._clear_stamp_history()

    # -- odometry checks -------------------------------------------------------------
    @property
    def max_angular_rate(self) -> float:
        """The |ω| bound in use: the parameter, or the larger of ANGULAR_RATE_FACTOR × the
        certified Λω and ``max_i (4π τi/Ji)^½``, the body rate the certified torque bound (60)
        gives over a full turn from rest (what the law can spin the vehicle to)."""
        if self.params.max_angular_rate:
            return self.params.max_angular_rate
        J = self.cfg.vehicle.inertia
        turn = max(math.sqrt(4.0 * math.pi * t / j) for t, j in zip(self.certificate.torque_max, J))
        return max(ANGULAR_RATE_FACTOR * self.certificate.lambdas["Lambda_omega"], turn)

    def check_plausible(self, state: VehicleState) -> None:
        """Raise (and count) :class:`InputError` for values no vehicle of this config has:
        finite spikes that the checks for NaN let through."""
        p = self.params
        for field, x, bound, unit, what in (
                ("twist.twist.angular", state.angular_velocity, self.max_angular_rate, "rad/s", "max_angular_rate"),
                ("twist.twist.linear", state.velocity, p.max_speed, "m/s", "max_speed"),
                ("pose.pose.position", state.position, p.max_position, "m", "max_position")):
            n = math.hypot(*x.tolist())         # no overflow for a 1e300 spike
            if not n <= bound:
                self._raise(InputError(f"{field} magnitude {n:.6g} {unit} exceeds {what} = {bound:.6g} "
                                       f"{unit}, got {np.asarray(x).tolist()}", field=field))

    def check_jump(self, t: float, state: VehicleState, t_received: float) -> None:
        """Raise (and count) :class:`InputError` for a position farther from the last accepted
        one than ``max_speed·dt + position_jump_margin``, dt the larger of the stamp and the
        reception intervals (a jump is accepted once enough time has passed)."""
        if self._p_last is None or self._t_odom is None or self._t_recv is None:
            return
        p = self.params
        dt = max(t - self._t_odom, t_received - self._t_recv, 0.0)
        d = math.hypot(*(state.position - self._p_last).tolist())
        allowed = p.max_speed * dt + p.position_jump_margin
        if not d <= allowed:
            self._raise(InputError(
                f"pose.pose.position jumps {d:.6g} m from the last accepted position in {dt:.6g} s "
                f"(at most max_speed·dt + position_jump_margin = {allowed:.6g} m), "
                f"got {state.position.tolist()}", field="pose.pose.position"))

    def _resync_candidate(self, t: float, t_received: float) -> bool:
        """Record a backward stamp; True when it completes ``resync_count`` consecutive ones
        whose stamps increase by what the node clock advanced (within ``max_stamp_lead``)."""
        tol = self.params.max_stamp_lead
        if self._resync:
            t0, r0 = self._resync[-1]
            if not (t > t0 and abs((t - t0) - (t_received - r0)) <= tol):
                self._resync = []
        self._resync.append((t, t_received))
        return len(self._resync) >= self.params.resync_count

    def _resync_to(self, t: float) -> None:
        """Start the stamp history again at ``t`` (on_odometry then recovers as from a
        failsafe: no integration across the jump, no flip)."""
        old = self._stamp_floor
        self._clear_stamp_history()
        self.resyncs += 1
        self.last_resync = (f"odometry stamps re-synced: {self.params.resync_count} consistent stamps "
                            f"behind the last one ({old:.9f} s), now {t:.9f} s (a restarted source?)")

    def _clear_stamp_history(self) -> None:
        self._stamp_floor = self._cmd_floor = self._p_last = None
        self._resync = []
        self.gaps.restart()

    def _raise(self, err: InputError):
        self.reject(err, "odom")
        raise err

    # -- internals ---------------------------------------------------------------
    def _reference(self, t: float) -> tuple[str, Reference]:
        """('tracking', the reference at ``t``), or ('hold', the hold reference) with none."""
        if self.trajectory is not None:
            return "tracking", self.trajectory.sample(t)
        if self.buffer.empty():
            assert self._hold is not None       # taken at the first odometry
            return "hold", self._hold
        return "tracking", self.buffer.sample(t)

    def _open_loop(self, t: float, mode: str, thrust: float) -> Command:
        c = self.ctrl
        z = np.zeros(3)
        rotors = c.allocation.saturate(c.allocation.rotors_from_wrench(thrust, z))
        R = np.eye(3) if self._last_Rd is None else self._last_Rd
        terms = LawTerms(sigma_p=z, sigma_v=z, sigma_zeta=z, sigma_theta=z, sigma_omega=z,
                         sigma_eps=z, p_err=z, v_err=z, theta_err=z, omega_err=z,
                         mrp_set=c.hybrid.m, jumps=c.hybrid.jumps, R_d=R, omega_d=z, omega_d_dot=z,
                         u_p=thrust / self.cfg.vehicle.mass * E3, zeta=c.zeta.copy(), eps=c.eps.copy())
        return Command(float(t), mode, Actuation(float(thrust), z, rotors, False), terms)

    def disarmed_command(self, t: float) -> Command:
        """Zero thrust, zero torque, zero rotor commands at ``t``: a stamp not answered yet
        (the odometry's, in :meth:`on_odometry`; one after it in :meth:`on_tick`)."""
        return self._open_loop(t, "disarmed", 0.0)

    def _guard(self, cmd: Command) -> Command:
        """Last line: finite, inside the certified bounds and the rotor limits; a clipped
        wrench is allocated again, so the rotors fly what is published."""
        if not self.guard:
            return cmd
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
            alloc = self.ctrl.allocation
            raw = alloc.rotors_from_wrench(T, tau)
            rot = alloc.saturate(raw)
            act = Actuation(T, tau, rot, bool(np.any(np.abs(rot - raw) > 1e-12)))
            cmd = replace(cmd, actuation=act)
        return cmd

    def _store(self, cmd: Command) -> Command:
        self.last_command = cmd
        self._cmd_floor = cmd.t
        return cmd

    def _after_last(self, t: float) -> bool:
        """``t`` is later than the last command's stamp (since the stamp history was last
        cleared), to the nanosecond of the messages."""
        return self._cmd_floor is None or round(t * 1e9) > round(self._cmd_floor * 1e9)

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

    def wall_age(self, steady: float) -> float | None:
        """Steady time since the last accepted odometry (None if none, or no steady times given)."""
        return None if self._steady_recv is None else steady - self._steady_recv
