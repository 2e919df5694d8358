"""Supervisor.on_reference: moving windows that repeat the buffer, extend it, or carry a bad point."""

import numpy as np
import pytest

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.reference_buffer import ReferenceBuffer, ReferenceError, ReferencePoints
from quad_mrp_control.core.supervisor import Supervisor
from quad_mrp_control.core.trajectory import make_trajectory

CFG = load_config("config/paper_sim.yaml")
TRAJ = make_trajectory(CFG)
FIELDS = ("position", "velocity", "acceleration", "rotation", "angular_velocity", "angular_acceleration")


def points(ts) -> ReferencePoints:
    rs = [TRAJ.sample(t) for t in ts]
    return ReferencePoints(np.asarray(ts, float), *[np.array([getattr(r, f) for r in rs]) for f in FIELDS])


def knots(t0, t1, h=0.02):
    return np.round(np.arange(t0, t1 + h / 2, h), 10)


@pytest.fixture
def sup():
    s = Supervisor(CFG)
    s.on_reference(points(knots(0.0, 4.0)))
    return s


def samples(buf, ts):
    return np.array([[*buf.sample(t).position, *buf.sample(t).jerk] for t in ts])


def test_a_window_that_repeats_the_buffer_changes_nothing(sup):
    before = (sup.buffer.span(), len(sup.buffer), samples(sup.buffer, np.linspace(0, 4, 77)))
    sup.on_reference(points(knots(1.0, 3.0)))
    assert (sup.buffer.span(), len(sup.buffer)) == before[:2]
    np.testing.assert_array_equal(samples(sup.buffer, np.linspace(0, 4, 77)), before[2])


def test_a_window_that_extends_the_buffer_equals_one_fresh_insert(sup):
    sup.on_reference(points(knots(3.0, 6.0)))
    fresh = ReferenceBuffer()
    fresh.insert(points(knots(0.0, 6.0)))
    assert sup.buffer.span() == fresh.span() and len(sup.buffer) == len(fresh)
    ts = np.linspace(0, 6, 301)
    np.testing.assert_allclose(samples(sup.buffer, ts), samples(fresh, ts), rtol=0, atol=1e-12)


def test_a_bad_point_after_the_repeated_part_is_rejected_and_changes_nothing(sup):
    window = points(knots(3.0, 5.0))
    window.acceleration[-3] = [50.0, 0.0, 0.0]                    # far outside the envelope (Ka12)
    before = (sup.buffer.span(), len(sup.buffer))
    with pytest.raises(ReferenceError):
        sup.on_reference(window)
    assert (sup.buffer.span(), len(sup.buffer)) == before


def test_a_window_that_changes_stored_points_replaces_them(sup):
    ts = knots(2.0, 3.0)
    window = points(ts + 1e-9)                                    # a re-plan: 1 ns later, other bits
    window = ReferencePoints(ts, *[getattr(window, f) for f in FIELDS])
    assert sup.buffer.known_prefix(window) == 0
    sup.on_reference(window)
    assert sup.buffer.known_prefix(window) == ts.size             # now stored bit for bit
    assert sup.buffer.span() == (0.0, 4.0)
