"""quad_mrp_launch: run a scenario with sim_node, controller_node, reference_node and a recorder.

    python3 -m quad_mrp_control.launch --scenario paper_sim --mode lockstep
    quad_mrp_launch --scenario hover --duration 10 --mode realtime --out runs/hover-test

Starts the recorder and the three nodes as separate processes with the
scenario's config file (``config/<scenario>.yaml``, or ``--config``), on a
ROS_DOMAIN_ID of their own unless one is given (environment or
``--domain-id``), waits until each is up and the recorder has subscribed,
runs the scenario for its duration on sim time (lockstep: as fast as the
loop allows, deterministic; realtime: at ``--real-time-factor``), calls
``controller_node/flip`` at the scenario's ``simulation.flip_times``, then
stops every process with SIGINT (the recorder last) and waits. Exit status:
0 when every node ran and exited cleanly, 1 when a node died, failed to start
or did not stop, or the run was interrupted (SIGINT, SIGTERM), 2 for bad
arguments or a bad config. Prints a summary (tracking error from the ground
truth, bound margins, loop rate and latency from the stamps) and writes the
run directory (``--out``, default ``runs/<scenario>-<YYYYmmdd-HHMMSS>/``):
``bag/`` (rosbag2, MCAP; ``--no-record`` for none), ``summary.json``, the
``config.yaml`` used and ``logs/``. ``python3 -m quad_mrp_control.analyze
RUN_DIR`` turns it into the paper's figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .core.certifier import certify
from .core.config import ConfigError, load_config
from .analysis.series import parse_diagnostic_value
from .core.trajectory import make_trajectory
from .scenario import find_config

NODES = (("sim_node", "sim_node.node"), ("controller_node", "quad_mrp_control.controller_node"),
         ("reference_node", "quad_mrp_control.reference_node"))
RECORDER = ("recorder", "quad_mrp_control.recorder_node")
FLIP_LEAD_S = 0.5     # sim s before a flip time at which the launcher schedules it
REFERENCE_HORIZON_MARGIN_S = 10.0   # s of reference past the run (the windows look 3 s ahead)
DRAIN_TIMEOUT_S = 20.0    # wall s the nodes stay up after the sim stops, for the recorder to catch up


DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")


class LaunchError(RuntimeError):
    pass


def discovery_range(option: str | None, environ) -> tuple[str, str]:
    """The nodes' ROS_AUTOMATIC_DISCOVERY_RANGE and where it came from: ``--discovery-range``,
    else the environment's, else LOCALHOST (a simulation stays on this host by default)."""
    if option:
        return option, "--discovery-range"
    env = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    if env:
        if env not in DISCOVERY_RANGES:
            raise ValueError(f"ROS_AUTOMATIC_DISCOVERY_RANGE={env!r} in the environment: must be one of "
                             + ", ".join(DISCOVERY_RANGES))
        return env, "$ROS_AUTOMATIC_DISCOVERY_RANGE"
    return "LOCALHOST", "default for a simulation"


def node_command(exe: str, module: str) -> list[str]:
    """The installed executable when this launcher runs from an install prefix, else ``python -m``."""
    here = Path(__file__).resolve()
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and Path(prefix).resolve() in here.parents:
            cand = Path(prefix) / "lib" / "quad_mrp_control" / exe
            if cand.is_file() and os.access(cand, os.X_OK):
                return [str(cand)]
    return [sys.executable, "-m", module]


def _ros_args(node: str, args, config: Path, duration: float) -> list[str]:
    out = ["--ros-args", "--params-file", str(config)]
    if args.namespace:
        out += ["-r", f"__ns:={args.namespace}"]
    if node == "recorder":
        return out + ["-p", f"output:={Path(args.out) / 'bag'}", "-p", f"segment_s:={float(args.segment_s)}"]
    if node == "sim_node":
        out += ["-p", f"mode:={args.mode}", "-p", f"real_time_factor:={float(args.real_time_factor)}",
                "-p", "wait_for_start:=true"]
        if args.odom_rate:
            out += ["-p", f"odom_rate:={float(args.odom_rate)}"]
    else:
        out += ["-p", "use_sim_time:=true"]
    if node == "controller_node":
        # lockstep must not lose a step (a lost odometry costs a lockstep timeout); in real
        # time, best effort is what a mocap stream is and spares the acknowledgements
        out += ["-p", f"odom_reliability:={'reliable' if args.mode == 'lockstep' else 'best_effort'}",
                "-p", f"debug_decimation:={debug_decimation(args)}"]
    if node == "reference_node":
        # the whole run in the first message: the node then cuts every moving window from
        # its serialized bytes (a window past the horizon costs it milliseconds of CPU)
        out += ["-p", f"horizon:={float(duration) + REFERENCE_HORIZON_MARGIN_S}"]
    return out


def debug_decimation(args) -> int:
    """--debug-decimation, or by default the ~/ topics at about 100 Hz whatever the odometry rate."""
    if args.debug_decimation:
        return args.debug_decimation
    return max(1, round((args.odom_rate or 100.0) / 100.0))


class Monitor:
    """The launcher's own node: waits for the others, calls the flips, collects the summary."""

    def __init__(self, cfg, args, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        self.rclpy, self.Trigger = rclpy, Trigger
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        ns = args.namespace.rstrip("/") if args.namespace else ""
        self.ns = ns
        self.node = rclpy.create_node("quad_mrp_launch", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.t_sim = -1.0
        self.truth: list = []
        self.cmds: list = []
        self.diag: dict = {}
        self.traj = make_trajectory(cfg)
        n = self.node
        n.create_subscription(Clock, "/clock", self._on_clock, 10)
        # The per-step streams are taken in batches (poll_streams) from a node that no
        # executor spins, as raw bytes decoded once for the summary: an executor callback
        # per sample cost the monitor a third of a core at 500 Hz, beside the loop it measures.
        self.Odometry, self.WrenchStamped = Odometry, WrenchStamped
        self.stream_node = rclpy.create_node("quad_mrp_launch_streams", context=self.ctx)
        deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.streams = [
            (self.stream_node.create_subscription(Odometry, f"{ns}/ground_truth/odom", lambda m: None,
                                                  deep, raw=True), self.truth),
            (self.stream_node.create_subscription(WrenchStamped, f"{ns}/cmd_wrench", lambda m: None,
                                                  deep, raw=True), self.cmds)]
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        from rcl_interfaces.srv import SetParameters
        self.SetParameters = SetParameters
        self.flip_client = n.create_client(Trigger, f"{ns}/controller_node/flip")
        self.param_client = n.create_client(SetParameters, f"{ns}/controller_node/set_parameters")
        self.start_client = n.create_client(Trigger, f"{ns}/sim_node/start")
        self.stop_client = n.create_client(Trigger, f"{ns}/sim_node/stop")
        self.services = {name: n.create_client(Trigger, f"{ns}/{name}/{srv}") for name, srv in
                         (("sim_node", "reset"), ("controller_node", "reset"))}

    def _on_clock(self, msg):
        self.t_sim = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def poll_streams(self) -> None:
        """Take every sample waiting on the stream subscriptions (raw bytes, receive time)."""
        for sub, out in self.streams:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                raw, info = got
                ts = info.get("received_timestamp", 0) if info else 0
                out.append((raw, (ts if ts > 0 else time.time_ns()) * 1e-9))

    def _decoded(self):
        """(truth rows t, x, y, z; command rows t, wall, T, τ) from the raw samples."""
        from rclpy.serialization import deserialize_message
        self.poll_streams()
        truth = []
        for raw, _ in self.truth:
            m = deserialize_message(raw, self.Odometry)
            p = m.pose.pose.position
            truth.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, p.x, p.y, p.z))
        cmds = []
        for raw, wall in self.cmds:
            m = deserialize_message(raw, self.WrenchStamped)
            w = m.wrench
            cmds.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, wall,
                         w.force.z, w.torque.x, w.torque.y, w.torque.z))
        return truth, cmds

    def _on_diag(self, msg):
        for s in msg.status:
            self.diag[s.name] = {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                                 else int(s.level), "message": s.message, "received": time.monotonic(),
                                 **{kv.key: parse_diagnostic_value(kv.value) for kv in s.values}}

    def wait_diagnostics(self, since: float, timeout: float = 3.0) -> None:
        """Until every node's status has been received after ``since`` (monotonic)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            fresh = [d for n, d in self.diag.items() if d["received"] > since
                     and (n.endswith("simulator") or n.endswith("controller"))]
            if len(fresh) >= 2:
                return
            self.spin(0.05)

    def recorder_drained(self, since: float, timeout: float) -> bool:
        """Until two statuses of the recorder received after ``since`` (monotonic) hold the
        same per-topic counts (``/diagnostics`` aside, which goes on): the recorder has taken
        everything the stopped simulation made. False at ``timeout``."""
        end = time.monotonic() + timeout
        last_seen, last_counts = None, None
        while time.monotonic() < end:
            self.spin(0.05)
            st = next((d for n, d in self.diag.items() if n.endswith(": recorder")), None)
            if st is None or st["received"] <= since or st["received"] == last_seen:
                continue
            counts = sorted((k, v) for k, v in st.items()
                            if k.startswith("written.") and not k.endswith("/diagnostics"))
            if counts and counts == last_counts:
                return True
            last_seen, last_counts = st["received"], counts
        return False

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                self.poll_streams()
                return
            self.ex.spin_once(timeout_sec=min(left, 0.05))

    def _recorded_topics(self) -> list[str]:
        """The recorder's default topics that have a publisher now."""
        from .recorder_node import DEFAULT_TOPICS
        out = []
        for t in DEFAULT_TOPICS:
            name = t if t.startswith("/") else f"{self.ns}/{t}"
            if any(i.node_name != "quad_mrp_launch" for i in self.node.get_publishers_info_by_topic(name)):
                out.append(t)
        return out

    def recorder_has(self, topic: str) -> bool:
        name = topic if topic.startswith("/") else f"{self.ns}/{topic}"
        return any(i.node_name == "recorder" for i in self.node.get_subscriptions_info_by_topic(name))

    def wait_up(self, procs, timeout: float) -> None:
        """Until every node answers (services, the reference publisher), the monitor's
        subscriptions have their publishers and the recorder (if any) has subscribed."""
        end = time.monotonic() + timeout
        pending = set(self.services) | {"reference_node", "cmd_wrench", "ground_truth/odom"}
        recording = "recorder" in procs
        while pending:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise LaunchError(f"{name} exited with code {p.returncode} during start-up")
            for name in list(pending):
                if name.startswith("recorder:"):
                    if self.recorder_has(name.split(":", 1)[1]):
                        pending.discard(name)
                elif name in ("reference_node", "cmd_wrench", "ground_truth/odom"):
                    topic = "reference" if name == "reference_node" else name
                    if self.node.count_publishers(f"{self.ns}/{topic}") > 0:
                        pending.discard(name)
                elif self.services[name].service_is_ready():
                    pending.discard(name)
            if not pending and recording:
                # every node is up, so every topic it publishes has its publisher: the
                # simulation starts only once the recorder has subscribed to all of them
                pending = {f"recorder:{t}" for t in self._recorded_topics()}
                recording = False
            if time.monotonic() > end:
                raise LaunchError(f"not up after {timeout} s: {sorted(pending)}")
            self.spin(0.05)

    def flip(self, start: float) -> str:
        """Schedule the controller's flip at sim time ``start`` (its ``flip_start_time``), then
        call ``~/flip``: the flip starts at the odometry stamped ``start``, whenever the call lands."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        req = self.SetParameters.Request(parameters=[Parameter(
            name="flip_start_time",
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(start)))])
        res = self._call(self.param_client, req)
        if res is None or not res.results[0].successful:
            return f"refused: flip_start_time not set ({'no answer' if res is None else res.results[0].reason})"
        return self.call(self.flip_client)

    def _call(self, client, request):
        fut = client.call_async(request)
        end = time.monotonic() + 5.0
        while not fut.done() and time.monotonic() < end:
            self.spin(0.01)
        return fut.result() if fut.done() else None

    def call(self, client) -> str:
        """Call a std_srvs/Trigger service; its answer as text."""
        r = self._call(client, self.Trigger.Request())
        if r is None:
            return "no answer"
        return ("ok: " if r.success else "refused: ") + r.message

    def close(self) -> None:
        self.stream_node.destroy_node()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)

    def summary(self, cfg, duration: float) -> dict:
        cert = certify(cfg)
        out: dict = {"duration_s": duration, "sim_time_reached_s": self.t_sim}
        truth_rows, cmd_rows = self._decoded()
        truth = np.asarray(truth_rows) if truth_rows else np.zeros((0, 4))
        if truth.size:
            pd = np.array([self.traj.sample(t).position for t in truth[:, 0]])
            err = np.linalg.norm(truth[:, 1:] - pd, axis=1)
            last = truth[:, 0] >= truth[-1, 0] - 5.0
            out["tracking"] = {"mean_position_error_last_5s_m": float(np.mean(err[last])),
                               "max_position_error_last_5s_m": float(np.max(err[last])),
                               "rms_position_error_m": float(np.sqrt(np.mean(err ** 2)))}
        cmds = np.asarray(cmd_rows) if cmd_rows else np.zeros((0, 6))
        if cmds.size:
            tq = np.asarray(cert.torque_max, float)
            out["bounds"] = {
                "thrust_max_N": float(np.max(cmds[:, 2])), "thrust_bound_N": cert.thrust_max,
                "thrust_margin_N": float(cert.thrust_max - np.max(cmds[:, 2])),
                "torque_max_abs_Nm": np.max(np.abs(cmds[:, 3:6]), axis=0).tolist(),
                "torque_bound_Nm": tq.tolist(),
                "torque_margin_Nm": (tq - np.max(np.abs(cmds[:, 3:6]), axis=0)).tolist(),
                "within_certified_bounds": bool(np.all(cmds[:, 2] < cert.thrust_max)
                                                and np.all(np.abs(cmds[:, 3:6]) <= tq)),
                "all_finite": bool(np.all(np.isfinite(cmds[:, 2:]))),
            }
            span_sim = cmds[-1, 0] - cmds[0, 0]
            span_wall = cmds[-1, 1] - cmds[0, 1]
            out["loop"] = {"commands": int(len(cmds)),
                           "rate_hz_sim": float((len(cmds) - 1) / span_sim) if span_sim > 0 else None,
                           "real_time_factor": float(span_sim / span_wall) if span_wall > 0 else None}
        for name, d in self.diag.items():
            if name.endswith("simulator"):
                out["simulator"] = {k: d.get(k) for k in ("latency_ms_p50", "latency_ms_p99",
                                                         "latency_ms_max", "missed_cycles",
                                                         "late_commands", "lockstep_timeouts",
                                                         "real_time_factor", "steps", "callback_errors")}
            if name.endswith("controller"):
                out["controller"] = {k: v for k, v in d.items()
                                     if k in ("mode", "rejected_total", "hybrid_jumps", "flips",
                                              "compute_ms_p50", "compute_ms_max", "duplicates",
                                              "callback_errors")
                                     or k.startswith("rejected.")}
        return out


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _stop(procs, timeout: float = 10.0) -> dict:
    """SIGINT every process, wait, escalate; return the exit codes."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    end = time.monotonic() + timeout
    for p in procs.values():
        try:
            p.wait(timeout=max(end - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.terminate()
            try:
                p.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return {name: p.returncode for name, p in procs.items()}


def _print_summary(s: dict) -> None:
    print(f"scenario: sim time {s.get('sim_time_reached_s', -1):.2f} s of {s['duration_s']:.2f} s")
    tr = s.get("tracking")
    if tr:
        print(f"  tracking: mean ‖p̃‖ over the last 5 s {100 * tr['mean_position_error_last_5s_m']:.2f} cm, "
              f"max {100 * tr['max_position_error_last_5s_m']:.2f} cm")
    b = s.get("bounds")
    if b:
        print(f"  thrust: max {b['thrust_max_N']:.3f} N < bound {b['thrust_bound_N']:.3f} N; |τ| max "
              f"({', '.join(f'{x:.3f}' for x in b['torque_max_abs_Nm'])}) ≤ "
              f"({', '.join(f'{x:.3f}' for x in b['torque_bound_Nm'])}) N m; "
              f"within bounds: {b['within_certified_bounds']}")
    lp, sm = s.get("loop"), s.get("simulator")
    if lp:
        rate = lp['rate_hz_sim'] or float('nan')
        rtf = lp['real_time_factor'] or float('nan')
        print(f"  loop: {lp['commands']} commands, {rate:.1f} Hz (sim), real-time factor {rtf:.2f}")
    if sm:
        print(f"  latency odometry → command: p50 {sm['latency_ms_p50']} ms, p99 {sm['latency_ms_p99']} ms; "
              f"missed cycles {sm['missed_cycles']}, lockstep timeouts {sm['lockstep_timeouts']}")
    c = s.get("controller")
    if c:
        print(f"  controller: mode {c.get('mode')}, rejected {c.get('rejected_total')}, "
              f"hybrid jumps {c.get('hybrid_jumps')}, flips {c.get('flips')}")
    for who, d in (("controller", c), ("simulator", sm)):
        if d and d.get("callback_errors"):
            print(f"  WARNING: {who}: {d['callback_errors']} callbacks failed (see its log)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="quad_mrp_launch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_sim", help="config/<name>.yaml: paper_sim, paper_experiment, hover, ...")
    ap.add_argument("--config", help="config file to use instead of the scenario's")
    ap.add_argument("--duration", type=float, help="sim seconds (default: simulation.duration)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--real-time-factor", type=float, default=1.0)
    ap.add_argument("--odom-rate", type=float, help="Hz of the simulated odometry (default 100)")
    ap.add_argument("--debug-decimation", type=int,
                    help="controller ~/ topics with every n-th command (default: about 100 Hz)")
    ap.add_argument("--out", help="run directory: bag/, summary.json, config.yaml, logs/ "
                                  "(default runs/<scenario>-<YYYYmmdd-HHMMSS>)")
    ap.add_argument("--no-record", dest="record", action="store_false",
                    help="do not start the recorder (no bag)")
    ap.add_argument("--segment-s", type=float, default=10.0,
                    help="bag segment length, s (a hard kill loses at most one)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a random one)")
    ap.add_argument("--namespace", default="", help="namespace of the vehicle's nodes, e.g. /uav1")
    ap.add_argument("--discovery-range", type=str.upper, choices=DISCOVERY_RANGES,
                    help="ROS_AUTOMATIC_DISCOVERY_RANGE of every node: LOCALHOST (default for a "
                         "simulation: tools on other hosts do not see it), SUBNET (a ground station "
                         "on the network sees it), OFF, SYSTEM_DEFAULT; default: "
                         "$ROS_AUTOMATIC_DISCOVERY_RANGE, else LOCALHOST")
    ap.add_argument("--startup-timeout", type=float, default=60.0, help="wall s for the nodes to come up")
    args = ap.parse_args(argv)
    # A parent that reads these lines (a script, a test, a CI log) sees each as it is
    # printed: a pipe is block-buffered by default and "all nodes up" stayed in the buffer.
    sys.stdout.reconfigure(line_buffering=True)
    try:
        config = Path(args.config) if args.config else find_config(args.scenario)
        cfg = load_config(config)
    except ConfigError as e:
        print(f"quad_mrp_launch: {e}", file=sys.stderr)
        return 2
    duration = cfg.simulation.duration if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0):
        print(f"quad_mrp_launch: --duration {duration!r}: must be > 0", file=sys.stderr)
        return 2
    if args.debug_decimation is not None and args.debug_decimation < 1:
        print(f"quad_mrp_launch: --debug-decimation {args.debug_decimation}: must be ≥ 1", file=sys.stderr)
        return 2
    if args.real_time_factor <= 0 or (args.odom_rate is not None and args.odom_rate <= 0):
        print("quad_mrp_launch: --real-time-factor and --odom-rate must be > 0", file=sys.stderr)
        return 2
    domain = args.domain_id
    if domain is None:
        env_id = os.environ.get("ROS_DOMAIN_ID")
        domain = int(env_id) if env_id else random.randint(100, 199)
    try:
        discovery, discovery_from = discovery_range(args.discovery_range, os.environ)
    except ValueError as e:
        print(f"quad_mrp_launch: {e}", file=sys.stderr)
        return 2
    if not args.out:
        args.out = str(Path("runs") / f"{args.scenario if not args.config else config.stem}-"
                                      f"{time.strftime('%Y%m%d-%H%M%S')}")
    out = Path(args.out)
    if args.record and (out / "bag").exists():
        print(f"quad_mrp_launch: --out {out}: already holds a bag; choose a new directory", file=sys.stderr)
        return 2
    (out / "logs").mkdir(parents=True, exist_ok=True)
    shutil.copy(config, out / "config.yaml")
    # the launcher's own node (the monitor) discovers like the nodes it watches
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    pkg_root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = pkg_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    print(f"quad_mrp_launch: {args.scenario if not args.config else config} for {duration} s, {args.mode}, "
          f"ROS_DOMAIN_ID={domain}, logs in {out / 'logs'}")
    print(f"quad_mrp_launch: discovery {discovery} ({discovery_from})"
          + ("; tools on other hosts do not see these nodes (--discovery-range subnet to let them)"
             if discovery == "LOCALHOST" else ""))

    # SIGTERM (a `timeout`, a CI runner, systemd) stops the nodes like Ctrl-C does,
    # instead of leaving them running without the launcher
    signal.signal(signal.SIGTERM, _raise_interrupt)
    procs: dict[str, subprocess.Popen] = {}
    codes: dict = {}
    commands: dict[str, list[str]] = {}
    monitor = None
    failed: list[str] = []
    flips_log: list = []
    summary: dict = {}
    sim_stop = None
    interrupted = False
    try:
        monitor = Monitor(cfg, args, domain)
        for name, module in ((RECORDER,) if args.record else ()) + NODES:
            log = open(out / "logs" / f"{name}.log", "w")
            commands[name] = node_command(name, module) + _ros_args(name, args, out / "config.yaml", duration)
            procs[name] = subprocess.Popen(commands[name],
                                           stdout=log, stderr=subprocess.STDOUT, env=env,
                                           start_new_session=True)
            log.close()
        monitor.wait_up(procs, args.startup_timeout)
        monitor.spin(0.5)                 # let the monitor's readers match their writers
        print(f"quad_mrp_launch: all nodes up; sim_node/start: {monitor.call(monitor.start_client)}")
        flips = sorted(t for t in cfg.simulation.flip_times if t < duration)
        wall_limit = time.monotonic() + max(120.0, 20.0 * duration / args.real_time_factor)
        while monitor.t_sim < duration:
            monitor.spin(0.02)
            if flips and monitor.t_sim >= flips[0] - FLIP_LEAD_S:
                tf = flips.pop(0)
                res = monitor.flip(tf)
                flips_log.append({"time_s": tf, "called_at_s": monitor.t_sim, "result": res})
                print(f"quad_mrp_launch: flip at t = {monitor.t_sim:.3f} s: {res}")
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                failed += [f"{n} died (exit {procs[n].returncode})" for n in dead]
                break
            if time.monotonic() > wall_limit:
                failed.append(f"sim time stuck at {monitor.t_sim:.3f} s")
                break
        # the run ends at its duration: the sim steps no further while the summary is made
        # and the nodes are stopped (it stays up, so that the recorder gets what it sent)
        sim_stop = monitor.call(monitor.stop_client)
        monitor.wait_diagnostics(time.monotonic())
        summary = monitor.summary(cfg, duration)
    except LaunchError as e:
        failed.append(str(e))
    except KeyboardInterrupt:
        interrupted = True
        failed.append("interrupted")
    finally:
        # The simulation is stopped (~/stop) so that nothing new is made, and every node
        # stays up until the recorder has taken what it sent (a reliable writer that exits
        # takes its unacknowledged samples with it: a recorder behind on a loaded machine
        # lost the last second of commands, or of odometry); then the nodes, the recorder last.
        codes = {}
        if "recorder" in procs and "sim_node" in procs and monitor is not None:
            try:
                if sim_stop is None and procs["sim_node"].poll() is None:
                    sim_stop = monitor.call(monitor.stop_client)      # a failed or interrupted run
                since = time.monotonic()
                if procs["recorder"].poll() is None and not monitor.recorder_drained(since, DRAIN_TIMEOUT_S):
                    print(f"quad_mrp_launch: the recorder was still taking messages {DRAIN_TIMEOUT_S:.0f} s "
                          "after the simulation stopped; stopping it", file=sys.stderr)
            except KeyboardInterrupt:           # a second Ctrl-C: stop now, but stop everything
                interrupted = True
        codes.update(_stop({n: p for n, p in procs.items() if n != "recorder" and n not in codes}))
        if "recorder" in procs:
            codes.update(_stop({"recorder": procs["recorder"]}, timeout=30.0))
        if monitor is not None:
            monitor.close()
    for name, code in codes.items():
        if code != 0 and not (interrupted and code in (-signal.SIGINT, 130)):
            failed.append(f"{name} exited with code {code}")
    summary.update({"scenario": args.scenario, "config": str(config), "mode": args.mode,
                    "domain_id": domain, "discovery_range": discovery, "sim_stop": sim_stop,
                    "flips": flips_log, "exit_codes": codes,
                    "pids": {n: p.pid for n, p in procs.items()}, "commands": commands,
                    "bag": str(out / "bag") if args.record else None,
                    "failures": failed})
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if "duration_s" in summary:
        _print_summary(summary)
    for f in failed:
        print(f"quad_mrp_launch: FAILED: {f}", file=sys.stderr)
    if failed:
        for name in procs:
            text = (out / "logs" / f"{name}.log").read_text(errors="replace").splitlines()
            print(f"--- last lines of {name}.log ---\n" + "\n".join(text[-15:]), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
