# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Message ↔ array conversions: round trips and the errors a bad message gets."""

import numpy as np
import pytest

pytest.importorskip("rclpy")

from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension  # noqa: E402

from pgnn_ffw_ros.core.errors import SignalError  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import (MessageError, array_to_samples, array_to_trajectory,  # noqa: E402
                                            decoded_from_message, reference_values, samples_to_array,
                                            trajectory_to_array, waypoint_values)


def _traj(values, t, joints=("a",)):
    return array_to_trajectory(Header(), list(joints), np.asarray(t), positions=np.asarray(values, dtype=float))


def test_trajectory_round_trip_and_rate():
    v = np.random.default_rng(0).standard_normal((50, 2))
    t, back, fs = trajectory_to_array(_traj(v, np.arange(50) / 250.0, ("a", "b")))
    np.testing.assert_array_equal(back, v)
    assert fs == pytest.approx(250.0, rel=1e-9)


@pytest.mark.parametrize("values,t,joints,match", [
    ([[1.0]], [0.0], ("a",), "at least 2"),
    ([[1.0], [2.0], [3.0]], [0.0, 0.1, 0.1], ("a",), "not increasing at point 2"),
    ([[1.0], [2.0], [3.0], [4.0]], [0.0, 0.1, 0.2, 0.35], ("a",), "not uniform at point 3"),
    ([[1.0], [np.nan]], [0.0, 0.1], ("a",), "point 1, joint 'a'"),
    ([[1.0], [2.0]], [0.0, 0.1], (), "names no joints"),
    ([[1.0, 1.0], [2.0, 2.0]], [0.0, 0.1], ("a", "a"), "repeat"),
])
def test_bad_trajectories(values, t, joints, match):
    with pytest.raises(MessageError, match=match):
        trajectory_to_array(_traj(values, t, joints))


def test_waypoint_values_pass_a_trajectory_at_the_rate_and_resample_any_other():
    v = np.sin(np.linspace(0, 3, 20))[:, None]
    same = decoded_from_message(_traj(v, 0.5 + np.arange(20) / 100.0))
    t, r, resampled = waypoint_values(same, sample_rate=100.0)
    assert resampled is None and r is same.positions and t[0] == pytest.approx(0.5)
    t, r, resampled = waypoint_values(same, sample_rate=1000.0)  # uniform, but at another rate
    assert resampled.method == "linear" and r.shape == (191, 1) and t[0] == pytest.approx(0.5)
    np.testing.assert_allclose(r[::10], v, rtol=0, atol=1e-12)
    uneven = decoded_from_message(_traj(v, np.cumsum(np.linspace(0.01, 0.03, 20))))
    assert waypoint_values(uneven, sample_rate=100.0)[2] is not None
    with pytest.raises(MessageError, match="names no joints"):  # the message's own checks come first
        waypoint_values(decoded_from_message(_traj(v, np.arange(20) / 10.0, ())), sample_rate=100.0)
    with pytest.raises(SignalError, match="max_samples = 100"):
        waypoint_values(uneven, sample_rate=1000.0, max_samples=100)


def test_a_non_uniform_trajectory_s_error_carries_the_hint():
    uneven = decoded_from_message(_traj([[1.0], [2.0], [3.0], [4.0]], [0.0, 0.1, 0.2, 0.4]))
    with pytest.raises(MessageError, match=r"not uniform at point 3 .*\); try this$"):
        reference_values(uneven, hint="try this")


def test_samples_round_trip_and_layout_errors():
    v = np.arange(12.0).reshape(6, 2)
    np.testing.assert_array_equal(samples_to_array(array_to_samples(v)), v)
    msg = array_to_samples(v)
    msg.layout.dim[0].label = "rows"
    with pytest.raises(MessageError, match="layout must have dims"):
        samples_to_array(msg)
    msg = array_to_samples(v)
    msg.data = msg.data[:-1]
    with pytest.raises(MessageError, match="data holds 11 values"):
        samples_to_array(msg)
    with pytest.raises(MessageError, match="2 joint column"):
        samples_to_array(array_to_samples(v), n_joints=3)
    column_major = array_to_samples(v)
    column_major.layout.dim[0].stride, column_major.layout.dim[1].stride = v.size, v.shape[0]
    with pytest.raises(MessageError, match=r"layout strides \[12, 6\] are not those of row-major"):
        samples_to_array(column_major)
    unset = array_to_samples(v)
    unset.layout.dim[0].stride = unset.layout.dim[1].stride = 0
    np.testing.assert_array_equal(samples_to_array(unset), v)
    bad = Float64MultiArray()
    bad.layout.dim = [MultiArrayDimension(label="samples", size=1, stride=1),
                      MultiArrayDimension(label="joints", size=1, stride=1)]
    bad.data = [float("inf")]
    with pytest.raises(MessageError, match="inf"):
        samples_to_array(bad)
