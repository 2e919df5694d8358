"""The batch engine in closed loop (quad_mrp_control/core/batch/closed_loop.py) against the
scalar closed loop it must equal: 16 vehicles, 10 s of paper_sim, noise off and on from the
same per-run seeds, within 1e-6 m and 1e-6 in ϑ̃ at every step."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIG_DIR

from quad_mrp_control.core import load_config
from quad_mrp_control.core.batch.campaign import initial_condition
from quad_mrp_control.core.batch.closed_loop import simulate_batch, start_of_campaign, start_of_configs
from quad_mrp_control.core.sim.closed_loop import simulate

pytestmark = pytest.mark.batch  # the batch engine against the scalar core: plain values, no ROS

BASE = load_config(CONFIG_DIR / "paper_sim.yaml").with_(simulation={"flip_times": []})  # no flips in a batch


def _configs(noise: bool, n: int = 8, seed: int = 0):
    """Vehicles from everywhere: any attitude (the first upside down), rates to 3 rad/s,
    1 m around the paper's start, disturbances up to the config's, their own noise seeds."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        rpy = [-179.0, 0.0, 100.0] if i == 0 else list(rng.uniform(-180.0, 180.0, 3))
        out.append(BASE.with_(simulation={
            "noise": noise, "seed": 1000 + i, "initial_rpy_deg": rpy,
            "initial_angular_velocity": list(rng.uniform(-3.0, 3.0, 3)),
            "initial_position": list(np.add(BASE.simulation.initial_position, rng.uniform(-1.0, 1.0, 3))),
            "force_disturbance": list(rng.uniform(-1.0, 1.0) * np.asarray(BASE.simulation.force_disturbance)),
        }))  # fmt: skip
    return out


@pytest.mark.parametrize("noise", [False, True])
def test_sixteen_vehicles_fly_as_the_scalar_closed_loop_flies_each(noise):
    cfgs = _configs(noise)
    batch = simulate_batch(cfgs[0], start_of_configs(cfgs), duration=10.0)
    for i, cfg in enumerate(cfgs):
        one = simulate(cfg, duration=10.0)
        assert np.max(np.abs(one["p"] - batch["p"][:, i])) < 1e-6, i
        assert np.max(np.abs(one["theta_err"] - batch["theta_err"][:, i])) < 1e-6, i
        np.testing.assert_allclose(batch["thrust"][:, i], one["thrust"], rtol=1e-9, atol=1e-9)
        assert np.array_equal(batch["jumps"][:, i], one["jumps"]) and np.array_equal(
            batch["mrp_set"][:, i], one["mrp_set"]
        )
    th = np.linalg.norm(batch["theta_err"][:, 0], axis=1)  # the upside-down start recovers
    assert th[0] > 0.8 and th[-1] < 0.05, (th[0], th[-1])  # 0.83 (179° from the start's Rd), 0.025


def test_a_campaign_start_is_on_the_reference_displaced_and_turned_by_the_run():
    ics = [initial_condition(s, BASE, disturbances=True) for s in range(5)]
    start = start_of_campaign(BASE, ics)
    from quad_mrp_control.core import make_trajectory

    r0 = make_trajectory(BASE).sample(0.0)
    for i, ic in enumerate(ics):
        np.testing.assert_allclose(start.p[i] - r0.position, ic.offset, atol=1e-15)
        np.testing.assert_allclose(r0.rotation.T @ start.R[i], ic.attitude_error, atol=1e-14)
        assert start.seeds[i] == ic.seed and np.array_equal(start.w[i], ic.rate)
    log = simulate_batch(BASE, start, duration=0.5)
    assert log["p"].shape == (51, 5, 3) and np.isfinite(log["torque"]).all()


@pytest.mark.parametrize(
    "odom_rate, latency, noise, waiting",
    [(0.0, 0.03, True, 3), (360.0, 0.01, False, 1), (360.0, 0.01, True, 1), (360.0, 0.0125, True, 2)],
)
def test_with_a_measurement_latency_the_batch_flies_as_the_scalar_loop_does(
    odom_rate, latency, noise, waiting
):
    """simulation.odom_latency 30 ms: both loops hold the rotors for 3 steps, then fly each
    measurement 3 steps late, stamped when taken (the reference at its stamp). With a 360 Hz
    rig (simulation.odom_rate) at the 100 Hz control: measured at the physics ticks inside
    the control steps, the newest arrived flown, 10 ms or 12.5 ms late (not whole control
    periods: the config's rule bypassed; the core does not need it)."""
    cfgs = [
        replace(c, simulation=replace(c.simulation, odom_rate=odom_rate, odom_latency=latency))
        for c in _configs(noise=noise, n=4, seed=5)
    ]
    log = simulate_batch(cfgs[0], start_of_configs(cfgs), duration=4.0)
    for i, cfg in enumerate(cfgs):
        ref = simulate(cfg, 4.0)
        np.testing.assert_allclose(log["p"][:, i], ref["p"], atol=1e-9)
        np.testing.assert_allclose(log["theta_err"][:, i], ref["theta_err"], atol=1e-9)
        np.testing.assert_allclose(log["att_err_angle"][:, i], ref["att_err_angle"], atol=1e-9)
        np.testing.assert_allclose(log["rotors"][:, i], ref["rotors"], atol=1e-9)
        assert (ref["mode"][:waiting] == 1).all() and ref["mode"][waiting] == 0


def test_each_vehicle_flies_its_own_plant_as_the_scalar_loop_flies_that_config():
    """A plant per vehicle (mass, inertia, centre of mass, rotors, drag, wind): vehicle i
    of the batch is the scalar loop of the config with plant i, the law's model the same."""
    from quad_mrp_control.core.sim.plant import Plant

    plants = [
        {},
        {"mass_factor": 1.1, "inertia_factor": (1.2, 0.9, 1.3), "com_offset": (0.005, -0.004, 0.0)},
        {"rotor_thrust_factor": (0.95, 1.0, 1.02, 0.98), "rotor_time_constant_factor": 1.5},
        {"parasitic_drag": (0.01, 0.01, 0.02), "rotor_drag": 0.005, "wind": (1.0, 0.5, 0.0),
         "gust_intensity": (0.4, 0.4, 0.1), "gust_seed": 9},
    ]  # fmt: skip
    cfgs = [c.with_(plant=p) for c, p in zip(_configs(True, n=len(plants), seed=3), plants)]
    batch = simulate_batch(cfgs[0], start_of_configs(cfgs), duration=5.0, plants=[Plant.of(c) for c in cfgs])
    for i, cfg in enumerate(cfgs):
        one = simulate(cfg, duration=5.0)
        assert np.max(np.abs(one["p"] - batch["p"][:, i])) < 1e-6, i
        assert np.max(np.abs(one["theta_err"] - batch["theta_err"][:, i])) < 1e-6, i
    # the plants differ: the same starts would not fly the same
    model = simulate(cfgs[1].with_(plant={"mass_factor": 1.0}), duration=5.0)
    assert np.max(np.abs(batch["p"][:, 1] - model["p"])) > 1e-3
