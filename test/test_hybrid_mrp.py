"""Tests of the hybrid MRP extraction (Appendix; jump (49) of the controller)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.law.hybrid_mrp import HybridMRP
from quad_mrp_control.core.law.rotation import exp_so3, mrp_to_rot, quat_to_rot, rot_to_quat, shadow

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

DT = 0.01


expm_so3 = exp_so3


def angle_between(Ra, Rb):
    """Principal angle of Raᵀ Rb, accurate for small angles."""
    q = rot_to_quat(Ra.T @ Rb)
    return 2.0 * math.atan2(np.linalg.norm(q[1:]), abs(q[0]))


def unit(rng):
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def random_rotation(rng):
    q = rng.standard_normal(4)
    return quat_to_rot(q / np.linalg.norm(q))


def noise_rotation(rng, max_angle):
    """exp([ν]×) with ν of random direction and |ν| uniform in [0, max_angle]."""
    return expm_so3(unit(rng) * max_angle * rng.uniform())


def rotating_path(rng, rate, n_steps, noise, R0=None):
    """R_k = R0 exp([ω]× k dt) exp([ν_k]×): constant body rate plus noise."""
    R0 = random_rotation(rng) if R0 is None else R0
    omega = rate * unit(rng)
    for k in range(n_steps):
        R = R0 @ expm_so3(omega * k * DT)
        if noise > 0.0:
            R = R @ noise_rotation(rng, noise)
        yield R


def lipschitz_constant(delta, step):
    """Bound on ‖dϑ‖/‖dR‖ along a step of angle ``step`` inside one MRP set.

    ‖ϑ̇‖ = (1+‖ϑ‖²)/4 ‖ω‖ and, starting from ‖ϑ‖ = tan(θ/4) ≤ 1+δ, the angle
    θ grows by at most the step, so ‖ϑ‖ ≤ tan(atan(1+δ) + step/4) on the way.
    """
    n = math.tan(math.atan(1.0 + delta) + step / 4.0)
    return (1.0 + n * n) / 4.0


path_params = dict(
    seed=st.integers(0, 2**32 - 1),
    rate=st.floats(0.0, 4.0),
    noise=st.sampled_from([0.0, math.radians(0.5), math.radians(2.0)]),
    delta=st.sampled_from([0.01, 0.06, 0.3]),
    alpha_l=st.sampled_from([0.1, 0.5, 0.9]),
)


# ----------------------------------------------------------- invariants


@given(**path_params)
@settings(max_examples=10, deadline=None)
def test_output_norm_bounded_and_rotation_reproduced_along_random_paths(seed, rate, noise, delta, alpha_l):
    rng = np.random.default_rng(seed)
    h = HybridMRP(delta, alpha_l)
    for R in rotating_path(rng, rate, 400, noise):
        th = h.update(R)
        assert np.linalg.norm(th) <= 1.0 + delta + 1e-12
        assert np.max(np.abs(mrp_to_rot(th) - R)) <= 1e-9
        assert h.m in (-1, 1)


@given(**path_params)
@settings(max_examples=10, deadline=None)
def test_output_continuous_except_at_jumps_where_it_switches_to_shadow_set(seed, rate, noise, delta, alpha_l):
    rng = np.random.default_rng(seed)
    h = HybridMRP(delta, alpha_l)
    R_prev = th_prev = None
    jumps_prev = 0
    for R in rotating_path(rng, rate, 400, noise):
        th = h.update(R)
        if R_prev is not None:
            step = angle_between(R_prev, R)
            C = lipschitz_constant(delta, step)
            if h.jumps == jumps_prev:
                # flow: ϑ moves no more than the rotation allows
                assert np.linalg.norm(th - th_prev) <= C * step * (1 + 1e-9) + 1e-12
            else:
                assert h.jumps == jumps_prev + 1
                # jump (49): the old ϑ was at the 1+δ boundary, the new one is
                # in the shadow set, well inside the unit ball
                assert np.linalg.norm(th_prev) >= 1.0 + delta - C * step - 1e-12
                assert np.linalg.norm(th) <= 1.0 / (1.0 + delta) + 1e-12
                # ... and it is Υ of the (continued) old value
                n_min = 1.0 + delta - C * step
                assert np.linalg.norm(th - shadow(th_prev)) <= C * step / n_min**2 * (1 + 1e-9) + 1e-12
        R_prev, th_prev, jumps_prev = R, th, h.jumps


@given(seed=st.integers(0, 2**32 - 1), delta=st.sampled_from([0.01, 0.06, 0.3]))
@settings(max_examples=20, deadline=None)
def test_first_output_is_shortest_rotation(seed, delta):
    rng = np.random.default_rng(seed)
    h = HybridMRP(delta)
    th = h.update(random_rotation(rng))
    assert np.linalg.norm(th) <= 1.0 + 1e-12
    assert h.m == 1 and h.jumps == 0


@given(seed=st.integers(0, 2**32 - 1), rate=st.floats(0.5, 4.0))
@settings(max_examples=10, deadline=None)
def test_quaternion_sign_of_input_does_not_change_output(seed, rate):
    """update_quat accepts q or -q: path lifting makes the output sign blind."""
    rng = np.random.default_rng(seed)
    a, b = HybridMRP(0.06), HybridMRP(0.06)
    for k, R in enumerate(rotating_path(rng, rate, 300, math.radians(1.0))):
        q = rot_to_quat(R)
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        if k == 0:
            sign = 1.0
        assert np.max(np.abs(a.update_quat(q) - b.update_quat(sign * q))) <= 1e-12
        assert a.jumps == b.jumps


# ---------------------------------------------------- hysteresis near 180°


def held_attitude(rng, angle, n_steps, noise, approach_steps=0):
    """Rotate from identity to ``angle`` about a random axis, then hold with noise."""
    n = unit(rng)
    for k in range(approach_steps):
        yield expm_so3(n * angle * k / approach_steps)
    R_hold = expm_so3(n * angle)
    for _ in range(n_steps):
        yield R_hold @ noise_rotation(rng, noise)


def run(h, rotations):
    for R in rotations:
        th = h.update(R)
        assert np.linalg.norm(th) <= 1.0 + h.delta + 1e-12
    return h.jumps


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=4, deadline=None)
def test_hysteresis_prevents_chattering_at_180_degree_error(seed):
    """Held at 180° with 3° noise, δ = 0.06 (switching at 186.7°): ≤ 1 switch."""
    rng = np.random.default_rng(seed)
    h = HybridMRP(0.06)
    assert run(h, held_attitude(rng, math.pi, 2000, math.radians(3.0))) <= 1


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=4, deadline=None)
def test_tiny_delta_chatters_at_180_degree_error(seed):
    """Same attitude and noise, δ = 1e-6: the set switches back and forth."""
    rng = np.random.default_rng(seed)
    h = HybridMRP(1e-6)
    assert run(h, held_attitude(rng, math.pi, 2000, math.radians(3.0))) > 100


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=4, deadline=None)
def test_excursion_past_switching_angle_jumps_exactly_once(seed):
    """Approach 186° from below, hold with 3° noise: the first crossing of
    4 atan(1+δ) = 186.7° switches to the shadow set, where the attitude is
    174° ± 3° and never reaches the boundary again."""
    rng = np.random.default_rng(seed)
    h = HybridMRP(0.06)
    assert run(h, held_attitude(rng, math.radians(186.0), 2000, math.radians(3.0), approach_steps=400)) == 1
    assert h.m == -1


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=4, deadline=None)
def test_held_inside_hysteresis_band_never_jumps(seed):
    """Past 180° (183°) but inside the band: stays in the original set, ‖ϑ‖ > 1."""
    rng = np.random.default_rng(seed)
    h = HybridMRP(0.06)
    norms = []
    for R in held_attitude(rng, math.radians(183.0), 1000, math.radians(2.0), approach_steps=400):
        norms.append(np.linalg.norm(h.update(R)))
    assert h.jumps == 0
    assert min(norms[-1000:]) > 1.0


def test_switching_angle_is_four_arctan_one_plus_delta():
    delta = 0.06
    n = np.array([0.0, 0.6, 0.8])
    th_switch = 4.0 * math.atan(1.0 + delta)
    h = HybridMRP(delta)
    for a in np.linspace(0.0, th_switch - 1e-6, 500):
        h.update(expm_so3(n * a))
    assert h.jumps == 0
    h.update(expm_so3(n * (th_switch + 1e-6)))
    assert h.jumps == 1


@pytest.mark.parametrize("turns", [1, 2, 3])
def test_full_turns_jump_once_per_turn(turns):
    rng = np.random.default_rng(turns)
    n = unit(rng)
    h = HybridMRP(0.06)
    total = turns * 2.0 * math.pi
    steps = int(round(total / 0.01))  # 1 rad/s at 10 ms
    for k in range(steps + 1):
        th = h.update(expm_so3(n * total * k / steps))
    assert h.jumps == turns
    assert np.linalg.norm(th) < 1e-9  # back at identity, in whichever set


# -------------------------------------------------------- state, validation


def test_reset_clears_state():
    n = np.array([1.0, 0.0, 0.0])
    h = HybridMRP(0.06)
    for a in np.linspace(0.0, math.radians(200.0), 300):
        h.update(expm_so3(n * a))
    assert h.jumps == 1 and h.m == -1 and h.q_hat is not None
    h.reset()
    assert h.jumps == 0 and h.m == 1 and h.q_hat is None
    R = expm_so3(n * math.radians(200.0))
    np.testing.assert_allclose(h.update(R), HybridMRP(0.06).update(R), atol=0)
    assert np.linalg.norm(h.update(R)) <= 1.0


@pytest.mark.parametrize("delta", [0.0, -0.01, float("nan")])
def test_invalid_delta_raises_value_error(delta):
    with pytest.raises(ValueError):
        HybridMRP(delta)


@pytest.mark.parametrize("alpha_l", [0.0, 1.0, -0.5, 1.5, float("nan")])
def test_invalid_alpha_l_raises_value_error(alpha_l):
    with pytest.raises(ValueError):
        HybridMRP(0.06, alpha_l)
