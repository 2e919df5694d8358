"""The tuner (quad_mrp_control/tune.py, core/tuning.py): its input checks, its search
space, its batch of candidates and its output, on short searches."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from tune_fixtures import ROOMY

from quad_mrp_control.core import tuning
from quad_mrp_control.core.config import load_config, params_file_text
from quad_mrp_control.core.law.certifier import certify
from quad_mrp_control.tune import load_vehicle, main

pytestmark = pytest.mark.core  # plain values, no ROS

CONFIG = Path(__file__).resolve().parent.parent / "config"
EXPERIMENT = load_config(CONFIG / "paper_experiment.yaml")
# a vehicle with the authority to certify Table 1-like gains with the sound readings


def _write(tmp_path, cfg, name="vehicle.yaml", drop=()) -> Path:
    doc = yaml.safe_load(params_file_text(cfg))
    params = doc["/**"]["ros__parameters"]
    for dotted in drop:
        sec, _, key = dotted.partition(".")
        if key:
            params[sec].pop(key)
        else:
            params.pop(sec)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    return path


def test_a_vehicle_description_needs_no_controller_section(tmp_path):
    cfg = load_vehicle(_write(tmp_path, EXPERIMENT, drop=("controller",)))
    assert cfg.controller.k_theta == 12.0 and cfg.vehicle == EXPERIMENT.vehicle


@pytest.mark.parametrize(
    "change, key",
    [
        ({"vehicle": {"rotor_thrust_max": [1.0] * 4}}, "vehicle.rotor_thrust_max"),  # 4 N < m g = 4.5 N
        ({"vehicle": {"rotor_time_constant": -0.02}}, "vehicle.rotor_time_constant"),
        ({"drop": ("vehicle.mass",)}, "vehicle.mass"),
    ],
    ids=["cannot-hover", "negative-lag", "missing-mass"],
)
def test_bad_vehicle_input_exits_2_naming_the_key_and_writes_nothing(tmp_path, capsys, change, key):
    path = _write(tmp_path, EXPERIMENT, drop=change.get("drop", ()))
    if "vehicle" in change:
        doc = yaml.safe_load(path.read_text())
        doc["/**"]["ros__parameters"]["vehicle"].update(change["vehicle"])
        path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "tuned.yaml"
    assert main([str(path), "--out", str(out), "--generations", "1"]) == 2
    err = capsys.readouterr().err
    assert key in err and err.count("\n") == 1, err
    assert not any(tmp_path.glob("tuned*"))


def test_the_start_point_gives_back_the_start_configs_gains():
    c = tuning.candidate_config(EXPERIMENT, tuning.start_point(EXPERIMENT)).controller
    e = EXPERIMENT.controller
    for k in ("k_p", "k_v", "k_zeta", "M_p", "M_v", "M_zeta"):
        assert getattr(c, k) == pytest.approx(getattr(e, k), rel=1e-9), k
    for k in ("k_theta", "k_omega", "M_theta", "M_omega", "M_eps"):
        assert getattr(c, k)[2] == pytest.approx(getattr(e, k), rel=1e-9), k  # yaw: its own
        # roll and pitch share ωn, ζ and the level's fraction of τmax: their mean is the start's
        rp = np.asarray(getattr(c, k)[:2])
        assert rp.min() <= getattr(e, k) * (1 + 1e-9) and rp.max() >= getattr(e, k) * (1 - 1e-9), k


def test_candidates_flown_in_one_batch_score_as_each_flown_alone():
    rng = np.random.default_rng(1)
    x0 = tuning.start_point(ROOMY)
    cands = [
        tuning.candidate_config(ROOMY, np.clip(x0 + rng.normal(scale=0.04, size=x0.size), 0, 1))
        for _ in range(3)
    ]
    together = tuning.evaluate_many(ROOMY, cands, 3.0, seed=2, physics_rate=200.0)
    for c, e in zip(cands, together):
        alone = tuning.evaluate(c, 3.0, seed=2, physics_rate=200.0)
        assert e.certified == alone.certified and e.failing == alone.failing
        assert e.score == pytest.approx(alone.score, rel=1e-9, abs=1e-12)


def _search(tmp_path, name, *extra):
    path = _write(tmp_path, ROOMY)
    out = tmp_path / name / "tuned.yaml"
    rc = main([str(path), "--out", str(out), "--generations", "2", "--popsize", "4", "--duration", "3",
               "--seed", "5", *extra])  # fmt: skip
    return rc, out


def test_a_short_search_writes_a_certified_file_a_report_and_a_figure_and_repeats(tmp_path):
    rc, out = _search(tmp_path, "a")
    assert rc == 0
    tuned = load_config(out)
    cert = certify(tuned)
    assert cert.certified, [c.name for c in cert.failing]
    assert tuned.controller.iota == "sound" and tuned.controller.lambda_ddot == "complete"
    assert tuned.vehicle == ROOMY.vehicle and tuned.trajectory == ROOMY.trajectory
    head = out.read_text().splitlines()[0]
    assert head.startswith("# tuned by quad_mrp_control.tune")
    report = json.loads(out.with_suffix(".report.json").read_text())
    assert report["candidates"] == 8 and report["certified"] >= 1
    assert report["chosen"]["certified"] and math.isfinite(report["chosen"]["final"]["rms"])
    assert out.with_suffix(".report.png").stat().st_size > 10_000
    rc2, out2 = _search(tmp_path, "b")  # the same seed and generations: the same search
    assert rc2 == 0 and out2.read_text().split("\n", 1)[1].replace("b/", "a/") == out.read_text().split(
        "\n", 1
    )[1].replace("b/", "a/")
    again = json.loads(out2.with_suffix(".report.json").read_text())
    assert [r["score"] for r in again["records"]] == [r["score"] for r in report["records"]]


def test_a_vehicle_nothing_certifies_on_is_told_which_conditions_bind(tmp_path, capsys):
    weak = ROOMY.with_(vehicle={"torque_max": [0.02, 0.02, 0.01], "yaw_coefficients": [0.005] * 4})
    path = _write(tmp_path, weak)
    out = tmp_path / "tuned.yaml"
    rc = main([str(path), "--out", str(out), "--generations", "1", "--popsize", "4", "--duration", "2"])
    err = capsys.readouterr().err
    assert rc == 1 and "no candidate certified" in err and "51" in err, err
    assert not out.exists()
    report = json.loads(out.with_suffix(".report.json").read_text())
    assert report["chosen"] is None and report["binding"]["failing_counts"]


def _rec(gen, index, score, certified=True, u=None):
    return {"generation": gen, "index": index, "u": u or [0.5] * len(tuning.SPACE), "score": score,
            "certified": certified}  # fmt: skip


def test_a_reports_generations_replay_in_the_order_they_were_asked():
    records = [_rec(0, 1, None, False), _rec(0, 0, 3.0), _rec(1, 0, 1500.0, False), _rec(1, 1, 2.0)]
    gens = tuning.generations_of(records)
    assert len(gens) == 2 and [s for _, s in gens] == [[3.0, tuning.REFUSED_SCORE], [1500.0, 2.0]]
    assert gens[0][0].shape == (2, len(tuning.SPACE))
    with pytest.raises(ValueError, match="generation 1: not whole"):
        tuning.generations_of([_rec(0, 0, 1.0), _rec(1, 1, 1.0)])
    with pytest.raises(ValueError, match="candidate 0 given twice"):
        tuning.generations_of([_rec(0, 0, 1.0), _rec(0, 0, 2.0)])
    with pytest.raises(ValueError, match="points of 3 coordinates"):
        tuning.generations_of([_rec(0, 0, 1.0, u=[0.1, 0.2, 0.3])])


def test_the_best_of_a_report_is_its_least_certified_score_the_earliest_of_equals():
    records = [_rec(1, 0, 2.0), _rec(0, 1, 2.0), _rec(0, 0, 0.5, certified=False), _rec(0, 2, 7.0)]
    assert tuning.best_of(records) is records[1]  # generation 0 before generation 1
    assert tuning.best_of([_rec(0, 0, 1.0, certified=False)]) is None


def test_a_report_resumes_only_with_its_own_settings():
    settings = {"seed": 5, "popsize": 4, "duration": 2.0, "config_sha256": "ab", "space": list(tuning.NAMES)}
    report = {"resume": dict(settings), "records": [_rec(0, 0, 1.0), _rec(0, 1, 2.0)]}
    assert tuning.resume_problem(report, settings) is None
    assert tuning.resume_problem(report, {**settings, "seed": 0}) == "it searched with --seed 5, not 0"
    assert "config file has changed" in tuning.resume_problem(report, {**settings, "config_sha256": "cd"})
    assert "search space" in tuning.resume_problem(report, {**settings, "space": ["k_p"]})
    assert "not a tune report" in tuning.resume_problem({"records": []}, settings)
    broken = {**report, "records": [_rec(0, 1, 1.0)]}
    assert "do not replay (generation 0: not whole" in tuning.resume_problem(broken, settings)


def test_a_resume_that_cannot_continue_exits_2_with_one_line(tmp_path, capsys):
    path = _write(tmp_path, ROOMY)
    out = tmp_path / "tuned.yaml"
    assert main([str(path), "--out", str(out), "--resume", str(tmp_path / "none.json")]) == 2
    assert "cannot be read (No such file or directory)" in capsys.readouterr().err
    report = tmp_path / "r.json"
    report.write_text(json.dumps({"config": str(path), "resume": {"seed": 5, "popsize": 4, "duration": 2.0,
                      "config_sha256": "0" * 64, "space": list(tuning.NAMES)}, "records": []}))  # fmt: skip
    assert main(["--resume", str(report), "--out", str(out), "--seed", "6"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "it searched with --seed 5, not 6" in err, err
    assert main(["--resume", str(report), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "config file has changed" in err, err
    assert not out.exists()


def _plant_section(cfg, p) -> dict:
    v = cfg.vehicle
    return {
        "mass_factor": p.mass / v.mass,
        "inertia_factor": tuple(j / j0 for j, j0 in zip(p.inertia, v.inertia)),
        "rotor_time_constant_factor": p.rotor_time_constant / v.rotor_time_constant,
        "parasitic_drag": p.parasitic_drag,
        "rotor_drag": p.rotor_drag,
        "wind": p.wind,
        "gust_intensity": p.gust_intensity,
        "gust_seed": p.gust_seed,
    }


def test_a_candidate_is_scored_on_the_family_at_twice_the_latency():
    """The ensemble: plants inside the declaration flown from the reference and upside down
    with twice the rig's latency; the worst member's RMS is the scalar loop's of that
    plant, and it, the worst final error from upside down and the members lost add to
    the score."""
    from quad_mrp_control.core import make_trajectory
    from quad_mrp_control.core.law.rotation import rot_to_euler_zyx
    from quad_mrp_control.core.sim.closed_loop import simulate

    declared = {"mass_uncertainty": 0.04, "inertia_uncertainty": 0.1, "parasitic_drag_max": (0.01, 0.01, 0.02),
                "wind_max": 0.3}  # fmt: skip
    base = ROOMY.with_(
        vehicle=declared,
        controller={"attitude_integral": "mrp", "c_eps": 0.5, "min_phase_margin": 20.0, "M_zeta": 0.7},
        simulation={"odom_latency": 0.01},
    )
    cfg = tuning.sound(tuning.candidate_config(base, tuning.start_point(base)))
    duration = 3.0
    ev = tuning.evaluate(cfg, duration, seed=2, physics_rate=200.0)
    assert (
        ev.certified and 0 <= ev.ensemble_lost <= 2 * tuning.ENSEMBLE_PLANTS
    )  # 3 s: not back from upside down
    assert ev.ensemble_rms_max >= ev.ensemble_rms_median > 0
    rest = (
        tuning.distance_cost(ev.rms)
        + tuning.RECOVERY_WEIGHT * min(ev.t_recover, duration)
        + tuning.distance_cost(ev.final_flipped)
        + tuning.distance_cost(ev.worst_final)
        + tuning.LOST * ev.lost
    )
    family = (
        tuning.distance_cost(ev.ensemble_rms_max)
        + tuning.distance_cost(ev.ensemble_flipped_worst)
        + tuning.LOST * ev.ensemble_lost
    )
    assert ev.score == pytest.approx(rest + family, rel=1e-12)
    assert math.isfinite(ev.ensemble_flipped_worst) and ev.ensemble_flipped_worst > 0
    # each member is the scalar loop of its plant, from the reference, twice as late
    late = tuning.late_rig(cfg)
    assert late.simulation.odom_latency == 2 * cfg.simulation.odom_latency > 0
    r0 = make_trajectory(cfg).sample(0.0)
    ref = tuning.starts(cfg, 2)[0]
    sim = {"initial_position": tuple(r0.position), "initial_velocity": tuple(r0.velocity),
           "initial_rpy_deg": tuple(np.degrees(rot_to_euler_zyx(r0.rotation))), "seed": int(ref.seed),
           "initial_angular_velocity": (0.0, 0.0, 0.0), "physics_rate": 200.0,
           "force_disturbance": (0.0, 0.0, 0.0), "torque_disturbance": (0.0, 0.0, 0.0)}  # fmt: skip
    rms = []
    for p in tuning.ensemble_plants(cfg, 2):
        log = simulate(late.with_(simulation=sim, plant=_plant_section(cfg, p)), duration=duration)
        after = log["t"] >= duration / 3.0
        rms.append(math.sqrt(np.mean(np.sum(log["p_err"][after] ** 2, axis=1))))
    assert ev.ensemble_rms_max == pytest.approx(max(rms), rel=1e-5)
    assert ev.ensemble_rms_median == pytest.approx(float(np.median(rms)), rel=1e-5)
