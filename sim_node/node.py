"""sim_node: integrates the core dynamics and publishes what motion capture would.

    ros2 run quad_mrp_control sim_node --ros-args --params-file config/paper_sim.yaml -p mode:=lockstep

Publishes ``odom`` (noisy nav_msgs/Odometry at ``odom_rate``),
``ground_truth/odom`` (the true state) and ``/clock`` (so that every other
node runs with ``use_sim_time:=true``; a vehicle in a namespace runs on a clock
of its own, ``-r /clock:=<ns>/clock`` for this node and every node of the
vehicle, as the launcher does: two simulators on one ``/clock`` made each
controller's time jump back and forth); subscribes ``cmd_rotor_thrusts``
(sensor_msgs/JointState, default) or ``cmd_wrench`` (``command_input:=wrench``).
Rotor lag and limits, disturbances, noise and seed come from the same config
as the controller's.

Timing (``mode``):

``realtime``  one step of ``1/odom_rate`` s every ``1/(odom_rate·real_time_factor)``
              s of wall time, with the latest command held (zero-order hold).
``lockstep``  odometry for step k is published; the simulation integrates
              to k+1 only when the command stamped with step k arrives (or
              after ``lockstep_timeout`` wall seconds, counted), so a run is
              deterministic and as fast as the loop allows.

In both modes the simulation waits, re-publishing step 0, until the first
command arrives (``wait_for_command``), so that a late controller finds the
vehicle where the scenario starts; with ``wait_for_start`` it publishes
nothing until ``~/start`` is called (the launcher opens this gate once every
node, its own monitor and the recorder are connected, so the bag holds the
run from step 0 and the first command on). Wall-time latency from each odometry to the
command that answers it (matched by stamp) and missed cycles are reported on
``/diagnostics``. ``~/reset`` restarts from the initial state (the clock goes on);
``~/stop`` ends the run: no step and no message after it, the node stays up.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quad_mrp_control.core.controller import InputError
from quad_mrp_control.core.dynamics import Quadrotor
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.events import quiet_publisher
from quad_mrp_control.ros.stats import LatencyHistogram
from quad_mrp_control.ros.run import StartupError, run_node
from quad_mrp_control.ros.params import declare_node

MODES = ("realtime", "lockstep")
COMMAND_INPUTS = ("rotors", "wrench")

NODE_PARAMETERS = {
    "mode": ("realtime", "realtime | lockstep"),
    "real_time_factor": (1.0, "sim seconds per wall second in realtime mode"),
    "odom_rate": (100.0, "Hz of the odometry (and of the simulation step)"),
    "command_input": ("rotors", "rotors: cmd_rotor_thrusts | wrench: cmd_wrench (ideal actuators)"),
    "lockstep_timeout": (0.5, "wall s to wait for the command of a step in lockstep mode"),
    "wait_for_command": (True, "hold step 0 until the first command arrives"),
    "wait_for_start": (False, "also hold step 0 until ~/start is called (the launcher's gate)"),
    "world_frame": ("world", "frame_id of the odometry (world ENU)"),
    "body_frame": ("base_link", "child_frame_id of the odometry (body FLU)"),
    "diagnostics_rate": (1.0, "Hz of /diagnostics (wall time)"),
    "clock_rate": (100.0, "Hz (sim time) of /clock, at most one per step; every node with "
                   "use_sim_time wakes for each, so 500 Hz odometry does not need a 500 Hz clock"),
}


class SimNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("sim_node", **node_kwargs)
        self.cfg = declare_node(self, NODE_PARAMETERS)
        p = {k: self.get_parameter(k).value for k in NODE_PARAMETERS}
        if p["mode"] not in MODES:
            raise StartupError(f"parameter 'mode' = {p['mode']!r}: must be one of {list(MODES)}")
        if p["command_input"] not in COMMAND_INPUTS:
            raise StartupError(f"parameter 'command_input' = {p['command_input']!r}: "
                               f"must be one of {list(COMMAND_INPUTS)}")
        for k in ("real_time_factor", "odom_rate", "lockstep_timeout", "diagnostics_rate", "clock_rate"):
            if not p[k] > 0:
                raise StartupError(f"parameter '{k}' = {p[k]!r}: must be > 0")
        if self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time' = True: sim_node publishes /clock itself")
        self.p = p
        self.lockstep = p["mode"] == "lockstep"
        self.dt = 1.0 / p["odom_rate"]
        # /clock on every n-th step (the steps whose time is a multiple of 1/clock_rate, or all)
        self.clock_every = max(1, int(round(p["odom_rate"] / p["clock_rate"])))
        self.world, self.body = p["world_frame"], p["body_frame"]
        self.quad = Quadrotor.from_config(self.cfg)
        self.k = 0
        self.rotor_cmd = self.quad.state.rotors.copy()
        v = self.cfg.vehicle
        self.wrench_cmd = (v.mass * v.gravity, np.zeros(3))
        self.gate_open = not p["wait_for_start"]
        self.have_command = not p["wait_for_command"]
        self.started = False
        self.halted = False              # ~/stop: no step and no message after it
        self.answered = False            # the pending step got its command
        self.t_pub_wall = 0.0            # wall time the pending step was published
        self.latency = LatencyHistogram()  # wall s from odometry k to the command stamped k
        self.missed = self.timeouts = self.rejected = self.late = 0
        self.wall0 = None
        self._clock_due = False          # step k's /clock is still to be sent
        self._next = None                # step k+1's messages, integrated already (_prepare)
        self._applied_ns = -1            # stamp of the command held

        # a history of 200 (1 s at 200 Hz): a reliable KEEP_LAST writer overwrites what a slow
        # reader (a recorder) has not acknowledged yet; subscriptions keep their own depth
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        # "/clock", global like rclpy's time source subscription: a namespaced vehicle remaps
        # both to "<ns>/clock" (-r /clock:=<ns>/clock), so that its nodes hear its clock only
        self.pub_clock = quiet_publisher(self, ClockMsg, "/clock", 200)
        self.pub_odom = self.create_publisher(Odometry, "odom", reliable)
        self.pub_truth = quiet_publisher(self, Odometry, "ground_truth/odom", reliable)
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        if p["command_input"] == "rotors":
            self._command_sub = self.create_subscription(JointState, "cmd_rotor_thrusts", self._on_rotors,
                                                         reliable)
        else:
            self._command_sub = self.create_subscription(WrenchStamped, "cmd_wrench", self._on_wrench,
                                                         reliable)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(0.01, self._on_lockstep_watchdog, clock=steady)
        else:
            self.create_timer(self.dt / p["real_time_factor"], self._on_realtime_tick, clock=steady)
        self.create_timer(1.0 / p["diagnostics_rate"], self._publish_diagnostics, clock=steady)
        self._new_step()
        self._maybe_start()
        self.get_logger().info(f"{p['mode']} at {p['odom_rate']} Hz, commands from "
                               f"{'cmd_rotor_thrusts' if p['command_input'] == 'rotors' else 'cmd_wrench'}")

    # -- stepping ---------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.k * self.dt

    def _stamp_ns(self) -> int:
        return int(round(self.t * 1e9))

    def _step_messages(self, k: int):
        """Measure the state as step ``k`` (its one noise draw) and build its messages."""
        stamp = convert.sec_to_stamp(k * self.dt)
        p, v, R, w = self.quad.measure()
        x = self.quad.state
        return (ClockMsg(clock=stamp),
                convert.state_to_odometry(stamp, p, v, R, w, self.world, self.body),
                convert.state_to_odometry(stamp, x.p, x.v, x.R, x.w, self.world, self.body))

    def _new_step(self) -> None:
        """Measure step k, build its messages and send them."""
        self._msgs = self._step_messages(self.k)
        self._send_step()

    def _prepare(self) -> None:
        """Integrate k → k+1 with the command held now and build step k+1's messages.

        In real time this runs as soon as step k is answered, in the slack before the
        tick, so that the tick only publishes: the next odometry goes out on time and
        the controller has the whole period to answer it. The command cannot change
        in between (one command per step), so the physics is the same as integrating
        at the tick; without an answer, the tick prepares with the held command."""
        if self.p["command_input"] == "rotors":
            self.quad.step(self.dt, rotor_cmd=self.rotor_cmd)
        else:
            self.quad.step(self.dt, wrench=self.wrench_cmd)
        self._next = self._step_messages(self.k + 1)

    def _send_step(self) -> None:
        """(Re-)send the messages of step k: a re-send draws no new noise, so a run does
        not depend on start-up timing; behind the start gate nothing goes out (~/start).

        Odometry first: the controller computes while the ground truth goes out (it
        stamps its answer with the odometry's stamp, not with its clock). In real time,
        a step's /clock waits for the command that answers it (or for the next tick):
        every node on sim time wakes for a clock message, and then they do so in the
        slack after the command rather than beside the controller's computation."""
        self.answered = False
        if not self.gate_open:
            return
        clock, odom, truth = self._msgs
        self.t_pub_wall = time.perf_counter()
        self.pub_odom.publish(odom)
        self.pub_truth.publish(truth)
        self._clock_due = self.k % self.clock_every == 0
        if self.lockstep or not self.started:
            self._send_clock()

    def _send_clock(self) -> None:
        if self._clock_due and not self.halted:
            self._clock_due = False
            self.pub_clock.publish(self._msgs[0])

    def _advance(self) -> None:
        if self.halted:
            return
        if not self.answered:
            self.missed += 1
        self._send_clock()
        if self._next is None:
            self._prepare()
        self.k += 1
        self._msgs, self._next = self._next, None
        self._send_step()

    def _on_command(self, stamp, apply) -> None:
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if ns >= self._applied_ns:      # a command older than the one held would undo it
            apply()
            self._applied_ns = ns
        if not self.started:
            self.have_command = True
            self._maybe_start()
            return
        if ns == self._stamp_ns() and not self.answered:
            lat = time.perf_counter() - self.t_pub_wall
            self.latency.add(lat)
            self.answered = True
            if self.lockstep:
                self._advance()
            else:
                self._send_clock()
                self._prepare()
        elif ns < self._stamp_ns():
            self.late += 1

    def _on_rotors(self, msg: JointState) -> None:
        self._take_command(msg, convert.rotors_from_msg, "cmd_rotor_thrusts", "rotor_cmd")

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._take_command(msg, convert.wrench_from_msg, "cmd_wrench", "wrench_cmd")

    def _take_command(self, msg, parse, topic: str, attr: str) -> None:
        """Parse a command message into ``self.<attr>``; a bad one is counted and warned about."""
        try:
            value = parse(msg)
        except InputError as e:
            self.rejected += 1
            self.get_logger().warning(f"rejected {topic}: {e}", throttle_duration_sec=1.0)
            return
        self._on_command(msg.header.stamp, lambda: setattr(self, attr, value))

    def _on_realtime_tick(self) -> None:
        if not self.started:
            self._send_step()   # step 0 again until the controller answers
            return
        if not self.answered:
            self._take_waiting_commands()
        self._advance()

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

    def _on_lockstep_watchdog(self) -> None:
        if self.halted:
            return                      # no step is pending: nothing is late
        age = time.perf_counter() - self.t_pub_wall
        if not self.started:
            if age > 0.05:
                self._send_step()
            return
        if age > self.p["lockstep_timeout"]:
            self.timeouts += 1
            self.get_logger().warning(f"lockstep: no command for step {self.k} in "
                                      f"{self.p['lockstep_timeout']} s; stepping with the last one",
                                      throttle_duration_sec=1.0)
            self._advance()

    def _maybe_start(self) -> None:
        if self.started or not (self.gate_open and self.have_command):
            return
        self.started = True
        self.wall0 = time.perf_counter()
        self.get_logger().info("simulation running")
        self.answered = True
        if self.lockstep:
            self._advance()

    # -- services, diagnostics ---------------------------------------------------------
    def _srv_start(self, req, resp):
        if self.halted:
            resp.success, resp.message = False, f"stopped at t = {self.t:.3f} s (~/stop): restart the node"
            return resp
        if not self.gate_open:
            # nothing was published behind the gate: step 0 goes out now, so that a
            # recorder started with the gate sees the whole run, the first command included
            self.gate_open = True
            self._send_step()
        self._maybe_start()
        resp.success = True
        resp.message = "running" if self.started else "started: waiting for the first command"
        return resp

    def _srv_stop(self, req, resp):
        """The end of a run: no further step and no further message (odometry, ground truth,
        /clock); the node stays up, so that a recorder can still take what it sent (the
        launcher stops the run so at its duration). Final: ~/start is refused after it."""
        self.halted = True
        self.gate_open = False
        resp.success, resp.message = True, f"stopped at step {self.k}, t = {self.t:.3f} s"
        self.get_logger().info(resp.message)
        return resp

    def _srv_reset(self, req, resp):
        self.quad = Quadrotor.from_config(self.cfg)
        self.rotor_cmd = self.quad.state.rotors.copy()
        self._next = None                # prepared from the old state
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
        h = self.latency
        p50, p99 = h.percentiles((50, 99))
        wall = time.perf_counter() - self.wall0 if self.wall0 else 0.0
        return {
            "mode": self.p["mode"], "running": self.started and not self.halted, "stopped": self.halted,
            "steps": self.k, "sim_time_s": self.t,
            "real_time_factor": (self.t / wall) if wall > 0 else 0.0,
            "latency_ms_p50": p50 * 1e3 if h.n else -1.0,
            "latency_ms_p99": p99 * 1e3 if h.n else -1.0,
            "latency_ms_max": h.max * 1e3 if h.n else -1.0,
            "answered": h.n, "missed_cycles": self.missed,
            "late_commands": self.late, "lockstep_timeouts": self.timeouts,
            "rejected_commands": self.rejected,
            "callback_errors": getattr(self, "callback_errors", 0),
        }

    def _publish_diagnostics(self) -> None:
        s = self.stats()
        level = (DiagnosticStatus.OK if (s["running"] or s["stopped"]) and not s["lockstep_timeouts"]
                 else DiagnosticStatus.WARN)
        msg = (f"{s['mode']}: t = {s['sim_time_s']:.2f} s" if s["running"]
               else f"stopped at t = {s['sim_time_s']:.2f} s" if s["stopped"]
               else "waiting for the first command")
        self.pub_diag.publish(convert.diagnostic_array(convert.sec_to_stamp(self.t), convert.diagnostic_status(
            f"{self.get_fully_qualified_name()}: simulator", self.body, level, msg, s)))


def main(args=None) -> int:
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
