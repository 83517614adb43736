# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The numpy JointTrajectory codec against rclpy's own serialisation: byte for byte and field for field."""

import os
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pgnn_ffw_ros.core.trajectory_codec import (FIELDS, CodecError, UnsupportedEncoding,  # noqa: E402
                                                decode_joint_trajectory, encode_joint_trajectory)
from pgnn_ffw_ros.nodes.conversions import decoded_from_message  # noqa: E402

EXAMPLES = int(os.environ.get("PGNN_HYPOTHESIS_EXAMPLES", "1000"))


def reference_cdr(stamp, frame_id, names, points):
    """An independent, point-by-point CDR writer: the bytes and which of them are fields (not padding)."""
    out, mask = bytearray(b"\x00\x01\x00\x00"), [True] * 4

    def pad(n):
        k = (-(len(out) - 4)) % n
        out.extend(b"\x00" * k)
        mask.extend([False] * k)

    def put(fmt, *values):
        pad(struct.calcsize(fmt[-1]))
        raw = struct.pack("<" + fmt, *values)
        out.extend(raw)
        mask.extend([True] * len(raw))

    def string(s):
        raw = s.encode() + b"\x00"
        put("I", len(raw))
        out.extend(raw)
        mask.extend([True] * len(raw))

    put("i", stamp[0]), put("I", stamp[1]), string(frame_id), put("I", len(names))
    for n in names:
        string(n)
    put("I", len(points))
    for fields, (sec, nsec) in points:
        for values in fields:
            put("I", len(values))
            if values:
                put("d" * len(values), *values)
        put("i", sec), put("I", nsec)
    return bytes(out), np.array(mask)


#: Floats placed among the random bits: zeros of both signs, infinities, NaNs (negative, with a payload),
#: the smallest subnormal and normal, the largest finite.
SPECIAL_FLOATS = [0.0, -0.0, float("inf"), float("-inf"), float("nan"), *struct.unpack("<2d", bytes.fromhex(
    "000000000000f8ff" "0100000000bef87f")), 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308]


@st.composite
def trajectories(draw):
    n_joints = draw(st.integers(0, 3))
    names = [draw(st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=300))
             for _ in range(n_joints)]
    n = draw(st.integers(0, 40))
    counts = [draw(st.sampled_from([0, n_joints, draw(st.integers(0, 4))])) for _ in FIELDS]
    size = n * sum(counts)
    # Any 64 bits are a float64 (NaNs with payloads, subnormals): drawn as bytes, one choice, not one a value;
    # the values a codec gets wrong most often are then put at places of their own.
    values = np.frombuffer(draw(st.binary(min_size=8 * size, max_size=8 * size)), "<f8").tolist()
    if size:
        for at, value in draw(st.lists(st.tuples(st.integers(0, size - 1), st.sampled_from(SPECIAL_FLOATS)),
                                       max_size=6)):
            values[at] = value
    times = [(draw(st.integers(-2**31, 2**31 - 1)), draw(st.integers(0, 999_999_999))) for _ in range(n)]
    stamp = (draw(st.integers(-2**31, 2**31 - 1)), draw(st.integers(0, 2**32 - 1)))
    frame = draw(st.text(max_size=40,
                         alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00")))
    it = iter(values)
    points = [([[next(it) for _ in range(c)] for c in counts], times[k]) for k in range(n)]
    return stamp, frame, names, points, counts


def _message(stamp, frame, names, points):
    m = JointTrajectory()
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.joint_names = names
    for fields, (sec, nsec) in points:
        p = JointTrajectoryPoint()
        for f, v in zip(FIELDS, fields):
            setattr(p, f, v)
        p.time_from_start = Duration(sec=sec, nanosec=nsec)
        m.points.append(p)
    return m


def _arrays(points, counts):
    n = len(points)
    return [np.array([fields[i] for fields, _ in points], dtype=np.float64).reshape(n, c) for i, c in enumerate(counts)]


@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(trajectories())
def test_round_trips_through_the_codec_and_through_rclpy(case):
    stamp, frame, names, points, counts = case
    ref_bytes, mask = reference_cdr(stamp, frame, names, points)
    ros_bytes = serialize_message(_message(stamp, frame, names, points))
    arrays = _arrays(points, counts)
    ours = encode_joint_trajectory(stamp_sec=stamp[0], stamp_nanosec=stamp[1], frame_id=frame, joint_names=names,
                                   sec=[t[0] for _, t in points], nanosec=[t[1] for _, t in points],
                                   **dict(zip(FIELDS, arrays)))
    # byte for byte: the independent writer exactly; rclpy on every byte that is a field (its padding and
    # the slack after the message are uninitialised memory)
    assert ours == ref_bytes
    assert len(ros_bytes) >= len(ours)
    assert bytes(np.frombuffer(ros_bytes[:len(ours)], np.uint8)[mask]) == bytes(np.frombuffer(ours, np.uint8)[mask])
    # field for field, both ways
    for decoded in (decode_joint_trajectory(ros_bytes), decode_joint_trajectory(ours),
                    decoded_from_message(deserialize_message(ours, JointTrajectory))):
        assert (decoded.stamp_sec, decoded.stamp_nanosec, decoded.frame_id, decoded.joint_names) == \
               (stamp[0], stamp[1], frame, names)
        assert decoded.sec.tolist() == [t[0] for _, t in points]
        assert decoded.nanosec.tolist() == [t[1] for _, t in points]
        for f, a in zip(FIELDS, arrays):
            got = getattr(decoded, f)
            if points:
                np.testing.assert_array_equal(got, a)
            else:
                assert got.size == 0


def test_ragged_points_are_refused_naming_the_first():
    points = [([[1.0], [], [], [2.0]], (0, k)) for k in range(6)]
    points[3] = ([[1.0, 2.0], [], [], [2.0]], (0, 3))
    data = serialize_message(_message((0, 0), "", ["j"], points))
    with pytest.raises(CodecError, match="ragged trajectory: point 3 has 2 positions, point 0 has 1"):
        decode_joint_trajectory(data)
    with pytest.raises(CodecError, match="ragged trajectory: point 3"):
        decoded_from_message(deserialize_message(data, JointTrajectory))


@settings(max_examples=EXAMPLES, deadline=None)
@given(st.binary(max_size=400), st.integers(0, 399))
def test_random_and_truncated_bytes_give_only_codec_errors(junk, cut):
    valid = serialize_message(_message((1, 2), "f", ["a", "b"], [([[1.0, 2.0], [], [3.0, 4.0], []], (0, k))
                                                                 for k in range(5)]))
    for data in (junk, valid[:cut], b"\x00\x01\x00\x00" + junk):
        try:
            decode_joint_trajectory(data)
        except (CodecError, UnsupportedEncoding):
            pass


def test_other_encodings_are_left_to_rclpy():
    with pytest.raises(UnsupportedEncoding):
        decode_joint_trajectory(b"\x00\x00\x00\x00" + bytes(40))  # big-endian CDR


def test_a_long_trajectory_is_decoded_without_per_point_work():
    n = 200_000
    data = encode_joint_trajectory(stamp_sec=0, stamp_nanosec=0, frame_id="", joint_names=["j"],
                                   sec=np.arange(n) // 1000, nanosec=(np.arange(n) % 1000) * 1_000_000,
                                   positions=np.arange(n, dtype=float)[:, None])
    d = decode_joint_trajectory(data, max_points=n)
    np.testing.assert_array_equal(d.positions[:, 0], np.arange(n))
    with pytest.raises(CodecError, match="more than max_samples"):
        decode_joint_trajectory(data, max_points=n - 1)


def test_trajectories_longer_than_a_copy_block_round_trip_byte_for_byte():
    """Copies in blocks of points: every field of every block, for both layouts (steady, first point apart)."""
    from pgnn_ffw_ros.core import trajectory_codec

    n, names, counts = 2 * trajectory_codec._BLOCK_POINTS + 3, ["j0", "j1"], (2, 0, 2, 1)
    rng = np.random.default_rng(0)
    arrays = [rng.standard_normal((n, c)) for c in counts]
    times = [(k // 1000, (k % 1000) * 1_000_000) for k in range(n)]
    points = [([a[k].tolist() for a in arrays], times[k]) for k in range(n)]
    layouts = set()
    for frame in ("", "abcd"):
        ref_bytes, mask = reference_cdr((0, 0), frame, names, points)
        ros_bytes = serialize_message(_message((0, 0), frame, names, points))
        ours = encode_joint_trajectory(stamp_sec=0, stamp_nanosec=0, frame_id=frame, joint_names=names,
                                       sec=[t[0] for t in times], nanosec=[t[1] for t in times],
                                       **dict(zip(FIELDS, arrays)))
        assert ours == ref_bytes
        assert bytes(np.frombuffer(ros_bytes[:len(ours)], np.uint8)[mask]) == \
            bytes(np.frombuffer(ours, np.uint8)[mask])
        decoded = decode_joint_trajectory(ros_bytes)
        for name, a in zip(FIELDS, arrays):
            np.testing.assert_array_equal(getattr(decoded, name), a)
        assert decoded.sec.tolist() == [t[0] for t in times] and decoded.nanosec.tolist() == [t[1] for t in times]
        names_end = 8 + 4 + -(-(len(frame) + 1) // 4) * 4 + 4 + 2 * 8  # stamp, frame_id, "j0", "j1" (padded)
        layouts.add(len(trajectory_codec._runs(names_end + 4, n, counts)[0]))  # after the points count
    assert layouts == {1, 2}  # both layouts were exercised
