"""quad_mrp_launch: run a scenario with sim_node, controller_node, reference_node and a recorder.

    python3 -m quad_mrp_control.tools.orchestrator --scenario paper_sim --mode lockstep
    quad_mrp_launch --scenario hover --duration 10 --mode realtime --out runs/hover-test

Starts the recorder and the three nodes as separate processes with the
scenario's config file (``config/<scenario>.yaml``, or ``--config``), on a
ROS_DOMAIN_ID of their own unless one is given (environment or
``--domain-id``; else a free one of 100-199: its lock file held for the run,
no node seen there), each node dying with the launcher (the parent-death
signal, even if the launcher is SIGKILLed). Before it starts anything it
certifies the config with the core certifier (refused, exit 2, unless
``--allow-uncertified`` or the file's ``allow_uncertified: true``), refuses an
``--out`` that is not empty (exit 2, unless ``--overwrite``), takes the
exclusive lock of its vehicle on a given domain (another launcher of it holds
it: exit 2, naming it), and refuses (exit 2, naming them) nodes of its names in
its namespace, or a publisher of its clock topic (``/clock``, ``<ns>/clock``
with ``--namespace``: every node of a namespaced vehicle runs on its own clock),
already on the domain. It waits until each is up and the recorder has subscribed,
runs the scenario for its duration on sim time (lockstep: as fast as the
loop allows, deterministic; realtime: at ``--real-time-factor``), calls
``controller_node/flip`` at the scenario's ``simulation.flip_times``, ends the
run when the vehicle's clock stands still for ``--clock-timeout`` wall seconds
while every node lives (saying what it waits for before), then stops every
process with SIGINT (the recorder last) and waits. Exit status: 0 when every
node ran and exited cleanly and the run had no fault; 1 when a node died,
failed to start or did not stop, the simulation stopped advancing, the run was
interrupted (SIGINT, SIGTERM) or ``summary.json`` could not be written (the
summary is printed all the same); 2 for bad arguments, a bad or uncertified
config or a refusal to start; 3 when the run went through but had a fault,
each named on a ``FAULT:`` line and in ``summary.json``'s ``faults``
(:func:`run_faults`): a command stall past the simulator's timeout, odometry
the controller processed older than its timeout, missed cycles beyond
``--max-missed-fraction`` of the steps, messages the nodes sent that the bag
lacks (:func:`recording_summary`). Prints a summary (tracking error from the ground
truth, bound margins, loop rate and latency from the stamps) and writes the
run directory (``--out``, default ``runs/<scenario>-<YYYYmmdd-HHMMSS>/``):
``bag/`` (rosbag2, MCAP; ``--no-record`` for none), ``summary.json``, the
``config.yaml`` used and ``logs/``. ``python3 -m quad_mrp_control.analyze
RUN_DIR`` turns it into the paper's figures.
"""

from __future__ import annotations

import argparse
import fcntl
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
import yaml

from .. import diagnostics
from ..core.config import ConfigError, load_config, read_params_file, ros_parameters
from ..core.law.certifier import certify
from ..core.reference.trajectory import make_trajectory
from ..scenario import find_config
from ..topics import RECORDED_TOPICS
from .analysis.metrics import run_summary
from .analysis.series import Channel, Series, levels_from_config, pose_channel, reference_channel

NODES = (
    ("sim_node", "sim_node.node"),
    ("controller_node", "quad_mrp_control.nodes.controller_node"),
    ("reference_node", "quad_mrp_control.nodes.reference_node"),
    # the controller's references come through it: a reference too large for the controller
    # is dropped in this process, never delivered to the controller's participant
    ("reference_relay", "quad_mrp_control.nodes.reference_relay"),
)
RECORDER = ("recorder", "quad_mrp_control.nodes.recorder_node")
FLIP_LEAD_S = 0.5  # sim s before a flip time at which the launcher schedules it
RELAYED_REFERENCE = "reference_relay/reference"  # the controller's reference topic (the relay's output)
REFERENCE_HORIZON_MARGIN_S = 10.0  # s of reference past the run (the windows look 3 s ahead)
DRAIN_TIMEOUT_S = 20.0  # wall s the nodes stay up after the sim stops, for the recorder to catch up
END_WALL_TIMEOUT_S = 60.0  # the controller's wall_timeout after the end of a run (its maximum; > the drain)


CLOCK_TIMEOUT_S = 10.0  # wall s /clock may stand still while every node lives (--clock-timeout)
MAX_MISSED_FRACTION = 0.05  # missed cycles beyond this share of the steps (1 in 20 held): a fault
PROGRESS_PERIOD_S = 60.0  # wall s between the launcher's progress lines in a long run
WAIT_NOTICE_S = 10.0  # wall s of waiting (start-up, a still clock) before it says what for
# the launcher's exit codes (docs/nodes.md, "Exit status")
EXIT_OK, EXIT_FAILED, EXIT_REFUSED, EXIT_FAULTS = 0, 1, 2, 3
RECORDER_EXIT_INCOMPLETE = 3  # the recorder's: it ran, but the bag lacks messages (recorder_node)
# what the launcher writes into --out (--overwrite replaces these, and only these)
RUN_OUTPUTS = ("bag", "logs", "summary.json", "config.yaml")

DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
NODE_NAMES = tuple(name for name, _ in NODES + (RECORDER,))
MONITOR_NAMES = ("quad_mrp_launch", "quad_mrp_launch_streams")
PREFLIGHT_S = 1.5  # wall s of discovery before a launcher decides its domain is free for it
NAMING_WAIT = 3.0  # a publisher found without its node's name: discovery goes on up to this × PREFLIGHT_S
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # rmw's node name of an endpoint whose node is not yet known
UNNAMED = "a node discovery has not named yet"
DOMAIN_RANGE = range(100, 200)  # the domains a launcher chooses from when none is given
DOMAIN_PROBES = 5  # domains (free of lock) probed by discovery before giving up
# one lock file per domain, held for the run; in /tmp, shared by every user of the host
# like its DDS domains are ($QUAD_MRP_LAUNCH_LOCK_DIR for another place)
LOCK_DIR_DEFAULT = "/tmp/quad_mrp_launch-domains"


def lock_dir() -> Path:
    return Path(os.environ.get("QUAD_MRP_LAUNCH_LOCK_DIR") or LOCK_DIR_DEFAULT)


# The children's first code after fork (a separate interpreter, so that no Python runs
# in a forked copy of this multi-threaded process, as preexec_fn would): the node gets
# SIGTERM when the launcher dies, even by SIGKILL (Linux's parent-death signal, kept
# across exec), and SIGINT/SIGTERM back to their defaults (a launcher started with
# SIGINT ignored would pass that on, and the node could not be stopped with it).
# The children start before the launcher has chosen its domain: a node run as
# ``python -m MODULE`` imports its module meanwhile (about a second of a node's start-up,
# in parallel with the launcher's discovery of its domain), then waits for one line on
# stdin: the run's domain and log file as JSON (empty: no run, exit 0). Then it runs the
# module's ``main()``, as its console script does; any other command is exec'ed then.
_CHILD_WRAPPER = """\
import ctypes, json, os, signal, sys
if ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0) != 0:  # PR_SET_PDEATHSIG
    sys.exit("quad_mrp_launch: prctl(PR_SET_PDEATHSIG): " + os.strerror(ctypes.get_errno()))
if os.getppid() != int(sys.argv[1]):    # the launcher died before the prctl
    sys.exit(1)
signal.signal(signal.SIGINT, signal.SIG_DFL)
signal.signal(signal.SIGTERM, signal.SIG_DFL)
cmd, mod, error = sys.argv[2:], None, None
if cmd[1:2] == ["-m"] and os.path.realpath(cmd[0]) == os.path.realpath(sys.executable):
    try:
        import importlib
        mod = importlib.import_module(cmd[2])
    except BaseException:
        import traceback
        error = traceback.format_exc()
go = sys.stdin.readline()
if not go.strip():
    os._exit(0)
go = json.loads(go)
sys.stdout.flush()
sys.stderr.flush()
log = os.open(go["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
os.lseek(1, 0, os.SEEK_SET)  # what was printed before the go (a temporary file): into the log
while True:
    chunk = os.read(1, 65536)
    if not chunk:
        break
    os.write(log, chunk)
os.dup2(log, 1)
os.dup2(log, 2)
os.close(log)
os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
os.environ.update(go["env"])
if error is not None:
    sys.stderr.write(error)
    sys.exit(1)
if mod is None:
    os.execvp(cmd[0], cmd)
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a fresh interpreter
sys.argv = [getattr(mod, "__file__", None) or cmd[2], *cmd[3:]]
sys.exit(mod.main())
"""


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
            raise ValueError(
                f"ROS_AUTOMATIC_DISCOVERY_RANGE={env!r} in the environment: must be one of "
                + ", ".join(DISCOVERY_RANGES)
            )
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


def child_command(cmd: list[str]) -> list[str]:
    """``cmd`` started so that it dies with this process (see ``_CHILD_WRAPPER``). Call from
    the main thread: the parent-death signal fires when the thread that forked ends. A
    ``python -m MODULE`` command gets an interpreter with the module's path and site (it
    imports the module before the go), any other an isolated one (it only execs)."""
    flags = [] if cmd[1:2] == ["-m"] else ["-I", "-S"]
    return [sys.executable, *flags, "-c", _CHILD_WRAPPER, str(os.getpid()), *cmd]


class Prestarted:
    """The node processes, started before the domain is chosen (``_CHILD_WRAPPER``): each
    waits for :meth:`go` (its domain and log file) or :meth:`abort` (exit 0, nothing run).
    Until the go, a child's output goes to a temporary file that it copies to its log."""

    def __init__(self, commands: dict[str, list[str]], env: dict):
        import tempfile

        self.procs: dict[str, subprocess.Popen] = {}
        try:
            for name, cmd in commands.items():
                with tempfile.TemporaryFile() as early:
                    # from this (the main) thread: each dies with the launcher, even a SIGKILLed one
                    self.procs[name] = subprocess.Popen(
                        child_command(cmd),
                        stdin=subprocess.PIPE,
                        stdout=early,
                        stderr=subprocess.STDOUT,
                        env=env,
                        start_new_session=True,
                    )
        except BaseException:
            self.abort()
            raise

    def go(self, domain: int, logs: Path) -> dict[str, subprocess.Popen]:
        for name, p in self.procs.items():
            line = json.dumps({"log": str(logs / f"{name}.log"), "env": {"ROS_DOMAIN_ID": str(domain)}})
            try:
                p.stdin.write(line.encode() + b"\n")
                p.stdin.close()
            except OSError:  # it died: the start-up check names it
                pass
        return self.procs

    def abort(self) -> None:
        """No run: every child exits (end of its stdin), killed if it does not within 5 s."""
        for p in self.procs.values():
            try:
                p.stdin.close()
            except OSError:
                pass
        end = time.monotonic() + 5.0
        for p in self.procs.values():
            try:
                p.wait(timeout=max(end - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def normalize_namespace(ns: str) -> str:
    """``uav1``, ``/uav1/`` → ``/uav1``; the root namespace → ``""``."""
    ns = (ns or "").strip().strip("/")
    return f"/{ns}" if ns else ""


def clock_topic(ns: str) -> str:
    """The vehicle's clock: ``/clock`` in the root namespace, else ``<ns>/clock`` (one clock per
    vehicle: two simulators on one ``/clock`` made each controller's time jump back and forth)."""
    return f"{ns}/clock" if ns else "/clock"


def _lock_domain(domain: int, exclusive: bool):
    """The lock file of ``domain``, flock'ed (exclusive: a domain this launcher chose for itself;
    shared: one it was given, which vehicles of other namespaces may share). The open file,
    or None when the lock is held elsewhere or the lock directory is not usable. The kernel
    drops the lock when this process ends, however it ends: no stale lock."""
    try:
        d = lock_dir()
        if not d.is_dir():
            d.mkdir(parents=True, exist_ok=True)
            try:
                os.chmod(d, 0o1777)  # every user's launchers share the host's domains
            except OSError:
                pass
        fd = os.open(d / f"domain-{domain}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
    except OSError:
        return None
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return os.fdopen(fd, "rb")


def vehicle_lock_path(domain: int, ns: str) -> Path:
    """The lock file of one vehicle (namespace) on ``domain``: ``domain-42-vehicle-uav1.lock``
    (``...-vehicle-root.lock`` for the root namespace)."""
    name = (ns or "").strip("/").replace("/", "+") or "root"
    return lock_dir() / f"domain-{domain}-vehicle-{name}.lock"


def _lock_vehicle(domain: int, ns: str, who: str):
    """(the open lock file, None) once this launcher holds the exclusive lock of its vehicle on
    ``domain`` (it writes ``who`` into the file); (None, who holds it) when another process
    does; (None, None) when the lock directory is not usable (discovery alone decides then).
    Taken before any discovery and held for the run: of two launchers of one vehicle started
    together on one domain exactly one gets it (each had seen the other's monitor in its
    discovery, and both refused). The kernel drops it when this process ends."""
    path = vehicle_lock_path(domain, ns)
    try:
        if not path.parent.is_dir():
            path.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.chmod(path.parent, 0o1777)
            except OSError:
                pass
        try:
            fd, writable = os.open(path, os.O_RDWR | os.O_CREAT, 0o666), True
        except PermissionError:  # another user's file: lockable, not writable
            fd, writable = os.open(path, os.O_RDONLY), False
    except OSError:
        return None, None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = ""
        for _ in range(10):  # the holder writes its name right after its flock
            try:
                holder = os.pread(fd, 4096, 0).decode(errors="replace").strip()
            except OSError:
                break
            if holder:
                break
            time.sleep(0.05)
        os.close(fd)
        return None, f"{holder or 'another process'} (lock file {path})"
    if writable:
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, who.encode(), 0)
        except OSError:
            pass
    return os.fdopen(fd, "rb"), None


def _ros_args(node: str, args, config: Path, duration: float) -> list[str]:
    out = ["--ros-args", "--params-file", str(config)]
    if args.namespace:
        # the vehicle's clock for every node of it, the sim's publisher and every
        # subscriber's (rclpy's time source subscribes "/clock", which the rule renames)
        out += ["-r", f"__ns:={args.namespace}", "-r", f"/clock:={clock_topic(args.namespace)}"]
    if node == "recorder":
        return out + ["-p", f"output:={Path(args.out) / 'bag'}", "-p", f"segment_s:={float(args.segment_s)}"]
    if node == "sim_node":
        out += [
            "-p",
            f"mode:={args.mode}",
            "-p",
            f"real_time_factor:={float(args.real_time_factor)}",
            "-p",
            "wait_for_start:=true",
            "-p",
            f"end_time:={float(duration)}",  # the run ends at its duration, to the step
        ]
        if args.odom_rate:
            out += ["-p", f"odom_rate:={float(args.odom_rate)}"]
    else:
        out += ["-p", "use_sim_time:=true"]
    if node == "controller_node":
        # lockstep must not lose a step (a lost odometry costs a lockstep timeout); in real
        # time, best effort is what a mocap stream is and spares the acknowledgements
        out += [
            "-p",
            f"odom_reliability:={'reliable' if args.mode == 'lockstep' else 'best_effort'}",
            "-p",
            f"debug_decimation:={debug_decimation(args)}",
            "-r",
            f"reference:={RELAYED_REFERENCE}",
        ]
    if node == "reference_node":
        # the whole run in the first message: the node then cuts every moving window from
        # its serialized bytes (a window past the horizon is built point by point)
        out += ["-p", f"horizon:={float(duration) + REFERENCE_HORIZON_MARGIN_S}"]
    return out


def run_config_text(config: Path) -> str:
    """The run's parameter file, given to every node: the file itself, or, for a file
    without a ``/**`` entry (``ros2 param dump`` of a running node, keyed by its name), that
    entry under ``/**``, so that every node of the run reads it (a node finds no entry of its
    own in another node's dump). The node-level parameters of the dump then reach every node
    of the package, which accept each other's names; rclpy's own (``use_sim_time``) are set on
    the command line, which wins."""
    text = config.read_text()
    doc = read_params_file(config)
    if "/**" in doc or len(doc) != 1:
        return text
    (entry,) = doc.values()
    head = f"# {config} re-keyed from {next(iter(doc))!r} to '/**' by quad_mrp_launch\n"
    return head + yaml.safe_dump({"/**": entry}, sort_keys=False, allow_unicode=True)


def debug_decimation(args) -> int:
    """--debug-decimation, or by default the ~/ topics at about 100 Hz whatever the odometry rate."""
    if args.debug_decimation:
        return args.debug_decimation
    rate = args.odom_rate or getattr(args, "config_odom_rate", 0.0) or 100.0  # sim_node's step rate
    return max(1, round(rate / 100.0))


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
        rclpy.init(context=self.ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        ns = self.ns = args.namespace  # normalized by main
        self.clock_topic = clock_topic(ns)
        # in the vehicle's namespace: two vehicles' launchers are two distinct nodes
        self.node = rclpy.create_node(MONITOR_NAMES[0], namespace=ns or "/", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.t_sim = -1.0
        self.truth: list = []
        self.cmds: list = []
        self.diag: dict = {}
        self.errors_seen: dict = {}  # status name -> ERROR statuses received (count, first, last)
        self.traj = None  # the scenario's trajectory, made for the summary (not on the start's path)
        n = self.node
        self.clock_sub = n.create_subscription(Clock, self.clock_topic, self._on_clock, 10)
        # The per-step streams are taken in batches (poll_streams) from a node that no
        # executor spins, as raw bytes decoded once for the summary: an executor callback per
        # sample would cost the monitor CPU beside the loop it measures (docs/performance.md).
        self.Odometry, self.WrenchStamped = Odometry, WrenchStamped
        self.stream_node = rclpy.create_node(MONITOR_NAMES[1], namespace=ns or "/", context=self.ctx)
        deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.streams = [
            (
                self.stream_node.create_subscription(
                    Odometry, f"{ns}/ground_truth/odom", lambda m: None, deep, raw=True
                ),
                self.truth,
            ),
            (
                self.stream_node.create_subscription(
                    WrenchStamped, f"{ns}/cmd_wrench", lambda m: None, deep, raw=True
                ),
                self.cmds,
            ),
        ]
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        from rcl_interfaces.srv import SetParameters

        self.SetParameters = SetParameters
        self.flip_client = n.create_client(Trigger, f"{ns}/controller_node/flip")
        self.param_client = n.create_client(SetParameters, f"{ns}/controller_node/set_parameters")
        self.start_client = n.create_client(Trigger, f"{ns}/sim_node/start")
        self.stop_client = n.create_client(Trigger, f"{ns}/sim_node/stop")
        self.services = {
            name: n.create_client(Trigger, f"{ns}/{name}/{srv}")
            for name, srv in (("sim_node", "reset"), ("controller_node", "reset"))
        }

    def _on_clock(self, msg):
        self.t_sim = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def status_name(self, kind: str) -> str:
        """The name of this vehicle's status of ``kind`` on /diagnostics (the global topic
        every vehicle's nodes publish on): ``<ns>/sim_node: simulator`` and so on."""
        node = {
            "simulator": "sim_node",
            "controller": "controller_node",
            "reference": "reference_node",
            "relay": "reference_relay",
            "recorder": "recorder",
        }[kind]
        return f"{self.ns}/{node}: {kind}"

    def preflight(self, seconds: float, any_node: bool) -> list[str]:
        """What stands in this launcher's way on its domain, after ``seconds`` of discovery:
        nodes of its names in its namespace, another launcher of its namespace, another
        publisher of its clock topic (every node but its own when ``any_node``: a domain
        the launcher chose for itself must be empty, and the first node found settles it;
        else the whole time, so that the refusal names all it found). A publisher whose node
        discovery has not named yet (a loaded machine: the endpoint comes before the node's
        name) keeps it listening up to ``NAMING_WAIT`` times as long, for the name."""
        start = time.monotonic()
        end, last = start + seconds, start + NAMING_WAIT * seconds
        while True:
            self.spin(0.1)
            found = self._conflicts(any_node)
            if found and any_node:
                return found
            now = time.monotonic()
            unnamed = any(UNNAMED in f for f in found)
            if now >= last or (now >= end and not unnamed):
                return found

    def _conflicts(self, any_node: bool) -> list[str]:
        here = self.ns or "/"
        nodes = list(self.node.get_node_names_and_namespaces())
        for mine in MONITOR_NAMES:  # this launcher's own two nodes, once each
            if (mine, here) in nodes:
                nodes.remove((mine, here))
        if any_node:
            return [f"node {n}" for n in sorted({f"{nsp.rstrip('/')}/{name}" for name, nsp in nodes})]
        out = [
            f"node {nsp.rstrip('/')}/{name}"
            for name, nsp in sorted(set(nodes))
            if nsp == here and name in NODE_NAMES + MONITOR_NAMES
        ]
        for info in self.node.get_publishers_info_by_topic(self.clock_topic):
            if info.node_name == UNKNOWN_NODE_NAME:
                out.append(f"a publisher of {self.clock_topic}: {UNNAMED}")
                continue
            who = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            out.append(f"a publisher of {self.clock_topic}: node {who}")
        return sorted(set(out))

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
        """(truth rows t, p, q (w, x, y, z), v, ω (body); command rows t, wall, T, τ) from the
        raw samples (:func:`stream_series` takes them)."""
        from rclpy.serialization import deserialize_message

        self.poll_streams()
        truth = []
        for raw, _ in self.truth:
            m = deserialize_message(raw, self.Odometry)
            p, q = m.pose.pose.position, m.pose.pose.orientation
            v, w = m.twist.twist.linear, m.twist.twist.angular
            truth.append(
                (
                    m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                    p.x,
                    p.y,
                    p.z,
                    q.w,
                    q.x,
                    q.y,
                    q.z,
                    v.x,
                    v.y,
                    v.z,
                    w.x,
                    w.y,
                    w.z,
                )
            )
        cmds = []
        for raw, wall in self.cmds:
            m = deserialize_message(raw, self.WrenchStamped)
            w = m.wrench
            cmds.append(
                (
                    m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                    wall,
                    w.force.z,
                    w.torque.x,
                    w.torque.y,
                    w.torque.z,
                )
            )
        return truth, cmds

    def _on_diag(self, msg):
        for s in msg.status:
            # this vehicle's nodes only: /diagnostics is global, and every vehicle's
            # simulator is "...sim_node: simulator"
            if s.name.split(": ", 1)[0].rsplit("/", 1)[0] != self.ns:
                continue
            level = int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)
            self.diag[s.name] = {
                "level": level,
                "message": s.message,
                "received": time.monotonic(),
                **diagnostics.parse_values(s.values),
            }
            if level >= 2:  # ERROR (and STALE): kept for the summary, however short it lasted
                e = self.errors_seen.setdefault(
                    s.name, {"count": 0, "first": s.message, "first_at_sim_s": getattr(self, "t_sim", -1.0)}
                )
                e["count"] += 1
                e["last"] = s.message

    def wait_diagnostics(self, since: float, timeout: float = 3.0) -> None:
        """Until every node's status has been received after ``since`` (monotonic)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            fresh = [
                d
                for n, d in self.diag.items()
                if d["received"] > since
                and n in (self.status_name("simulator"), self.status_name("controller"))
            ]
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
            st = self.diag.get(self.status_name("recorder"))
            if st is None or st["received"] <= since or st["received"] == last_seen:
                continue
            counts = sorted(
                (k, v) for k, v in st.items() if k.startswith("written.") and not k.endswith("/diagnostics")
            )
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

    def _resolve(self, topic: str) -> str:
        """A recorder topic as the recorder resolves it (the clock remapped with a namespace)."""
        if topic == "/clock":
            return self.clock_topic
        return topic if topic.startswith("/") else f"{self.ns}/{topic}"

    def _recorded_topics(self) -> list[str]:
        """The recorder's default topics that have a publisher now."""
        out = []
        for t in RECORDED_TOPICS:
            if any(
                i.node_name not in MONITOR_NAMES
                for i in self.node.get_publishers_info_by_topic(self._resolve(t))
            ):
                out.append(t)
        return out

    def recorder_has(self, topic: str) -> bool:
        return any(
            i.node_name == "recorder" and i.node_namespace == (self.ns or "/")
            for i in self.node.get_subscriptions_info_by_topic(self._resolve(topic))
        )

    def wait_up(self, procs, timeout: float) -> None:
        """Until every node answers (services, the reference publisher, a status of the
        controller), the monitor's
        subscriptions have matched their publishers and the recorder (if any) has
        subscribed (the simulator's ~/start then waits until its writers have matched
        every subscription it sees: sim_node ``_srv_start``)."""
        end = time.monotonic() + timeout
        readers = {
            "ground_truth/odom": self.streams[0][0],
            "cmd_wrench": self.streams[1][0],
            "clock": self.clock_sub,
        }
        # a status from the controller: its node spins. Its services are in the graph
        # before it does (it starts its parameter process first): a simulation started on
        # the services alone sent odometry to a controller not yet taking it (a command
        # stall at start, or a first odometry answered in "hold" before the reference was
        # taken, and a lockstep run that differed from the same run started later)
        pending = set(self.services) | {"reference_node", "controller:status"} | set(readers)
        recording = "recorder" in procs
        notice = time.monotonic() + WAIT_NOTICE_S
        while pending:
            if time.monotonic() > notice:  # a long start-up says what it waits for
                notice = time.monotonic() + WAIT_NOTICE_S
                print(
                    f"quad_mrp_launch: waiting for the nodes to come up: {sorted(pending)} "
                    f"({max(end - time.monotonic(), 0.0):.0f} s left of --startup-timeout {timeout:g} s)"
                )
            for name, p in procs.items():
                if p.poll() is not None:
                    raise LaunchError(f"{name} exited with code {p.returncode} during start-up")
            for name in list(pending):
                if name.startswith("recorder:"):
                    if self.recorder_has(name.split(":", 1)[1]):
                        pending.discard(name)
                elif name == "reference_node":
                    if (
                        self.node.count_publishers(f"{self.ns}/reference") > 0
                        and self.node.count_publishers(f"{self.ns}/{RELAYED_REFERENCE}") > 0
                    ):
                        pending.discard(name)
                elif name == "controller:status":
                    if self.status_name("controller") in self.diag:
                        pending.discard(name)
                elif name in readers:
                    # the monitor's own reader matched to its writer (the graph shows a
                    # publisher before the local reader has matched it)
                    if readers[name].get_publisher_count() > 0:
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

    def set_controller_double(self, name: str, value: float) -> str | None:
        """Set one double parameter of the controller; None, or why it was not set."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue

        req = self.SetParameters.Request(
            parameters=[
                Parameter(
                    name=name,
                    value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)),
                )
            ]
        )
        res = self._call(self.param_client, req)
        if res is None or not res.results[0].successful:
            return f"{name} not set ({'no answer' if res is None else res.results[0].reason})"
        return None

    def flip(self, start: float) -> str:
        """Schedule the controller's flip at sim time ``start`` (its ``flip_start_time``), then
        call ``~/flip``: the flip starts at the odometry stamped ``start``, whenever the call lands."""
        why = self.set_controller_double("flip_start_time", start)
        if why:
            return f"refused: {why}"
        return self.call(self.flip_client)

    def end_run(self) -> str:
        """Stop the simulation (``sim_node/stop``; a run that reached its duration has
        stopped already, at the step of its ``end_time``; an interrupted or failed one stops
        here). The controller's wall-clock watchdog would take the silence that follows
        (odometry and /clock both stop while the recorder drains) for a dead input and fail
        safe into the bag: right after the stop it is given the longest timeout it takes,
        longer than the drain."""
        stop = self.call(self.stop_client)
        why = self.set_controller_double("wall_timeout", END_WALL_TIMEOUT_S)
        return stop if why is None else f"{stop} (controller {why})"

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
        """The run's summary: the figures of :func:`~quad_mrp_control.tools.analysis.metrics.run_summary`
        (``tracking``: the ground truth against the scenario's trajectory; ``margins`` of the
        commands; ``hybrid_jumps``: the scenario CLI's and analyze's figures, by their keys), the
        loop's rate, and this vehicle's simulator and controller diagnostics."""
        out: dict = {"duration_s": duration, "sim_time_reached_s": self.t_sim}
        if self.traj is None:
            self.traj = make_trajectory(cfg)
        truth_rows, cmd_rows = self._decoded()
        out.update(
            stream_summary(
                cfg, truth_rows, cmd_rows, self.traj, self.diag.get(self.status_name("controller"))
            )
        )
        cmds = np.asarray(cmd_rows) if cmd_rows else np.zeros((0, 6))
        if cmds.size:
            span_sim = float(np.ptp(cmds[:, 0]))  # stamps: their spread, whatever the arrival order
            span_wall = float(np.ptp(cmds[:, 1]))
            out["loop"] = {
                "commands": int(len(cmds)),
                "rate_hz_sim": float((len(cmds) - 1) / span_sim) if span_sim > 0 else None,
                "real_time_factor": float(span_sim / span_wall) if span_wall > 0 else None,
            }
        d = self.diag.get(self.status_name("simulator"))
        if d is not None:
            out["simulator"] = {
                "name": self.status_name("simulator"),
                **{
                    k: d.get(k)
                    for k in (
                        "latency_ms_p50",
                        "latency_ms_p99",
                        "latency_ms_max",
                        "missed_cycles",
                        "late_commands",
                        "lockstep_timeouts",
                        "real_time_factor",
                        "steps",
                        "callback_errors",
                        "stopped",
                        # the command stalls (sim_node's; absent from an older sim_node: None)
                        "command_stalls",
                        "command_stall_max_s",
                        "command_stall_total_s",
                        "command_stall_log",
                        "loss_action",
                    )
                },
            }
        d = self.diag.get(self.status_name("relay"))
        if d is not None:
            out["reference_relay"] = {
                "name": self.status_name("relay"),
                **{k: v for k, v in d.items() if k in ("forwarded", "rejected_total", "largest_bytes")},
                **{k: v for k, v in d.items() if k.startswith("rejected.")},
            }
        d = self.diag.get(self.status_name("controller"))
        if d is not None:
            out["controller"] = {
                "name": self.status_name("controller"),
                **{
                    k: v
                    for k, v in d.items()
                    if k
                    in (
                        "mode",
                        "rejected_total",
                        "hybrid_jumps",
                        "flips",
                        "compute_ms_p50",
                        "compute_ms_max",
                        "duplicates",
                        "callback_errors",
                        "commands_published",
                        "odometry_received",
                        # late and lost odometry (the controller's; absent from an older one)
                        "late_odometry",
                        "late_odometry_max_s",
                        "odometry_lost",
                        "odometry_lost_fraction",
                    )
                    or k.startswith("rejected.")
                },
            }
        if self.errors_seen:
            out["diagnostics_errors"] = {k: dict(v) for k, v in self.errors_seen.items()}
        return out


def stream_series(
    cfg, truth_rows, cmd_rows, traj=None, controller_diagnostics: dict | None = None, label: str = "launcher"
) -> Series:
    """The :class:`~quad_mrp_control.tools.analysis.series.Series` of the launcher's live streams:
    ``truth`` of the ground-truth rows ``(t, p, q (w, x, y, z), v, ω)`` (v and ω in the body
    frame, as nav_msgs/Odometry carries them; one per stamp), the ``reference`` of the
    scenario's trajectory ``traj`` sampled at their stamps, ``wrench`` of the command rows
    ``(t, wall, T, τ)``; the levels and bounds of ``cfg``. Times: s since the first
    ground-truth stamp (a bag's: since its first odometry, the same step)."""
    traj = make_trajectory(cfg) if traj is None else traj
    truth = np.asarray(truth_rows, float).reshape(-1, 14)
    cmds = np.asarray(cmd_rows, float).reshape(-1, 6)
    if len(truth):
        truth = truth[np.argsort(truth[:, 0], kind="stable")]
        truth = truth[np.r_[True, np.diff(truth[:, 0]) > 0]]
    t0 = float(truth[0, 0]) if len(truth) else (float(np.min(cmds[:, 0])) if len(cmds) else 0.0)
    ch: dict = {}
    if len(truth):
        t = truth[:, 0] - t0
        ch["truth"] = pose_channel(t, truth[:, 1:4], truth[:, 4:8], truth[:, 8:11], truth[:, 11:14])
        refs = [traj.sample(x) for x in truth[:, 0]]
        ch["reference"] = reference_channel(
            t,
            [r.position for r in refs],
            [r.velocity for r in refs],
            [r.acceleration for r in refs],
            [r.rotation for r in refs],
            [r.angular_velocity for r in refs],
        )
    if len(cmds):
        cmds = cmds[np.argsort(cmds[:, 0], kind="stable")]
        ch["wrench"] = Channel(cmds[:, 0] - t0, {"thrust": cmds[:, 2], "torque": cmds[:, 3:6]})
    return Series(
        label=label,
        source="launcher streams",
        channels=ch,
        levels=levels_from_config(cfg),
        levels_source=f"config {cfg.name}",
        diagnostics={"controller": dict(controller_diagnostics)} if controller_diagnostics else {},
    )


def stream_summary(cfg, truth_rows, cmd_rows, traj=None, controller_diagnostics: dict | None = None) -> dict:
    """``tracking`` (when there is ground truth), ``margins`` (when there are commands) and
    ``hybrid_jumps`` of :func:`~quad_mrp_control.tools.analysis.metrics.run_summary` on
    :func:`stream_series`: the launcher's figures, by the keys of the scenario CLI and analyze."""
    figs = run_summary(stream_series(cfg, truth_rows, cmd_rows, traj, controller_diagnostics))
    out: dict = {}
    if figs["tracking"]["position_error_m"] is not None:
        out["tracking"] = figs["tracking"]
    if figs["margins"] is not None:
        out["margins"] = figs["margins"]
    out["hybrid_jumps"] = figs["hybrid_jumps"]
    return out


class ClockWatch:
    """Whether the vehicle's sim time still advances, for the launcher's run loop: fed the
    latest ``/clock`` time and the wall time (monotonic s, the caller's clock), it says
    ``"stalled"`` once the clock has stood still for ``timeout`` s, ``"notice"`` once (per
    standstill) after ``notice`` s of it, ``"progress"`` every ``progress`` s of a run that
    advances, else ``"ok"``; with the seconds the clock has stood still."""

    def __init__(self, timeout: float, now: float, notice: float = WAIT_NOTICE_S, progress=PROGRESS_PERIOD_S):
        self.timeout = float(timeout)
        self.notice = min(float(notice), self.timeout / 2)
        self.progress = float(progress)
        self.t_sim: float | None = None
        self.since = now  # wall time of the last change of the clock
        self._noticed = False
        self._next_progress = now + self.progress

    def update(self, t_sim: float, now: float) -> tuple[str, float]:
        if t_sim != self.t_sim:
            self.t_sim, self.since, self._noticed = t_sim, now, False
        still = now - self.since
        if still >= self.timeout:
            return "stalled", still
        if still >= self.notice and not self._noticed:
            self._noticed = True
            return "notice", still
        if now >= self._next_progress:
            self._next_progress = now + self.progress
            return "progress", still
        return "ok", still


def recording_summary(bag: Path, recorder_status: dict | None, controller: dict | None, ns: str) -> dict:
    """What the bag lacks of what the nodes sent (the summary's ``recording``):

    - ``missed``: per topic, messages a publisher sent that the recorder never received
      (the gaps in the publishers' sequence numbers it counted, from the bag's
      ``metadata.yaml`` custom_data, else its last status);
    - ``tail_missing``: commands the controller says it published (``commands_published``,
      its last status) beyond what the bag holds and missed of ``cmd_wrench`` and
      ``cmd_rotor_thrusts`` (a tail the recorder never got, which no gap shows);
    - ``lost``: messages received but not in the bag (a segment or a write that failed);
    - ``messages_missing``: all of these together; ``source`` says where the counts are from."""
    import yaml

    out: dict = {"bag": str(bag)}
    meta = None
    try:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    except (OSError, yaml.YAMLError):
        pass
    from .recording import read_missed

    missed = read_missed(meta) if meta else None
    st = recorder_status or {}
    if missed is not None:
        out["source"] = "bag metadata.yaml (custom_data)"
    elif st:
        missed = {k[len("missed.") :]: int(v) for k, v in st.items() if k.startswith("missed.")}
        out["source"] = "the recorder's last status"
    else:
        out["source"] = "none: no metadata.yaml with counts and no status of the recorder"
        missed = {}
    counts: dict[str, int] = {}
    if meta:
        for t in (meta.get("rosbag2_bagfile_information") or {}).get("topics_with_message_count") or []:
            counts[t["topic_metadata"]["name"]] = int(t["message_count"])
    tail: dict[str, int] = {}
    sent = (controller or {}).get("commands_published")
    if meta and isinstance(sent, int):
        for topic in (f"{ns}/cmd_wrench", f"{ns}/cmd_rotor_thrusts"):
            have = counts.get(topic, 0) + missed.get(topic, 0)
            if sent > have:
                tail[topic] = sent - have
    lost: dict[str, int] = {}
    for what in ("lost.", "write_errors."):
        for k, v in st.items():
            if k.startswith(what):
                lost[k[len(what) :]] = lost.get(k[len(what) :], 0) + int(v)
    out.update(
        {
            "missed": missed,
            "tail_missing": tail,
            "lost": lost,
            "messages_missing": sum(missed.values()) + sum(tail.values()) + sum(lost.values()),
        }
    )
    return out


def run_faults(s: dict, max_missed_fraction: float = MAX_MISSED_FRACTION) -> list[str]:
    """What makes a run that went through a faulty one (exit 3), one line each naming the
    node: a command stall past the simulator's timeout, odometry older than the controller's
    ``odom_timeout`` when it was processed, missed cycles beyond ``max_missed_fraction`` of
    the steps, messages the nodes sent that the bag lacks. Keys that are absent (an older
    node) are no fault."""
    faults = []
    sm = s.get("simulator") or {}
    who = str(sm.get("name", "sim_node")).split(": ")[0]
    n = sm.get("command_stalls")
    if isinstance(n, int) and n > 0:
        faults.append(
            f"{who}: {n} command stall{'s' if n != 1 else ''} past its timeout (longest "
            f"{_fmt(sm.get('command_stall_max_s'))} s, {_fmt(sm.get('command_stall_total_s'))} s in all; "
            f"loss action {sm.get('loss_action')}): {sm.get('command_stall_log') or ''}".rstrip(": ")
        )
    missed, steps = sm.get("missed_cycles"), sm.get("steps")
    if (
        isinstance(missed, int)
        and isinstance(steps, int)
        and steps > 0
        and missed > max_missed_fraction * steps
    ):
        faults.append(
            f"{who}: {missed} missed cycles of {steps} steps ({100 * missed / steps:.2f} % > "
            f"{100 * max_missed_fraction:g} %, --max-missed-fraction)"
        )
    c = s.get("controller") or {}
    n = c.get("late_odometry")
    if isinstance(n, int) and n > 0:
        faults.append(
            f"{str(c.get('name', 'controller_node')).split(': ')[0]}: {n} odometry message"
            f"{'s' if n != 1 else ''} older than odom_timeout when processed (oldest "
            f"{_fmt(c.get('late_odometry_max_s'))} s)"
        )
    r = s.get("recording") or {}
    if r.get("messages_missing"):
        parts = [
            f"{what} " + ", ".join(f"{t} {k}" for t, k in sorted(counts.items()))
            for what, counts in (
                ("sent but never received:", r.get("missed") or {}),
                ("published by the controller beyond the bag's end:", r.get("tail_missing") or {}),
                ("received but not written:", r.get("lost") or {}),
            )
            if counts
        ]
        faults.append(f"recorder: {r['messages_missing']} messages missing from the bag; " + "; ".join(parts))
    return faults


def _fmt(x) -> str:
    return f"{x:.2f}" if isinstance(x, (int, float)) else "?"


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
    pe = (s.get("tracking") or {}).get("position_error_m")
    if pe:
        print(
            f"  tracking: mean ‖p̃‖ over the last 5 s {100 * pe['mean_last_5s']:.2f} cm, "
            f"max {100 * pe['max_last_5s']:.2f} cm"
        )
    b = s.get("margins")
    if b and b.get("thrust_certified") and b.get("torque_certified"):
        print(
            f"  thrust: max {b['thrust_max_N']:.3f} N < bound {b['thrust_certified']['bound']:.3f} N; |τ| max "
            f"({', '.join(f'{x:.3f}' for x in b['torque_max_abs_Nm'])}) ≤ "
            f"({', '.join(f'{x:.3f}' for x in b['torque_certified']['bound'])}) N m; "
            f"within bounds: {b['within_certified_bounds']}"
        )
    lp, sm = s.get("loop"), s.get("simulator")
    if lp:
        rate = lp["rate_hz_sim"] or float("nan")
        rtf = lp["real_time_factor"] or float("nan")
        print(f"  loop: {lp['commands']} commands, {rate:.1f} Hz (sim), real-time factor {rtf:.2f}")
    if sm:
        print(
            f"  simulator {str(sm.get('name')).split(': ')[0]}: latency odometry → command: p50 {sm['latency_ms_p50']} ms, p99 {sm['latency_ms_p99']} ms; "
            f"missed cycles {sm['missed_cycles']}, lockstep timeouts {sm['lockstep_timeouts']}"
        )
    c = s.get("controller")
    if c:
        print(
            f"  controller: mode {c.get('mode')}, rejected {c.get('rejected_total')}, "
            f"hybrid jumps {c.get('hybrid_jumps')}, flips {c.get('flips')}"
        )
    if sm and sm.get("command_stalls") is not None:
        print(
            f"  command stalls: {sm['command_stalls']} (longest {_fmt(sm.get('command_stall_max_s'))} s, "
            f"{_fmt(sm.get('command_stall_total_s'))} s in all), loss action {sm.get('loss_action')}"
            + (f": {sm['command_stall_log']}" if sm.get("command_stall_log") else "")
        )
    if c and c.get("late_odometry") is not None:
        lost, got = c.get("odometry_lost"), c.get("odometry_received")
        # of the whole run (the status's odometry_lost_fraction is of its last period)
        share = (
            f" ({100 * lost / (lost + got):.2f} % of the run)"
            if isinstance(lost, int) and isinstance(got, int) and lost + got > 0
            else ""
        )
        print(
            f"  odometry: late {c['late_odometry']} (oldest {_fmt(c.get('late_odometry_max_s'))} s), "
            f"lost {lost}{share}"
        )
    rr = s.get("reference_relay")
    if rr and rr.get("rejected_total"):
        print(
            f"  reference relay: {rr.get('forwarded')} forwarded, {rr['rejected_total']} dropped "
            f"(largest {rr.get('largest_bytes')} bytes)"
        )
    r = s.get("recording")
    if r:
        print(
            f"  bag: {r['messages_missing']} messages missing"
            + (
                " ("
                + ", ".join(f"{t} {n}" for t, n in sorted((r.get("missed") or {}).items()))
                + " never received)"
                if r.get("missed")
                else ""
            )
        )
    for name, e in sorted((s.get("diagnostics_errors") or {}).items()):
        print(
            f"  ERROR on /diagnostics from {name}: {e['count']} status(es), the first at t = "
            f"{e.get('first_at_sim_s', -1.0):.2f} s: {e['first']}"
        )
    for who, d in (("controller", c), ("simulator", sm)):
        if d and d.get("callback_errors"):
            print(f"  WARNING: {who}: {d['callback_errors']} callbacks failed (see its log)")


def certification_refusal(cfg, config: Path, allow_option: bool) -> str | None:
    """Why the launcher refuses ``cfg`` before it starts anything, or None: the core certifier
    (what the controller runs at its start) fails, and neither ``--allow-uncertified`` nor the
    file's ``allow_uncertified: true`` (the controller's parameter) lets it fly."""
    cert = certify(cfg)
    if cert.holds:  # certified, or the paper's reading that the file declares (the node says so)
        return None
    allowed = allow_option
    if not allowed:
        try:
            doc = read_params_file(config)
            for node in ("controller_node", None):
                try:
                    allowed = allowed or ros_parameters(doc, node).get("allow_uncertified") is True
                except ConfigError:
                    pass
        except ConfigError:
            pass
    if allowed:
        return None
    failing = "; ".join(
        f"({c.name}) {c.description}: {c.lhs:.6g} {c.relation} {c.rhs:.6g} fails" for c in cert.failing
    )
    return f"--config {config}: not certified: {failing}; not starting (--allow-uncertified to fly it anyway)"


def out_refusal(out: Path, overwrite: bool) -> str | None:
    """Why ``--out`` is refused, or None: a file, or a directory that is not empty (a user's
    summary.json and logs were overwritten without a word) unless ``overwrite``."""
    if out.exists() and not out.is_dir():
        return f"--out {out}: exists and is not a directory"
    if overwrite or not out.is_dir():
        return None
    try:
        held = sorted(p.name for p in out.iterdir())
    except OSError as e:
        return f"--out {out}: cannot be read ({e.strerror})"
    if not held:
        return None
    shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
    return f"--out {out}: not empty ({shown}); choose a new directory, or --overwrite to replace its run"


def _clear_outputs(out: Path) -> None:
    """``--overwrite``: remove what an earlier run wrote into ``out`` (:data:`RUN_OUTPUTS`; a
    summary.json or config.yaml only when it is a file), nothing else."""
    for name in RUN_OUTPUTS:
        path = out / name
        if name in ("bag", "logs") and path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.is_file() or path.is_symlink():
            path.unlink()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="quad_mrp_launch", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--scenario", default="paper_sim", help="config/<name>.yaml: paper_sim, paper_experiment, hover, ..."
    )
    ap.add_argument("--config", help="config file to use instead of the scenario's")
    ap.add_argument("--duration", type=float, help="sim seconds (default: simulation.duration)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--real-time-factor", type=float, default=1.0)
    ap.add_argument("--odom-rate", type=float, help="Hz of the simulated odometry (default 100)")
    ap.add_argument(
        "--debug-decimation",
        type=int,
        help="controller ~/ topics with every n-th command (default: about 100 Hz)",
    )
    ap.add_argument(
        "--out",
        help="run directory: bag/, summary.json, config.yaml, logs/ "
        "(default runs/<scenario>-<YYYYmmdd-HHMMSS>)",
    )
    ap.add_argument(
        "--overwrite",
        action="store_true",
        help="run into an --out that is not empty: its bag/, logs/, summary.json and config.yaml "
        "are replaced (other files stay); without it such an --out is refused (exit 2)",
    )
    ap.add_argument(
        "--allow-uncertified",
        action="store_true",
        help="fly a config the certifier refuses (the controller's allow_uncertified; "
        "also taken from the config file's allow_uncertified: true)",
    )
    ap.add_argument(
        "--clock-timeout",
        type=float,
        default=CLOCK_TIMEOUT_S,
        help=f"wall s the vehicle's /clock may stand still while every node runs before the run "
        f"is ended as stopped (exit 1; default {CLOCK_TIMEOUT_S:g})",
    )
    ap.add_argument(
        "--max-missed-fraction",
        type=float,
        default=MAX_MISSED_FRACTION,
        help=f"missed cycles beyond this share of the steps make the run a faulty one (exit 3; "
        f"default {MAX_MISSED_FRACTION:g})",
    )
    ap.add_argument(
        "--no-record", dest="record", action="store_false", help="do not start the recorder (no bag)"
    )
    ap.add_argument(
        "--segment-s", type=float, default=10.0, help="bag segment length, s (a hard kill loses at most one)"
    )
    ap.add_argument(
        "--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a free one of 100-199)"
    )
    ap.add_argument("--namespace", default="", help="namespace of the vehicle's nodes, e.g. /uav1")
    ap.add_argument(
        "--discovery-range",
        type=str.upper,
        choices=DISCOVERY_RANGES,
        help="ROS_AUTOMATIC_DISCOVERY_RANGE of every node: LOCALHOST (default for a "
        "simulation: tools on other hosts do not see it), SUBNET (a ground station "
        "on the network sees it), OFF, SYSTEM_DEFAULT; default: "
        "$ROS_AUTOMATIC_DISCOVERY_RANGE, else LOCALHOST",
    )
    ap.add_argument("--startup-timeout", type=float, default=60.0, help="wall s for the nodes to come up")
    ap.add_argument(
        "--preflight-s",
        type=float,
        default=PREFLIGHT_S,
        help=f"wall s of discovery before the launcher decides its domain is free (default {PREFLIGHT_S:g}; "
        "more on a loaded machine, where a fresh participant can take longer to be seen)",
    )
    args = ap.parse_args(argv)
    args.namespace = normalize_namespace(args.namespace)
    # A parent that reads these lines (a script, a test, a CI log) sees each as it is
    # printed: a pipe is block-buffered by default and "all nodes up" stayed in the buffer.
    sys.stdout.reconfigure(line_buffering=True)
    try:
        config = Path(args.config) if args.config else find_config(args.scenario)
        cfg = load_config(config)
    except ConfigError as e:
        print(f"quad_mrp_launch: {e}", file=sys.stderr)
        return 2
    # the certifier first, as the controller would at its start: an uncertified config
    # is refused before anything starts (it had started every node, and exited 1 after 10 s)
    refusal = certification_refusal(cfg, config, args.allow_uncertified)
    if refusal:
        print(f"quad_mrp_launch: {refusal}", file=sys.stderr)
        return 2
    duration = cfg.simulation.duration if args.duration is None else args.duration
    args.config_odom_rate = cfg.simulation.odom_rate  # sim_node steps at it without --odom-rate
    if not (math.isfinite(duration) and duration > 0):
        print(f"quad_mrp_launch: --duration {duration!r}: must be > 0", file=sys.stderr)
        return 2
    if args.debug_decimation is not None and args.debug_decimation < 1:
        print(f"quad_mrp_launch: --debug-decimation {args.debug_decimation}: must be ≥ 1", file=sys.stderr)
        return 2
    if args.real_time_factor <= 0 or (args.odom_rate is not None and args.odom_rate <= 0):
        print("quad_mrp_launch: --real-time-factor and --odom-rate must be > 0", file=sys.stderr)
        return 2
    if not (math.isfinite(args.preflight_s) and 0.0 < args.preflight_s <= 60.0):
        print(f"quad_mrp_launch: --preflight-s {args.preflight_s!r}: must be in (0, 60] s", file=sys.stderr)
        return 2
    if not (math.isfinite(args.clock_timeout) and 0.0 < args.clock_timeout <= 3600.0):
        print(
            f"quad_mrp_launch: --clock-timeout {args.clock_timeout!r}: must be in (0, 3600] s",
            file=sys.stderr,
        )
        return 2
    if not (math.isfinite(args.max_missed_fraction) and 0.0 <= args.max_missed_fraction <= 1.0):
        print(
            f"quad_mrp_launch: --max-missed-fraction {args.max_missed_fraction!r}: must be in [0, 1]",
            file=sys.stderr,
        )
        return 2
    domain, domain_from = args.domain_id, "--domain-id"
    if domain is None and os.environ.get("ROS_DOMAIN_ID", "").strip():
        domain_from = "$ROS_DOMAIN_ID"
        try:
            domain = int(os.environ["ROS_DOMAIN_ID"])
        except ValueError:
            domain = -1
    if domain is not None and not 0 <= domain <= 232:
        print(f"quad_mrp_launch: {domain_from} {domain}: must be 0-232", file=sys.stderr)
        return 2
    if domain is None:
        domain_from = "free: its lock file held for the run, no node seen on it"
    try:
        discovery, discovery_from = discovery_range(args.discovery_range, os.environ)
    except ValueError as e:
        print(f"quad_mrp_launch: {e}", file=sys.stderr)
        return 2
    if not args.out:
        args.out = str(
            Path("runs") / f"{args.scenario if not args.config else config.stem}-"
            f"{time.strftime('%Y%m%d-%H%M%S')}"
        )
    out = Path(args.out)
    refusal = out_refusal(out, args.overwrite)
    if refusal:
        print(f"quad_mrp_launch: {refusal}", file=sys.stderr)
        return 2
    # Ctrl-C and SIGTERM (a `timeout`, a CI runner, systemd) stop the nodes. SIGINT is set
    # explicitly: a launcher started in the background of a script inherits it ignored.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    # the launcher's own node (the monitor) discovers like the nodes it watches
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    env = dict(os.environ)
    # each child gets the run's domain with its go (os.environ, not /proc/PID/environ, holds
    # it then); a domain known already is in its environment from the start too
    if domain is None:
        env.pop("ROS_DOMAIN_ID", None)
    else:
        env["ROS_DOMAIN_ID"] = str(domain)
    pkg_root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = pkg_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    commands: dict[str, list[str]] = {
        name: node_command(name, module) + _ros_args(name, args, out / "config.yaml", duration)
        for name, module in ((RECORDER,) if args.record else ()) + NODES
    }
    # The nodes start now and import their code while the launcher claims its domain
    # (Prestarted); they join the domain only once it is claimed.
    # Before anything joins: a domain of its own (a lock file per domain, then discovery),
    # or on the domain it was given, no node of its names in its namespace and no clock
    # publisher on its clock topic (another run's nodes answered this one's calls).
    try:
        early = Prestarted(commands, env)
    except KeyboardInterrupt:
        print("quad_mrp_launch: FAILED: interrupted", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"quad_mrp_launch: cannot start the nodes: {e}", file=sys.stderr)
        return 1
    try:
        # domain_lock is not read: held open (in this frame) until the launcher exits
        monitor, domain, domain_lock, refusal = _claim_domain(cfg, args, domain)
    except KeyboardInterrupt:
        early.abort()
        print("quad_mrp_launch: FAILED: interrupted", file=sys.stderr)
        return 1
    except BaseException:
        early.abort()
        raise
    if refusal:
        early.abort()
        print(f"quad_mrp_launch: {refusal}", file=sys.stderr)
        return 2
    try:
        if args.overwrite:
            _clear_outputs(out)
        (out / "logs").mkdir(parents=True, exist_ok=True)
        (out / "config.yaml").write_text(run_config_text(config))
    except OSError as e:
        early.abort()
        monitor.close()
        print(f"quad_mrp_launch: --out {out}: cannot write the run directory: {e}", file=sys.stderr)
        return 2
    print(
        f"quad_mrp_launch: {args.scenario if not args.config else config} for {duration} s, {args.mode}, "
        f"ROS_DOMAIN_ID={domain} ({domain_from}), namespace {args.namespace or '/'}, "
        f"logs in {out / 'logs'}"
    )
    print(
        f"quad_mrp_launch: discovery {discovery} ({discovery_from})"
        + (
            "; tools on other hosts do not see these nodes (--discovery-range subnet to let them)"
            if discovery == "LOCALHOST"
            else ""
        )
    )

    procs: dict[str, subprocess.Popen] = {}
    failed: list[str] = []
    flips_log: list = []
    summary: dict = {}
    sim_stop = None
    interrupted = False
    drained = False  # the recorder's drain was done (or interrupted) in the run
    try:
        procs = early.go(domain, out / "logs")
        monitor.wait_up(procs, args.startup_timeout)
        # the other nodes' readers (the recorder's above all) match the simulator's writers
        # some time after this monitor's graph shows them: without this settle, a pair of
        # vehicles on one domain lost a recorder the first ~30 steps of ground truth
        monitor.spin(0.5)
        print(f"quad_mrp_launch: all nodes up; sim_node/start: {monitor.call(monitor.start_client)}")
        flips = sorted(t for t in cfg.simulation.flip_times if t < duration)
        wall_limit = time.monotonic() + max(120.0, 20.0 * duration / args.real_time_factor)
        # the clock must advance: a simulation stopped (its ~/stop called from outside, a
        # stopped process) had kept the launcher silent up to its wall limit (80 min for 240 s)
        clock_timeout = max(args.clock_timeout, 20 * 0.01 / args.real_time_factor)  # 20 clock periods
        watch = ClockWatch(clock_timeout, time.monotonic())
        while monitor.t_sim < duration:
            monitor.spin(0.02)
            state, still = watch.update(monitor.t_sim, time.monotonic())
            if state != "ok":
                sim_said = (monitor.diag.get(monitor.status_name("simulator")) or {}).get(
                    "message", "no status"
                )
                if state == "stalled":
                    failed.append(
                        f"the simulation stopped advancing: /clock stood at t = {monitor.t_sim:.3f} s "
                        f"of {duration:g} s for {still:.1f} s while every node ran (sim_node says: "
                        f"{sim_said}); run ended (--clock-timeout {clock_timeout:g} s)"
                    )
                    print(f"quad_mrp_launch: {failed[-1]}", file=sys.stderr)
                    break
                if state == "notice":
                    print(
                        f"quad_mrp_launch: waiting for sim time to reach {duration:g} s: /clock at "
                        f"t = {monitor.t_sim:.3f} s has not moved for {still:.0f} s (sim_node says: "
                        f"{sim_said}); the run ends if it stands still for {clock_timeout:g} s"
                    )
                else:
                    print(f"quad_mrp_launch: t = {monitor.t_sim:.1f} s of {duration:g} s (sim)")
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
        # the run ends at its duration (the sim stopped itself at end_time): it steps no
        # further while the summary is made and the nodes are stopped (it stays up, so that
        # the recorder gets what it sent)
        sim_stop = monitor.end_run()
        since = time.monotonic()
        if "recorder" in procs and procs["recorder"].poll() is None:
            # the drain first: the simulator's and controller's statuses that the summary
            # waits for come in meanwhile (they had been waited for one after the other)
            drained = True
            _drain_recorder(monitor, since)
        monitor.wait_diagnostics(since)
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
        if "recorder" in procs and "sim_node" in procs and not drained:
            try:
                if sim_stop is None and procs["sim_node"].poll() is None:
                    sim_stop = monitor.end_run()  # a failed or interrupted run
                if procs["recorder"].poll() is None:
                    _drain_recorder(monitor, time.monotonic())
            except KeyboardInterrupt:  # a second Ctrl-C: stop now, but stop everything
                interrupted = True
        codes = _stop({n: p for n, p in procs.items() if n != "recorder"})
        if "recorder" in procs:
            codes.update(_stop({"recorder": procs["recorder"]}, timeout=30.0))
        monitor.close()
    recorder_incomplete = False
    for name, code in codes.items():
        if name == "recorder" and code == RECORDER_EXIT_INCOMPLETE:
            recorder_incomplete = True  # a bag with a hole: a fault, named below with its counts
        elif code != 0 and not (interrupted and code in (-signal.SIGINT, 130)):
            failed.append(f"{name} exited with code {code}")
    if args.record and "duration_s" in summary:
        summary["recording"] = recording_summary(
            out / "bag",
            monitor.diag.get(monitor.status_name("recorder")),
            summary.get("controller"),
            args.namespace,
        )
    faults = run_faults(summary, args.max_missed_fraction) if "duration_s" in summary else []
    if recorder_incomplete and not any(f.startswith("recorder:") for f in faults):
        faults.append(
            f"recorder: exited with code {RECORDER_EXIT_INCOMPLETE}: the bag lacks messages it was given "
            "(see its log's last lines)"
        )
    summary.update(
        {
            "scenario": args.scenario,
            "config": str(config),
            "mode": args.mode,
            "domain_id": domain,
            "namespace": args.namespace or "/",
            "clock_topic": clock_topic(args.namespace),
            "discovery_range": discovery,
            "sim_stop": sim_stop,
            "flips": flips_log,
            "exit_codes": codes,
            "pids": {n: p.pid for n, p in procs.items()},
            "commands": commands,
            "bag": str(out / "bag") if args.record else None,
            "failures": failed,
            "faults": faults,
        }
    )
    # the terminal has the summary whatever the disk does (a full disk left a 0-byte file
    # and a traceback): printed first, then written whole or not at all
    if "duration_s" in summary:
        _print_summary(summary)
    try:
        _write_atomically(out / "summary.json", json.dumps(summary, indent=2))
    except OSError as e:
        failed.append(f"could not write {out / 'summary.json'}: {e}")
        if "duration_s" not in summary:
            print(json.dumps(summary, indent=2))
    for f in faults:
        print(f"quad_mrp_launch: FAULT: {f}", file=sys.stderr)
    for f in failed:
        print(f"quad_mrp_launch: FAILED: {f}", file=sys.stderr)
    if failed or recorder_incomplete:
        for name in procs:
            try:
                text = (out / "logs" / f"{name}.log").read_text(errors="replace").splitlines()
            except OSError as e:
                text = [f"(unreadable: {e})"]
            print(f"--- last lines of {name}.log ---\n" + "\n".join(text[-15:]), file=sys.stderr)
    return EXIT_FAILED if failed else EXIT_FAULTS if faults else EXIT_OK


def _drain_recorder(monitor: Monitor, since: float) -> None:
    """Until the recorder has taken what the stopped simulation sent (:meth:`Monitor.recorder_drained`)."""
    if not monitor.recorder_drained(since, DRAIN_TIMEOUT_S):
        print(
            f"quad_mrp_launch: the recorder was still taking messages {DRAIN_TIMEOUT_S:.0f} s "
            "after the simulation stopped; stopping it",
            file=sys.stderr,
        )


def _write_atomically(path: Path, text: str) -> None:
    """``path`` holds ``text`` whole, or keeps what it held (no 0-byte file on a full disk)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _probe(cfg, args, domain: int, any_node: bool):
    """(the monitor on ``domain``, []) when its preflight finds nothing there, else
    (None, what it found), the monitor closed."""
    monitor = Monitor(cfg, args, domain)
    try:
        found = monitor.preflight(getattr(args, "preflight_s", PREFLIGHT_S), any_node=any_node)
    except BaseException:
        monitor.close()
        raise
    if found:
        monitor.close()
        return None, found
    return monitor, []


def _claim_domain(cfg, args, domain: int | None):
    """(monitor, domain, lock, refusal): the launcher's monitor on the domain it runs on.

    Given a domain (``--domain-id``, ``$ROS_DOMAIN_ID``): first the exclusive lock of its
    vehicle there (:func:`_lock_vehicle`; refused, naming the holder, when another launcher
    has it), then the domain's lock file shared (vehicles of
    other namespaces may fly there too), refused (text) if nodes of this launcher's names
    in its namespace, another launcher of it, or a publisher of its clock topic are there.
    Else the first of the domains 100-199 (in random order) whose lock file it can hold
    alone, and on which discovery finds no node at all within ``PREFLIGHT_S``: the lock
    settles launchers of this host that start together (two that probed the same empty
    domain by discovery alone would both take it), discovery the processes that hold no
    lock (a test session, ``ros2`` tools, another host with SUBNET)."""
    if domain is not None:
        who = (
            f"quad_mrp_launch pid {os.getpid()} (--out {args.out}, started "
            f"{time.strftime('%Y-%m-%d %H:%M:%S')})"
        )
        vehicle, holder = _lock_vehicle(domain, args.namespace, who)
        if holder:
            return (
                None,
                domain,
                None,
                (
                    f"ROS_DOMAIN_ID={domain}, namespace {args.namespace or '/'}: another launcher "
                    f"of this vehicle holds it: {holder}; not starting (stop it, or use another "
                    "--namespace or --domain-id)"
                ),
            )
        lock = (_lock_domain(domain, exclusive=False), vehicle)
        monitor, found = _probe(cfg, args, domain, any_node=False)
        if found:
            return (
                None,
                domain,
                lock,
                (
                    f"ROS_DOMAIN_ID={domain}, namespace {args.namespace or '/'}: already has "
                    + ", ".join(found)
                    + "; not starting (another run of this vehicle? stop it, "
                    "or use another --namespace or --domain-id)"
                ),
            )
        return monitor, domain, lock, None
    candidates = list(DOMAIN_RANGE)
    random.shuffle(candidates)
    probed: list[str] = []
    for cand in candidates:
        lock = _lock_domain(cand, exclusive=True)
        if lock is None:
            continue
        monitor, found = _probe(cfg, args, cand, any_node=True)
        if not found:
            return monitor, cand, lock, None
        lock.close()
        probed.append(f"{cand} ({found[0]}{', ...' if len(found) > 1 else ''})")
        if len(probed) >= DOMAIN_PROBES:
            break
    return (
        None,
        None,
        None,
        (
            "no free ROS_DOMAIN_ID in 100-199: "
            + ("in use: " + "; ".join(probed) if probed else "every lock file is held")
            + "; give one with --domain-id"
        ),
    )


if __name__ == "__main__":
    sys.exit(main())
