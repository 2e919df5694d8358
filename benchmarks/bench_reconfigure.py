"""Parameter requests in flight, in real time: command-stamp gaps with and without them.

Run from anywhere as ``python benchmarks/bench_reconfigure.py [--duration 12] [--pairs 2]``;
prints numbers, no pass/fail. Each pair flies the launcher's realtime hover twice on one
domain of its own: once quiet, once with every key of the config in one SetParameters
request at 5 s and a request of 1000 ``controller.k_p`` entries at 7 s (simulated time),
sent by a client node as ``ros2 param load`` and a script would (the same client, sending
nothing, runs beside the quiet flight). For each flight it reads
the recorded commands' stamps (the odometry stamps they answer) and prints the largest gap
within 2 s after each request time, the odometry the controller never saw, and the
simulator's missed cycles; the ratio row compares the two flights of the pair. The pass/fail
form, deterministic, is the lockstep one in test/test_reconfigure_in_flight.py.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

T_ALL, T_FLOOD = 5.0, 7.0  # s of simulated time


def _client(domain: int):
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_reconfigure_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    clock = {"t": -1.0}
    node.create_subscription(
        Clock, "/clock", lambda m: clock.__setitem__("t", m.clock.sec + 1e-9 * m.clock.nanosec), 10
    )
    cli = node.create_client(SetParameters, "/controller_node/set_parameters")

    def wait_sim(t: float, deadline: float = 120.0) -> None:
        end = time.monotonic() + deadline
        while clock["t"] < t and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)

    def send(params) -> list:
        cli.wait_for_service(timeout_sec=60.0)
        fut = cli.call_async(SetParameters.Request(parameters=[p.to_parameter_msg() for p in params]))
        ex.spin_until_future_complete(fut, timeout_sec=60.0)
        return fut.result().results if fut.done() else []

    def close() -> None:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    return wait_sim, send, close


def _every_key(tmp: Path):
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    from quad_mrp_control.core import load_config
    from quad_mrp_control.core.config import params_file_text

    f = tmp / "every_key.yaml"
    f.write_text(params_file_text(load_config(ROOT / "config" / "hover.yaml")))
    return [Parameter.from_parameter_msg(v) for v in parameter_dict_from_yaml_file(str(f), True).values()]


def fly(tmp: Path, name: str, requests: bool, duration: float, domain: int) -> dict:
    from rclpy.parameter import Parameter

    from quad_mrp_control.tools.analysis.series import series_from_bag

    out = tmp / name
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(domain))
    cmd = [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", "--scenario", "hover"]
    cmd += [
        "--mode",
        "realtime",
        "--duration",
        str(duration),
        "--out",
        str(out),
        "--max-missed-fraction",
        "1",
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    answers = {}
    try:
        # the same client in both flights (its own CPU is the machine's in both), sending
        # in one only
        wait_sim, send, close = _client(domain)
        try:
            wait_sim(T_ALL)
            if requests:
                answers["all"] = send(_every_key(tmp))
            wait_sim(T_FLOOD)
            if requests:
                answers["flood"] = send([Parameter("controller.k_p", value=0.5)] * 1000)
            wait_sim(duration)
        finally:
            close()
        p.wait(timeout=120 + 4 * duration)
    finally:
        if p.poll() is None:
            p.kill()
    s = json.loads((out / "summary.json").read_text())
    series = series_from_bag(out / "bag")
    t = np.asarray(series.channels["wrench"].t)
    pe = series.channels["position_error"] if series.has("position_error") else None
    if pe is not None:
        after = np.asarray(pe.t) > T_ALL - 0.5
        err = np.linalg.norm(np.asarray(pe["value"])[after], axis=1)
        err_max = float(err.max()) if err.size else float("nan")
    else:
        err_max = float("nan")
    gaps = {}
    for key, t_req in (("all", T_ALL), ("flood", T_FLOOD)):
        near = t[(t > t_req - 0.5) & (t < t_req + 2.0)]
        gaps[key] = float(np.max(np.diff(near))) if near.size > 1 else float("nan")
    ok = {k: sum(r.successful for r in v) for k, v in answers.items()}
    return {
        "gaps_ms": {k: 1e3 * v for k, v in gaps.items()},
        "err_cm": 1e2 * err_max,
        "odometry_lost": s.get("controller", {}).get("odometry_lost"),
        "missed_cycles": s.get("simulator", {}).get("missed_cycles"),
        "accepted": ok,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0, help="simulated s of each flight")
    ap.add_argument("--pairs", type=int, default=2, help="quiet/requests pairs, alternating")
    args = ap.parse_args(argv)
    domain = random.randint(150, 199)
    print(f"realtime hover, {args.duration} s, ROS_DOMAIN_ID={domain}: largest command-stamp gap in the 2 s")
    print(f"after {T_ALL} s (every key, one request) and {T_FLOOD} s (1000 entries)")
    print("and the largest position error from 0.5 s before the first request to the end")
    print(
        f"{'flight':>10} {'gap@all ms':>11} {'gap@flood ms':>13} {'err cm':>7} {'odom lost':>10} "
        f"{'missed':>7} accepted"
    )
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for i in range(args.pairs):
            rows = {}
            for name, req in (("quiet", False), ("requests", True)):
                r = rows[name] = fly(tmp, f"{name}-{i}", req, args.duration, domain)
                g = r["gaps_ms"]
                print(
                    f"{name:>10} {g['all']:11.0f} {g['flood']:13.0f} {r['err_cm']:7.2f} {r['odometry_lost']!s:>10} "
                    f"{r['missed_cycles']!s:>7} {r['accepted'] or ''}"
                )
            q, w = rows["quiet"]["gaps_ms"], rows["requests"]["gaps_ms"]
            e = rows["requests"]["err_cm"] / rows["quiet"]["err_cm"]
            print(f"{'ratio':>10} {w['all'] / q['all']:11.2f} {w['flood'] / q['flood']:13.2f} {e:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
