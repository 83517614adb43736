# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Fourth-order references (make4) against closed-form peaks and total time."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pgnn_ffw_ros.core.errors import ReferenceProfileError
from pgnn_ffw_ros.core.references import make4, point_to_point, sample_profile
from pgnn_ffw_ros.core.signals import discrete_derivatives


def _check(prof, p, v, a, j, d, fs):
    s = sample_profile(prof)
    rtol = 1e-8  # round-off accumulated over the 15 phases
    assert s[0, -1] == pytest.approx(p, abs=1e-12)
    assert np.max(np.abs(s[1])) <= v * (1 + rtol)
    assert np.max(np.abs(s[2])) <= a * (1 + rtol)
    assert np.max(np.abs(s[3])) <= j * (1 + rtol)
    assert np.max(np.abs(s[4])) <= d * (1 + rtol)
    # closed-form peaks
    assert np.max(np.abs(s[1])) == pytest.approx(prof.peak_velocity, rel=1e-7)
    assert np.max(np.abs(s[2])) == pytest.approx(prof.peak_acceleration, rel=1e-7)
    assert np.max(np.abs(s[3])) == pytest.approx(prof.peak_jerk, rel=1e-7)
    T = 8 * prof.t1 + 4 * prof.t2 + 2 * prof.t3 + prof.t4
    assert prof.total_time == pytest.approx(T)
    assert s.shape[1] == round(T * fs) + 1
    for t in prof.durations:  # whole samples
        assert abs(t * fs - round(t * fs)) < 1e-9
    expected = prof.peak_velocity * (4 * prof.t1 + 2 * prof.t2 + prof.t3 + prof.t4)
    assert abs(prof.distance) == pytest.approx(expected, rel=1e-12)


def test_all_bounds_active_case():
    # p=1, v=.5, a=1, j=10, d=100: t1 = j/d = 0.1, t2 = 0 (a/jp - t1 = 0), t3 = v/a - 2 t1 = 0.3, t4 = p/v - ... = 1.3
    prof = make4(1.0, 0.5, 1.0, 10.0, 100.0, 1000.0)
    np.testing.assert_allclose(prof.durations, (0.1, 0.0, 0.3, 1.3), atol=1e-12)
    assert prof.snap == pytest.approx(100.0)
    assert prof.total_time == pytest.approx(8 * 0.1 + 2 * 0.3 + 1.3)
    _check(prof, 1.0, 0.5, 1.0, 10.0, 100.0, 1000.0)


def test_distance_limited_case_is_pure_snap():
    prof = make4(1e-3, 10.0, 10.0, 10.0, 1.0, 1000.0)
    assert prof.t2 == prof.t3 == prof.t4 == 0.0
    # 8 d t1^4 = p, after rounding with the snap lowered to match
    assert 8 * prof.snap * prof.t1**4 == pytest.approx(1e-3, rel=1e-12)


def test_negative_distance_mirrors():
    a = sample_profile(make4(2.0, 1.0, 2.0, 20.0, 400.0, 500.0))
    b = sample_profile(make4(-2.0, 1.0, 2.0, 20.0, 400.0, 500.0))
    np.testing.assert_allclose(a, -b, atol=1e-12)


def test_samples_agree_with_discrete_derivatives():
    """The analytic velocity is the continuous one; its backward difference matches to O(1/f_s)."""
    fs = 2000.0
    s = sample_profile(make4(1.0, 0.8, 2.0, 20.0, 300.0, fs))
    d = discrete_derivatives(s[0], fs, 1)
    assert np.max(np.abs(d[1] - s[1])) < 2e-3


@settings(max_examples=40, deadline=None)
@given(p=st.floats(1e-3, 10), v=st.floats(0.05, 10), a=st.floats(0.1, 200), j=st.floats(1, 1e4),
       d=st.floats(10, 1e6), fs=st.sampled_from([100.0, 500.0, 1000.0]))
def test_bounds_hold_for_any_feasible_request(p, v, a, j, d, fs):
    _check(make4(p, v, a, j, d, fs), p, v, a, j, d, fs)


def test_rest_before_and_after():
    r = point_to_point(1.0, 0.5, 1.0, 10.0, 100.0, 100.0, start_position=2.0, rest_before=0.5, rest_after=0.2)
    assert np.all(r[:50] == 2.0) and np.all(r[-20:] == 3.0)


@pytest.mark.parametrize("args", [(1.0, 0.0, 1, 1, 1, 100), (1.0, 1, -1, 1, 1, 100), (float("nan"), 1, 1, 1, 1, 100),
                                  (1.0, 1, 1, 1, 1, 0.0), (1.0, 1, 1, "x", 1, 100)])
def test_bad_bounds(args):
    with pytest.raises(ValueError):
        make4(*args)
    with pytest.raises(ReferenceProfileError if args[-1] != 0.0 else ValueError):
        make4(*args)
