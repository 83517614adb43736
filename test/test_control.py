# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The plant in closed loop (core/control.py): open loop as a special case, the one-sample delay, saturation,
measurement, and divergence refused."""

import numpy as np
import pytest

from pgnn_ffw_ros.core.control import FeedbackGains, LoopState, MeasurementModel, pd_gains, simulate_loop
from pgnn_ffw_ros.core.errors import OptionError, PlantError
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.signals import discrete_derivatives
from pgnn_ffw_ros.scenario import SIMILAR, reference

FS = 1000.0
PLANT = StribeckPlant()
GAINS = pd_gains(PLANT.mass, 5.0)


@pytest.fixture(scope="module")
def move():
    _, r = reference(SIMILAR)
    return r, discrete_derivatives(r, FS, 1)[1]


def test_pd_gains_are_the_stated_formulas():
    w = 2 * np.pi * 5.0
    assert GAINS.kp == pytest.approx(5.0 * w**2) and GAINS.kd == pytest.approx(2 * 0.7 * 5.0 * w)


def test_without_gains_the_loop_is_the_open_loop_simulation(move):
    r, rd = move
    f = PLANT.inverse(r, FS) * 1.1
    loop = simulate_loop(PLANT, r, rd, f, FS)
    np.testing.assert_array_equal(loop.y, PLANT.simulate(f, FS, initial_position=r[0]))
    assert loop.report()["feedback_share"] == 0.0


def test_a_perfect_feedforward_leaves_nothing_to_the_feedback(move):
    r, rd = move
    loop = simulate_loop(PLANT, r, rd, PLANT.inverse(r, FS), FS, gains=GAINS)
    assert np.max(np.abs(loop.error)) < 1e-12 and loop.report()["feedback_share"] < 1e-10


def test_feedback_acts_on_the_previous_measurement(move):
    """u(k) = f_ff(k) + kp (r(k−1) − y_m(k−1)) + kd (ṙ(k−1) − ẏ_m(k−1)): one sample of computation delay."""
    r, rd = move
    gains = FeedbackGains(kp=3000.0, kd=150.0, ki=20.0)
    loop = simulate_loop(PLANT, r, rd, np.zeros_like(r), FS, gains=gains,
                         measurement=MeasurementModel(encoder_resolution=1e-6))
    y_prev = np.concatenate([[np.round(r[0] / 1e-6) * 1e-6], loop.y_measured[:-1]])
    v_prev = np.concatenate([[0.0], loop.v_measured[:-1]])
    r_prev, rd_prev = np.concatenate([[r[0]], r[:-1]]), np.concatenate([[0.0], rd[:-1]])
    e = r_prev - y_prev
    expected = gains.kp * e + gains.kd * (rd_prev - v_prev) + gains.ki * np.cumsum(e) / FS
    np.testing.assert_allclose(loop.u_feedback, expected, rtol=1e-12, atol=1e-12)
    assert loop.report()["feedback_share"] == pytest.approx(1.0)


def test_saturation_is_applied_and_counted(move):
    r, rd = move
    loop = simulate_loop(PLANT, r, rd, PLANT.inverse(r, FS), FS, gains=GAINS.replace(effort_limit=2.0))
    assert np.max(np.abs(loop.u)) <= 2.0 and loop.saturated > 0 and loop.report()["saturated"] == loop.saturated


def test_the_measurement_is_quantised_and_its_noise_seeded(move):
    r, rd = move
    meas = MeasurementModel(encoder_resolution=1e-6, position_noise_std=2e-6, effort_noise_std=0.05, noise_seed=3)
    a = simulate_loop(PLANT, r, rd, np.zeros_like(r), FS, gains=GAINS, measurement=meas)
    b = simulate_loop(PLANT, r, rd, np.zeros_like(r), FS, gains=GAINS, measurement=meas)
    c = simulate_loop(PLANT, r, rd, np.zeros_like(r), FS, gains=GAINS, measurement=meas.__class__(1e-6, 2e-6, 0.05, 4))
    np.testing.assert_allclose(a.y_measured / 1e-6, np.round(a.y_measured / 1e-6), atol=1e-9)
    np.testing.assert_array_equal(a.effort_measured, b.effort_measured)
    assert not np.array_equal(a.effort_measured, c.effort_measured)
    assert np.std(a.effort_measured - a.u) == pytest.approx(0.05, rel=0.1)


def test_a_loop_simulated_in_pieces_is_the_loop_simulated_whole(move):
    r, rd = move
    ff = PLANT.inverse(r, FS) * 0.9
    whole = simulate_loop(PLANT, r, rd, ff, FS, gains=GAINS)
    first = simulate_loop(PLANT, r[:2000], rd[:2000], ff[:2000], FS, gains=GAINS)
    second = simulate_loop(PLANT, r[2000:], rd[2000:], ff[2000:], FS, gains=GAINS, state=first.state)
    np.testing.assert_allclose(np.concatenate([first.y, second.y]), whole.y, rtol=0, atol=1e-14)
    assert isinstance(first.state, LoopState)


def test_unstable_gains_diverge_into_an_error_not_into_nan(move):
    r, rd = move
    with pytest.raises(PlantError, match="diverged"):
        simulate_loop(PLANT, r, rd, np.zeros_like(r), FS, gains=FeedbackGains(kp=1e8, kd=1e6))


def test_gains_are_checked():
    with pytest.raises(OptionError, match="kp must be >= 0"):
        FeedbackGains(kp=-1.0)
