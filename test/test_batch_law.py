"""The batch law (core/batch/law.py) equals the scalar TrackingController, vehicle by vehicle.

One step from 1,000 random states that cover every saturation regime, both MRP sets, the
hysteresis edge of the hybrid jump, the memory quaternion's lift and jump, fresh and running
controllers; 50 consecutive steps of 16 vehicles from the paper's upside-down start; over every
saturation family, both yaw_rate and all attitude_integral options.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from quad_mrp_control.core import load_config, make_trajectory
from quad_mrp_control.core.batch.law import BatchController, reference_batch
from quad_mrp_control.core.law.controller import (
    ControllerState,
    InputError,
    TrackingController,
    VehicleState,
)
from quad_mrp_control.core.law.rotation import (
    cross,
    cross_many,
    euler_zyx_to_rot,
    exp_so3,
    mrp_kinematics,
    mrp_kinematics_many,
    quat_to_rot,
    quat_to_rot_many,
    rot_to_quat,
    rot_to_quat_many,
    rot_z,
    skew,
    skew_many,
)
from quad_mrp_control.core.reference.trajectory import Reference
from quad_mrp_control.core.sim.dynamics import Quadrotor

pytestmark = pytest.mark.batch  # the batch engine against the scalar core: plain values, no ROS

CONFIG = Path(__file__).resolve().parent.parent / "config"
RTOL, ATOL = 1e-9, 1e-12

_BASE = load_config(CONFIG / "paper_sim.yaml")
_OPTIONS = {
    "rate": {"attitude_integral": "rate"},
    "rate_mrp": {"attitude_integral": "rate_mrp", "c_eps": 0.5},
    "mrp": {"attitude_integral": "mrp", "c_eps": 0.5},
}
CONFIGS = {
    f"{fam}-{yaw}-{integral}": _BASE.with_(controller={"saturation": fam, "yaw_rate": yaw, **opts})
    for fam, yaw, (integral, opts) in itertools.product(
        ("tanh", "algebraic", "arctan"), ("exact", "paper"), _OPTIONS.items()
    )
}
# gains and levels per body axis (roll, pitch, yaw), each axis its own
PER_AXIS = {
    "k_theta": [12.0, 10.0, 6.0],
    "k_omega": [0.05, 0.06, 0.04],
    "k_eps": [0.001, 0.0015, 0.002],
    "M_theta": [0.3, 0.25, 0.1],
    "M_omega": [0.08, 0.07, 0.03],
    "M_eps": [0.02, 0.025, 0.018],
}
CONFIGS["tanh-exact-rate_mrp-per_axis"] = _BASE.with_(
    controller={**PER_AXIS, "attitude_integral": "rate_mrp", "c_eps": 0.5}
)
CONFIGS["tanh-exact-mrp-projected"] = _BASE.with_(
    controller={"attitude_integral": "mrp", "c_eps": 0.5, "thrust": "projected", "thrust_min": 1.0}
)  # the floor Tmin acts where the projection falls below it (tilted, inverted)
# the consecutive steps: each family, each yaw_rate, each attitude_integral at least once
STEP_CONFIGS = [
    "tanh-exact-rate",
    "algebraic-paper-rate_mrp",
    "arctan-exact-mrp",
    "tanh-paper-mrp",
    "tanh-exact-rate_mrp-per_axis",
    "tanh-exact-mrp-projected",
]

COMMAND_FIELDS = ("thrust", "torque", "rotor_thrusts")
TERM_FIELDS = (
    "sigma_p",
    "sigma_v",
    "sigma_zeta",
    "sigma_theta",
    "sigma_omega",
    "sigma_eps",
    "p_err",
    "v_err",
    "theta_err",
    "omega_err",
    "R_d",
    "omega_d",
    "omega_d_dot",
    "u_p",
    "zeta",
    "eps",
)


def _unit(rng, n, k=3):
    x = rng.normal(size=(n, k))
    return x / np.linalg.norm(x, axis=1)[:, None]


def _log_uniform(rng, n, lo, hi):
    """(n, 3) vectors of random directions and magnitudes 10**U(lo, hi)."""
    return _unit(rng, n) * 10.0 ** rng.uniform(lo, hi, (n, 1))


def _random_reference(rng, traj) -> Reference:
    """Half the paper trajectory at a random time (yaw turn included), half a random reference
    within Assumption 2 (tilt up to 60°, e3ᵀRr e3 > 0)."""
    if rng.random() < 0.5:
        return traj.sample(rng.uniform(0.0, 45.0))
    tilt = exp_so3(_unit(rng, 1)[0] * rng.uniform(0.0, np.pi / 3))
    return Reference(
        position=rng.normal(size=3) * 2.0,
        velocity=rng.normal(size=3),
        acceleration=rng.uniform(-2.0, 2.0, 3),
        jerk=rng.normal(size=3) * 3.0,
        snap=rng.normal(size=3) * 5.0,
        rotation=tilt @ rot_z(rng.uniform(-np.pi, np.pi)),
        angular_velocity=rng.normal(size=3) * 3.0,
        angular_acceleration=rng.normal(size=3) * 10.0,
    )


def _quat_near(rng, q, cos_angle):
    """A unit quaternion whose dot product with the unit quaternion ``q`` is ``cos_angle``."""
    u = rng.normal(size=4)
    u -= (u @ q) * q
    u /= np.linalg.norm(u)
    return cos_angle * q + np.sqrt(1.0 - cos_angle**2) * u


def _edge_quat(rng, norm):
    """A quaternion mq (q0 < 0 when norm > 1) whose MRP ϕ(mq) has the norm ``norm``:
    the rotation by 4 atan(norm) about a random axis."""
    angle = 4.0 * np.arctan(norm)
    return np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * _unit(rng, 1)[0]))


def random_cases(cfg, n, seed):
    """``n`` (t, scalar state, vehicle state, reference) cases; see the module docstring."""
    rng = np.random.default_rng(seed)
    traj = make_trajectory(cfg)
    delta, alpha_l = cfg.controller.delta, cfg.controller.alpha_l
    t = 3.0
    cases = []
    kinds = rng.choice(["uniform", "small", "edge", "identity"], size=n, p=[0.45, 0.15, 0.3, 0.1])
    for kind in kinds:
        ref = _random_reference(rng, traj)
        p = ref.position + _log_uniform(rng, 1, -4.0, 3.0)[0]
        v = ref.velocity + _log_uniform(rng, 1, -4.0, 3.0)[0]
        w = _log_uniform(rng, 1, -4.0, np.log10(12.0))[0]
        fresh = rng.random() < 0.1
        m = int(rng.choice([-1, 1]))
        q_hat = None if fresh else _unit(rng, 1, 4)[0]
        state = ControllerState(
            zeta=_log_uniform(rng, 1, -4.0, 3.0)[0],
            eps=_log_uniform(rng, 1, -3.0, 5.0)[0],
            zeta_dot=rng.uniform(-4.0, 4.0, 3),
            eps_dot=rng.normal(size=3) * 10.0,
            t_last=None if fresh else t - rng.choice([0.01, 0.002, 0.1]),
            hybrid=(q_hat, 1 if fresh else m, 0 if fresh else int(rng.integers(0, 6))),
        )
        if kind == "uniform":
            R = quat_to_rot(_unit(rng, 1, 4)[0])
        else:
            # R = Rd R̃ with R̃ chosen against Rd, which does not depend on R or ω
            probe = TrackingController(cfg)
            probe.restore(state)
            probe_cmd = probe.update(t, VehicleState(p, v, np.eye(3), w), ref)
            R_d = probe_cmd.terms.R_d
            if kind == "small":  # σϑ in its linear region
                R_tilde = exp_so3(_unit(rng, 1)[0] * 10.0 ** rng.uniform(-6.0, -1.5))
            elif kind == "identity":  # m Φ(q̂, R̃) at q0 = -1 (or near): the first jump test
                R_tilde = exp_so3(_unit(rng, 1)[0] * rng.choice([0.0, 1e-9, 1e-4]))
                q_l = rot_to_quat(R_tilde)
                m = -1 if rng.random() < 0.7 else 1
                state = _with_hybrid(state, _quat_near(rng, q_l, 0.95), m)
            else:  # ‖ϕ(m Φ(q̂, R̃))‖ just below or above 1 + δ
                side = rng.choice([-1.0, 1.0])
                mq = _edge_quat(rng, (1.0 + delta) * (1.0 + side * rng.choice([1e-6, 1e-9])))
                if rng.random() < 0.2:  # the other set's ϕ(-mq) (norm ≈ 1/(1+δ)): no jump
                    mq = -mq
                q_l = m * mq  # the lifted quaternion: q̂ on its side; dist ≥ αl for some (Dl)
                cos_hat = rng.uniform(0.05, 0.95 * (1.0 - alpha_l)) if rng.random() < 0.3 else 0.95
                state = _with_hybrid(state, _quat_near(rng, q_l, cos_hat), m)
                R_tilde = quat_to_rot(mq)
            R = R_d @ R_tilde
            if rng.random() < 0.5:  # ω̃ small: σω in its linear region
                w = R_tilde.T @ probe_cmd.terms.omega_d + _log_uniform(rng, 1, -5.0, -1.5)[0]
        cases.append((t, state, VehicleState(p, v, R, w), ref, kind))
    return cases


def _with_hybrid(state, q_hat, m):
    return ControllerState(
        state.zeta, state.eps, state.zeta_dot, state.eps_dot, state.t_last, (q_hat, m, state.hybrid[2])
    )


def assert_commands_equal(batch_cmd, scalar_cmds, where=""):
    for f in COMMAND_FIELDS:
        want = np.array([getattr(c, f) for c in scalar_cmds])
        np.testing.assert_allclose(getattr(batch_cmd, f), want, rtol=RTOL, atol=ATOL, err_msg=f + where)
    want = np.array([c.rotor_saturated for c in scalar_cmds])
    np.testing.assert_array_equal(batch_cmd.rotor_saturated, want, err_msg="rotor_saturated" + where)
    for f in TERM_FIELDS:
        want = np.array([getattr(c.terms, f) for c in scalar_cmds])
        np.testing.assert_allclose(getattr(batch_cmd, f), want, rtol=RTOL, atol=ATOL, err_msg=f + where)
    for f in ("mrp_set", "jumps"):
        want = np.array([getattr(c.terms, f) for c in scalar_cmds])
        np.testing.assert_array_equal(getattr(batch_cmd, f), want, err_msg=f + where)


def assert_states_equal(batch, ctrls, where=""):
    for i, ctrl in enumerate(ctrls):
        a, b = batch.snapshot(i), ctrl.snapshot()
        for f in ("zeta", "eps", "zeta_dot", "eps_dot"):
            np.testing.assert_allclose(
                getattr(a, f), getattr(b, f), rtol=RTOL, atol=ATOL, err_msg=f"{f}[{i}]{where}"
            )
        assert a.t_last == b.t_last
        (qa, ma, ja), (qb, mb, jb) = a.hybrid, b.hybrid
        assert (ma, ja) == (mb, jb), f"hybrid m, jumps of vehicle {i}{where}"
        np.testing.assert_allclose(qa, qb, rtol=RTOL, atol=ATOL, err_msg=f"q_hat[{i}]{where}")


@pytest.mark.parametrize("name", list(CONFIGS))
def test_one_step_from_1000_random_states_equals_the_scalar_controller(name):
    cfg = CONFIGS[name]
    cases = random_cases(cfg, 1000, seed=12)
    ctrls, scalar_cmds = [], []
    for t, state, vs, ref, _ in cases:
        ctrl = TrackingController(cfg)
        ctrl.restore(state)
        scalar_cmds.append(ctrl.update(t, vs, ref))
        ctrls.append(ctrl)
    batch = BatchController.from_states(cfg, [s for _, s, *_ in cases])
    cmd = batch.update(
        cases[0][0],
        np.array([vs.position for _, _, vs, _, _ in cases]),
        np.array([vs.velocity for _, _, vs, _, _ in cases]),
        np.array([vs.rotation for _, _, vs, _, _ in cases]),
        np.array([vs.angular_velocity for _, _, vs, _, _ in cases]),
        reference_batch([ref for *_, ref, _ in cases]),
    )
    assert_commands_equal(cmd, scalar_cmds)
    assert_states_equal(batch, ctrls)

    # the cases cover what they claim: each saturation inside its linear region (|k x|/M < 0.05)
    # and deep in saturation (|k x|/M > 3: tanh 3 = 0.995; rates stay within 12 rad/s)
    c = cfg.controller
    theta = cmd.theta_err
    for label, arg, gain, level in (
        ("p", cmd.p_err, c.k_p, c.M_p),
        ("v", cmd.v_err + cmd.sigma_p, c.k_v, c.M_v),
        ("zeta", cmd.zeta, c.k_zeta, c.M_zeta),
        ("theta", theta, c.k_theta, c.M_theta),
        ("omega", cmd.omega_err, c.k_omega, c.M_omega),
        ("eps", cmd.eps, c.k_eps, c.M_eps),
    ):
        s = np.max(np.abs(np.asarray(gain) * arg) / np.asarray(level), axis=1)  # per axis
        assert (s < 0.05).sum() >= 20 and (s > 3.0).sum() >= 20, label
    kinds = np.array([k for *_, k in cases])
    edge = kinds == "edge"
    before = np.array([s.hybrid[1] for _, s, *_ in cases])
    jumped = cmd.jumps > np.array([s.hybrid[2] for _, s, *_ in cases])
    assert jumped[edge].sum() >= 50 and (~jumped[edge]).sum() >= 50  # both sides of 1 + δ
    assert jumped[kinds == "identity"].sum() >= 20
    assert {-1, 1} <= set(before.tolist()) and {-1, 1} <= set(cmd.mrp_set.tolist())
    assert np.any(np.linalg.norm(theta, axis=1) > 1.0)  # the shadow side of 1, below 1 + δ
    assert cmd.rotor_saturated.any() and not cmd.rotor_saturated.all()


def _initial_states(cfg, n, rng):
    s = cfg.simulation
    out = []
    for _ in range(n):
        rpy = np.radians(np.asarray(s.initial_rpy_deg) + rng.normal(size=3) * [1.0, 20.0, 60.0])
        out.append(
            (
                np.asarray(s.initial_position) + rng.normal(size=3) * 0.5,
                rng.normal(size=3) * 0.3,
                euler_zyx_to_rot(*rpy),
                rng.normal(size=3) * [8.0, 2.0, 2.0],  # rolling on past 180° for some: jumps
            )
        )
    return out


@pytest.mark.parametrize("name", STEP_CONFIGS)
def test_50_steps_of_16_vehicles_from_upside_down_equal_16_scalar_controllers(name):
    """Closed loop of 16 scalar controllers on 16 simulated vehicles (100 Hz, the paper
    trajectory, upside-down starts); the batch sees the same measurements each step."""
    cfg = CONFIGS[name]
    n, rate = 16, 100.0
    rng = np.random.default_rng(3)
    traj = make_trajectory(cfg)
    quads, ctrls = [], [TrackingController(cfg) for _ in range(n)]
    for p, v, R, w in _initial_states(cfg, n, rng):
        quad = Quadrotor.from_config(cfg)
        quad.reset(p, v, R, w)
        quads.append(quad)
    batch = BatchController(cfg, n)
    for k in range(50):
        t = k / rate
        ref = traj.sample(t)
        meas = [q.measure() for q in quads]
        scalar_cmds = [c.update(t, VehicleState(*x), ref) for c, x in zip(ctrls, meas)]
        cmd = batch.update(t, *(np.array([x[j] for x in meas]) for j in range(4)), reference_batch([ref] * n))
        assert_commands_equal(cmd, scalar_cmds, where=f" at step {k}")
        for quad, sc in zip(quads, scalar_cmds):
            quad.step(1.0 / rate, sc.rotor_thrusts)
    assert_states_equal(batch, ctrls)
    assert cmd.jumps.sum() > 0  # the upside-down starts cross the hysteresis


def test_reset_mask_snapshot_and_input_errors():
    cfg = CONFIGS["tanh-exact-rate"]
    cases = random_cases(cfg, 8, seed=5)
    states = [s for _, s, *_ in cases]
    batch = BatchController.from_states(cfg, states)
    for i, s in enumerate(states):  # snapshot gives back what from_states took
        a = batch.snapshot(i)
        assert a.t_last == s.t_last and a.hybrid[1:] == s.hybrid[1:]
        assert (a.hybrid[0] is None) == (s.hybrid[0] is None)
        np.testing.assert_array_equal(a.eps, s.eps)
    mask = np.zeros(8, bool)
    mask[[1, 4]] = True
    batch.reset(mask)
    fresh = TrackingController(cfg).snapshot()
    for i in range(8):
        a = batch.snapshot(i)
        if mask[i]:
            assert a.t_last is None and a.hybrid == (None, 1, 0) and not a.zeta.any() and not a.eps.any()
        else:
            assert a.t_last == states[i].t_last
    assert fresh.t_last is None

    # a reference that asks for thrust downwards: an InputError naming the vehicle, no state change
    refs = [ref for *_, ref, _ in cases]
    bad = refs[3]
    refs[3] = Reference(
        bad.position,
        bad.velocity,
        np.array([0.0, 0.0, -30.0]),
        bad.jerk,
        bad.snap,
        bad.rotation,
        bad.angular_velocity,
        bad.angular_acceleration,
    )
    before = batch.snapshots()
    args = [np.array([getattr(vs, f) for _, _, vs, _, _ in cases]) for f in VehicleState.__annotations__]
    with pytest.raises(InputError, match=r"vehicles \[3\]"):
        batch.update(3.0, *args, reference_batch(refs))
    after = batch.snapshots()
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a.zeta, b.zeta)
        assert a.t_last == b.t_last and a.hybrid[1:] == b.hybrid[1:]
    with pytest.raises(InputError, match="t must increase"):
        batch.update(1.0, *args, reference_batch([ref for *_, ref, _ in cases]))
    with pytest.raises(InputError, match="shape"):
        batch.update(4.0, args[0][:3], *args[1:], reference_batch([ref for *_, ref, _ in cases]))


def test_vectorised_rotation_helpers_equal_their_scalar_functions_row_by_row():
    rng = np.random.default_rng(7)
    q = _unit(rng, 400, 4)
    # every Shepperd branch: near-π rotations about each axis, the identity
    extra = [exp_so3(np.pi * (1.0 - 1e-9) * e) for e in np.eye(3)] + [np.eye(3), exp_so3([0.0, 0.0, np.pi])]
    R = np.concatenate([quat_to_rot_many(q), np.array(extra)])
    want = np.array([rot_to_quat(r) for r in R])
    np.testing.assert_allclose(rot_to_quat_many(R), want, rtol=0, atol=1e-15)
    x, y = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    np.testing.assert_array_equal(cross_many(x, y), np.array([cross(a, b) for a, b in zip(x, y)]))
    np.testing.assert_array_equal(skew_many(x), np.array([skew(a) for a in x]))
    np.testing.assert_array_equal(mrp_kinematics_many(x), np.array([mrp_kinematics(a) for a in x]))


def test_vehicles_with_their_own_gains_fly_as_batches_of_each_config_alone():
    """A batch whose vehicles each have their own gains and levels (a gain search's
    candidates) gives each vehicle the commands of a batch of its config alone, to rounding."""
    base = CONFIGS["tanh-exact-rate"]
    cfgs = [
        base,
        CONFIGS["tanh-exact-rate_mrp-per_axis"].with_(controller={"attitude_integral": "rate", "c_eps": 0.0}),
        base.with_(controller={"k_p": 1.2, "M_v": 3.0, "k_theta": [20.0, 20.0, 5.0], "M_omega": 0.08}),
    ]
    cases = random_cases(base, 30, seed=4)
    states = [s for _, s, *_ in cases]
    args = [
        np.array([vs.position for _, _, vs, _, _ in cases]),
        np.array([vs.velocity for _, _, vs, _, _ in cases]),
        np.array([vs.rotation for _, _, vs, _, _ in cases]),
        np.array([vs.angular_velocity for _, _, vs, _, _ in cases]),
        reference_batch([ref for *_, ref, _ in cases]),
    ]
    which = np.arange(len(cases)) % len(cfgs)
    mixed = BatchController(base, len(cases), [cfgs[i].controller for i in which])
    mixed.restore(states)
    got = mixed.update(cases[0][0], *args)
    for i, cfg in enumerate(cfgs):
        alone = BatchController.from_states(cfg, states)
        want = alone.update(cases[0][0], *args)
        rows = which == i
        for f in COMMAND_FIELDS + TERM_FIELDS:
            np.testing.assert_allclose(getattr(got, f)[rows], getattr(want, f)[rows], rtol=RTOL, atol=ATOL,
                                       err_msg=f"{f} of config {i}")  # fmt: skip
    with pytest.raises(ValueError, match="delta"):
        BatchController(base, 2, [base.controller, base.with_(controller={"delta": 0.1}).controller])
