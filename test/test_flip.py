"""The flip's Rd(t) turns through 360° with exact ωd, ω̇d inside the certified rates."""

import math

import numpy as np
import pytest

from quad_mrp_control.core.law.rotation import euler_zyx_to_rot, rot_x, vee
from quad_mrp_control.core.sim.flip import Flip

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_flip_turns_360_degrees_with_exact_rates(axis):
    R0 = euler_zyx_to_rot(0.1, -0.2, 1.0)
    f = Flip(10.0, 1.0, R0, axis)
    m, g, h = 0.46, 9.81, 1e-6
    for t in np.linspace(10.01, 10.99, 25):
        Rm, _, _, _ = f.sample(t - h, m, g)
        Rp, _, _, _ = f.sample(t + h, m, g)
        R, w, wd, _ = f.sample(t, m, g)
        w_fd = vee(R.T @ (Rp - Rm) / (2 * h))  # Ṙd = Rd[ωd]×
        assert np.allclose(w, w_fd, rtol=1e-6, atol=1e-6)
        _, wm, _, _ = f.sample(t - h, m, g)
        _, wp, _, _ = f.sample(t + h, m, g)
        assert np.allclose(wd, (wp - wm) / (2 * h), rtol=1e-5, atol=1e-4)
    assert f.angle(10.0)[0] == 0.0 and f.angle(11.0)[0] == pytest.approx(2 * math.pi)
    assert np.allclose(f.sample(11.0, m, g)[0], R0)
    assert f.active(10.0) and not f.active(11.0)


def test_flip_peak_rate_and_acceleration_match_the_profile():
    f = Flip(0.0, 1.0, np.eye(3))
    ts = np.linspace(0, 1, 100001)
    rates = np.array([f.angle(t)[1] for t in ts])
    accs = np.array([abs(f.angle(t)[2]) for t in ts])
    assert rates.max() == pytest.approx(Flip.peak_rate(1.0), rel=1e-6)
    assert accs.max() == pytest.approx(Flip.peak_acceleration(1.0), rel=1e-4)


def test_flip_thrust_holds_height_when_upright_and_drops_when_inverted():
    f = Flip(0.0, 1.0, rot_x(0.0))
    m, g = 0.46, 9.81
    assert f.sample(0.0, m, g)[3] == pytest.approx(m * g)
    assert f.sample(0.5, m, g)[3] == pytest.approx(0.2 * m * g)  # inverted at mid-flip
