# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A planner's waypoints sampled at the model's rate, checked against closed forms."""

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from pgnn_ffw_ros.core.errors import SignalError
from pgnn_ffw_ros.core.waypoints import resample_waypoints

FS = 1000.0


def _irregular_times(n, seed=0, start=0.25):
    """Waypoint times 7–113 ms apart, as a time parameterisation spaces them."""
    steps = np.random.default_rng(seed).uniform(0.007, 0.113, n - 1)
    return start + np.concatenate([[0.0], np.cumsum(steps)])


@pytest.mark.parametrize("degree, method", [(1, "linear"), (3, "cubic"), (5, "quintic")])
def test_a_polynomial_of_the_method_s_degree_is_reproduced_exactly(degree, method):
    """Each segment is the polynomial of least degree through the values given, so a global one is kept."""
    poly = Polynomial(np.random.default_rng(degree).normal(size=degree + 1))
    t = _irregular_times(12, seed=degree)
    given = {"velocities": poly.deriv(1)(t), "accelerations": poly.deriv(2)(t)}
    kwargs = dict(list(given.items())[:(degree - 1) // 2])
    out = resample_waypoints(t, poly(t), sample_rate=FS, **kwargs)
    assert out.method == method and out.sample_rate == FS
    inside = out.time <= t[-1]
    np.testing.assert_allclose(out.positions[inside, 0], poly(out.time[inside]), rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.diff(out.time), 1 / FS, rtol=0, atol=1e-12)
    assert out.time[0] == t[0]


def test_a_lower_degree_does_not_reproduce_a_higher_polynomial():
    """The cubic through a quintic's positions and velocities misses it between the waypoints: the test can fail."""
    poly = Polynomial([0.0, 0.1, -0.4, 1.3, -2.0, 0.9])
    t = _irregular_times(8)
    out = resample_waypoints(t, poly(t), sample_rate=FS, velocities=poly.deriv(1)(t))
    inside = out.time <= t[-1]
    assert np.max(np.abs(out.positions[inside, 0] - poly(out.time[inside]))) > 1e-7


def test_the_samples_end_at_or_after_the_last_waypoint_and_hold_its_position():
    t = np.array([0.0, 0.0125, 0.0301])
    out = resample_waypoints(t, [0.0, 1.0, 2.0], sample_rate=FS)
    assert out.time.size == 32 and out.time[-1] == pytest.approx(0.031, abs=1e-15)
    assert out.positions[-1, 0] == 2.0 > out.positions[-2, 0]  # 0.030 is before 0.0301: only the last is held
    on_sample = resample_waypoints([0.0, 0.5, 1.0], [0.0, 1.0, 2.0], sample_rate=FS)
    assert on_sample.time.size == 1001 and on_sample.positions[-1, 0] == 2.0


def test_several_joints_are_sampled_on_one_grid_and_match_one_joint_at_a_time():
    t = _irregular_times(9)
    rng = np.random.default_rng(3)
    p, v, a = (rng.normal(size=(9, 3)) for _ in range(3))
    both = resample_waypoints(t, p, sample_rate=FS, velocities=v, accelerations=a)
    for j in range(3):
        one = resample_waypoints(t, p[:, j], sample_rate=FS, velocities=v[:, j], accelerations=a[:, j])
        np.testing.assert_array_equal(both.positions[:, j], one.positions[:, 0])
    assert both.positions.shape == (both.time.size, 3) and both.method == "quintic"


def test_positions_only_warn_of_the_linear_interpolation_and_a_still_joint_does_not():
    t = _irregular_times(5)
    (warning,) = resample_waypoints(t, np.arange(5.0), sample_rate=FS).warnings
    assert "interpolated linearly" in warning and "send velocities" in warning
    assert resample_waypoints(t, np.ones(5), sample_rate=FS).warnings == ()
    assert resample_waypoints(t, np.arange(5.0), velocities=np.ones(5), sample_rate=FS).warnings == ()


@pytest.mark.parametrize("change, message", [
    (dict(time=[0.0]), "at least 2"),
    (dict(time=[0.0, 0.1, 0.1]), "do not increase at waypoint 2"),
    (dict(time=[0.0, 0.2, 0.1]), r"do not increase at waypoint 2 \(t = 0\.1 after 0\.2\)$"),
    (dict(time=[0.0, np.nan, 0.2]), "waypoint 1"),
    (dict(positions=[[0.0, 1.0], [1.0, np.inf], [2.0, 0.0]], joint_names=["x", "y"]), "waypoint 1, joint 'y'"),
    (dict(positions=["a", "b", "c"]), "not numbers"),
    (dict(positions=[0.0, 1.0]), "shape"),
    (dict(velocities=[0.0, 1.0]), "velocities has shape"),
    (dict(accelerations=[0.0, 1.0, 0.0]), "accelerations but no velocities"),
    (dict(time=[0.0, 1.0, 1e12]), "more than max_samples"),
    (dict(time=[0.0, 1.0, 2.0], max_samples=2000), "2001 samples"),
])
def test_bad_waypoints_are_refused_naming_the_cause(change, message):
    args = {"time": [0.0, 0.1, 0.2], "positions": [0.0, 1.0, 2.0], "sample_rate": FS, **change}
    with pytest.raises(SignalError, match=message):
        resample_waypoints(args.pop("time"), args.pop("positions"), **args)


def test_the_sample_limit_allows_exactly_max_samples():
    out = resample_waypoints([0.0, 1.999], [0.0, 1.0], sample_rate=FS, max_samples=2000)
    assert out.time.size == 2000


@pytest.mark.parametrize("given", [0, 1, 2])
def test_the_coefficients_are_scipy_s_from_derivatives_segment_by_segment(given):
    """scipy builds the same Hermite segments one at a time: random waypoints, three joints, 1e-12."""
    from scipy.interpolate import BPoly

    rng = np.random.default_rng(given)
    t = _irregular_times(30, seed=given)
    p, v, a = (rng.normal(size=(30, 3)) for _ in range(3))
    out = resample_waypoints(t, p, sample_rate=FS, velocities=v if given else None,
                             accelerations=a if given == 2 else None)
    inside = out.time <= t[-1]
    for j in range(3):
        oracle = BPoly.from_derivatives(t, np.stack([p[:, j], v[:, j], a[:, j]], axis=1)[:, :given + 1])
        np.testing.assert_allclose(out.positions[inside, j], oracle(out.time[inside]), rtol=0, atol=1e-12)
