"""The README's tuning figure: what limits the yaw axis, and what a motor lag costs.

    python3 -m quad_mrp_control.tools.analysis.tuning_figures --vehicles A.yaml B.yaml ...
        --lag-sweep LAG_DIR --out FIG.png

Left: the yaw condition (51c) of each tuned vehicle, its left side split into its terms
(``J3 Λω̇``: the feed-forward ``J R̃ᵀ ω̇d``, which at a large attitude error can point
along the body z axis, so the yaw actuator must cover the whole ‖ω̇d‖ bound;
``½|J2 − J1| Λω²``; ``ι3``), against the vehicle's yaw authority ``τψ,max``.
Right: the best tracking RMS among the certified candidates the tuner flew at each motor
time constant (the ``*.report.json`` files of ``LAG_DIR``, named ``lag_<ms>.report.json``),
beside Table 1's gains flown on the same vehicle (uncertified there).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ...core.config import load_config
from ...core.law.certifier import certify
from ...core.law.controller import InputError
from ...core.sim.closed_loop import simulate

# Table 1's controller section (config/paper_experiment.yaml: the paper's gains and readings)
TABLE1_KEYS = ("saturation", "k_p", "k_v", "k_zeta", "k_theta", "k_omega", "k_eps", "M_p", "M_v", "M_zeta",
               "M_theta", "M_omega", "M_eps", "delta", "attitude_integral", "c_eps", "lambda_ddot", "iota")  # fmt: skip


def yaw_terms(cfg) -> dict:
    """The terms of (51c) for ``cfg`` (N m) and the yaw authority."""
    cert = certify(cfg)
    lam = cert.lambdas
    J = np.asarray(cfg.vehicle.inertia, float)
    return {
        "feed_forward": float(J[2] * lam["Lambda_omega_dot"]),
        "gyroscopic": float(0.5 * abs(J[1] - J[0]) * lam["Lambda_omega"] ** 2),
        "iota": float(lam["iota"][2]),
        "limit": float(cfg.vehicle.torque_max[2]),
    }


def tracking_rms(cfg, after: float) -> float:
    """RMS of ‖p̃‖ after ``after`` s of the core closed loop (noise on), inf when lost."""
    try:
        log = simulate(cfg.with_(simulation={"initial_rpy_deg": [0.0, 0.0, 0.0]}))
    except InputError:  # the Supervisor gave the vehicle up
        return math.inf
    e = np.linalg.norm(log["p_err"], axis=1)[log["t"] >= after]
    return float(np.sqrt(np.mean(e**2))) if np.isfinite(e).all() else math.inf


def figure(vehicles: list, lag_dir: Path | None, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...scenario import find_config

    t1_ctrl = load_config(find_config("paper_experiment")).controller
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    data: dict = {"yaw": {}, "lag": []}
    names = []
    for i, path in enumerate(vehicles):
        cfg = load_config(path)
        t = yaw_terms(cfg)
        data["yaw"][cfg.name] = t
        names.append(cfg.name)
        base = 0.0
        for key, color, label in (("feed_forward", "C0", "J3 Λω̇ (feed-forward)"),
                                  ("gyroscopic", "C1", "½|J2−J1| Λω²"), ("iota", "C2", "ι3 (levels)")):  # fmt: skip
            share = t[key] / t["limit"]
            a.bar(i, share, bottom=base, color=color, label=label if i == 0 else None)
            base += share
        # Table 1's gains on the same vehicle, with the paper's readings (51c's left side)
        table1 = cfg.with_(controller={k: getattr(t1_ctrl, k) for k in TABLE1_KEYS})
        t1 = yaw_terms(table1)
        share1 = (t1["feed_forward"] + t1["gyroscopic"] + t1["iota"]) / t1["limit"]
        t["table1_share"] = share1
        a.text(i, 1.03, f"Table 1: {share1:.0f}×", ha="center", fontsize=8, color="0.3")
    a.axhline(1.0, color="k", ls="--", lw=1.0, label="τψ,max")
    a.set_ylim(0.0, 1.25)
    a.set_xticks(range(len(names)), names)
    a.set_ylabel("share of the yaw authority τψ,max")
    a.set_title("(a) the yaw condition (51c), tuned gains", loc="left")
    a.legend(fontsize=8, loc="lower center", framealpha=0.9)
    if lag_dir is not None:
        rows = []
        for rep in sorted(Path(lag_dir).glob("lag_*.report.json")):
            r = json.loads(rep.read_text())
            ms = float(rep.name.split("_")[1].split(".")[0])
            certified = [x["rms"] for x in r["records"] if x["certified"] and x.get("rms") is not None]
            tuned = min(certified) if certified else None  # the best tracking that certifies
            cfg = load_config(Path(r["config"]))
            table1 = tracking_rms(cfg, after=cfg.simulation.duration / 3.0)
            rows.append((ms, tuned, table1))
        rows.sort()
        data["lag"] = [{"lag_ms": ms, "tuned_rms_m": tu, "table1_rms_m": t1} for ms, tu, t1 in rows]
        if rows:
            ms = [r[0] for r in rows]
            b.plot(ms, [100 * r[1] if r[1] is not None else np.nan for r in rows], "o-", color="C3",
                   label="best tracking of the certified candidates")  # fmt: skip
            t1 = [100 * r[2] if math.isfinite(r[2]) else np.nan for r in rows]
            b.plot(ms, t1, "s--", color="0.4", label="Table 1 (uncertified on this vehicle)")
            for m, v in zip(ms, t1):
                if not math.isfinite(v):
                    b.annotate("lost", (m, b.get_ylim()[1] if b.get_ylim()[1] > 0 else 1.0), ha="center",
                               fontsize=8, color="0.4")  # fmt: skip
            b.set_yscale("log")
        b.set_xlabel("motor time constant τm [ms]")
        b.set_ylabel("tracking RMS after the transient [cm]")
        b.set_title("(b) what a motor lag costs", loc="left")
        b.grid(True, alpha=0.3)
        b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tuning_figures", description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", nargs="+", required=True, help="tuned parameter files")
    ap.add_argument("--lag-sweep", type=Path, help="directory of lag_<ms>.report.json files")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    data = figure(args.vehicles, args.lag_sweep, args.out)
    print(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
