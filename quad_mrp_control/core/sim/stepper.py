"""The simulator's stepping decisions and its integration, without ROS.

:class:`SimStepper` decides what sim_node does and when: which step k is
current and whether its command has arrived, when the vehicle is integrated to
k+1, which command is held, the start gate, the stop, the reset, and which
steps carry a ``/clock``. Each event method returns the outputs it decided, in
order (:class:`SendStep`, :class:`SendClock`, ...); the node turns them into
messages. Every time passed in is a plain float of seconds on a wall (steady)
clock of the caller's choosing, so that a test drives the stepper with a fake
clock; sim time is ``k / odom_rate`` s and advances only by steps.

Steps. Step k is the vehicle at sim time ``t = k / odom_rate`` s, stamped
``round(t · 1e9)`` ns. Its measurement (one noise draw) is taken once, when
the step is made, and every re-send of the step carries the same one, so that
a run does not depend on how often step 0 went out before the start. Frames
and units are those of :mod:`.dynamics`: position (m) and velocity (m/s) in
world ENU, R body (FLU, REP-103) to world, ω (rad/s) in the body frame.

Latency (``StepperParams.odom_latency``, the config's ``simulation.odom_latency``, a
whole number ``n`` of steps): the odometry that goes out with step k is the
measurement taken at step k − n, stamped when it was taken (``Step.odom``), so
that its stamp lags the step's (and its ``/clock``) by the latency; the ground
truth goes out with the step, stamped with it. Before the first measurement has
arrived (k < n) a step carries no odometry: it awaits no answer, and the vehicle
integrates holding the initial rotor thrusts. Without a latency ``Step.odom`` is the
step's own measurement. "The command stamped with step k" below is the command
stamped with the stamp of the odometry that went out with step k (the controller
copies the odometry's stamp into its answer).

Modes (``StepperParams.mode``):

``lockstep``  step k goes out, and the integration to k+1 waits for the command
              stamped with step k. Without it, ``lockstep_timeout`` wall seconds
              after step k went out, the stepper steps on with the held command
              and counts a timeout (once per step: the next step waits afresh).
              ``lockstep_timeout = 0`` (or inf) waits forever: a run then cannot
              depend on the machine's load (a lost command stops it instead).
``realtime``  each :meth:`SimStepper.tick` advances one step with the command held
              then (zero-order hold). The answer to step k integrates to k+1 at
              once, so that the tick only sends the step prepared in the slack.

Start. The run starts once the gate is open (``wait_for_start``: after
:meth:`SimStepper.open_gate`) and a command has arrived (``wait_for_command``);
until then step 0 is re-sent (every tick in real time, every
:data:`RESEND_INTERVAL` s of wall time in lockstep), and behind a closed gate
nothing is sent at all. The first command starts the run as the answer to
step 0. With a latency of n steps the wait is at step n, the first with odometry
(a controller cannot answer before): steps 0 … n−1 go out (ground truth and
``/clock``) and are integrated with the initial rotor thrusts at once in lockstep,
one a tick in real time, then step n is re-sent until the first command, which
answers it. Without ``wait_for_command`` the run starts at step 0 and steps on
over 0 … n−1 so.

Commands act in stamp order: a command older than the one held does not replace
it (the late answer to step k-1 after the answer to step k); a command answering
a step older than the current one is counted late; one stamped ahead of the
current step is held but answers nothing, unless it is more than
:data:`MAX_COMMAND_LEAD` ahead: then it is refused and counted in ``future`` (held,
its stamp would make every later command look older and pin it for the run).

``/clock``. The steps whose index is a multiple of ``round(odom_rate /
clock_rate)`` (at least 1: at most one clock per step) carry one. In lockstep,
and before the start, it goes out right after the step; in real time, after the
answer to the step, or at the next tick without one, so that the nodes on sim
time wake in the slack after the controller's answer.

Command loss (:mod:`.command_loss`, ``CommandLossParams``): the stepper's
:class:`~.command_loss.CommandWatch` (``watch``) measures the age of the newest command
taken (a command that replaces the held one) and decides what flies each step: the held
command while the age is within ``command_timeout + command_loss_hold``, then the
vehicle's own failsafe (``hover``: :class:`~.command_loss.LevelHover` on the true state;
``cut``: zero thrust) until a new command is taken. Realtime ages on the sim clock;
lockstep also counts a wall-clock wait beyond ``command_timeout`` as a stall (the
simulation waits: the vehicle is unharmed). No output is added for it: the node reads
``watch`` (its counters and :meth:`~.command_loss.CommandWatch.take_notices`).

Stop ends the run: no step and no output but an :class:`Answered` after it
(:meth:`SimStepper.open_gate` does nothing). With ``end_time`` the stepper stops
itself at the step of that sim time, once it is answered (lockstep) or at the
next tick (real time), with an :class:`Ended`; that step carries a ``/clock``
whatever the cadence, so a run ends at its duration to the step, however
loaded the machine. Reset puts the vehicle back in its
initial state at the current step: the clock goes on, and the measurements
taken before it still arrive (the rig had taken them).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .command_loss import CommandLossParams, CommandWatch, LevelHover
from .dynamics import Quadrotor

MODES = ("realtime", "lockstep")
COMMAND_INPUTS = ("rotors", "wrench")
RESEND_INTERVAL = 0.05  # wall s between re-sends of step 0 in lockstep, before the start
MAX_COMMAND_LEAD = 1.0  # sim s a command's stamp may be ahead of the current step
DEFAULT_LOSS = CommandLossParams()  # the command-loss defaults (sim_node's)


@dataclass(frozen=True)
class StepperParams:
    """How the simulation steps; a bad value raises ValueError naming the key."""

    mode: str = "realtime"  # realtime | lockstep
    odom_rate: float = 100.0  # Hz: steps per second of sim time
    clock_rate: float = 100.0  # Hz of sim time: /clock on every round(odom_rate/clock_rate)-th step
    lockstep_timeout: float = 0.5  # wall s to wait for a step's command in lockstep; 0 or inf: forever
    wait_for_command: bool = True  # hold step 0 until the first command arrives
    wait_for_start: bool = False  # hold step 0, sending nothing, until open_gate()
    command_input: str = "rotors"  # rotors: thrusts (N, 4) | wrench: an ideal (T N, τ N m body FLU)
    end_time: float = 0.0  # sim s of the last step: the run stops after it; 0: no end
    odom_latency: float = 0.0  # s (simulation.odom_latency): a whole number of steps

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"'mode' = {self.mode!r}: must be one of {list(MODES)}")
        if self.command_input not in COMMAND_INPUTS:
            raise ValueError(
                f"'command_input' = {self.command_input!r}: must be one of {list(COMMAND_INPUTS)}"
            )
        for key in ("odom_rate", "clock_rate"):
            if not getattr(self, key) > 0:
                raise ValueError(f"'{key}' = {getattr(self, key)!r}: must be > 0")
        if not self.lockstep_timeout >= 0:
            raise ValueError(f"'lockstep_timeout' = {self.lockstep_timeout!r}: must be ≥ 0 (0: wait forever)")
        if not (self.end_time >= 0 and math.isfinite(self.end_time)):
            raise ValueError(f"'end_time' = {self.end_time!r}: must be finite and ≥ 0 (0: no end)")
        steps = self.odom_latency * self.odom_rate
        if not (self.odom_latency >= 0 and math.isfinite(steps) and abs(steps - round(steps)) <= 1e-6):
            raise ValueError(
                f"'simulation.odom_latency' = {self.odom_latency!r}: must be ≥ 0 and a whole number "
                f"of steps of the simulator (1/odom_rate = {1 / self.odom_rate:g} s; it is {steps:.6g})"
            )

    @property
    def latency_steps(self) -> int:
        """``odom_latency`` in steps: the odometry of step k is the measurement of step k - n."""
        return int(round(self.odom_latency * self.odom_rate))


@dataclass(frozen=True, eq=False, slots=True)
class Odom:
    """A measurement as the odometry carries it: taken at step ``k``, sim time ``t`` (s),
    stamped ``stamp_ns`` (when it was taken), ``measured`` ``(p, v, R, ω)``."""

    k: int
    t: float
    stamp_ns: int
    measured: tuple


@dataclass(frozen=True, eq=False, slots=True)
class Step:
    """Step ``k``: sim time ``t`` (s), its stamp (ns), and the vehicle then as
    ``(p, v, R, ω)`` (p m and v m/s in world ENU, R body FLU → world, ω rad/s in
    the body frame), measured (with the configured noise: what motion capture
    reports) and true. ``taken`` is that measurement as odometry; ``odom`` the odometry
    that goes out with this step: the measurement of step ``k - n`` (``n`` the latency in
    steps; ``taken`` itself without one), or None before the first has arrived. Compared
    by identity: a re-sent step is the same object."""

    k: int
    t: float
    stamp_ns: int
    measured: tuple
    truth: tuple
    taken: Odom
    odom: Odom | None

    @property
    def awaits(self) -> int | None:
        """The stamp (ns) of the command that answers this step: its odometry's; None if
        it carries none (nothing to answer)."""
        return None if self.odom is None else self.odom.stamp_ns


# -- outputs, in the order the node is to carry them out --------------------------
@dataclass(frozen=True, slots=True)
class SendStep:
    """Publish the step's odometry (``step.odom``, stamped when taken; none if None) and
    ground truth (stamped with the step): it is the current step."""

    step: Step


@dataclass(frozen=True, slots=True)
class SendClock:
    """Publish ``/clock`` at the step's time."""

    step: Step


@dataclass(frozen=True, slots=True)
class Prepared:
    """The next step is integrated and measured; a later :class:`SendStep` sends it
    (its messages may be built now, in the slack)."""

    step: Step


@dataclass(frozen=True, slots=True)
class Answered:
    """The command stamped with step ``k`` arrived ``latency`` wall s after step k went out."""

    k: int
    latency: float


@dataclass(frozen=True, slots=True)
class TimedOut:
    """Lockstep: no command for step ``k`` within the timeout; stepping on with the held one."""

    k: int


@dataclass(frozen=True, slots=True)
class Ended:
    """The run reached ``end_time`` at step ``k`` and stopped (as :meth:`SimStepper.stop`)."""

    k: int


@dataclass(frozen=True, slots=True)
class Started:
    """The run started at step ``k`` (the gate is open and a command arrived)."""

    k: int


class SimStepper:
    """The stepping state of one simulated vehicle; see the module docstring.

    ``make_quad()`` builds the vehicle in its initial state, at the start and at
    each :meth:`reset` (``Quadrotor.from_config`` in :meth:`from_config`). The
    held command starts as hover: each rotor at its initial thrust, or the
    wrench ``(m g, 0)``. Read-only attributes: ``k``, ``t``, ``step`` (current),
    ``next`` (prepared, or None), ``held`` (the command held) and ``applied_ns``
    (its stamp), ``started``, ``answered`` (also true of a step that awaits nothing),
    ``gate_open``, ``halted``, ``lag`` (the latency in steps), ``started_wall`` (wall s
    of the start, or None), the counters ``missed``
    (steps left without their command), ``timeouts``, ``late``, ``future``, and ``watch``
    (the command-loss decisions, a :class:`~.command_loss.CommandWatch`).
    """

    def __init__(
        self,
        make_quad: Callable[[], Quadrotor],
        params: StepperParams = StepperParams(),
        loss: CommandLossParams = DEFAULT_LOSS,
    ):
        self.params = params
        self.lockstep = params.mode == "lockstep"
        self.rotor_input = params.command_input == "rotors"
        self.dt = 1.0 / params.odom_rate
        self.clock_every = max(1, int(round(params.odom_rate / params.clock_rate)))
        self.timeout = params.lockstep_timeout if params.lockstep_timeout > 0 else math.inf
        self.end_k = int(round(params.end_time * params.odom_rate)) if params.end_time > 0 else None
        self.lag = params.latency_steps
        self._taken: deque = deque(maxlen=self.lag)  # the measurements of the last lag steps
        self._make_quad = make_quad
        self.quad = make_quad()
        q = self.quad
        self.held = q.state.rotors.copy() if self.rotor_input else (q.m * q.g, np.zeros(3))
        self.applied_ns = -1
        self.k = 0
        self.gate_open = not params.wait_for_start
        self.have_command = not params.wait_for_command
        self.started = False
        self.halted = False
        self.answered = False  # the current step got its command
        self.sent_wall = -math.inf  # wall s the current step went out
        self.started_wall: float | None = None
        self.missed = self.timeouts = self.late = self.future = 0
        self._clock_due = False  # the current step's /clock is still to go out
        self.step = self._measure(0)
        self._taken.append(self.step.taken)
        self.next: Step | None = None
        self.watch = CommandWatch(loss, self.dt, self.lockstep, params.lockstep_timeout)  # command loss
        self._hover: LevelHover | None = None  # the hover action's law while it acts

    @classmethod
    def from_config(
        cls, cfg, params: StepperParams = StepperParams(), loss: CommandLossParams = DEFAULT_LOSS
    ) -> SimStepper:
        """The vehicle of ``cfg`` (a core :class:`~quad_mrp_control.core.config.Config`), reset to it by :meth:`reset`."""
        return cls(lambda: Quadrotor.from_config(cfg), params, loss)

    @property
    def t(self) -> float:
        """Sim time of the current step, s."""
        return self.k * self.dt

    # -- events -------------------------------------------------------------------
    def begin(self, wall: float) -> list:
        """Once, when the node is up: step 0 goes out (unless behind the gate), and the
        run starts at once if it waits for nothing."""
        out: list = []
        self._send(out, wall)
        self._maybe_start(out, wall)
        self._fill(out, wall)
        return out

    def command(self, stamp_ns: int, value, wall: float) -> list:
        """A command stamped ``stamp_ns`` arrived at ``wall``: rotor thrusts (N, 4) or an
        ideal wrench ``(T, τ)`` (N, N m, body FLU), as ``command_input`` says."""
        out: list = []
        if stamp_ns - self.step.stamp_ns > MAX_COMMAND_LEAD * 1e9:
            self.future += 1
            return out
        if stamp_ns >= self.applied_ns:  # an older command than the one held would undo it
            self.held = value
            self.applied_ns = stamp_ns
            self.watch.taken(self.k, wall)  # ends a stall
        if not self.started:
            self.have_command = True
            self._maybe_start(out, wall)
            return out
        awaited = self.step.awaits  # the stamp of the odometry that went out with this step
        if awaited is None:
            return out  # nothing to answer (no odometry has arrived yet)
        if stamp_ns == awaited and not self.answered:
            out.append(Answered(self.k, wall - self.sent_wall))
            self.answered = True
            if self.lockstep:
                self._step_on(out, wall)
            elif not self.halted:
                self._send_clock(out)
                self._prepare(out, wall)
        elif stamp_ns < awaited:
            self.late += 1
        return out

    def tick(self, wall: float) -> list:
        """Real time: one step (the node calls it every ``1/(odom_rate · real_time_factor)``
        wall s), or step 0 again before the start. Lockstep: the watchdog (called often:
        the timeout is checked only here), which re-sends step 0 before the start."""
        out: list = []
        if self.lockstep:
            if self.halted:
                return out  # no step is pending: nothing is late
            age = wall - self.sent_wall
            if not self.started:
                if age > RESEND_INTERVAL:
                    self._send(out, wall)
                return out
            self.watch.check(self.k, wall)  # the wall-clock wait: a stall, the vehicle unharmed
            if age > self.timeout:
                self.timeouts += 1
                out.append(TimedOut(self.k))
                self._step_on(out, wall)
        elif not self.started:
            if self.step.odom is None and self.gate_open:
                self._advance(out, wall)  # no odometry yet (latency): nothing to wait for
            else:
                self._send(out, wall)  # the step again until the first command
        else:
            self._advance(out, wall)
        return out

    def open_gate(self, wall: float) -> list:
        """``wait_for_start``'s gate opens: step 0 goes out now (nothing went out behind
        the gate) and the run starts if a command has arrived. Nothing after :meth:`stop`."""
        out: list = []
        if self.halted:
            return out
        if not self.gate_open:
            self.gate_open = True
            self._send(out, wall)
        self._maybe_start(out, wall)
        self._fill(out, wall)
        return out

    def stop(self) -> None:
        """The end of the run: no further step and no further output but :class:`Answered`;
        final (:meth:`open_gate` does nothing after it)."""
        self.halted = True
        self.gate_open = False
        self.watch.end()

    def reset(self) -> None:
        """The vehicle back in its initial state (a new ``make_quad()``: the noise sequence
        restarts too) at the current step: the clock goes on. The step prepared from the
        old state is dropped; a held rotor command returns to the initial rotor thrusts
        (a held wrench is kept). With a latency, the measurements taken before the reset
        still go out with the next n steps (they were taken)."""
        self.quad = self._make_quad()
        self._hover = None
        if self.rotor_input:
            self.held = self.quad.state.rotors.copy()
        self.next = None

    def sent(self, step: Step, wall: float) -> None:
        """The node published ``step`` at ``wall``: if it is the current step, its latency
        and lockstep timeout count from then (else from the wall time of the call that
        sent it)."""
        if step is self.step:
            self.sent_wall = wall

    # -- internals ----------------------------------------------------------------
    def _measure(self, k: int) -> Step:
        """Step ``k`` (the current one or the next): the vehicle now, measured, and the
        measurement that goes out with it (of step ``k - lag``, from the steps made current)."""
        t = k * self.dt
        x = self.quad.state
        stamp = int(round(t * 1e9))
        measured = self.quad.measure()
        taken = Odom(k, t, stamp, measured)
        if not self.lag:
            odom: Odom | None = taken
        else:
            odom = self._taken[0] if len(self._taken) == self.lag else None
        return Step(k, t, stamp, measured, (x.p, x.v, x.R, x.w), taken, odom)

    def _send(self, out: list, wall: float) -> None:
        """(Re-)send the current step; behind a closed gate nothing goes out. Its /clock goes
        with it in lockstep, before the start and when it carries no odometry; in real time
        it waits for the answer. A step without odometry awaits no answer."""
        self.answered = self.step.odom is None
        if not self.gate_open:
            return
        self.sent_wall = wall
        out.append(SendStep(self.step))
        self._clock_due = self.k % self.clock_every == 0 or self.k == self.end_k
        if self.lockstep or not self.started or self.step.odom is None:
            self._send_clock(out)

    def _send_clock(self, out: list) -> None:
        if self._clock_due and not self.halted:
            self._clock_due = False
            out.append(SendClock(self.step))

    def _prepare(self, out: list, wall: float) -> None:
        """Integrate k → k+1 with the command held now, or the command-loss action the
        watch decides, and measure step k+1. In real time this runs as soon as step k is
        answered: the command cannot change before the tick (one command per step), so the
        physics is that of integrating at the tick."""
        action = self.watch.check(self.k, wall)
        if action == "hover" or action == "cut":
            if action == "hover":
                if self._hover is None:
                    self._hover = LevelHover.of(self.quad, self.dt)
                x = self.quad.state
                rotors = self._hover.rotors(x.R, x.w)
            else:
                rotors = np.zeros(4)
            if self.rotor_input:
                self.quad.step(self.dt, rotor_cmd=rotors)
            else:
                self.quad.step(self.dt, wrench=self.quad.wrench(rotors))
        else:
            self._hover = None  # a new engagement starts the law afresh
            if self.rotor_input:
                self.quad.step(self.dt, rotor_cmd=self.held)
            else:
                self.quad.step(self.dt, wrench=self.held)
        self.next = self._measure(self.k + 1)
        out.append(Prepared(self.next))

    def _advance(self, out: list, wall: float) -> None:
        if self.halted:
            return
        if self.end_k is not None and self.k >= self.end_k:
            self._send_clock(out)  # real time: the last step's clock waited for its answer
            self.stop()
            out.append(Ended(self.k))
            return
        if not self.answered:
            self.missed += 1
        self._send_clock(out)
        if self.next is None:
            self._prepare(out, wall)
        assert self.next is not None  # _prepare made it
        self.k += 1
        self.step, self.next = self.next, None
        self._taken.append(self.step.taken)
        self._send(out, wall)

    def _fill(self, out: list, wall: float) -> None:
        """Lockstep: on over the steps that carry no odometry (before the first measurement
        has arrived): there is no answer to wait for."""
        while self.lockstep and self.gate_open and not self.halted and self.step.odom is None:
            self._advance(out, wall)

    def _step_on(self, out: list, wall: float) -> None:
        """Lockstep: the next step, and on over the steps that await nothing."""
        self._advance(out, wall)
        self._fill(out, wall)

    def _maybe_start(self, out: list, wall: float) -> None:
        if self.started or not (self.gate_open and self.have_command):
            return
        self.started = True
        self.started_wall = wall
        self.watch.start(self.k, wall)
        out.append(Started(self.k))
        self.answered = True  # the first command answers the current step
        if self.lockstep:
            self._step_on(out, wall)
