# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""feedforward_node's boundary, for whole classes of message (hypothesis): every random JointTrajectory (also
as a planner's waypoints, resampled) and Float64MultiArray is answered with finite setpoints or rejected with
the package's own error, and counted."""

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardNode  # noqa: E402
from pgnn_ffw_ros.nodes.status import ERROR  # noqa: E402
from pgnn_ffw_ros.core.trajectory_codec import decode_joint_trajectory  # noqa: E402
from ros_helpers import RosHarness  # noqa: E402

pytestmark = pytest.mark.ros
EXAMPLES = int(os.environ.get("PGNN_HYPOTHESIS_EXAMPLES", "1000"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FLOATS = st.one_of(st.floats(-2.0, 2.0), st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([1e308, -1e308, 5e-324, 0.0]))


class Captured:
    """feedforward_node with its publishers and status events recorded instead of sent."""

    def __init__(self, node):
        self.node, self.published, self.events = node, [], []
        for name in ("_pub_traj", "_pub_samples"):
            getattr(node, name).publish = self.published.append
        original = node.status.event

        def event(level, message, values=None):
            self.events.append((level, message))
            original(level, message, values)

        node.status.event = event

    def outcome(self, call) -> tuple[int, int]:
        before = (self.node.counts["answered"], self.node.counts["rejected"])
        self.published.clear()
        self.events.clear()
        call()  # a callback that raised would fail the test here
        return self.node.counts["answered"] - before[0], self.node.counts["rejected"] - before[1]


def _captured(trained_models, **parameters):
    ros = RosHarness()
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["p"]), "max_samples": 5000,
                                              **parameters})
    yield Captured(ff)
    ros.close()


@pytest.fixture(scope="module")
def node(trained_models):
    yield from _captured(trained_models)


@pytest.fixture(scope="module")
def resampling(trained_models):
    yield from _captured(trained_models, resample_waypoints=True)


@st.composite
def trajectories(draw):
    msg = JointTrajectory()
    msg.header.stamp.sec = draw(st.integers(0, 2**31 - 1))
    msg.joint_names = draw(st.lists(st.sampled_from(["joint", "a", "", "x" * 300]), max_size=3))
    n, width = draw(st.integers(0, 120)), len(msg.joint_names)
    if draw(st.booleans()):
        width = draw(st.integers(0, 3))
    ns = np.arange(n, dtype=np.int64) * 1_000_000  # uniform at the model's 1 kHz, or not
    if draw(st.booleans()):
        ns = np.asarray(draw(st.lists(st.integers(0, 10**9), min_size=n, max_size=n)), dtype=np.int64)
    values = np.sin(0.01 * np.arange(n * width, dtype=np.float64))
    if draw(st.booleans()):
        values = np.asarray(draw(st.lists(FLOATS, min_size=n * width, max_size=n * width)), dtype=np.float64)
    ragged = draw(st.sampled_from([None] + list(range(n))))  # one point with another width
    for k in range(n):
        p = JointTrajectoryPoint()
        p.time_from_start = Duration(sec=int(ns[k] // 1_000_000_000), nanosec=int(ns[k] % 1_000_000_000))
        p.positions = values[k * width:(k + 1) * width].tolist() + ([0.0] if k == ragged else [])
        msg.points.append(p)
    return msg


SEEN = {"trajectory": set(), "samples": set(), "waypoints": set()}


@st.composite
def waypoint_trajectories(draw):
    """A planner's waypoints, or something like them: increasing times (or not), and 0–3 fields of any width."""
    msg = JointTrajectory()
    msg.joint_names = draw(st.sampled_from([["joint"], ["joint"], [], ["a", "b"]]))
    n = draw(st.integers(0, 40))
    steps = draw(st.lists(st.integers(-1_000_000, 300_000_000), min_size=n, max_size=n))
    if draw(st.booleans()):
        steps = [abs(x) + 1 for x in steps]  # strictly increasing
    ns = np.cumsum(np.asarray(steps, dtype=np.int64)) if n else np.empty(0, dtype=np.int64)
    fields = draw(st.sampled_from([("positions",), ("positions", "velocities"),
                                   ("positions", "velocities", "accelerations"), ("positions", "accelerations")]))
    widths = {f: len(msg.joint_names) if draw(st.booleans()) else draw(st.integers(0, 2)) for f in fields}
    smooth = draw(st.booleans())
    for k in range(n):
        p = JointTrajectoryPoint()
        p.time_from_start = Duration(sec=int(ns[k] // 1_000_000_000), nanosec=int(ns[k] % 1_000_000_000))
        for f in fields:
            setattr(p, f, [math.sin(0.3 * k) for _ in range(widths[f])] if smooth else
                    draw(st.lists(FLOATS, min_size=widths[f], max_size=widths[f])))
        msg.points.append(p)
    return msg


@st.composite
def sample_arrays(draw):
    msg = Float64MultiArray()
    n = draw(st.integers(0, 200))
    dims = draw(st.lists(st.tuples(st.sampled_from(["samples", "joints", "", "x"]), st.integers(0, 300)),
                         max_size=3))
    if draw(st.booleans()):  # the layout of a samples × joints array, or anything
        dims = [("samples", n), ("joints", 1)]
    msg.layout.dim = [MultiArrayDimension(label=lab, size=size, stride=size) for lab, size in dims]
    msg.layout.data_offset = draw(st.sampled_from([0, 0, 1, 3]))
    smooth = draw(st.booleans())
    msg.data = [math.sin(0.01 * k) for k in range(n)] if smooth else draw(st.lists(FLOATS, max_size=n))
    return msg


def _check(node, kind, answered, rejected):
    SEEN[kind].add("answered" if answered else "rejected")
    assert answered + rejected == 1  # every message is counted once
    assert not any("internal error" in m for _, m in node.events), node.events  # only the package's errors
    if rejected:
        assert any(level == ERROR for level, _ in node.events)


def _answer(node, kind, msg):
    """The decoded answer to a JointTrajectory, checked finite in every field; None if it was rejected."""
    data = serialize_message(msg)
    answered, rejected = node.outcome(lambda: node.node._on_reference(data, None))
    _check(node, kind, answered, rejected)
    if not answered:
        return None
    (out,) = node.published
    answer = decode_joint_trajectory(out)
    for field in (answer.positions, answer.velocities, answer.accelerations, answer.effort):
        assert field.size and np.all(np.isfinite(field))
    return answer


@SETTINGS
@given(trajectories())
def test_random_joint_trajectories_are_answered_finite_or_rejected(node, msg):
    _answer(node, "trajectory", msg)


@SETTINGS
@given(sample_arrays())
def test_random_sample_arrays_are_answered_finite_or_rejected(node, msg):
    answered, rejected = node.outcome(lambda: node.node._on_samples(msg, None))
    _check(node, "samples", answered, rejected)
    (out,) = node.published  # a rejection is answered with an empty array (pairing stays aligned)
    values = np.asarray(out.data)
    assert np.all(np.isfinite(values)) and (values.size > 0) == bool(answered)


@SETTINGS
@given(waypoint_trajectories())
def test_random_waypoints_are_answered_finite_on_the_model_s_grid_or_rejected(resampling, msg):
    answer = _answer(resampling, "waypoints", msg)
    if answer is not None:
        assert answer.n_points <= 5000
        np.testing.assert_allclose(np.diff(answer.time_from_start), 1e-3, rtol=0, atol=2e-9)


def test_both_outcomes_were_drawn():
    """The properties above saw answered and rejected messages of both kinds (else they proved little)."""
    assert SEEN == {kind: {"answered", "rejected"} for kind in ("trajectory", "samples", "waypoints")}
