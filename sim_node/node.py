"""sim_node: integrates the core dynamics and publishes what motion capture would.

    ros2 run quad_mrp_control sim_node --ros-args --params-file config/paper_sim.yaml -p mode:=lockstep

Publishes ``odom`` (noisy nav_msgs/Odometry at ``odom_rate``, what motion capture
reports, ``simulation.odom_latency`` late), ``ground_truth/odom`` (the true state)
and ``/clock`` (so that every other
node runs with ``use_sim_time:=true``; a vehicle in a namespace runs on a clock
of its own, ``-r /clock:=<ns>/clock`` for this node and every node of the
vehicle, as the launcher does: two simulators on one ``/clock`` made each
controller's time jump back and forth); subscribes ``cmd_rotor_thrusts``
(sensor_msgs/JointState, default) or ``cmd_wrench`` (``command_input:=wrench``).
Rotor lag and limits, disturbances, noise and seed come from the same config
as the controller's.

Rate and latency. The node steps (and measures) at ``odom_rate``: the node
parameter if it is given (> 0), else the config's ``simulation.odom_rate`` (the
motion-capture rate), else 100 Hz. The odometry published at step k is the
measurement taken at step k − n, ``n = simulation.odom_latency · odom_rate`` (a
whole number, else the node refuses to start naming the key), stamped when it was
taken: its stamp lags ``/clock`` and the ground truth by the latency. Before the
first measurement arrives (k < n) no odometry goes out and the vehicle holds its
initial rotor thrusts.

Timing (``mode``):

``realtime``  one step of ``1/odom_rate`` s every ``1/(odom_rate·real_time_factor)``
              s of wall time, with the latest command held (zero-order hold).
``lockstep``  odometry for step k is published; the simulation integrates
              to k+1 only when the command stamped with that odometry's stamp
              arrives (or after ``lockstep_timeout`` wall seconds, counted), so a run
              is deterministic and as fast as the loop allows; a step without
              odometry (k < n) waits for nothing. ``lockstep_timeout:=0.0``
              waits forever: no wall-clock timeout at all, whatever the load.

In both modes the simulation waits, re-publishing step 0 (step n, the first with
odometry, with a latency), until the first command arrives (``wait_for_command``),
so that a late controller finds the
vehicle where the scenario starts; with ``wait_for_start`` it publishes
nothing until ``~/start`` is called (the launcher opens this gate once every
node, its own monitor and the recorder are connected, so the bag holds the
run from step 0 and the first command on). Wall-time latency from each odometry to the
command that answers it (matched by stamp) and missed cycles are reported on
``/diagnostics``. ``~/reset`` restarts from the initial state (the clock goes on);
``~/stop`` ends the run: no step and no message after it, the node stays up.

Command loss (as a vehicle's firmware does with a setpoint stream that stops): a
command older than ``command_timeout`` (sim s in realtime; in lockstep also the wall
s waited for an answer, the vehicle unharmed) is a stall, ERROR on ``/diagnostics``
while it lasts and counted (``command_stalls``, ``command_stall_max_s``,
``command_stall_total_s``, ``command_stall_log``, ``loss_action``); the last command
is held ``command_loss_hold`` more, then ``command_loss_action`` flies (``hover``:
levelling on the true state with m·g, or ``cut``) until a command returns
(:mod:`quad_mrp_control.core.sim.command_loss`).

The decisions (which step, when to integrate, which command holds, the gate,
stop, reset, when a /clock is due, command loss) are :class:`quad_mrp_control.core.sim.stepper.SimStepper`'s;
this node holds the ROS side: parameters, topics, timers, services, message
conversion and diagnostics. It calls the stepper and publishes what it says.
"""

from __future__ import annotations

import dataclasses
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quad_mrp_control.core.config import ConfigError
from quad_mrp_control.core.law.controller import InputError
from quad_mrp_control.core.sim.command_loss import (
    LOSS_KEYS,
    ActionEngaged,
    CommandLossParams,
    StallBegan,
    StallEnded,
)
from quad_mrp_control.core.sim.plant import describe, plant_changes
from quad_mrp_control.core.sim.stepper import (
    Answered,
    Ended,
    Prepared,
    SendClock,
    SendStep,
    SimStepper,
    Started,
    StepperParams,
    TimedOut,
)
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.events import quiet_publisher
from quad_mrp_control.ros.params import declare, declare_node, descriptor
from quad_mrp_control.ros.run import StartupError, run_node
from quad_mrp_control.ros.stats import LatencyHistogram

_SP = StepperParams()  # the defaults of the stepping parameters
# the stepping parameters that are the node's own, as given (odom_rate is resolved, the
# latency is the config's simulation.odom_latency)
STEPPER_KEYS = tuple(
    f.name for f in dataclasses.fields(StepperParams) if f.name not in ("odom_rate", "odom_latency")
)
WATCHDOG_PERIOD = 0.01  # wall s between the lockstep watchdog's checks
START_MATCH_TIMEOUT = 1.0  # wall s ~/start waits at most for the step's writers to match their readers

NODE_PARAMETERS = {
    "mode": (_SP.mode, "realtime | lockstep"),
    "real_time_factor": (1.0, "sim seconds per wall second in realtime mode"),
    "odom_rate": (
        0.0,
        "Hz of the odometry and of the simulation step; 0.0: simulation.odom_rate, "
        f"or {_SP.odom_rate:g} Hz if that is 0 too",
    ),
    "command_input": (_SP.command_input, "rotors: cmd_rotor_thrusts | wrench: cmd_wrench (ideal actuators)"),
    "lockstep_timeout": (
        _SP.lockstep_timeout,
        "wall s to wait for the command of a step in lockstep mode (0: wait forever)",
    ),
    "wait_for_command": (_SP.wait_for_command, "hold step 0 until the first command arrives"),
    "wait_for_start": (_SP.wait_for_start, "also hold step 0 until ~/start is called (the launcher's gate)"),
    "end_time": (
        _SP.end_time,
        "sim s of the last step (the run's duration): then it stops as on ~/stop; 0: no end",
    ),
    "world_frame": ("world", "frame_id of the odometry (world ENU)"),
    "body_frame": ("base_link", "child_frame_id of the odometry (body FLU)"),
    "diagnostics_rate": (1.0, "Hz of /diagnostics (wall time)"),
    "clock_rate": (
        _SP.clock_rate,
        "Hz (sim time) of /clock, at most one per step; every node with "
        "use_sim_time wakes for each, so 500 Hz odometry does not need a 500 Hz clock",
    ),
    # the command-loss failsafe (core/sim/command_loss.py): declared with their ranges
    **{k.name: (k.default, k.description) for k in LOSS_KEYS},
}
LOSS_NAMES = tuple(k.name for k in LOSS_KEYS)


class SimNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("sim_node", **node_kwargs)
        try:
            for k in LOSS_KEYS:  # read-only like the others, with the ranges of their rules
                d = descriptor(k)
                d.read_only = True
                declare(self, k, k.default, d)
        except ConfigError as e:
            raise StartupError(f"parameter {e}") from None
        self.cfg = declare_node(self, {k: v for k, v in NODE_PARAMETERS.items() if k not in LOSS_NAMES})
        p = {k: self.get_parameter(k).value for k in NODE_PARAMETERS}
        sim = self.cfg.simulation
        # one name, one thing: the rate of the steps is the odometry's (the rig's) rate
        rate = p["odom_rate"] or sim.odom_rate or _SP.odom_rate
        try:
            stepping = StepperParams(
                **{k: p[k] for k in STEPPER_KEYS},
                odom_rate=float(rate),
                odom_latency=sim.odom_latency,
            )
            loss = CommandLossParams(**{k: p[k] for k in LOSS_NAMES})
        except ValueError as e:
            raise StartupError(f"parameter {e}") from None
        for k in ("real_time_factor", "diagnostics_rate"):
            if not p[k] > 0:
                raise StartupError(f"parameter '{k}' = {p[k]!r}: must be > 0")
        if self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time' = True: sim_node publishes /clock itself")
        self.p = p
        self.odom_rate = stepping.odom_rate  # Hz: the steps' (and the odometry's)
        self.world, self.body = p["world_frame"], p["body_frame"]
        self.stepper = SimStepper.from_config(self.cfg, stepping, loss)
        self.latency = LatencyHistogram()  # wall s from odometry k to the command stamped k
        self.rejected = 0
        self._built: tuple = ()  # ((step, its messages), ...): the current and the next

        # a history of 200 (1 s at 200 Hz): a reliable KEEP_LAST writer overwrites what a slow
        # reader (a recorder) has not acknowledged yet; subscriptions keep their own depth.
        # Not STREAM_DEPTH (ros/qos.py) as the controller's: with 5000 here a recorder stopped
        # for 5 s in lockstep held the loop up for 2.6 s once (a command stall, through DDS);
        # what a longer recorder stall loses is counted exactly instead
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        # "/clock", global like rclpy's time source subscription: a namespaced vehicle remaps
        # both to "<ns>/clock" (-r /clock:=<ns>/clock), so that its nodes hear its clock only
        self.pub_clock = quiet_publisher(self, ClockMsg, "/clock", 200)
        self.pub_odom = self.create_publisher(Odometry, "odom", reliable)
        self.pub_truth = quiet_publisher(self, Odometry, "ground_truth/odom", reliable)
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        if p["command_input"] == "rotors":
            self._command_sub = self.create_subscription(
                JointState, "cmd_rotor_thrusts", self._on_rotors, reliable
            )
        else:
            self._command_sub = self.create_subscription(
                WrenchStamped, "cmd_wrench", self._on_wrench, reliable
            )
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        st = self.stepper
        # lockstep: the watchdog (timeouts, re-sends of step 0); real time: the step
        self.create_timer(
            WATCHDOG_PERIOD if st.lockstep else st.dt / p["real_time_factor"], self._on_tick, clock=steady
        )
        self.create_timer(1.0 / p["diagnostics_rate"], self._publish_diagnostics, clock=steady)
        self._carry_out(st.begin(time.perf_counter()))
        late = f", odometry {sim.odom_latency * 1e3:g} ms late" if st.lag else ""
        self.get_logger().info(
            f"{p['mode']} at {self.odom_rate:g} Hz{late}, commands from "
            f"{'cmd_rotor_thrusts' if p['command_input'] == 'rotors' else 'cmd_wrench'}"
        )
        if plant_changes(self.cfg.plant):
            self.get_logger().info(f"the plant is not the controller's model: {describe(self.cfg.plant)}")

    @property
    def t(self) -> float:
        """Sim time of the current step, s."""
        return self.stepper.t

    # -- what the stepper says ------------------------------------------------------
    def _carry_out(self, outputs) -> None:
        """Publish what the stepper decided, in its order. Odometry goes first: the
        controller computes while the ground truth goes out (it stamps its answer with
        the odometry's stamp, not with its clock). A step before the first measurement
        has arrived (latency) has no odometry."""
        for out in outputs:
            kind = type(out)
            if kind is SendStep:
                _, odom, truth = self._messages(out.step)
                self.stepper.sent(out.step, time.perf_counter())
                if odom is not None:
                    self.pub_odom.publish(odom)
                self.pub_truth.publish(truth)
            elif kind is SendClock:
                self.pub_clock.publish(self._messages(out.step)[0])
            elif kind is Prepared:
                # built now: in real time this is the slack after the answer, so that the
                # tick only publishes and the controller has the whole period
                self._messages(out.step)
            elif kind is Answered:
                self.latency.add(out.latency)
            elif kind is TimedOut:
                self.get_logger().warning(
                    f"lockstep: no command for step {out.k} in "
                    f"{self.p['lockstep_timeout']} s; stepping with the last one",
                    throttle_duration_sec=1.0,
                )
            elif kind is Started:
                self.get_logger().info("simulation running")
            elif kind is Ended:
                self.get_logger().info(
                    f"simulation ended at step {out.k}, t = {self.stepper.t:.3f} s (end_time)"
                )
        self._log_loss()

    def _log_loss(self) -> None:
        """A log line when a stall begins, when its action engages and when it ends, and the
        status published at once: the timer's next one may come after a short stall has
        ended (a stopped controller's reader backs up the writers, and the timer with them)."""
        watch = self.stepper.watch
        began = None
        notices = watch.take_notices()
        for n in notices:
            kind, stall = type(n), n.stall
            if kind is StallBegan:
                began = stall
                self.get_logger().error(f"{self._loss_text(n.age)} (since t = {stall.t:.2f} s)")
            elif kind is ActionEngaged and stall is not began:  # else the line above named it
                self.get_logger().error(
                    f"command lost since t = {stall.t:.2f} s: {n.action} engaged at t = {self.t:.2f} s"
                )
            elif kind is StallEnded:
                how = "a new command" if n.by_command else "the end of the run"
                self.get_logger().warning(
                    f"command stall ended by {how} at t = {self.t:.2f} s: {stall.text()}"
                )
        if notices:
            self._publish_diagnostics()

    def _loss_text(self, age: float) -> str:
        """``command lost: no command for 0.52 s (timeout 0.20 s): hover``."""
        watch = self.stepper.watch
        clock = "wall s" if watch.lockstep else "s"
        return (
            f"command lost: no command for {age:.2f} {clock} "
            f"(timeout {self.p['command_timeout']:.2f} s): {watch.action}"
        )

    def _messages(self, step):
        """(/clock, odometry or None, ground truth) of ``step``, built once: a re-send draws
        no new noise and builds nothing. The odometry is ``step.odom``, stamped when it was
        taken (the latency before the step's stamp); the clock and the truth at the step."""
        for s, msgs in self._built:
            if s is step:
                return msgs
        stamp = convert.sec_to_stamp(step.t)
        odom = step.odom
        msgs = (
            ClockMsg(clock=stamp),
            None
            if odom is None
            else convert.state_to_odometry(
                convert.sec_to_stamp(odom.t), *odom.measured, self.world, self.body
            ),
            convert.state_to_odometry(stamp, *step.truth, self.world, self.body),
        )
        self._built = ((step, msgs),) + self._built[:1]
        return msgs

    # -- commands, timer --------------------------------------------------------------
    def _on_rotors(self, msg: JointState) -> None:
        self._take_command(msg, convert.rotors_from_msg, "cmd_rotor_thrusts")

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._take_command(msg, convert.wrench_from_msg, "cmd_wrench")

    def _take_command(self, msg, parse, topic: str) -> None:
        """Parse a command message and hand it to the stepper; a bad one is counted and warned about."""
        try:
            value = parse(msg)
        except InputError as e:
            self.rejected += 1
            self.get_logger().warning(f"rejected {topic}: {e}", throttle_duration_sec=1.0)
            return
        stamp = msg.header.stamp
        self._carry_out(
            self.stepper.command(stamp.sec * 1_000_000_000 + stamp.nanosec, value, time.perf_counter())
        )

    def _on_tick(self) -> None:
        st = self.stepper
        if not st.lockstep and st.started and not st.answered and not st.halted:
            self._take_waiting_commands()
        self._carry_out(st.tick(time.perf_counter()))

    def _take_waiting_commands(self) -> None:
        """Commands that arrived but wait behind this tick in the executor (it runs ready
        timers first): take them now, so that an answer that came in time counts as one."""
        sub = self._command_sub
        for _ in range(10):
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                return
            sub.callback(got[0])

    # -- services, diagnostics ---------------------------------------------------------
    def _srv_start(self, req, resp):
        st = self.stepper
        if st.halted:
            resp.success, resp.message = False, f"stopped at t = {self.t:.3f} s (~/stop): restart the node"
            return resp
        # behind the gate nothing was published: step 0 goes out now, so that a recorder
        # started with the gate sees the whole run, the first command included
        if not st.gate_open:
            self._wait_matched(START_MATCH_TIMEOUT)
        self._carry_out(st.open_gate(time.perf_counter()))
        resp.success = True
        resp.message = "running" if st.started else "started: waiting for the first command"
        return resp

    def _wait_matched(self, timeout: float) -> None:
        """Until each writer of the step (odometry, ground truth, /clock) has matched every
        subscription of its topic that this node's graph shows, at most ``timeout`` wall s:
        a reader seen in the graph but not matched yet (discovery is not instantaneous)
        would miss step 0. The launcher had waited a fixed 0.5 s for this."""
        end = time.monotonic() + timeout
        pubs = (self.pub_odom, self.pub_truth, self.pub_clock)
        while time.monotonic() < end:
            if all(p.get_subscription_count() >= self.count_subscribers(p.topic_name) for p in pubs):
                return
            time.sleep(0.005)

    def _srv_stop(self, req, resp):
        """The end of a run: no further step and no further message (odometry, ground truth,
        /clock); the node stays up, so that a recorder can still take what it sent (the
        launcher stops the run so at its duration). Final: ~/start is refused after it."""
        self.stepper.stop()
        self._log_loss()  # a stall going on ends with the run
        resp.success, resp.message = True, f"stopped at step {self.stepper.k}, t = {self.t:.3f} s"
        self.get_logger().info(resp.message)
        return resp

    def _srv_reset(self, req, resp):
        self.stepper.reset()
        resp.success, resp.message = True, f"vehicle reset to the initial state at t = {self.t:.3f} s"
        self.get_logger().info(resp.message)
        return resp

    def warm_up(self) -> None:
        """First calls before the run (``run_node`` calls this; see ControllerNode.warm_up)."""
        h = LatencyHistogram()
        h.add(1e-3)
        h.percentiles((50, 99))
        self.stats()

    def stats(self) -> dict:
        h, st = self.latency, self.stepper
        w = st.watch
        p50, p99 = h.percentiles((50, 99))
        wall = time.perf_counter() - st.started_wall if st.started_wall is not None else 0.0
        return {
            "mode": self.p["mode"],
            "running": st.started and not st.halted,
            "stopped": st.halted,
            "steps": st.k,
            "sim_time_s": self.t,
            "real_time_factor": (self.t / wall) if wall > 0 else 0.0,
            "latency_ms_p50": p50 * 1e3 if h.n else -1.0,
            "latency_ms_p99": p99 * 1e3 if h.n else -1.0,
            "latency_ms_max": h.max * 1e3 if h.n else -1.0,
            "answered": h.n,
            "missed_cycles": st.missed,
            "late_commands": st.late,
            "future_commands": st.future,
            "lockstep_timeouts": st.timeouts,
            "rejected_commands": self.rejected,
            "callback_errors": getattr(self, "callback_errors", 0),
            "command_stalls": w.stalls,
            "command_stall_max_s": w.max_s,
            "command_stall_total_s": w.total_s,
            "command_stall_log": w.log_text(),
            "loss_action": w.action,
        }

    def _publish_diagnostics(self) -> None:
        s = self.stats()
        stall = self.stepper.watch.current
        level = (
            DiagnosticStatus.ERROR
            if stall is not None
            else DiagnosticStatus.OK
            if (s["running"] or s["stopped"]) and not s["lockstep_timeouts"] and not s["command_stalls"]
            else DiagnosticStatus.WARN
        )
        msg = (
            self._loss_text(stall.length)
            if stall is not None
            else f"{s['mode']}: t = {s['sim_time_s']:.2f} s"
            if s["running"]
            else f"stopped at t = {s['sim_time_s']:.2f} s"
            if s["stopped"]
            else "waiting for the first command"
        )
        if stall is None and s["command_stalls"]:
            n = s["command_stalls"]
            msg += (
                f" ({n} command stall{'' if n == 1 else 's'}, the longest {s['command_stall_max_s']:.2f} s)"
            )
        self.pub_diag.publish(
            convert.diagnostic_array(
                convert.sec_to_stamp(self.t),
                convert.diagnostic_status(
                    f"{self.get_fully_qualified_name()}: simulator", self.body, level, msg, s
                ),
            )
        )


def main(args=None) -> int:
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
