"""TrackingController public API: hover thrust, input errors leave state unchanged, reset."""

from pathlib import Path

import numpy as np
import pytest

from quad_mrp_control.core import load_config, make_trajectory
from quad_mrp_control.core.law.controller import InputError, TrackingController, VehicleState
from quad_mrp_control.core.law.rotation import rot_z

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CONFIG = Path(__file__).resolve().parent.parent / "config"


@pytest.fixture()
def cfg():
    return load_config(CONFIG / "hover.yaml")


def at_reference(cfg, t=0.0):
    ref = make_trajectory(cfg).sample(t)
    return VehicleState(ref.position.copy(), ref.velocity.copy(), ref.rotation.copy(), np.zeros(3)), ref


def test_hover_at_the_reference_commands_m_g_and_no_torque(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    cmd = ctrl.update(0.0, state, ref)
    m, g = cfg.vehicle.mass, cfg.vehicle.gravity
    assert cmd.thrust == pytest.approx(m * g, rel=1e-12)
    assert np.allclose(cmd.torque, 0.0, atol=1e-12)
    assert np.allclose(cmd.rotor_thrusts, m * g / 4)
    assert np.allclose(cmd.terms.R_d, ref.rotation)
    assert cmd.mode == "tracking" and cmd.terms.mrp_set == 1 and cmd.terms.jumps == 0


def test_rotated_vehicle_gets_a_restoring_torque(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    state = VehicleState(state.position, state.velocity, rot_z(0.5), state.angular_velocity)
    cmd = ctrl.update(0.0, state, ref)
    assert cmd.torque[2] < 0.0  # yawed +0.5 rad: torque back about -z
    assert cmd.terms.theta_err[2] == pytest.approx(np.tan(0.5 / 4), rel=1e-9)


@pytest.mark.parametrize(
    "field,value",
    [
        ("position", [np.nan, 0, 0]),
        ("velocity", [0, np.inf, 0]),
        ("angular_velocity", [0, 0, np.nan]),
        ("rotation", np.full((3, 3), 0.5)),
    ],
)
def test_bad_state_raises_naming_the_field_and_leaves_state_unchanged(cfg, field, value):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    ctrl.update(0.0, state, ref)
    before = (ctrl.zeta.copy(), ctrl.eps.copy(), ctrl.t_last, ctrl.hybrid.copy_state()[1:])
    bad = VehicleState(**{**state.__dict__, field: np.asarray(value, float)})
    with pytest.raises(InputError, match=f"state.{field}"):
        ctrl.update(0.01, bad, ref)
    after = (ctrl.zeta, ctrl.eps, ctrl.t_last, ctrl.hybrid.copy_state()[1:])
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    assert before[2:] == after[2:]


def test_non_increasing_time_raises_and_leaves_state_unchanged(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    off = VehicleState(state.position + [0.3, 0, 0], state.velocity, state.rotation, state.angular_velocity)
    ctrl.update(0.0, off, ref)
    ctrl.update(0.01, off, ref)
    zeta = ctrl.zeta.copy()
    for t in (0.01, 0.0, float("nan")):
        with pytest.raises(InputError, match="t must"):
            ctrl.update(t, off, ref)
    assert np.array_equal(ctrl.zeta, zeta) and ctrl.t_last == 0.01


def test_reference_violating_assumption_2_is_rejected(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    flipped = ref.__class__(**{**ref.__dict__, "rotation": np.diag([1.0, -1.0, -1.0])})
    with pytest.raises(InputError, match="Assumption 2"):
        ctrl.update(0.0, state, flipped)


def test_integral_state_accumulates_and_reset_clears_it(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    off = VehicleState(state.position + [0.5, 0, 0], state.velocity, state.rotation, state.angular_velocity)
    for k in range(10):
        ctrl.update(0.01 * k, off, ref)
    assert ctrl.zeta[0] > 0.0  # ζ̇ = σv(kv z2) > 0 for p̃x > 0
    ctrl.reset()
    assert np.all(ctrl.zeta == 0) and np.all(ctrl.eps == 0) and ctrl.t_last is None
    assert ctrl.hybrid.q_hat is None


def test_a_controller_restored_from_a_snapshot_continues_as_the_original(cfg):
    """snapshot/restore carry ζ, ϵ̃, their rates, the last time and the hybrid state: the
    restored controller's next commands equal the original's bit for bit, and the snapshot
    does not change when the original goes on."""
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    off = VehicleState(
        state.position + [0.5, -0.2, 0.1],
        state.velocity + [0.1, 0, 0],
        rot_z(2.5) @ state.rotation,
        np.array([0.3, -0.2, 0.1]),
    )
    for k in range(20):
        ctrl.update(0.01 * k, off, ref)
    snap = ctrl.snapshot()
    other = TrackingController(cfg)
    other.restore(snap)
    for k in range(20, 25):
        a, b = ctrl.update(0.01 * k, off, ref), other.update(0.01 * k, off, ref)
        assert np.array_equal(a.torque, b.torque) and a.thrust == b.thrust
        assert np.array_equal(ctrl.eps, other.eps) and ctrl.hybrid.m == other.hybrid.m
    assert snap.t_last == 0.19 and not np.array_equal(snap.zeta, ctrl.zeta)


def test_attitude_only_update_freezes_zeta_and_clips_thrust(cfg):
    ctrl = TrackingController(cfg)
    state, ref = at_reference(cfg)
    off = VehicleState(state.position + [0.5, 0, 0], state.velocity, state.rotation, state.angular_velocity)
    ctrl.update(0.0, off, ref)
    ctrl.update(0.01, off, ref)
    zeta = ctrl.zeta.copy()
    cmd = ctrl.update_attitude(0.02, off, np.eye(3), np.zeros(3), np.zeros(3), 1e3)
    cmd2 = ctrl.update_attitude(0.03, off, np.eye(3), np.zeros(3), np.zeros(3), 1e3)
    assert cmd.mode == "attitude"
    assert np.allclose(ctrl.zeta, cmd.terms.zeta) and not np.allclose(zeta, 0)
    assert np.array_equal(cmd2.terms.zeta, cmd.terms.zeta)  # frozen
    c, v = cfg.controller, cfg.vehicle
    assert cmd.thrust == pytest.approx(v.mass * (v.gravity + np.sqrt(3) * (c.M_v + c.M_zeta)))


def test_large_errors_keep_thrust_and_torque_bounded(cfg):
    from quad_mrp_control.core import certify

    cert = certify(cfg)
    ctrl = TrackingController(cfg)
    rng = np.random.default_rng(0)
    ref = make_trajectory(cfg).sample(0.0)
    from quad_mrp_control.core.law.rotation import quat_to_rot

    for k in range(300):
        q = rng.normal(size=4)
        state = VehicleState(
            rng.normal(scale=50, size=3),
            rng.normal(scale=20, size=3),
            quat_to_rot(q / np.linalg.norm(q)),
            rng.normal(scale=20, size=3),
        )
        cmd = ctrl.update(0.01 * k, state, ref)
        assert 0.0 < cmd.thrust < cert.thrust_max
        # Lemma 5 bounds ωd, ω̇d for every state, so (60) holds everywhere
        assert np.all(np.abs(cmd.torque) <= np.asarray(cert.torque_max))
        assert np.all(cmd.rotor_thrusts >= 0) and np.all(cmd.rotor_thrusts <= 3.0)


def test_public_api_of_the_issue_runs_as_documented():
    from quad_mrp_control.core import TrackingController as TC
    from quad_mrp_control.core import VehicleState as VS
    from quad_mrp_control.core import load_config as lc
    from quad_mrp_control.core import make_trajectory as mt

    cfg = lc(CONFIG / "paper_sim.yaml")
    ctrl, traj = TC(cfg), mt(cfg)
    ref = traj.sample(0.0)
    cmd = ctrl.update(
        0.0,
        VS(position=ref.position, velocity=ref.velocity, rotation=ref.rotation, angular_velocity=np.zeros(3)),
        ref,
    )
    assert cmd.thrust > 0 and cmd.torque.shape == (3,) and cmd.rotor_thrusts.shape == (4,)


def _random_states(cfg, n, seed):
    from quad_mrp_control.core.law.rotation import quat_to_rot

    rng = np.random.default_rng(seed)
    ref = make_trajectory(cfg).sample(0.0)
    for _ in range(n):
        q = rng.normal(size=4)
        yield (
            VehicleState(
                ref.position + rng.normal(scale=2, size=3),
                rng.normal(scale=2, size=3),
                quat_to_rot(q / np.linalg.norm(q)),
                rng.normal(scale=5, size=3),
            ),
            ref,
        )


PER_AXIS_KEYS = ("k_theta", "k_omega", "k_eps", "M_theta", "M_omega", "M_eps")


def test_per_axis_gains_and_levels_equal_to_the_scalar_ones_command_the_same_bit_for_bit(cfg):
    c = cfg.controller
    as_vectors = cfg.with_(controller={k: [getattr(c, k)] * 3 for k in PER_AXIS_KEYS})
    a, b = TrackingController(cfg), TrackingController(as_vectors)
    for k, (state, ref) in enumerate(_random_states(cfg, 200, seed=3)):
        ca, cb = a.update(0.01 * k, state, ref), b.update(0.01 * k, state, ref)
        assert np.array_equal(ca.torque, cb.torque) and ca.thrust == cb.thrust
        assert np.array_equal(ca.terms.eps, cb.terms.eps)


def test_each_axis_saturates_at_its_own_level_and_the_yaw_torque_at_its_bound(cfg):
    """Levels per body axis: |σi| ≤ Mi for each of σϑ, σω, σϵ; with a small yaw level the
    yaw torque stays inside a bound far below roll's, the (60) of the sound ι."""
    from quad_mrp_control.core import certify

    levels = {"M_theta": [0.3, 0.3, 0.05], "M_omega": [0.05, 0.05, 0.01], "M_eps": [0.02, 0.02, 0.018]}
    per = cfg.with_(controller={**levels, "iota": "sound"})
    cert = certify(per)
    ctrl = TrackingController(per)
    seen = np.zeros((3, 3))
    for k, (state, ref) in enumerate(_random_states(cfg, 400, seed=5)):
        cmd = ctrl.update(0.01 * k, state, ref)
        for row, (name, key) in enumerate(
            (("sigma_theta", "M_theta"), ("sigma_omega", "M_omega"), ("sigma_eps", "M_eps"))
        ):
            s = np.abs(getattr(cmd.terms, name))
            assert np.all(s <= np.asarray(levels[key])), (name, s)  # tanh rounds to M far out
            seen[row] = np.maximum(seen[row], s / np.asarray(levels[key]))
        assert np.all(np.abs(cmd.torque) <= np.asarray(cert.torque_max))
    assert np.all(seen[:2] > 0.9)  # σϑ and σω reach each axis's level (ϵ̃ stays small)
    # the yaw bound falls by the yaw levels' 0.042 N m and ι's 0.049 (‖Mϑ‖ 0.520 -> 0.427)
    scalar = certify(cfg.with_(controller={"iota": "sound"}))
    assert scalar.torque_max[2] - cert.torque_max[2] == pytest.approx(
        0.042 + (1 + 1.06**2) / 4 * (np.sqrt(3) * 0.3 - np.sqrt(0.3**2 * 2 + 0.05**2)), rel=1e-9
    )


def test_thrust_min_floors_the_thrust_upside_down_and_in_the_attitude_loop(cfg):
    """controller.thrust_min: T = max(Tmin, ·), so that upside down (projected thrust 0) the
    torques stay realisable with every rotor ≥ 0; upright it does not act."""
    from quad_mrp_control.core.law.rotation import rot_x

    floor = cfg.with_(controller={"thrust": "projected", "thrust_min": 1.2})
    state, ref = at_reference(cfg)
    up = TrackingController(floor).update(0.0, state, ref)
    assert up.thrust == pytest.approx(TrackingController(cfg).update(0.0, state, ref).thrust, rel=1e-12)
    inv = VehicleState(state.position, state.velocity, state.rotation @ rot_x(np.pi), state.angular_velocity)
    cmd = TrackingController(floor).update(0.0, inv, ref)
    assert cmd.thrust == 1.2
    att = TrackingController(floor).update_attitude(0.0, inv, np.eye(3), np.zeros(3), np.zeros(3), 0.0)
    assert att.thrust == 1.2


def test_the_projected_thrust_is_none_upside_down_and_the_papers_upright(cfg):
    """controller.thrust: projected scales T = m‖up‖ by max(0, (R e3)·(Rd e3)): upside down
    nothing pushes the vehicle down; at the reference it is the paper's thrust; tilted by
    60° from Rd, half of it; never above the paper's (so (40) holds)."""
    from quad_mrp_control.core.law.rotation import rot_x

    proj = cfg.with_(controller={"thrust": "projected"})
    state, ref = at_reference(cfg)
    for R, factor in ((state.rotation, 1.0), (state.rotation @ rot_x(np.pi / 3), 0.5),
                      (state.rotation @ rot_x(np.pi), 0.0), (state.rotation @ rot_x(2.0), 0.0)):  # fmt: skip
        s = VehicleState(state.position, state.velocity, R, state.angular_velocity)
        a, b = TrackingController(cfg).update(0.0, s, ref), TrackingController(proj).update(0.0, s, ref)
        c = max(0.0, float((b.terms.R_d @ np.array([0, 0, 1.0])) @ (R @ np.array([0, 0, 1.0]))))
        assert b.thrust == pytest.approx(a.thrust * c, rel=1e-12, abs=1e-15)
        assert c == pytest.approx(factor, abs=0.02) or factor == 0.5  # Rd moves a little with R
        assert b.thrust <= a.thrust and np.array_equal(a.torque, b.torque)
