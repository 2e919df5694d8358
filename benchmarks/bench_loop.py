"""Latency and rate of the ROS 2 loop, against a raw rclpy round trip on the same machine.

Run from anywhere as ``python benchmarks/bench_loop.py [--duration 60] [--quick]``;
prints numbers, no pass/fail (the targets are printed beside them).
Everything is measured in one run, one case after the other:

(1) baseline: a raw rclpy round trip between two processes through DDS. A
    "pinger" publishes nav_msgs/Odometry on a steady-clock timer at 100 Hz and
    at 500 Hz; an "echo" answers each with a geometry_msgs/WrenchStamped
    carrying the same ``header.stamp`` (no computation). Reliable QoS, depth 5,
    on a ROS_DOMAIN_ID of its own, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
    Latency is wall time from the return of ``publish`` to the receipt of the
    echo, and "missed" counts pings not answered before the next one was
    published, exactly as sim_node counts missed cycles (its latency
    percentiles, like sim_node's, are over the answers that came in time).
    A third baseline, "ping-pong", sends the next ping as soon as the echo
    arrives (the lockstep pattern): its rate / 100 Hz is the real-time factor
    a lockstep loop at 100 Hz could reach if the nodes computed nothing.
(2) the package's loop: ``python -m quad_mrp_control.tools.orchestrator --scenario hover
    --mode realtime --odom-rate R --duration D`` for R = 100 and 500 Hz, read
    from the summary.json it writes (sim_node's latency odometry k -> command
    stamped k, missed cycles, commands);
(3) lockstep: ``--scenario paper_sim --mode lockstep --duration 45``: the
    real-time factor (the launcher's, from the command stamps, and sim_node's)
    and the latency; once without and once with the recorder (a bag of
    every topic, which costs the loop CPU: the cases above run without it).

D = 60 s by default (--duration), 10 s with --quick (lockstep 15 s). The
CPU column is the CPU time of the case's processes over its wall time
(``getrusage(RUSAGE_CHILDREN)``): 1.0 = one core busy.

Internal roles (spawned by the benchmark itself):
``--role echo`` and ``--role pinger --rate HZ|0 --duration S``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ODOM_TOPIC, ECHO_TOPIC = "bench_loop/odom", "bench_loop/echo"
TARGETS = {"500": "p99 ≤ 1.5 ms, no missed cycle", "lockstep": "≥ 5× real time"}


# ----------------------------------------------------------------------------- roles (rclpy)
def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def role_echo() -> int:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("bench_loop_echo")
    pub = node.create_publisher(WrenchStamped, ECHO_TOPIC, _qos())

    def on_odom(msg: Odometry) -> None:
        out = WrenchStamped()
        out.header = msg.header
        pub.publish(out)

    node.create_subscription(Odometry, ODOM_TOPIC, on_odom, _qos())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _pct(xs, q):
    import numpy as np

    return float(np.percentile(np.asarray(xs) * 1e3, q)) if len(xs) else None


def role_pinger(rate: float, duration: float, warmup: float = 1.0) -> int:
    """Ping at ``rate`` Hz (0: ping-pong) for ``duration`` s after a warm-up; JSON on stdout."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("bench_loop_pinger")
    pub = node.create_publisher(Odometry, ODOM_TOPIC, _qos())
    period_ns = int(round(1e9 / rate)) if rate > 0 else 10_000_000  # stamps as sim_node: k * dt
    st = {"k": 0, "answered": True, "measuring": False, "running": True, "t_last": 0.0}
    t_pub: dict[int, float] = {}
    on_time: list[float] = []  # latency of answers received before the next ping
    every: list[float] = []  # latency of every answer
    counts = {"sent": 0, "missed": 0, "late": 0, "received": 0}
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = "world", "base_link"

    def ping() -> None:
        if st["measuring"] and not st["answered"]:
            counts["missed"] += 1
        st["k"] += 1
        ns = st["k"] * period_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        pub.publish(msg)
        t = st["t_last"] = time.perf_counter()
        st["answered"] = False
        if st["measuring"]:
            t_pub[st["k"]] = t
            counts["sent"] += 1

    def on_echo(m: WrenchStamped) -> None:
        now = time.perf_counter()
        k = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec) // period_ns
        t0 = t_pub.pop(k, None)
        if k == st["k"] and not st["answered"]:
            st["answered"] = True
            if t0 is not None:
                on_time.append(now - t0)
        elif t0 is not None:
            counts["late"] += 1
        if t0 is not None:
            every.append(now - t0)
            counts["received"] += 1
        if rate <= 0 and k == st["k"] and st["running"]:
            ping()

    node.create_subscription(WrenchStamped, ECHO_TOPIC, on_echo, _qos())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + 30.0
    while not (pub.get_subscription_count() and node.count_publishers(ECHO_TOPIC)):
        if time.monotonic() > end:
            print(json.dumps({"error": "echo not discovered in 30 s"}))
            return 1
        ex.spin_once(timeout_sec=0.05)
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    if rate > 0:
        timer = node.create_timer(1.0 / rate, ping, clock=steady)
    else:

        def rescue() -> None:  # a ping that got no answer in 50 ms (start-up): send another
            if st["running"] and not st["answered"] and time.perf_counter() - st["t_last"] > 0.05:
                ping()

        timer = node.create_timer(0.05, rescue, clock=steady)

    def spin_for(sec: float) -> None:
        stop = time.monotonic() + sec
        while time.monotonic() < stop:
            ex.spin_once(timeout_sec=min(0.01, max(stop - time.monotonic(), 0.0)))

    if rate <= 0:
        ping()
    spin_for(warmup)
    st["measuring"] = True
    k0, w0 = st["k"], time.perf_counter()
    spin_for(duration)
    wall = time.perf_counter() - w0
    ticks = st["k"] - k0
    st["measuring"] = False
    st["running"] = False
    timer.cancel()
    spin_for(0.5)  # stragglers
    res = {
        "rate_hz": rate,
        "duration_s": duration,
        "wall_s": wall,
        **counts,
        "lost": counts["sent"] - counts["received"],
        "answered_in_time": len(on_time),
        "achieved_rate_hz": ticks / wall if wall > 0 else None,
        "real_time_factor": (ticks * period_ns * 1e-9 / wall) if wall > 0 else None,
        "latency_ms_p50": _pct(on_time, 50),
        "latency_ms_p99": _pct(on_time, 99),
        "latency_ms_max": max(on_time) * 1e3 if on_time else None,
        "all_latency_ms_p50": _pct(every, 50),
        "all_latency_ms_p99": _pct(every, 99),
        "all_latency_ms_max": max(every) * 1e3 if every else None,
    }
    node.destroy_node()
    rclpy.try_shutdown()
    print(json.dumps(res))
    return 0


# ----------------------------------------------------------------------------- driver
def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


class CpuMeter:
    """CPU seconds of the terminated, waited-for children over wall seconds."""

    def __enter__(self):
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        self.c0, self.w0 = r.ru_utime + r.ru_stime, time.perf_counter()
        return self

    def __exit__(self, *exc):
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        self.cpu = r.ru_utime + r.ru_stime - self.c0
        self.wall = time.perf_counter() - self.w0
        self.load = os.getloadavg()[0]
        return False


def _stop(p: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT, wait, escalate: the launcher's own stop."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from quad_mrp_control.tools.orchestrator import _stop as stop_all

    return stop_all({"p": p}, timeout)["p"]


def run_baseline(rates, duration: float, pingpong_duration: float, out: Path) -> dict:
    domain = random.randint(100, 199)
    env = _env(domain)
    me = [sys.executable, str(Path(__file__).resolve())]
    results: dict = {"domain_id": domain}
    print(f"bench_loop: baseline rclpy round trip, ROS_DOMAIN_ID={domain}", flush=True)
    with CpuMeter() as cm_all:
        echo_log = open(out / "baseline_echo.log", "w")
        echo = subprocess.Popen(
            me + ["--role", "echo"],
            env=env,
            stdout=echo_log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        echo_log.close()
        try:
            for rate, dur in [(r, duration) for r in rates] + [(0.0, pingpong_duration)]:
                name = f"{rate:g}" if rate > 0 else "pingpong"
                print(
                    f"bench_loop:   pinger {name + ' Hz' if rate > 0 else 'ping-pong'} for {dur:g} s",
                    flush=True,
                )
                with CpuMeter() as cm:
                    p = subprocess.run(
                        me + ["--role", "pinger", "--rate", str(rate), "--duration", str(dur)],
                        env=env,
                        capture_output=True,
                        text=True,
                        timeout=dur + 90,
                    )
                (out / f"baseline_pinger_{name}.log").write_text(p.stdout + p.stderr)
                try:
                    r = json.loads(p.stdout.strip().splitlines()[-1])
                except (ValueError, IndexError):
                    r = {
                        "error": f"pinger exit {p.returncode}: " + (p.stderr.strip().splitlines() or [""])[-1]
                    }
                r["cpu_pinger_per_wall"] = cm.cpu / cm.wall if cm.wall else None
                r["load1_after"] = cm.load
                results[name] = r
                if "error" in r:
                    print(f"bench_loop:   pinger {name}: {r['error']}", flush=True)
        finally:
            code = _stop(echo)
    results["echo_exit"] = code
    results["cpu_total_s"], results["wall_total_s"] = cm_all.cpu, cm_all.wall
    return results


def run_launch(label: str, extra: list[str], duration: float, out: Path) -> dict:
    domain = random.randint(100, 199)
    d = out / label
    cmd = [
        sys.executable,
        "-m",
        "quad_mrp_control.tools.orchestrator",
        *extra,
        "--duration",
        str(duration),
        "--out",
        str(d),
        "--domain-id",
        str(domain),
    ]
    print(f"bench_loop: {label}: {' '.join(cmd[1:])}", flush=True)
    d.mkdir(parents=True, exist_ok=True)
    with CpuMeter() as cm:
        with open(out / f"{label}.launch.log", "w") as log:
            try:
                p = subprocess.run(
                    cmd,
                    cwd=ROOT,
                    env=_env(domain),
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    timeout=300 + 30 * duration,
                )
                code = p.returncode
            except subprocess.TimeoutExpired:
                code = "timeout"
    res: dict = {
        "exit": code,
        "cpu_per_wall": cm.cpu / cm.wall if cm.wall else None,
        "wall_s": cm.wall,
        "load1_after": cm.load,
        "launch_log": str(out / f"{label}.launch.log"),
    }
    try:
        res["summary"] = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError) as e:
        res["summary"] = {}
        res["error"] = f"no summary.json: {e}"
    if code != 0:
        tail = (out / f"{label}.launch.log").read_text(errors="replace").splitlines()[-25:]
        print(f"bench_loop: {label}: launcher exit {code}; last lines:\n  " + "\n  ".join(tail), flush=True)
    return res


# ----------------------------------------------------------------------------- report
def _f(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _num(x, fmt="{:.3f}", none="-"):
    x = _f(x)
    return none if x is None else fmt.format(x)


def _ratio(a, b):
    a, b = _f(a), _f(b)
    return f"{a / b:.2f}×" if a is not None and b not in (None, 0.0) else "-"


def _loop_row(case: str, rate: str, r: dict, base: dict | None, target: str = "") -> dict:
    s = r.get("summary", {})
    sm, lp = s.get("simulator") or {}, s.get("loop") or {}
    steps, missed = _f(sm.get("steps")), _f(sm.get("missed_cycles"))
    answered = steps - missed if steps is not None and missed is not None else None
    return {
        "case": case,
        "rate": rate,
        "p50": sm.get("latency_ms_p50"),
        "p99": sm.get("latency_ms_p99"),
        "max": sm.get("latency_ms_max"),
        "n": answered,
        "steps": steps,
        "missed": missed,
        "late": sm.get("late_commands"),
        "cmds": lp.get("commands"),
        "rtf": f"{_num(lp.get('real_time_factor'), '{:.2f}')}/{_num(sm.get('real_time_factor'), '{:.2f}')}",
        "cpu": r.get("cpu_per_wall"),
        "base": base,
        "target": target,
        "note": ""
        if r.get("exit") == 0 and "error" not in r
        else f"launcher exit {r.get('exit')}" + (f", {r['error']}" if "error" in r else ""),
    }


def _base_row(case: str, rate: str, b: dict) -> dict:
    return {
        "case": case,
        "rate": rate,
        "p50": b.get("latency_ms_p50"),
        "p99": b.get("latency_ms_p99"),
        "max": b.get("latency_ms_max"),
        "n": b.get("answered_in_time"),
        "steps": b.get("sent"),
        "missed": b.get("missed"),
        "late": b.get("late"),
        "cmds": b.get("received"),
        "rtf": _num(b.get("real_time_factor"), "{:.2f}"),
        "cpu": b.get("cpu_pinger_per_wall"),
        "base": None,
        "target": "",
        "note": b.get("error", ""),
    }


def print_table(rows: list[dict]) -> None:
    hdr = (
        f"{'case':<30} {'rate':>8} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'p50/b':>7} {'p99/b':>7} "
        f"{'in time':>8} {'steps':>7} {'missed':>7} {'late':>6} {'answers':>7} {'RTF':>11} {'CPU':>5}  target"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        b = r["base"] or {}
        line = (
            f"{r['case']:<30} {r['rate']:>8} {_num(r['p50']):>8} {_num(r['p99']):>8} {_num(r['max']):>8} "
            f"{_ratio(r['p50'], b.get('latency_ms_p50')) if b else '':>7} "
            f"{_ratio(r['p99'], b.get('latency_ms_p99')) if b else '':>7} "
            f"{_num(r['n'], '{:.0f}'):>8} {_num(r['steps'], '{:.0f}'):>7} {_num(r['missed'], '{:.0f}'):>7} "
            f"{_num(r['late'], '{:.0f}'):>6} {_num(r['cmds'], '{:.0f}'):>7} {r['rtf']:>11} "
            f"{_num(r['cpu'], '{:.2f}'):>5}  {r['target']}"
        )
        print(line + (f"  [{r['note']}]" if r["note"] else ""))


def machine_info() -> dict:
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import rclpy

        rmw = rclpy.get_rmw_implementation_identifier()
    except Exception as e:  # noqa: BLE001 - informational only
        rmw = f"? ({e})"
    return {
        "nproc": os.cpu_count(),
        "usable_cpus": affinity,
        "cpu_model": cpu,
        "loadavg_start": os.getloadavg(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "rmw": os.environ.get("RMW_IMPLEMENTATION") or rmw,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--duration", type=float, help="s per realtime case and baseline rate (default 60, 10 with --quick)"
    )
    ap.add_argument(
        "--lockstep-duration", type=float, help="sim s of paper_sim lockstep (default 45, 15 with --quick)"
    )
    ap.add_argument("--quick", action="store_true", help="shorter runs: 10 s realtime, 15 s lockstep")
    ap.add_argument(
        "--out", help="directory for the logs, the summaries and bench_loop.json (default: a temp dir)"
    )
    ap.add_argument("--role", choices=("echo", "pinger"), help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, default=100.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == "echo":
        return role_echo()
    if args.role == "pinger":
        return role_pinger(args.rate, args.duration or 10.0)

    dur = args.duration or (10.0 if args.quick else 60.0)
    ldur = args.lockstep_duration or (15.0 if args.quick else 45.0)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_loop_"))
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    print(
        f"machine: nproc {info['nproc']} (usable {info['usable_cpus']}), {info['cpu_model']}; "
        f"load average at start {' '.join(f'{x:.2f}' for x in info['loadavg_start'])}; "
        f"Python {info['python']}, {info['rmw']}; {info['platform']}"
    )
    print(f"bench_loop: realtime cases {dur:g} s each, lockstep {ldur:g} s sim; output in {out}", flush=True)

    t0 = time.perf_counter()
    base = run_baseline((100.0, 500.0), dur, min(dur, 15.0), out)
    loops = {
        rate: run_launch(
            f"hover_realtime_{rate}hz",
            ["--scenario", "hover", "--mode", "realtime", "--odom-rate", str(rate), "--no-record"],
            dur,
            out,
        )
        for rate in (100, 500)
    }
    lock = run_launch(
        "paper_sim_lockstep", ["--scenario", "paper_sim", "--mode", "lockstep", "--no-record"], ldur, out
    )
    lock_rec = run_launch(
        "paper_sim_lockstep_recorded", ["--scenario", "paper_sim", "--mode", "lockstep"], ldur, out
    )
    total = time.perf_counter() - t0

    b100, b500, bpp = base.get("100", {}), base.get("500", {}), base.get("pingpong", {})
    rows = [
        _base_row("baseline rclpy echo", "100 Hz", b100),
        _loop_row("hover realtime (launch)", "100 Hz", loops[100], b100),
        _base_row("baseline rclpy echo", "500 Hz", b500),
        _loop_row("hover realtime (launch)", "500 Hz", loops[500], b500, TARGETS["500"]),
        _base_row("baseline ping-pong (no timer)", "max", bpp),
        _loop_row("paper_sim lockstep (launch)", "100 Hz st", lock, bpp, TARGETS["lockstep"]),
        _loop_row("  same, recording a bag", "100 Hz st", lock_rec, bpp),
    ]
    print()
    print(
        f"bench_loop results ({dur:g} s realtime, {ldur:g} s lockstep; total wall {total:.0f} s; "
        f"load average at start {info['loadavg_start'][0]:.2f}, nproc {info['nproc']})"
    )
    print_table(rows)
    print("""
columns: latency = wall time odometry/ping k published -> command/echo stamped k received, over the answers
  that came before the next step/ping ('in time'; sim_node's definition, which its percentiles also use);
  p50/b, p99/b = ratio to the baseline of the same rate (lockstep: to the ping-pong baseline);
  steps = odometry steps / pings sent; missed = steps not answered before the next one; late = answers that
  came after it; answers = commands the launcher received (baseline: echoes received);
  RTF = loop.real_time_factor/simulator.real_time_factor (baseline: pings*dt / wall; ping-pong: rate/100 Hz);
  CPU = CPU s of the case's processes / wall s (baseline: the pinger only).""")
    for name, b in (("100 Hz", b100), ("500 Hz", b500), ("ping-pong", bpp)):
        if b.get("received"):
            print(
                f"baseline {name}: every echo (in time or late): p50 {_num(b.get('all_latency_ms_p50'))} ms, "
                f"p99 {_num(b.get('all_latency_ms_p99'))} ms, max {_num(b.get('all_latency_ms_max'))} ms; "
                f"lost {b.get('lost')}; achieved {_num(b.get('achieved_rate_hz'), '{:.1f}')} Hz"
            )
    if bpp.get("achieved_rate_hz"):
        print(
            f"baseline ping-pong: {bpp['achieved_rate_hz']:.0f} round trips/s = a lockstep ceiling of "
            f"{bpp['achieved_rate_hz'] / 100:.1f}× real time at 100 Hz with no computation"
        )
    for label, r in (
        ("hover 100 Hz", loops[100]),
        ("hover 500 Hz", loops[500]),
        ("paper_sim lockstep", lock),
        ("paper_sim lockstep recorded", lock_rec),
    ):
        s = r.get("summary", {})
        c, sm = s.get("controller") or {}, s.get("simulator") or {}
        print(
            f"{label}: sim time {_num(s.get('sim_time_reached_s'), '{:.2f}')} s of "
            f"{_num(s.get('duration_s'), '{:.0f}')} s, lockstep timeouts {sm.get('lockstep_timeouts', '-')}, "
            f"controller compute p50 {c.get('compute_ms_p50', '-')} ms max {c.get('compute_ms_max', '-')} ms, "
            f"rejected {c.get('rejected_total', '-')}, failures {s.get('failures', '-')}"
        )
    print("targets: 500 Hz: p99 ≤ 1.5 ms, no missed cycle; lockstep ≥ 5× real time")
    (out / "bench_loop.json").write_text(
        json.dumps(
            {
                "machine": info,
                "duration_s": dur,
                "lockstep_duration_s": ldur,
                "baseline": base,
                "loop": {str(k): v for k, v in loops.items()},
                "lockstep": lock,
                "lockstep_recorded": lock_rec,
                "total_wall_s": total,
            },
            indent=2,
            default=str,
        )
    )
    print(f"bench_loop: details in {out / 'bench_loop.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
