"""Bounds certifier command line.

    python3 -m quad_mrp_control.certify CONFIG [--json] [--lambda-ddot printed|complete]

Prints every condition with both sides (a table for a person, or JSON for a
program), the margins of the loops linearised about hover (gain, phase, delay
margin and crossover: ``core/law/margins.py``) and the thrust (40) and torque
(60) bounds the law guarantees.
A file is certified only under the readings that are bounds (``lambda_ddot: complete``,
``iota: sound``, the defaults; the allocation of the wrench included). A file that declares
the paper's printed readings is evaluated under them, with the sound reading printed beside
it: "paper's reading: holds; sound reading: refused by …" (docs/certifier.md).
Exit status: 0 certified, 1 not certified (the file's own reading fails), 2 bad config,
3 the paper's reading holds but the sound reading refuses the file (no proof).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .core.config import ConfigError, load_config
from .core.law.certifier import certify, least_thrust
from .core.law.robust import mass_headroom


def format_table(cert, cfg) -> str:
    lines = [
        f"config: {cfg.name}   (reading: {cert.reading}; Λü {cert.lambda_ddot}, ι {cert.iota})",
        "",
    ]
    w = max(len(c.name) for c in cert.conditions)
    lines.append(f"{'condition':<{w}}  {'lhs':>12}    {'rhs':>12}  holds  meaning")
    for c in cert.conditions:
        lines.append(
            f"{c.name:<{w}}  {c.lhs:12.5g} {c.relation:>2} {c.rhs:12.5g}  "
            f"{'yes' if c.holds else 'NO ':<5}  {c.description}"
        )
    lines += margins_table(cert, cfg)
    lam = cert.lambdas
    env = cert.envelope
    lines += [
        "",
        "envelope: " + ", ".join(f"{k}={v:.5g}" for k, v in env.as_dict().items()),
        f"Lemma 5: Λu̇={lam['Lambda_u_dot']:.4g} 1/s, Λü={lam['Lambda_u_ddot']:.4g} 1/s², "
        f"Λω={lam['Lambda_omega']:.4g} rad/s, Λω̇={lam['Lambda_omega_dot']:.4g} rad/s², "
        "ι=(" + ", ".join(f"{x:.4g}" for x in lam["iota"]) + f") N m ({cert.iota})",
        f"thrust bound ({'40' if cert.reading == 'paper' else 'thrust_box'}): T < {cert.thrust_max:.4f} N   "
        f"(actuator limit {cfg.vehicle.thrust_max} N)",
        "torque bounds (60): |τ| <= ("
        + ", ".join(f"{x:.4f}" for x in cert.torque_max)
        + f") N m   (actuator limits {tuple(cfg.vehicle.torque_max)} N m)",
        f"least thrust: controller.thrust_min = {cfg.controller.thrust_min:.4g} N; the torques (60) of the "
        f"sound reading allocate with every rotor >= 0 from {least_thrust(cfg):.4g} N",
        f"mass headroom: the thrust margin allows a mass uncertainty of at most ±{100 * mass_headroom(cfg):.1f} % "
        f"(declared ±{100 * cfg.vehicle.mass_uncertainty:g} %; robust_zeta, 22b and the thrust the law can "
        "command, whatever the gains, with no torque)",
    ]
    if cert.reading == "paper" and cert.sound_failing:
        lines += ["", "the sound reading (lambda_ddot complete, iota sound, the allocation) refuses:"]
        lines += [
            f"  {c.name:<{w}}  {c.lhs:12.5g} {c.relation:>2} {c.rhs:12.5g}  {c.description}"
            for c in cert.sound_failing
        ]
    lines += ["", cert.verdict]
    return "\n".join(lines)


def margins_table(cert, cfg) -> list[str]:
    """The loop margins of the certificate (``core/law/margins.py``): one line per loop."""
    if not cert.margins:
        return []
    s, v = cfg.simulation, cfg.vehicle
    lines = [
        "",
        f"loop margins (linearised about hover; τm {v.rotor_time_constant * 1e3:g} ms, latency "
        f"{s.odom_latency * 1e3:g} ms, {s.control_rate:g} Hz):",
        f"  {'loop':<11} {'GM':>8} {'PM deg':>8} {'DM ms':>8} {'ωc rad/s':>9}",
    ]
    drift = []
    for name, m in cert.margins.items():
        if not m.stable and math.isnan(m.spectral_radius):
            lines.append(f"  {name:<11} not evaluated: the latency is longer than the margins evaluate")
        elif not m.stable:
            lines.append(f"  {name:<11} UNSTABLE in closed loop (largest |z| = {m.spectral_radius:.5g})")
        else:
            lines.append(
                f"  {name:<11} {m.gain_margin:8.3g} {m.phase_margin_deg:8.1f} "
                f"{m.delay_margin_s * 1e3:8.1f} {m.crossover_rad_s:9.3g}"
            )
        if m.drift_rate_per_s > 1e-9:  # nan compares False
            drift.append(f"{name} {m.drift_rate_per_s:.3g}/s")
    if drift:
        lines.append(
            "  the ϵ̃ memory mode (integral of ω̃) grows in the linear model until σϵ saturates "
            "(set aside; docs/certifier.md, the rate integral's drift): " + ", ".join(drift)
        )
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="certify", description=__doc__.split("\n\n")[0])
    ap.add_argument("config", help="ROS 2 parameter YAML file (config/*.yaml)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument(
        "--lambda-ddot",
        choices=("printed", "complete"),
        default=None,
        help="reading of Lemma 5's Λü (default: the config's controller.lambda_ddot)",
    )
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config)
    except ConfigError as e:
        # one line; it names the file (the value of a '<file>' error, else "[in FILE]")
        print(f"certify: bad config: {e}", file=sys.stderr)
        return 2
    cert = certify(cfg, args.lambda_ddot)
    if args.json:
        d = cert.as_dict()
        d["least_thrust"], d["mass_headroom"] = least_thrust(cfg), mass_headroom(cfg)
        print(json.dumps(d, indent=2))
    else:
        print(format_table(cert, cfg))
    return exit_status(cert)


def exit_status(cert) -> int:
    """0 certified, 3 the paper's reading holds (not certified), 1 otherwise."""
    if cert.certified:
        return 0
    return 3 if cert.reading == "paper" and cert.holds else 1


if __name__ == "__main__":
    sys.exit(main())
