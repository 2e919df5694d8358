"""Plants drawn inside a vehicle's declared uncertainty, flown on the batch engine
(core/batch/ensemble.py), and the ensemble command line (quad_mrp_control/ensemble.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control import ensemble as cli
from quad_mrp_control.core import load_config
from quad_mrp_control.core.batch.ensemble import GUST_FRACTION, draw_plants, fly_ensemble, summary
from quad_mrp_control.core.sim.closed_loop import simulate
from quad_mrp_control.core.sim.plant import Plant

ROOT = Path(__file__).resolve().parents[1]
HOVER = load_config(ROOT / "config" / "hover.yaml")


@settings(max_examples=30, deadline=None)
@given(
    u=st.floats(0.0, 0.4),
    uj=st.floats(0.0, 0.4),
    cd=st.tuples(*[st.floats(0.0, 0.1)] * 3),
    kr=st.floats(0.0, 0.01),
    wind=st.floats(0.0, 5.0),
    spread=st.floats(0.0, 0.9),
    seed=st.integers(0, 1000),
)
def test_every_plant_lies_inside_the_declaration(u, uj, cd, kr, wind, spread, seed):
    cfg = HOVER.with_(
        vehicle={
            "mass_uncertainty": u,
            "inertia_uncertainty": uj,
            "parasitic_drag_max": cd,
            "rotor_drag_max": kr,
            "wind_max": wind,
        }
    )
    v, base = cfg.vehicle, Plant.of(cfg)
    plants = draw_plants(cfg, 20, seed, spread)
    for p in plants:
        assert v.mass * (1 - u) <= p.mass <= v.mass * (1 + u)
        for j, j0 in zip(p.inertia, v.inertia):
            assert j0 * (1 - uj) <= j <= j0 * (1 + uj)
        assert all(0 <= c <= m for c, m in zip(p.parasitic_drag, cd)) and 0 <= p.rotor_drag <= kr
        t = p.rotor_time_constant / base.rotor_time_constant
        assert 1 - spread <= t <= 1 + spread
        speed = math.hypot(*p.wind)
        assert speed + 3 * max(p.gust_intensity) <= wind * (1 + 1e-12) + 1e-15
        assert max(p.gust_intensity) <= GUST_FRACTION * wind + 1e-15
        np.testing.assert_array_equal(p.matrix, base.matrix)  # rotors and geometry as the model's
    again = draw_plants(cfg, 20, seed, spread)
    assert [p.mass for p in again] == [p.mass for p in plants]  # the seed repeats the draws


def test_nothing_declared_leaves_only_the_motor_lag_to_vary():
    plants = draw_plants(HOVER, 5, seed=1, lag_spread=0.0)
    base = Plant.of(HOVER)
    for p in plants:
        assert p.mass == base.mass and p.inertia == base.inertia and not p.aero
        assert p.rotor_time_constant == base.rotor_time_constant


def test_each_member_flies_as_the_scalar_loop_of_its_plant():
    cfg = HOVER.with_(
        vehicle={"mass_uncertainty": 0.1, "inertia_uncertainty": 0.1, "parasitic_drag_max": (0.02, 0.02, 0.04),
                 "wind_max": 2.0},
    )  # fmt: skip
    plants = draw_plants(cfg, 3, seed=4)
    result = fly_ensemble(cfg, plants, duration=6.0, window=3.0)
    keys = ("mass_factor", "inertia_factor", "parasitic_drag", "wind", "gust_intensity", "gust_seed")
    for i, p in enumerate(plants):
        one_cfg = cfg.with_(
            simulation={"seed": cfg.simulation.seed + i},
            plant=dict(
                zip(
                    keys,
                    (
                        p.mass / cfg.vehicle.mass,
                        tuple(j / j0 for j, j0 in zip(p.inertia, cfg.vehicle.inertia)),
                        p.parasitic_drag,
                        p.wind,
                        p.gust_intensity,
                        p.gust_seed,
                    ),
                ),
                rotor_time_constant_factor=p.rotor_time_constant / cfg.vehicle.rotor_time_constant,
            ),
        )
        log = simulate(one_cfg, duration=6.0)
        last = log["t"] >= 3.0 - 1e-9
        rms = math.sqrt(np.mean(np.sum(log["p_err"][last] ** 2, axis=1)))
        assert result["rms"][i] == pytest.approx(rms, rel=1e-6, abs=1e-9)
    assert not result["lost"].any() and result["thrust_bound"] > 0


def _result(rms, lost=None, thrust=None, torque=None, clipped=None):
    n = len(rms)
    return {
        "rms": np.asarray(rms, float),
        "lost": np.zeros(n, bool) if lost is None else np.asarray(lost),
        "thrust_max": np.ones(n) if thrust is None else np.asarray(thrust, float),
        "torque_max": np.zeros((n, 3)) if torque is None else np.asarray(torque, float),
        "clipped_steps": np.zeros(n, int) if clipped is None else np.asarray(clipped),
        "thrust_bound": 2.0,
        "torque_bound": (0.1, 0.1, 0.1),
    }


def test_the_summary_meets_only_with_every_criterion():
    assert summary(_result([0.01] * 20))["meets"]
    assert not summary(_result([0.01] * 18 + [0.2] * 2))["meets"]  # p95 over 5 cm
    assert not summary(_result([0.01] * 20, lost=[True] + [False] * 19))["meets"]
    assert not summary(_result([0.01] * 20, thrust=[2.5] + [1.0] * 19))["meets"]
    assert not summary(_result([0.01] * 20, torque=[[0, 0.2, 0]] + [[0, 0, 0]] * 19))["meets"]
    s = summary(_result([0.01] * 20, clipped=[3] + [0] * 19))
    assert not s["meets"] and s["clipped_plants"] == 1
    s = summary(_result([0.01, 5.0], lost=[False, True]))
    assert s["rms_max_m"] == pytest.approx(0.01) and s["lost"] == 1  # the lost are not in the RMS


def test_the_command_line_writes_its_figures_and_exits_by_the_criterion(tmp_path, capsys):
    args = [str(ROOT / "config" / "hover.yaml"), "--plants", "3", "--duration", "6", "--window", "3"]
    assert cli.main(args + ["--out", str(tmp_path / "a")]) == 0
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["plants"] == 3 and s["meets"] and s["latency_s"] == 0.0
    rows = (tmp_path / "a" / "plants.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("plant,mass,")
    out = capsys.readouterr().out
    assert "tracking RMS over the last 3 s" in out and "meets" in out
    assert cli.main(args + ["--rms-max", "1e-6"]) == 1


@pytest.mark.parametrize(
    "extra, says",
    [
        (["--plants", "0"], "--plants must be >= 1"),
        (["--latency", "0.015"], "simulation.odom_latency"),
        (["--lag-spread", "1.0"], "--lag-spread"),
        (["--window", "20"], "must be > --window"),
    ],
)
def test_bad_arguments_exit_2_naming_them(extra, says, capsys):
    assert cli.main([str(ROOT / "config" / "hover.yaml"), *extra]) == 2
    assert says in capsys.readouterr().err
