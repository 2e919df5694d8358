"""A vehicle file's law flying RotorPy's own vehicle: tracking against an independent simulator.

Runs in the RotorPy venv (``scripts/bench_rotorpy_venv`` makes it and prints its python)::

    "$(scripts/bench_rotorpy_venv)" benchmarks/bench_track_rotorpy.py [CONFIG] [--duration 60]
        [--aero on|off] [--start reference|file]

The controller is this package's Supervisor (the controller node's decisions, the law of the
file's ``controller`` section, its ``vehicle`` as the model) on CONFIG (default
config/vehicles/crazyflie_2_1.yaml). The vehicle is RotorPy 3.0's ``Multirotor`` with its
published Crazyflie parameters (``rotorpy.vehicles.crazyflie_params``: its own mass, inertia,
rotor geometry and coefficients, rotor-speed motors with their lag, its parasitic and rotor
drag with ``--aero on``), driven by the law's rotor thrusts (``cmd_motor_thrusts``: RotorPy
turns them into motor speeds with its ``k_eta`` and clips them at its speed limits). The
measurement is RotorPy's true state, ``simulation.odom_latency`` late (whole control periods),
without noise; the control rate is the file's. Frames: both world ENU (z up) and body FLU,
rotor 1 at (+x, +y) and the yaw signs alike (``rotor_directions`` 1, -1, 1, -1).

Prints the tracking RMS of ‖p̃‖ over the last 10 s and after 20 s, the mean height error
over the last 10 s, the largest commands against the file's certified bounds (40), (60) and
the steps with a rotor command outside ``[0, Ti,max]`` before the clip. Numbers, no pass/fail.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from quad_mrp_control.core import load_config, make_trajectory  # noqa: E402
from quad_mrp_control.core.law.certifier import certify  # noqa: E402
from quad_mrp_control.core.law.rotation import euler_zyx_to_rot, rot_to_quat  # noqa: E402
from quad_mrp_control.core.supervisor import Supervisor, VehicleState  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "config" / "vehicles" / "crazyflie_2_1.yaml"))
    ap.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    ap.add_argument("--aero", choices=("on", "off"), default="on", help="RotorPy's drag (default on)")
    ap.add_argument("--start", choices=("reference", "file"), default="reference",
                    help="on the reference, level (default), or the file's initial state")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        from scipy.spatial.transform import Rotation
    except ImportError as e:
        print(
            f"bench_track_rotorpy: needs the RotorPy venv (scripts/bench_rotorpy_venv): {e}", file=sys.stderr
        )
        return 2

    cfg = load_config(args.config)
    s = cfg.simulation
    dt = 1.0 / s.control_rate
    lag = int(round(s.odom_latency * s.control_rate))
    traj = make_trajectory(cfg)
    cert = certify(cfg)
    sup = Supervisor(cfg, trajectory=traj)
    k_eta, w_max = quad_params["k_eta"], quad_params["rotor_speed_max"]
    m_rp = quad_params["mass"]
    hover_w = math.sqrt(m_rp * 9.81 / (4 * k_eta))
    if args.start == "reference":
        r0 = traj.sample(0.0)
        p0, v0, R0, w0 = r0.position, r0.velocity, r0.rotation, np.zeros(3)
    else:
        p0, v0 = np.asarray(s.initial_position, float), np.asarray(s.initial_velocity, float)
        R0, w0 = (
            euler_zyx_to_rot(*np.radians(s.initial_rpy_deg)),
            np.asarray(s.initial_angular_velocity, float),
        )
    q = rot_to_quat(R0)  # scalar first; RotorPy's is scalar last
    state = {"x": np.array(p0, float), "v": np.array(v0, float), "q": np.array([q[1], q[2], q[3], q[0]]),
             "w": np.array(w0, float), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover_w)}  # fmt: skip
    quad = Multirotor(quad_params, state, control_abstraction="cmd_motor_thrusts", aero=args.aero == "on")
    print(
        f"{cfg.name} on RotorPy's Crazyflie (mass {m_rp * 1e3:g} g against the file's {cfg.vehicle.mass * 1e3:g} g, "
        f"Izz {quad_params['Izz']:.3g} against {cfg.vehicle.inertia[2]:.3g} kg m², drag {args.aero}), "
        f"{s.control_rate:g} Hz, latency {s.odom_latency * 1e3:g} ms, start: {args.start}, {args.duration:g} s"
    )
    n = int(round(args.duration * s.control_rate)) + 1
    t_all, err, thrust, torque, clipped = np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), 0
    taken: deque = deque()
    cmd = None
    t0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        R = Rotation.from_quat(state["q"]).as_matrix()
        taken.append((t, VehicleState(state["x"].copy(), state["v"].copy(), R, state["w"].copy())))
        if len(taken) > lag:
            stamp, meas = taken.popleft()
            cmd = sup.on_odometry(stamp, meas, t_received=t)
        rotors = np.full(4, m_rp * 9.81 / 4) if cmd is None else np.asarray(cmd.rotor_thrusts, float)
        if cmd is not None:
            clipped += bool(cmd.rotor_saturated)
            thrust[k], torque[k] = cmd.thrust, cmd.torque
        t_all[k], err[k] = t, state["x"] - traj.sample(t).position
        if not np.all(np.isfinite(state["x"])):
            print(f"  lost at t = {t:.2f} s (state not finite)")
            return 0
        state = quad.step(state, {"cmd_motor_thrusts": rotors}, dt)
    wall = time.perf_counter() - t0
    e = np.linalg.norm(err, axis=1)
    last = t_all >= t_all[-1] - 10.0 - 1e-9
    after = t_all >= 20.0
    print(f"  tracking RMS ‖p̃‖: last 10 s {100 * math.sqrt(np.mean(e[last] ** 2)):.2f} cm, after 20 s "
          f"{100 * math.sqrt(np.mean(e[after] ** 2)):.2f} cm; mean height error, last 10 s "
          f"{100 * np.mean(err[last, 2]):+.2f} cm")  # fmt: skip
    tb = np.asarray(cert.torque_max)
    tm = np.max(np.abs(torque), axis=0)
    inside = thrust.max() <= cert.thrust_max and bool(np.all(tm <= tb))

    def g3(x) -> str:
        return "(" + ", ".join(f"{v:.3g}" for v in x) + ")"

    print(f"  thrust max {thrust.max():.4f} / certified bound {cert.thrust_max:.4f} N; |τ| max "
          f"{g3(tm)} / bounds (60) {g3(tb)} N m: inside the certificate: "
          f"{'yes' if inside else 'NO'} (certified: {cert.certified})")  # fmt: skip
    print(f"  control steps with a rotor command clipped to [0, Ti,max]: {clipped} of {n}; RotorPy's rotor "
          f"limit k_eta w_max² = {k_eta * w_max**2:.4f} N against the file's {cfg.vehicle.rotor_thrust_max[0]} N")  # fmt: skip
    print(f"  wall {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
