# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Discrete derivatives (eq. 3) and the regressor (eq. 13) against closed forms."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pgnn_ffw_ros.core.checks import MAX_MAGNITUDE, finite_array
from pgnn_ffw_ros.core.errors import BasisError, SignalError
from pgnn_ffw_ros.core.signals import (Basis, check_full_rank, discrete_derivatives, model_output_of_derivatives,
                                       regressor, regressor_of_derivatives)


def test_derivatives_of_a_ramp_are_exact_backward_differences():
    fs = 100.0
    r = 0.5 * np.arange(10) / fs  # slope 0.5
    d = discrete_derivatives(r, fs, 2)
    np.testing.assert_allclose(d[1], [0.0] + [0.5] * 9, rtol=0, atol=1e-12)
    # the step of velocity at the first sample gives one acceleration spike
    np.testing.assert_allclose(d[2], [0.0, 50.0] + [0.0] * 8, rtol=0, atol=1e-9)


def test_derivatives_are_zero_at_the_first_sample():
    d = discrete_derivatives([3.0, 4.0, 6.0], 10.0, 4)
    assert np.all(d[1:, 0] == 0.0)


def test_quadratic_has_constant_second_difference():
    fs = 1000.0
    k = np.arange(50)
    r = 3.0 * (k / fs) ** 2
    d = discrete_derivatives(r, fs, 2)
    # backward difference of t^2: (2k-1)/fs^2 * fs * 3 ; second difference = 6 for k >= 2
    np.testing.assert_allclose(d[2, 2:], 6.0, rtol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=40), st.floats(1.0, 1e4))
def test_cumulative_sum_inverts_the_difference(values, fs):
    r = np.array(values)
    d = discrete_derivatives(r, fs, 1)
    np.testing.assert_allclose(r[0] + np.cumsum(d[1]) / fs, r, rtol=1e-9, atol=1e-9 * (1 + np.abs(r).max()))


def test_regressor_columns_follow_the_basis():
    fs = 50.0
    r = np.sin(np.linspace(0, 3, 40))
    M = regressor(r, fs, "d2r,sign(dr),1,r")
    d = discrete_derivatives(r, fs, 2)
    np.testing.assert_array_equal(M[:, 0], d[2])
    np.testing.assert_array_equal(M[:, 1], np.sign(d[1]))
    np.testing.assert_array_equal(M[:, 2], 1.0)
    np.testing.assert_array_equal(M[:, 3], r)
    np.testing.assert_array_equal(regressor(r, fs, "sin(r),cos(r)"), np.stack([np.sin(r), np.cos(r)], axis=1))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=60), st.floats(1.0, 1e4), st.integers(0, 4))
def test_derivatives_are_eq_3_to_the_last_bit(values, fs, order):
    """Eq. (3) written out, rounding for rounding: y⁽ⁿ⁺¹⁾(k) = f_s (y⁽ⁿ⁾(k) − y⁽ⁿ⁾(k−1)), zero at k = 1."""
    expected = [np.array(values)]
    for _ in range(order):
        prev = expected[-1]
        expected.append(np.array([0.0] + [fs * (prev[k] - prev[k - 1]) for k in range(1, prev.size)]))
    np.testing.assert_array_equal(discrete_derivatives(values, fs, order), np.stack(expected))


@pytest.mark.parametrize("spec", ["r,dr,d2r", "d2r,sign(dr),1,r", "1", "sign(dr)", "d4r,d3r", "dr",
                                  "d2r,dr,sin(r),cos(r)"])
def test_model_output_without_the_regressor_is_m_theta(spec):
    basis = Basis.parse(spec)
    rng = np.random.default_rng(3)
    r = np.cumsum(rng.normal(size=500)) * 1e-3
    d = discrete_derivatives(r, 1000.0, 4)
    theta = rng.normal(size=basis.size) * np.logspace(0, -6, basis.size)
    M = regressor_of_derivatives(d, basis)
    scale = np.abs(M).max(axis=0) @ np.abs(theta)
    np.testing.assert_allclose(model_output_of_derivatives(d, basis, theta), M @ theta, rtol=0, atol=1e-14 * scale)


@pytest.mark.parametrize("names", [("r", "dr", "d2r"), ("dr", "d2r"), ("d2r",), ("r", "d2r"), ("d2r", "r"),
                                   ("dr", "r", "d3r")])
def test_network_inputs_are_the_named_derivative_rows(names):
    from pgnn_ffw_ros.core.model import inputs_of_derivatives

    d = discrete_derivatives(np.sin(np.linspace(0, 3, 50)), 100.0, 3)
    x = inputs_of_derivatives(d, names)
    expected = np.stack([d[["r", "dr", "d2r", "d3r"].index(n)] for n in names], axis=1)
    np.testing.assert_array_equal(x, expected)
    assert x.shape == (50, len(names))


@pytest.mark.parametrize("bad,index", [(np.nan, 0), (np.inf, 7), (-np.inf, 99), (2 * MAX_MAGNITUDE, 50),
                                       (-2 * MAX_MAGNITUDE, 3)])
def test_every_kind_of_bad_value_is_found_where_it_is(bad, index):
    values = np.linspace(-1.0, 1.0, 100)
    values[index] = bad
    with pytest.raises(SignalError, match=rf"x: sample {index} is "):
        finite_array(values, "x")
    values[99 - index] = bad  # the first bad sample is named
    with pytest.raises(SignalError, match=rf"x: sample {min(index, 99 - index)} is "):
        finite_array(values, "x")
    assert finite_array(np.full(3, MAX_MAGNITUDE), "x").shape == (3,)  # the limit itself is allowed
    assert finite_array(np.empty((0, 2)), "x", ndim=2).shape == (0, 2)


@pytest.mark.parametrize("spec,msg", [("r,foo", "unknown"), ("r,r", "unique"), ("", "at least one")])
def test_bad_basis_is_rejected(spec, msg):
    with pytest.raises(BasisError, match=msg):
        Basis.parse(spec)


def test_basis_network_inputs():
    assert Basis.parse("r,dr,d2r").network_inputs == ("r", "dr", "d2r")
    assert Basis.parse("1,sign(dr)").network_inputs == ("r", "dr")
    assert Basis.parse("d4r").network_inputs == ("r", "dr", "d2r", "d3r", "d4r")


@pytest.mark.parametrize("bad", [[1.0, np.nan, 2.0], [1.0, np.inf], [[1.0, 2.0]]])
def test_bad_signals_are_rejected(bad):
    with pytest.raises(SignalError):
        discrete_derivatives(bad, 10.0, 1)


@pytest.mark.parametrize("fs", [0.0, -1.0, np.nan, "x"])
def test_bad_sample_rate_is_rejected(fs):
    with pytest.raises(SignalError, match="sample rate"):
        discrete_derivatives([1.0, 2.0], fs, 1)


def test_rank_checks():
    basis = Basis()
    with pytest.raises(SignalError, match="needs more than 3"):
        check_full_rank(regressor([0.0, 1.0, 2.0], 10.0, basis), basis)
    with pytest.raises(SignalError, match="zero over the whole signal"):
        check_full_rank(regressor(np.zeros(10), 10.0, basis), basis)
    ramp = np.linspace(0, 1, 20)  # dr constant after the first sample, d2r a single spike: still full rank
    check_full_rank(regressor(ramp, 10.0, basis), basis)
    # "1" and "r" are collinear on a constant, non-zero signal
    with pytest.raises(SignalError, match="rank deficient"):
        b = Basis.parse("r,1")
        check_full_rank(regressor(np.full(10, 2.0), 10.0, b), b)


def _median_rule(t, resolution):
    """The uniform-sampling rule written out: every step within UNIFORM_RTOL of the median step + resolution."""
    from pgnn_ffw_ros.core.timebase import RATE_DIGITS, UNIFORM_RTOL

    dt = np.diff(t - t[0])
    if not np.all(dt > 0):
        return None
    step = np.median(dt)
    if np.any(np.abs(dt - step) > UNIFORM_RTOL * step + resolution):
        return None
    return float(f"{(t.size - 1) / (t[-1] - t[0]):.{RATE_DIGITS}g}")


@pytest.mark.parametrize("fs, n, t0", [(1000.0, 10_000, 0.0), (4000.0, 5413, 0.0), (250.0, 1234, 3.25),
                                       (2000.0, 70_000, 12.5), (500.0, 101, 0.0), (999.909, 5000, 0.0),
                                       (1234.56789012, 3000, 0.0)])
def test_a_rate_from_the_span_of_its_times_is_the_rate_they_were_sampled_at(fs, n, t0):
    """(N − 1)/span is off by ulps (1000.0000000000001 Hz): models trained on such data recorded it so."""
    from pgnn_ffw_ros.core.timebase import uniform_sample_rate

    t = t0 + np.arange(n) / fs
    assert uniform_sample_rate(t, name="t") == fs


@settings(max_examples=1000, deadline=None)
@given(n=st.integers(2, 60), t0=st.floats(-1e3, 1e3), step=st.floats(1e-5, 1.0),
       jitter=st.sampled_from([0.0, 1e-9, 5e-7, 1e-6, 2e-6, 1e-3]), seed=st.integers(0, 2**32 - 1),
       resolution=st.sampled_from([None, 2e-9, 0.0]), outlier=st.booleans())
def test_uniform_sample_rate_accepts_exactly_what_the_median_rule_accepts(n, t0, step, jitter, seed, resolution,
                                                                          outlier):
    """The fast path (two reductions) and the median rule agree on accepting, and on the rate to the bit."""
    from pgnn_ffw_ros.core.errors import DatasetError
    from pgnn_ffw_ros.core.timebase import uniform_sample_rate

    rng = np.random.default_rng(seed)
    t = t0 + step * (np.arange(n) + jitter * rng.uniform(-1, 1, n))
    if outlier:
        t[rng.integers(1, n)] += step * rng.choice([-2.0, 1e-5, 0.5])
    res = 8.0 * float(np.spacing(max(abs(t[0]), abs(t[-1])))) if resolution is None else resolution
    expected = _median_rule(t, res)
    try:
        got = uniform_sample_rate(t, name="t", resolution=resolution)
    except DatasetError:
        got = None
    assert got == expected


def test_moving_start_finds_a_reference_that_starts_moving_and_passes_profiles_that_start_at_rest():
    from pgnn_ffw_ros.core.references import back_and_forth
    from pgnn_ffw_ros.core.signals import START_SPIKE_FACTOR, moving_start

    fs = 1000.0
    t = np.arange(3000) / fs
    ramp = discrete_derivatives(0.5 + 0.3 * t, fs, 2)  # 0.3 m/s from its first sample
    message = moving_start(ramp, name="the ramp")
    assert message.startswith("the ramp does not start at rest") and "its dr is 0.3 at sample 1" in message
    assert "d2r jumps to 300 there" in message
    assert moving_start(discrete_derivatives(back_and_forth(0.4, 0.6, 2.0, 20.0, 300.0, fs), fs, 4)) is None
    assert moving_start(discrete_derivatives(np.full(100, 0.3), fs, 4)) is None  # standing still
    jump = discrete_derivatives(0.5 * (1 - np.cos(2 * np.pi * t / t[-1])), fs, 3)  # acceleration jumps at t = 0
    assert moving_start(jump[:3]) is None and "d3r jumps to" in moving_start(jump)
    # the factor is the rule: a start spike just under it passes, just over it does not
    base = back_and_forth(0.4, 0.6, 2.0, 20.0, 300.0, fs)
    t = np.arange(base.size) / fs
    peak = np.max(np.abs(discrete_derivatives(base, fs, 2)[2][3:]))
    for factor, found in ((0.9 * START_SPIKE_FACTOR, False), (1.1 * START_SPIKE_FACTOR, True)):
        v0 = factor * peak / fs  # d2r at sample 1 is v0 · f_s (the profile's own is 0 there)
        shifted = base + v0 * t
        assert (moving_start(discrete_derivatives(shifted, fs, 2)) is not None) == found
    # training data: a large share of the energy is needed as well; one outlier sample among 3000 is not
    assert moving_start(ramp, min_share=0.05) is not None
    assert moving_start(discrete_derivatives(shifted, fs, 2), min_share=0.05) is None


@pytest.mark.parametrize("t, needle", [
    ([np.inf, 0.001, 0.002], "the time at sample 0 is inf"),
    ([0.0, np.nan, 0.002], "the time at sample 1 is nan"),
    ([-1.7e308, 0.0, 1.7e308], "the step to sample 2 overflows"),
])
def test_uniform_sample_rate_refuses_times_that_are_not_finite_or_whose_steps_overflow(t, needle):
    """With a waypoint file's t = inf first, NaN steps used to pass to the rules with numpy's RuntimeWarnings on
    stderr before the error; and steps that overflow gave a sample rate of 0."""
    from pgnn_ffw_ros.core.timebase import uniform_sample_rate

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SignalError, match=needle):
            uniform_sample_rate(np.array(t), name="t", error=SignalError)


def test_a_sample_rate_above_one_per_nanosecond_is_refused_where_every_signal_is_checked():
    """A model file's 1e200 Hz (a random header in test_reliability once met it) overflowed the derivatives
    with numpy's warning on stderr, and a dataset with steps of 1e-200 s stopped training with an
    OverflowError in the noise estimate: the shared checks now refuse both, naming the bound."""
    from pgnn_ffw_ros.core.data import Trajectory, assemble
    from pgnn_ffw_ros.core.errors import DatasetError
    from pgnn_ffw_ros.core.timebase import MAX_SAMPLE_RATE

    r = np.sin(np.linspace(0.0, 3.0, 100))
    assert np.all(np.isfinite(discrete_derivatives(1e100 * r, MAX_SAMPLE_RATE, 4)))  # the bound itself is fine
    with pytest.raises(SignalError, match="sample rate must be <= 1e\\+09, got 1e\\+200"):
        discrete_derivatives(r, 1e200, 2)
    with pytest.raises(DatasetError, match="a sample rate of 1e\\+200 Hz, above 1e\\+09 Hz"):
        assemble([Trajectory("a", np.arange(100) * 1e-200, r, r)], source="x", row_of=None, need_input=True)
