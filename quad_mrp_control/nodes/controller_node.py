"""controller_node: odometry and reference in, thrust and torque out.

    ros2 run quad_mrp_control controller_node --ros-args --params-file config/paper_sim.yaml

Subscribes ``odom`` (nav_msgs/Odometry) and ``reference``
(trajectory_msgs/MultiDOFJointTrajectory); publishes ``cmd_wrench``
(geometry_msgs/WrenchStamped, body frame) and ``cmd_rotor_thrusts``
(sensor_msgs/JointState, effort = rotor thrust in N), both stamped with the
odometry they answer; the flight's internals on ``~/`` topics; a
DiagnosticArray on ``/diagnostics``. Services ``~/reset``, ``~/enable``,
``~/flip``. All control decisions are in :mod:`quad_mrp_control.core`
(:class:`~quad_mrp_control.core.supervisor.Supervisor`); this node converts
messages, holds the parameters, timers and QoS.
"""

from __future__ import annotations

import functools
import queue
import sys
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Int8, String, UInt32
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.config import ConfigError
from ..core.law.certifier import certify
from ..core.law.controller import InputError, VehicleState
from ..core.law.laws import make_controller
from ..core.reference.reference_buffer import ReferenceBuffer, ReferenceError
from ..core.supervisor import SUPERVISOR_KEYS, Supervisor, SupervisorParams, hold_reference
from ..ros import convert
from ..ros.cdr_trajectory import HEADER_BYTES, POINT_BYTES, bytes_for_points, peek_stamp_sec
from ..ros.events import quiet_publisher
from ..ros.param_service import ParameterServiceProcess, ParameterServiceThread
from ..ros.params import changed_config, declare, declare_config, declare_own, descriptor, is_config_key
from ..ros.qos import STREAM_DEPTH  # history of the per-command topics (see __init__)
from ..ros.run import StartupError, run_node
from ..ros.throttle import WarnThrottle
from ..topics import DEBUG_VECTORS

DEFER_WHILE_ODOM_AGE_BELOW = 0.05  # s: odometry that fresh is streaming; see _on_diagnostics_timer
# reference intake (see _on_reference): points kept behind the last command's time, references
# queued for the reference thread at most, and the GIL switch interval while it runs
REFERENCE_KEEP_S = 1.0
REFERENCE_BACKLOG_CAPS = 4  # bytes waiting for the reference thread ≤ this × max_reference_bytes
SYNC_REFERENCE_BYTES = bytes_for_points(5000)  # before tracking, taken in at once up to this
REFERENCE_SWITCH_INTERVAL = (
    0.001  # s: the reference thread's GIL switch (CPython's default would delay an odometry that long)
)

# name: (default, description, read_only); the Supervisor's parameters (SUPERVISOR_KEYS) too
NODE_PARAMETERS = {
    "allow_uncertified": (False, "start (and accept changes) even if the certifier fails", False),
    "world_frame": ("world", "frame_id of odometry poses and references (world ENU)", True),
    "body_frame": ("base_link", "child_frame_id of odometry, frame of the commands (body FLU)", True),
    "control_rate": (0.0, "Hz; 0: run the law on each new odometry (event-driven)", True),
    "diagnostics_rate": (1.0, "Hz of /diagnostics", True),
    "publish_debug": (True, "publish the ~/ diagnostic topics", True),
    "flip_start_time": (
        -1.0,
        "time (s, of the node's clock) at which ~/flip starts the flip; "
        "in the past or negative: at the next odometry",
        False,
    ),
    "debug_decimation": (
        1,
        "publish the ~/ topics with every n-th command (1: all; "
        "5 at 500 Hz gives 100 Hz plots for a fifth of the cost)",
        False,
    ),
    "odom_reliability": ("best_effort", "QoS of the odom subscription: best_effort | reliable", True),
    "reference_durability": (
        "transient_local",
        "QoS of the reference subscription: transient_local | volatile",
        True,
    ),
    "max_reference_bytes": (
        bytes_for_points(20000),
        "larger reference messages are rejected "
        f"before decoding (default: 20000 points of {POINT_BYTES} bytes)",
        True,
    ),
}
_SUPERVISOR_KEYS = tuple(k.name for k in SUPERVISOR_KEYS if k.name != "start_enabled")  # changeable


def _failure(c) -> str:
    return f"({c.name}) {c.description}: {c.lhs:.6g} {c.relation} {c.rhs:.6g} fails"


PARAMETER_SERVICES_WAIT = 10.0  # s "ready" waits for the parameter services' process
_PARAMETER_HOSTS = {"thread": ParameterServiceThread, "process": ParameterServiceProcess, "rclpy": None}


class ControllerNode(Node):
    """``parameter_services``: who serves the six parameter services (ros/param_service.py):
    ``"process"`` (a child process: what ``ros2 run`` starts, a request of any size never
    holds the control thread), ``"thread"`` (a thread of this process: the in-process
    default, no child to start) or ``"rclpy"`` (rclpy's own, on the node's executor)."""

    def __init__(self, parameter_services: str = "thread", **node_kwargs):
        if parameter_services not in _PARAMETER_HOSTS:
            raise ValueError(
                f"parameter_services = {parameter_services!r}: must be one of {sorted(_PARAMETER_HOSTS)}"
            )
        if node_kwargs.pop("start_parameter_services", False):
            parameter_services = "rclpy"
        self._rclpy_param_services = parameter_services == "rclpy"
        super().__init__(
            "controller_node", start_parameter_services=self._rclpy_param_services, **node_kwargs
        )
        try:
            for name, (default, text, ro) in NODE_PARAMETERS.items():
                declare_own(self, name, default, text, read_only=ro)
            for k in SUPERVISOR_KEYS:  # their ranges are refused by rclpy too
                d = descriptor(k)
                d.read_only = k.name == "start_enabled"
                declare(self, k, k.default, d)
        except ConfigError as e:
            raise StartupError(f"parameter {e}") from None
        try:
            cfg = declare_config(self)
        except ConfigError as e:
            raise StartupError(f"parameter {e}") from None
        cert = certify(cfg)
        self._log_certificate(cert)
        if not cert.holds and not self._p("allow_uncertified"):
            raise StartupError(
                "not certified: "
                + "; ".join(_failure(c) for c in cert.failing)
                + " (set allow_uncertified:=true to fly anyway)"
            )
        try:
            self.sup = Supervisor(cfg, self._supervisor_params(), cert)
        except InputError as e:
            raise StartupError(f"parameter {e}") from None
        self.world, self.body = self._p("world_frame"), self._p("body_frame")
        self.epoch: int | None = None
        self.warn = WarnThrottle(self.get_logger(), prefix="rejected ")

        rel = self._p("odom_reliability")
        dur = self._p("reference_durability")
        if rel not in ("best_effort", "reliable") or dur not in ("transient_local", "volatile"):
            raise StartupError(
                f"odom_reliability = {rel!r} / reference_durability = {dur!r}: "
                "must be best_effort|reliable / transient_local|volatile"
            )
        odom_qos = QoSProfile(
            depth=5,
            reliability=(
                ReliabilityPolicy.BEST_EFFORT if rel == "best_effort" else ReliabilityPolicy.RELIABLE
            ),
        )
        ref_qos = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL if dur == "transient_local" else DurabilityPolicy.VOLATILE
            ),
        )
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        # reliable KEEP_LAST writers overwrite what a slow reader has not acknowledged: a
        # history of STREAM_DEPTH (ros/qos.py: a 10 s stall budget) keeps a recorder that lags from losing samples
        self.pub_wrench = self.create_publisher(WrenchStamped, "cmd_wrench", STREAM_DEPTH)
        self.pub_rotors = self.create_publisher(JointState, "cmd_rotor_thrusts", STREAM_DEPTH)
        self.msg_wrench, self.msg_rotors = WrenchStamped(), JointState()  # refilled per command
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        self.pub_mode = quiet_publisher(self, String, "~/mode", latched)
        self.debug = bool(self._p("publish_debug"))
        self.debug_decimation = self._p("debug_decimation")
        if self.debug_decimation < 1:
            raise StartupError(f"parameter 'debug_decimation' = {self.debug_decimation}: must be ≥ 1")
        self._n_debug = 0
        if self.debug:
            # messages built once and refilled per command (the constructors cost more than publish)
            self.pub_vec = {
                k: quiet_publisher(self, Vector3Stamped, f"~/{k}", STREAM_DEPTH) for k in DEBUG_VECTORS
            }
            self.msg_vec = {k: Vector3Stamped() for k in DEBUG_VECTORS}
            for k, m in self.msg_vec.items():
                m.header.frame_id = self.world if k == "position_error" else self.body
            self.pub_Rd = quiet_publisher(self, QuaternionStamped, "~/desired_attitude", STREAM_DEPTH)
            self.msg_Rd = QuaternionStamped()
            self.msg_Rd.header.frame_id = self.world
            self.pub_mrp_set = quiet_publisher(self, Int8, "~/mrp_set", STREAM_DEPTH)
            self.pub_jumps = quiet_publisher(self, UInt32, "~/jumps", STREAM_DEPTH)
        # raw, like the reference: the few fields read straight from the bytes, in the
        # latency path (docs/performance.md)
        self.create_subscription(Odometry, "odom", self._on_odom, odom_qos, raw=True)
        # raw: a trajectory is decoded straight into arrays (ros/cdr_trajectory.py); rclpy's
        # per-point Python objects would stall the odometry callbacks
        self.create_subscription(MultiDOFJointTrajectory, "reference", self._on_reference, ref_qos, raw=True)
        self._start_reference_thread()
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(SetBool, "~/enable", self._srv_enable)
        self.create_service(Trigger, "~/flip", self._srv_flip)

        rate = self._rate = float(self._p("control_rate"))
        self._pending = None
        if rate > 0:
            self.create_timer(1.0 / rate, self._on_control_timer)
        # the tick (failsafe) and the status run on the steady clock: with use_sim_time and
        # /clock dead, timers on the node's clock never fire (no failsafe, a frozen status)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._on_tick, clock=steady)
        self._diagnostics_due = False
        self.create_timer(
            1.0 / max(float(self._p("diagnostics_rate")), 1e-3), self._on_diagnostics_timer, clock=steady
        )
        self._resyncs_logged = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._mode_sent = None
        self._late_logged = 0
        self.parameter_changes = 0  # accepted changes (staged; swapped in before the next step)
        self._window_reset()
        self.n_odom = self.n_cmd = 0
        # last: a request is served from here on, off the control thread
        host = _PARAMETER_HOSTS[parameter_services]
        self._param_service = host(self) if host is not None else None
        if self._param_service is not None and not self._param_service.wait_ready(PARAMETER_SERVICES_WAIT):
            self.get_logger().warning(
                f"parameter services not up after {PARAMETER_SERVICES_WAIT:g} s: they start late"
            )
        self.get_logger().info(
            f"ready: mode '{self.sup.mode}', {'event-driven' if rate <= 0 else f'{rate} Hz timer'}"
        )

    # -- helpers ---------------------------------------------------------------
    def _p(self, name):
        return self.get_parameter(name).value

    def _epoch_of(self, sec: int) -> int:
        """Integer second subtracted from every time given to the core (see convert.stamp_to_sec)."""
        if self.epoch is None:
            self.epoch = int(sec)
        return self.epoch

    def _now(self) -> float:
        ns = self.get_clock().now().nanoseconds
        if ns == 0 and self.epoch is None:
            return 0.0  # use_sim_time before the first /clock: no epoch from a clock not yet set
        return (ns - self._epoch_of(ns // 1_000_000_000) * 1_000_000_000) * 1e-9

    def _supervisor_params(self, **changes) -> SupervisorParams:
        vals = {k: self._p(k) for k in _SUPERVISOR_KEYS}
        vals.update(changes)
        return SupervisorParams(start_enabled=bool(self._p("start_enabled")), **vals)

    def _log_certificate(self, cert) -> None:
        tq = ", ".join(f"{x:.3f}" for x in cert.torque_max)
        bounds = f"thrust < {cert.thrust_max:.3f} N, |τ| ≤ ({tq}) N m"
        # one call site per severity: rclpy refuses a call site that changes its severity
        if cert.certified:
            self.get_logger().info(f"certifier: CERTIFIED: {bounds}")
        elif cert.holds:  # the file declares the paper's reading (lambda_ddot, iota: printed)
            self.get_logger().warning(f"certifier: {cert.verdict}: {bounds}")
        else:
            self.get_logger().error(f"certifier: NOT CERTIFIED: {bounds}")
        for c in cert.failing:
            self.get_logger().error(f"  fails {_failure(c)}")

    def _window_reset(self) -> None:
        self._w_t0 = time.monotonic()
        self._w_odom = 0
        self._w_thrust = 0.0
        self._w_torque = np.zeros(3)
        self._w_compute = []
        self._w_rejected = sum(self.sup.rejected.values())
        self._w_resyncs = self.sup.resyncs
        self._w_lost, self._w_seen = self.sup.gaps.total, self.sup.gaps.received
        self._w_late = self.sup.late_odometry

    # -- inputs ---------------------------------------------------------------
    def _on_odom(self, msg) -> None:
        """An Odometry, serialized (the subscription, decoded by ros/cdr_odometry.py) or as
        a message (tests)."""
        self.n_odom += 1
        self._w_odom += 1
        if self.epoch is None and self.get_clock().now().nanoseconds > 0:
            self._now()  # the epoch from the clock, not from a stamp (maybe bad)
        try:
            f = convert.odometry_fields(msg)
            t, state = convert.odometry_fields_to_state(f, self.world, self.body, self._epoch_of(f.stamp_sec))
        except InputError as e:
            self.sup.reject(e, "odom")
            self.warn.warn(f"odom.{e.field}", f"odom: {e}")
            return
        stamp = Time(sec=f.stamp_sec, nanosec=f.stamp_nanosec)
        if self._pending is not None or self._rate > 0:
            self._pending = (t, state, stamp)
            return
        self._run(t, state, stamp)

    def _on_control_timer(self) -> None:
        if self._pending is not None:
            t, state, stamp = self._pending
            self._pending = None
            self._run(t, state, stamp)

    def _run(self, t, state, stamp) -> None:
        c0 = time.perf_counter()
        try:
            cmd = self.sup.on_odometry(t, state, self._now(), time.monotonic())
        except InputError as e:
            self.warn.warn(f"odom.{e.field}", f"odom: {e}")
            return
        if self.sup.resyncs != self._resyncs_logged:
            self._resyncs_logged = self.sup.resyncs
            self.get_logger().warning(self.sup.last_resync)
        if self.sup.late_odometry != self._late_logged:
            self._late_logged = self.sup.late_odometry
            self.get_logger().warning(self.sup.last_late, throttle_duration_sec=1.0)
        if cmd is None:
            return
        self._publish(cmd, stamp)
        self._w_compute.append(time.perf_counter() - c0)
        self._deferred_work()

    def _on_reference(self, msg) -> None:
        """A MultiDOFJointTrajectory, serialized (the subscription) or as a message (tests).

        Here, on the control thread, only O(1) work: a message over ``max_reference_bytes``
        is rejected before anything is decoded (counted as ``reference.points``), the epoch
        is fixed from the header stamp, and the message is queued for the reference thread
        (:meth:`_reference_worker`), which decodes, checks and merges it into a new buffer
        and prunes it; :meth:`_swap_references` swaps that buffer in (one assignment) as
        soon as it is built. While tracking, the thread starts a message in the slack after
        a command (where the merge of a window delays no command); in any other mode
        at once."""
        raw = isinstance(msg, (bytes, bytearray, memoryview))
        size = len(msg) if raw else 0
        if raw:
            cap = self._max_reference_bytes
            if size > cap:
                self._reject_reference(
                    ReferenceError(
                        "points",
                        None,
                        size,
                        f"message of {size} bytes (~{size // POINT_BYTES} points) "
                        f"exceeds max_reference_bytes = {cap} (~{max(cap - HEADER_BYTES, 0) // POINT_BYTES} "
                        "points): not decoded",
                    )
                )
                return
            sec = peek_stamp_sec(msg)
        else:
            sec = msg.header.stamp.sec
        # the epoch is set here, never on the reference thread (it is set once, by whichever
        # message comes first); a stamp that cannot be peeked: the clock's second, if unset
        if sec is None:
            sec = self.get_clock().now().nanoseconds // 1_000_000_000
        epoch = self._epoch_of(sec)
        if (
            size <= SYNC_REFERENCE_BYTES
            and self.sup.mode not in ("tracking", "flip")
            and self._ref_pending == 0
        ):
            # Before tracking, a reference of ordinary size is taken in here and now: the
            # first odometry after it tracks it, as in the core's closed loop (a lockstep run
            # is then the core run step for step); nothing is queued ahead of it.
            self._build_reference(msg, epoch)
            self._swap_references()
            return
        # Every reference is taken in order (a dropped window would leave a hole); only a
        # flood beyond what memory should hold is refused: the bytes waiting are bounded.
        limit = REFERENCE_BACKLOG_CAPS * self._max_reference_bytes
        with self._ref_lock:
            full = self._ref_pending > 0 and self._ref_pending_bytes + size > limit
            if not full:
                self._ref_pending += 1
                self._ref_pending_bytes += size
        if full:
            self._reject_reference(
                ReferenceError(
                    "backlog",
                    None,
                    self._ref_pending_bytes,
                    f"{self._ref_pending} references "
                    f"({self._ref_pending_bytes} bytes, the limit {limit}) are still being taken in: "
                    "this one is dropped",
                )
            )
            return
        self._ref_jobs.put((msg, epoch, size))
        if self.sup.mode not in ("tracking", "flip"):
            self._ref_slack.set()

    def _start_reference_thread(self) -> None:
        self._max_reference_bytes = int(self._p("max_reference_bytes"))
        if self._max_reference_bytes < 1:
            raise StartupError(f"parameter 'max_reference_bytes' = {self._max_reference_bytes}: must be ≥ 1")
        self._ref_jobs: queue.SimpleQueue = queue.SimpleQueue()  # (message, epoch); None: stop
        self._ref_lock = threading.Lock()  # guards the three below
        self._ref_pending = 0  # queued or being taken in
        self._ref_pending_bytes = 0  # their serialized size
        self._ref_done: list = []  # results to take: a ReferenceBuffer or an exception
        self._ref_latest = self.sup.buffer  # the newest buffer built (taken or not)
        self._ref_slack = threading.Event()  # set in the slack after a command
        # the thread wakes the executor when a buffer is built: it is swapped in at once, in
        # any mode, whether or not odometry or a tick comes (one waitable more per spin)
        self._ref_wake = self.create_guard_condition(self._swap_references)
        # bounds how long the reference thread holds the GIL while an odometry waits for it
        sys.setswitchinterval(min(sys.getswitchinterval(), REFERENCE_SWITCH_INTERVAL))
        self._ref_thread = threading.Thread(
            target=self._reference_worker, daemon=True, name="controller_node reference"
        )
        self._ref_thread.start()

    def _reference_worker(self) -> None:
        """The reference thread: takes the queued messages in order. Each one is decoded and
        merged into a copy of the newest buffer (ReferenceBuffer.merged: the original, maybe
        the one the control thread samples, is not touched), pruned to REFERENCE_KEEP_S
        behind the last command, and handed to :meth:`_swap_references`."""
        while True:
            job = self._ref_jobs.get()
            if job is None:
                return
            if self.sup.mode in ("tracking", "flip"):
                self._ref_slack.clear()
                self._ref_slack.wait(0.05)  # the next command's slack (or a tick's)
            msg, epoch, size = job
            self._build_reference(msg, epoch, size)
            try:
                self._ref_wake.trigger()
            except Exception:  # noqa: BLE001 - the node is being destroyed
                pass

    def _build_reference(self, msg, epoch, queued_size: int | None = None) -> None:
        """Hand :meth:`_swap_references` the newest buffer with ``msg`` merged in
        (Supervisor.merged_reference: the original, maybe the one the control thread
        samples, is not touched), pruned to REFERENCE_KEEP_S behind the last command; or
        the exception that refused it. ``queued_size``: a queued message, leaving the backlog."""
        try:
            pts = convert.trajectory_arrays_to_points(convert.trajectory_arrays(msg), self.world, epoch)
            result = self.sup.merged_reference(pts, self._ref_latest)
            last = self.sup.last_command
            if last is not None:
                result.prune(last.t - REFERENCE_KEEP_S)
        except Exception as e:  # noqa: BLE001 - counted on the control thread
            result = e
        with self._ref_lock:
            if isinstance(result, ReferenceBuffer):
                self._ref_latest = result
            self._ref_done.append(result)
            if queued_size is not None:
                self._ref_pending -= 1
                self._ref_pending_bytes -= queued_size

    def _take_references(self) -> None:
        """In the slack after a command (and on the tick): what the reference thread has
        built, and the signal to a reference that waits for the slack."""
        self._swap_references()
        if self._ref_pending:
            self._ref_slack.set()

    def _swap_references(self) -> None:
        """On the control thread: swap in the buffer the reference thread built last (O(1))
        and count its rejections."""
        if self._ref_done:
            with self._ref_lock:
                done, self._ref_done = self._ref_done, []
            for r in done:
                if isinstance(r, ReferenceBuffer):
                    self.sup.buffer = r
                elif isinstance(r, (ReferenceError, InputError)):
                    self._reject_reference(r)
                else:  # a bug: count and log it as spin_resilient does
                    self.callback_errors = getattr(self, "callback_errors", 0) + 1
                    self.get_logger().error(f"reference thread: {r!r}")

    def destroy_node(self):
        if getattr(self, "_param_service", None) is not None:
            self._param_service.close()
            self._param_service = None
        if getattr(self, "_ref_thread", None) is not None:
            self._ref_jobs.put(None)
            self._ref_thread.join(timeout=1.0)
        return super().destroy_node()

    def _reject_reference(self, e) -> None:
        self.sup.reject(e, "reference")
        self.warn.warn(f"reference.{getattr(e, 'field', '')}", f"reference: {e}")

    def _deferred_work(self) -> None:
        """What must not delay a command: merging references, a due status. Runs in the
        slack right after a command, and on every tick (should the odometry stop)."""
        self._take_references()
        if self._diagnostics_due:
            self._publish_diagnostics()

    def _on_tick(self) -> None:
        self._deferred_work()
        if not self._publish_tick_command() and self.sup.mode != self._mode_sent:
            self._send_mode()

    def _publish_tick_command(self) -> bool:
        """Publish what the core sends outside the odometry's answers (failsafe, a disarm
        with the odometry stopped), stamped as it says: a stamp no command had."""
        cmd = self.sup.on_tick(self._now(), time.monotonic())
        if cmd is None:
            return False
        self._publish(cmd, convert.sec_to_stamp(cmd.t, self.epoch))
        return True

    # -- outputs ----------------------------------------------------------------
    def _send_mode(self) -> None:
        self._mode_sent = self.sup.mode
        self.pub_mode.publish(String(data=self.sup.mode))
        self.get_logger().info(f"mode: {self.sup.mode}")

    def _publish(self, cmd, stamp) -> None:
        # rotor thrusts first: the simulator (and most rigs) act on them, the wrench is for people
        self.pub_rotors.publish(convert.command_to_rotors(cmd, stamp, self.body, self.msg_rotors))
        self.pub_wrench.publish(convert.command_to_wrench(cmd, stamp, self.body, self.msg_wrench))
        self.n_cmd += 1
        self._w_thrust = max(self._w_thrust, cmd.thrust)
        self._w_torque = np.maximum(self._w_torque, np.abs(cmd.torque))
        if self.sup.mode != self._mode_sent:
            self._send_mode()
        if not self.debug:
            return
        self._n_debug += 1
        if self._n_debug < self.debug_decimation:
            return
        self._n_debug = 0
        for k, attr in DEBUG_VECTORS.items():
            m = self.msg_vec[k]
            m.header.stamp = stamp
            convert.fill_vector3(m.vector, getattr(cmd.terms, attr))
            self.pub_vec[k].publish(m)
        self.msg_Rd.header.stamp = stamp
        convert.fill_quaternion(self.msg_Rd.quaternion, cmd.terms.R_d)
        self.pub_Rd.publish(self.msg_Rd)
        self.pub_mrp_set.publish(Int8(data=int(cmd.terms.mrp_set)))
        self.pub_jumps.publish(UInt32(data=int(cmd.terms.jumps)))

    def warm_up(self) -> None:
        """Make the first calls here, before the run (``run_node`` calls this): numpy loads
        some routines on first use (``np.median``, the first law evaluation), which in the
        loop would cost missed cycles (docs/performance.md)."""
        state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
        make_controller(self.sup.cfg).update(0.0, state, hold_reference(state))
        np.median(np.zeros(3))
        self.status()

    def status(self) -> DiagnosticStatus:
        """The controller's DiagnosticStatus (also published on /diagnostics)."""
        sup, cert = self.sup, self.sup.certificate
        now = self._now()
        dt = max(time.monotonic() - self._w_t0, 1e-9)
        age = sup.odometry_age(now)
        wall_age = sup.wall_age(time.monotonic())
        mode = sup.mode
        rejected = sum(sup.rejected.values())
        comp = np.asarray(self._w_compute) * 1e3
        tq = np.asarray(cert.torque_max, float)
        act_tq = np.asarray(sup.cfg.vehicle.torque_max, float)
        # odometry never seen in this status period, as a fraction of what was sent
        lost = sup.gaps.total - self._w_lost
        seen = sup.gaps.received - self._w_seen
        lost_fraction = lost / (lost + seen) if lost + seen else 0.0
        late = sup.late_odometry - self._w_late
        values = {
            "mode": mode,
            "enabled": sup.enabled,
            "certified": cert.certified,
            "reading": cert.reading,
            "sound_refused_by": ", ".join(c.name for c in cert.sound_failing),
            "thrust_bound_N": cert.thrust_max,
            "torque_bound_Nm": list(tq),
            "thrust_limit_N": sup.cfg.vehicle.thrust_max,
            "torque_limit_Nm": list(act_tq),
            "odometry_age_s": -1.0 if age is None else age,
            "odometry_wall_age_s": -1.0 if wall_age is None else wall_age,
            "odometry_rate_hz": self._w_odom / dt,
            "odometry_received": self.n_odom,
            "commands_published": self.n_cmd,
            "rejected_total": rejected,
            "duplicates": sup.duplicates,
            "unanswered": sup.unanswered,
            "callback_errors": getattr(self, "callback_errors", 0),
            "thrust_margin_N": cert.thrust_max - self._w_thrust,
            "torque_margin_Nm": list(tq - self._w_torque),
            "thrust_limit_margin_N": sup.cfg.vehicle.thrust_max - self._w_thrust,
            "torque_limit_margin_Nm": list(act_tq - self._w_torque),
            "hybrid_jumps": sup.ctrl.hybrid.jumps,
            "flips": sup.flips_done,
            "reference_points": len(sup.buffer),
            "compute_ms_p50": float(np.median(comp)) if comp.size else 0.0,
            "compute_ms_max": float(np.max(comp)) if comp.size else 0.0,
            "resyncs": sup.resyncs,
            "max_angular_rate_rad_s": sup.max_angular_rate,
            "late_odometry": sup.late_odometry,
            "late_odometry_max_s": sup.late_odometry_max,
            "odometry_lost": sup.gaps.total,
            "odometry_lost_fraction": lost_fraction,
            "odometry_period_s": -1.0 if sup.gaps.period is None else sup.gaps.period,
            "parameter_changes": self.parameter_changes,
            "parameter_service_restarts": getattr(self._param_service, "restarts", 0),
        }
        for k, n in sorted(sup.rejected.items()):
            values[f"rejected.{k}"] = n
        if mode.startswith("failsafe"):
            level, msg = DiagnosticStatus.ERROR, f"{mode}: {sup.failsafe_reason}"
        elif late:
            level, msg = DiagnosticStatus.ERROR, f"{mode}: {late} odometry {sup.last_late}"
        elif lost_fraction > sup.params.odom_loss_warn:
            level, msg = (
                DiagnosticStatus.WARN,
                f"{mode}: {lost} odometry never seen ({100 * lost_fraction:.1f} % of this period; "
                f"odom_loss_warn {100 * sup.params.odom_loss_warn:g} %)",
            )
        elif sup.resyncs > self._w_resyncs:
            level, msg = DiagnosticStatus.WARN, f"{mode}: {sup.last_resync}"
        elif not cert.holds:
            level, msg = DiagnosticStatus.WARN, f"{mode}: flying UNCERTIFIED (allow_uncertified)"
        elif rejected > self._w_rejected:
            level, msg = DiagnosticStatus.WARN, f"{mode}: {rejected - self._w_rejected} inputs rejected"
        elif mode in ("waiting", "disarmed"):
            level, msg = DiagnosticStatus.WARN, mode
        else:
            level, msg = DiagnosticStatus.OK, mode
        if cert.holds and not cert.certified:  # the file's declared reading: accepted, and said
            msg += " (the paper's reading: not a proof; the sound reading refuses it)"
        return convert.diagnostic_status(
            f"{self.get_fully_qualified_name()}: controller", self.body, level, msg, values
        )

    def _on_diagnostics_timer(self) -> None:
        """While odometry streams in (the last one younger than DEFER_WHILE_ODOM_AGE_BELOW),
        the status goes out right after the next command, in the slack before the odometry
        after it, or at the next tick; at once otherwise."""
        age = self.sup.odometry_age(self._now())
        if (
            self.sup.mode in ("tracking", "flip")
            and age is not None
            and age < DEFER_WHILE_ODOM_AGE_BELOW
            and not self._diagnostics_due
        ):
            self._diagnostics_due = True
        else:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self._diagnostics_due = False
        self.pub_diag.publish(convert.diagnostic_array(self.get_clock().now().to_msg(), self.status()))
        self._window_reset()

    # -- services -----------------------------------------------------------------
    def _srv_reset(self, req, resp):
        self.sup.reset()
        resp.success, resp.message = True, "integral and hybrid states and the stamp history cleared"
        self.get_logger().info("reset: " + resp.message)
        return resp

    def _srv_enable(self, req, resp):
        resp.message = self.sup.set_enabled(bool(req.data))
        resp.success = True
        if not req.data:
            # No zero command here with the clock's stamp: in lockstep that is the stamp just
            # answered (two commands at one stamp). With the odometry flowing, the answer to
            # the next odometry is the zero; with it stopped, the core sends the zero now at
            # an unanswered stamp after the last odometry (Supervisor.on_tick).
            self._publish_tick_command()
        self.get_logger().info(f"enable({req.data}): {resp.message}")
        return resp

    def _srv_flip(self, req, resp):
        st = float(self._p("flip_start_time"))
        start = None
        if st >= 0.0:  # through a stamp, as the odometry times are
            start = convert.stamp_to_sec(convert.sec_to_stamp(st), self._epoch_of(int(st)))
        resp.success, resp.message = self.sup.request_flip(start)
        if resp.success:
            self.get_logger().info(resp.message)
        else:
            self.get_logger().warning(resp.message)
        return resp

    # -- parameters -----------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        cfg_changed = [p for p in params if is_config_key(p.name)]
        node_changes = {p.name: p.value for p in params if p.name in _SUPERVISOR_KEYS}
        allow = next((p.value for p in params if p.name == "allow_uncertified"), self._p("allow_uncertified"))
        dec = next((p.value for p in params if p.name == "debug_decimation"), None)
        if dec is not None and dec < 1:
            return self._refuse(f"parameter 'debug_decimation' = {dec}: must be ≥ 1")
        try:
            sp = self._supervisor_params(**node_changes)
            sp.check()
            cfg = changed_config(self, cfg_changed) if cfg_changed else None
        except (ConfigError, InputError) as e:
            return self._refuse(f"parameter {e}")
        cert = None
        if cfg is not None:
            cert = certify(cfg)
            if not cert.holds and not allow:
                return self._refuse("not certified: " + "; ".join(_failure(c) for c in cert.failing))
        # built here (the parameter thread), swapped in by the control thread before its next step
        self.sup.stage(sp, cfg, cert)
        self.parameter_changes += 1
        if dec is not None:
            self.debug_decimation = dec
        if cfg is not None:
            self._log_certificate(cert)
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self.get_logger().warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)


def main(args=None) -> int:
    return run_node(functools.partial(ControllerNode, parameter_services="process"), "controller_node", args)


if __name__ == "__main__":
    sys.exit(main())
