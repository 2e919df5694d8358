"""Test bags from a core closed-loop run, written with rosbags (no ROS, no DDS).

:func:`write_bag` turns a :func:`quad_mrp_control.core.sim.closed_loop.simulate`
log into the topics a recorder writes during a ROS run (names, types and
encodings as the nodes publish them, see ``quad_mrp_control/ros/convert.py``):
odometry (the measured position; attitude and rates from the true state) and
ground truth at every control step, the reference as the reference node
publishes it (the whole trajectory once, then 1 Hz windows of 3 s), the
commands, the controller's ``~/`` topics, ``/diagnostics`` at 1 Hz and
``/clock``. Receive times are a wall clock (ns since the epoch) with a known
command latency; the first odometry is re-sent while "waiting" as sim_node does.

Also a command line, to make a demo run directory from a core run:

    python test/bag_fixtures.py paper_sim --duration 45 --out /tmp/analysis_demo/runs/paper_sim-demo
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from quad_mrp_control import diagnostics  # noqa: E402
from quad_mrp_control.core.law.certifier import certify  # noqa: E402
from quad_mrp_control.core.law.rotation import rot_to_quat  # noqa: E402
from quad_mrp_control.core.reference.trajectory import make_trajectory  # noqa: E402

GROUPS = ("odom", "truth", "reference", "commands", "debug", "diagnostics", "clock")
SIGMAS = ("sigma_p", "sigma_theta", "sigma_v", "sigma_omega", "sigma_zeta", "sigma_eps")
WALL0_NS = 1_765_000_000_000_000_000  # receive-time epoch of the test bags
LATENCY_S = 0.0012  # base odometry → command latency (+ 0..0.4 ms)
SIM_LATENCY_MS = (1.4, 1.6, 1.6)  # p50, p99, max the simulator reports on /diagnostics
REJECTED = {"odom.header.frame_id": 2, "reference.points": 1}

_TS = None


def typestore():
    global _TS
    if _TS is None:
        from rosbags.typesys import Stores, get_typestore

        _TS = get_typestore(Stores.ROS2_JAZZY)
    return _TS


class _Msgs:
    """Constructors of the Jazzy messages (rosbags typestore classes)."""

    def __init__(self):
        T = typestore().types
        self.T = T

    def time(self, ns: int):
        return self.T["builtin_interfaces/msg/Time"](
            sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)
        )

    def duration(self, ns: int):
        return self.T["builtin_interfaces/msg/Duration"](
            sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)
        )

    def header(self, ns: int, frame: str):
        return self.T["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def v3(self, a):
        return self.T["geometry_msgs/msg/Vector3"](x=float(a[0]), y=float(a[1]), z=float(a[2]))

    def quat(self, R):
        q = rot_to_quat(R)
        return self.T["geometry_msgs/msg/Quaternion"](
            x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])
        )

    def odometry(self, ns, p, v_world, R, w_body):
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self.quat(R),
        )
        twist = T["geometry_msgs/msg/Twist"](
            linear=self.v3(np.asarray(R).T @ np.asarray(v_world)), angular=self.v3(w_body)
        )
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, "world"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )

    def trajectory(self, stamp_ns, t0, taus, refs):
        T = self.T
        pts = []
        for tau, r in zip(taus, refs):
            pts.append(
                T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
                    transforms=[
                        T["geometry_msgs/msg/Transform"](
                            translation=self.v3(r.position), rotation=self.quat(r.rotation)
                        )
                    ],
                    velocities=[
                        T["geometry_msgs/msg/Twist"](
                            linear=self.v3(r.velocity), angular=self.v3(r.angular_velocity)
                        )
                    ],
                    accelerations=[
                        T["geometry_msgs/msg/Twist"](
                            linear=self.v3(r.acceleration), angular=self.v3(r.angular_acceleration)
                        )
                    ],
                    time_from_start=self.duration(int(round((tau - t0) * 1e9))),
                )
            )
        return T["trajectory_msgs/msg/MultiDOFJointTrajectory"](
            header=self.header(stamp_ns, "world"), joint_names=["base_link"], points=pts
        )

    def wrench(self, ns, thrust, torque):
        T = self.T
        return T["geometry_msgs/msg/WrenchStamped"](
            header=self.header(ns, "base_link"),
            wrench=T["geometry_msgs/msg/Wrench"](force=self.v3([0.0, 0.0, thrust]), torque=self.v3(torque)),
        )

    def rotors(self, ns, eff):
        return self.T["sensor_msgs/msg/JointState"](
            header=self.header(ns, "base_link"),
            name=[f"rotor_{i}" for i in range(1, 5)],
            position=np.zeros(0),
            velocity=np.zeros(0),
            effort=np.asarray(eff, float),
        )

    def vector3_stamped(self, ns, frame, a):
        return self.T["geometry_msgs/msg/Vector3Stamped"](header=self.header(ns, frame), vector=self.v3(a))

    def quaternion_stamped(self, ns, R):
        return self.T["geometry_msgs/msg/QuaternionStamped"](
            header=self.header(ns, "world"), quaternion=self.quat(R)
        )

    def status(self, name, level, message, values: dict):
        T = self.T
        return T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level,
            name=name,
            message=message,
            hardware_id="base_link",
            values=[
                T["diagnostic_msgs/msg/KeyValue"](key=k, value=text)  # as the nodes write them
                for k, text in diagnostics.format_values(values)
            ],
        )

    def diagnostics(self, ns, statuses):
        return self.T["diagnostic_msgs/msg/DiagnosticArray"](header=self.header(ns, ""), status=statuses)


def write_bag(
    path,
    log: dict,
    cfg,
    *,
    storage: str = "mcap",
    namespace: str = "",
    groups=GROUPS,
    stamp0_ns: int = 0,
    wall0_ns: int = WALL0_NS,
    latency_s: float = LATENCY_S,
    drop_odom=(),
    odom_resends: int = 2,
    rejected: dict | None = None,
    reference_rate: float = 50.0,
    sim_latency_ms: tuple | None = SIM_LATENCY_MS,
    sim_mode: str = "realtime",
    controller_extra: dict | None = None,
) -> Path:
    """Write ``log`` as a rosbag2 (version 9) bag at ``path``; returns the bag directory.

    ``groups``: which topics to write (subset of :data:`GROUPS`); ``drop_odom``:
    step indices whose odometry is not written (gaps); ``stamp0_ns``: stamp of
    step 0 (0: sim time; a Unix time: a rig's clock); ``latency_s``: the
    recorder's receive-time gap odometry → command; ``sim_latency_ms``: the
    (p50, p99, max) the simulator reports (None: no latency keys); ``sim_mode``:
    the simulator's reported mode; ``controller_extra``: more values of the controller's
    status (its late and lost odometry counts, say).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    M = _Msgs()
    ns = namespace.rstrip("/")
    if ns and not ns.startswith("/"):
        ns = "/" + ns
    groups = set(groups)
    rejected = REJECTED if rejected is None else rejected
    t = np.asarray(log["t"])
    n = len(t)
    stamps = [stamp0_ns + int(round(x * 1e9)) for x in t]
    recv = [wall0_ns + int(round(x * 1e9)) + 300_000 + (k % 7) * 20_000 for k, x in enumerate(t)]
    msgs: list[tuple[str, str, int, object]] = []  # (topic, type, receive ns, message)

    def add(topic, typ, lg, m):
        msgs.append((topic, typ, int(lg), m))

    odom_t = "nav_msgs/msg/Odometry"
    drop = set(int(i) for i in drop_odom)
    for k in range(n):
        if "odom" in groups and k not in drop:
            m = M.odometry(stamps[k], log["p_meas"][k], log["v"][k], log["R"][k], log["w"][k])
            if k == 0:
                for r in range(odom_resends, 0, -1):  # sim_node re-sends step 0 while waiting
                    add(f"{ns}/odom", odom_t, recv[0] - r * 100_000_000, m)
            add(f"{ns}/odom", odom_t, recv[k], m)
        if "truth" in groups:
            add(
                f"{ns}/ground_truth/odom",
                odom_t,
                recv[k] + 10_000,
                M.odometry(stamps[k], log["p"][k], log["v"][k], log["R"][k], log["w"][k]),
            )
        if "clock" in groups:
            add(
                "/clock",
                "rosgraph_msgs/msg/Clock",
                recv[k] - 10_000,
                ts.types["rosgraph_msgs/msg/Clock"](clock=M.time(stamps[k])),
            )
        cmd = recv[k] + int(round(latency_s * 1e9)) + (k % 5) * 100_000
        if "commands" in groups:
            add(
                f"{ns}/cmd_wrench",
                "geometry_msgs/msg/WrenchStamped",
                cmd,
                M.wrench(stamps[k], log["thrust"][k], log["torque"][k]),
            )
            add(
                f"{ns}/cmd_rotor_thrusts",
                "sensor_msgs/msg/JointState",
                cmd + 20_000,
                M.rotors(stamps[k], log["rotors"][k]),
            )
        if "debug" in groups:
            v3 = "geometry_msgs/msg/Vector3Stamped"
            for j, s in enumerate(SIGMAS):
                add(
                    f"{ns}/controller_node/{s}",
                    v3,
                    cmd + 30_000 + j,
                    M.vector3_stamped(stamps[k], "base_link", log[s][k]),
                )
            add(
                f"{ns}/controller_node/position_error",
                v3,
                cmd + 40_000,
                M.vector3_stamped(stamps[k], "world", log["p_err"][k]),
            )
            add(
                f"{ns}/controller_node/mrp_error",
                v3,
                cmd + 41_000,
                M.vector3_stamped(stamps[k], "base_link", log["theta_err"][k]),
            )
            add(
                f"{ns}/controller_node/desired_angular_velocity",
                v3,
                cmd + 42_000,
                M.vector3_stamped(stamps[k], "base_link", log["omega_d"][k]),
            )
            add(
                f"{ns}/controller_node/desired_attitude",
                "geometry_msgs/msg/QuaternionStamped",
                cmd + 43_000,
                M.quaternion_stamped(stamps[k], log["R_d"][k]),
            )
            add(
                f"{ns}/controller_node/mrp_set",
                "std_msgs/msg/Int8",
                cmd + 44_000,
                ts.types["std_msgs/msg/Int8"](data=int(log["mrp_set"][k])),
            )
            add(
                f"{ns}/controller_node/jumps",
                "std_msgs/msg/UInt32",
                cmd + 45_000,
                ts.types["std_msgs/msg/UInt32"](data=int(log["jumps"][k])),
            )
            if k == 0 or log["mode"][k] != log["mode"][k - 1]:
                add(
                    f"{ns}/controller_node/mode",
                    "std_msgs/msg/String",
                    cmd + 46_000,
                    ts.types["std_msgs/msg/String"](data="tracking" if log["mode"][k] == 0 else "flip"),
                )
    if "reference" in groups:
        traj = make_trajectory(cfg)
        h = 1.0 / reference_rate
        dur = float(t[-1])

        def span(a, b):
            k0, k1 = int(np.floor(max(a, 0.0) / h + 1e-9)), int(np.ceil(b / h - 1e-9))
            return np.arange(k0, k1 + 1) * h

        taus = span(0.0, dur)
        add(
            f"{ns}/reference",
            "trajectory_msgs/msg/MultiDOFJointTrajectory",
            wall0_ns - 500_000_000,
            M.trajectory(stamp0_ns, 0.0, taus, [traj.sample(x) for x in taus]),
        )
        for sec in range(1, int(dur) + 1):
            taus = span(sec - 0.1, sec + 3.0)
            add(
                f"{ns}/reference",
                "trajectory_msgs/msg/MultiDOFJointTrajectory",
                wall0_ns + sec * 1_000_000_000,
                M.trajectory(stamp0_ns, 0.0, taus, [traj.sample(x) for x in taus]),
            )
    if "diagnostics" in groups:
        cert = certify(cfg)
        v = cfg.vehicle
        for sec in range(1, int(t[-1]) + 1):
            k = min(int(round(sec / (t[1] - t[0]))), n - 1)
            ctrl = {
                "mode": "tracking" if log["mode"][k] == 0 else "flip",
                "enabled": True,
                "certified": cert.certified,
                "thrust_bound_N": float(cert.thrust_max),
                "torque_bound_Nm": list(cert.torque_max),
                "thrust_limit_N": float(v.thrust_max),
                "torque_limit_Nm": list(v.torque_max),
                "odometry_age_s": 0.004,
                "odometry_rate_hz": 100.0,
                "odometry_received": k + 1,
                "commands_published": k + 1,
                "rejected_total": int(sum(rejected.values())),
                "duplicates": 0,
                "hybrid_jumps": int(log["jumps"][k]),
                "flips": 0,
                "reference_points": 150,
                "compute_ms_p50": 0.8,
                "compute_ms_max": 1.9,
            }
            ctrl.update({f"rejected.{a}": b for a, b in sorted(rejected.items())})
            ctrl.update(controller_extra or {})
            sim = {
                "mode": sim_mode,
                "running": True,
                "steps": k,
                "sim_time_s": float(t[k]),
                "real_time_factor": 1.0,
                "answered": k,
                "missed_cycles": 0,
                "late_commands": 0,
                "lockstep_timeouts": 0,
                "rejected_commands": 0,
            }
            if sim_latency_ms is not None:
                sim.update(zip(("latency_ms_p50", "latency_ms_p99", "latency_ms_max"), sim_latency_ms))
            st = [
                M.status(f"{ns}/controller_node: controller", 0, "tracking", ctrl),
                M.status(f"{ns}/sim_node: simulator", 0, sim_mode, sim),
            ]
            add(
                "/diagnostics",
                "diagnostic_msgs/msg/DiagnosticArray",
                wall0_ns + sec * 1_000_000_000 + 500_000,
                M.diagnostics(stamps[k], st),
            )
    msgs.sort(key=lambda x: x[2])
    path = Path(path)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, typ, lg, m in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], lg, ts.serialize_cdr(m, typ))
    return path


def write_run_dir(run_dir, log: dict, cfg, config_file, **kw) -> Path:
    """A run directory as the launcher writes one: ``bag/``, ``config.yaml``, ``summary.json``
    (the scenario CLI's summary of the log: the launcher's figures, by the same keys)."""
    from quad_mrp_control.scenario import summarize_log

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_bag(run_dir / "bag", log, cfg, **kw)
    shutil.copy(config_file, run_dir / "config.yaml")
    (run_dir / "summary.json").write_text(json.dumps(summarize_log(cfg, log), indent=2))
    return run_dir


def bare_file(bag_dir, dest) -> Path:
    """The bag's single storage file (.mcap / .db3) copied alone to ``dest`` (a file path)."""
    files = sorted(Path(bag_dir).glob("*.mcap")) + sorted(Path(bag_dir).glob("*.db3"))
    assert len(files) == 1, files
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(files[0], dest)
    return dest


def main(argv=None) -> int:
    import argparse

    from quad_mrp_control.core.config import load_config
    from quad_mrp_control.core.sim.closed_loop import simulate

    ap = argparse.ArgumentParser(
        description="write a run directory (bag/, config.yaml, summary.json) from a core closed-loop run"
    )
    ap.add_argument("scenario", help="config/<scenario>.yaml")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", required=True, help="run directory to create (must not hold bag/)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--namespace", default="")
    a = ap.parse_args(argv)
    cfg_file = ROOT / "config" / f"{a.scenario}.yaml"
    cfg = load_config(cfg_file)
    log = simulate(cfg, a.duration)
    write_run_dir(a.out, log, cfg, cfg_file, storage=a.storage, namespace=a.namespace)
    print(f"wrote {a.out}: {len(log['t'])} steps, {float(log['t'][-1]):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
