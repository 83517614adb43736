# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""JointState messages read by their layout: exactly what rosbags decodes, for any message and any recording."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pgnn_ffw_ros.core.data import DatasetOptions, bag_format, read_dataset
from pgnn_ffw_ros.core.data.bag_format import JOINT_STATE, BagWriter, _typestore
from pgnn_ffw_ros.core.data.joint_state_layout import FIELDS, learn_layout, match_layout
from pgnn_ffw_ros.core.errors import DatasetError
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.references import back_and_forth

NAMES = st.lists(st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=20),
                 max_size=3)
FS = 1000.0
T0 = 1_797_000_000 * 1_000_000_000


def _serialized(stamp_sec, stamp_nanosec, frame_id, names, values):
    ts = _typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp_sec, nanosec=stamp_nanosec),
                                      frame_id=frame_id)
    msg = T[JOINT_STATE](header=header, name=list(names), **{f: np.asarray(values[f], dtype=np.float64)
                                                             for f in FIELDS})
    return bytes(ts.serialize_cdr(msg, JOINT_STATE))


@st.composite
def joint_states(draw):
    names = draw(NAMES)
    values = {}
    for f in FIELDS:
        n = draw(st.sampled_from([0, len(names), draw(st.integers(0, 4))]))
        values[f] = np.frombuffer(draw(st.binary(min_size=8 * n, max_size=8 * n)), "<f8")
    frame = draw(st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=9))
    return draw(st.integers(-2**31, 2**31 - 1)), draw(st.integers(0, 2**32 - 1)), frame, names, values


@settings(max_examples=300, deadline=None)
@given(joint_states())
def test_a_layout_reads_every_field_as_rosbags_decodes_it(state):
    raw = _serialized(*state)
    msg = _typestore().deserialize_cdr(raw, JOINT_STATE)
    layout = learn_layout(raw, msg)
    assert layout is not None and layout.name == tuple(msg.name)
    stamps, values = layout.columns(np.frombuffer(raw, np.uint8)[None, :])
    assert int(stamps[0]) == state[0] * 1_000_000_000 + state[1]
    for f in FIELDS:
        assert values[f][0].view(np.uint64).tolist() == np.asarray(getattr(msg, f)).view(np.uint64).tolist()


def test_the_layout_of_rclpys_serialization_is_the_same():
    """A real recording's bytes come from the rmw's serializer, not rosbags': the same offsets."""
    pytest.importorskip("rclpy")
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 1_797_000_123, 456_789, "base"
    m.name = ["shoulder", "elbow_joint", "w"]
    m.position, m.velocity, m.effort = [0.25, -1.5, 3.0], [], [1e-3, 2e-3, -4.0]
    values = {"position": m.position, "velocity": m.velocity, "effort": m.effort}
    ours = _serialized(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.name, values)
    # serialize_message returns its buffer with slack after the message (uninitialised); the rmw delivers a
    # message's own length
    raw = bytes(serialize_message(m))[:len(ours)]
    layout = learn_layout(raw, _typestore().deserialize_cdr(raw, JOINT_STATE))
    assert layout is not None
    stamps, values = layout.columns(np.frombuffer(raw, np.uint8)[None, :])
    assert stamps.tolist() == [1_797_000_123_000_456_789]
    assert values["position"].tolist() == [[0.25, -1.5, 3.0]] and values["velocity"].shape == (1, 0)
    assert values["effort"].tolist() == [[1e-3, 2e-3, -4.0]]


def test_only_messages_whose_every_structural_byte_agrees_are_matched():
    one = {"position": [1.0], "velocity": [0.0], "effort": [2.0]}
    base = _serialized(1, 2, "", ["joint"], one)
    layout = learn_layout(base, _typestore().deserialize_cdr(base, JOINT_STATE))
    others = [
        _serialized(5, 6, "", ["joint"], {"position": [3.0], "velocity": [4.0], "effort": [-1.0]}),  # matches
        _serialized(1, 2, "", ["jOint"], one),  # another joint of the same length
        _serialized(1, 2, "", ["joint"], {"position": [1.0, 0.0], "velocity": [], "effort": [2.0, 3.0]}),
        _serialized(1, 2, "x", ["joint"], one),  # another frame id
        _serialized(1, 2, "", ["joint", "b"], {"position": [1.0], "velocity": [], "effort": []}),
    ]
    assert len(others[2]) == len(base)  # counts moved between fields, the size kept: only the counts differ
    big_endian = bytes([0, 0]) + base[2:]
    which, rows = match_layout([base, *others, big_endian], {len(base): layout})
    assert which.tolist() == [len(base), len(base), -1, -1, -1, -1, -1]
    stamps, values = layout.columns(rows[len(base)][1])
    assert stamps.tolist() == [1_000_000_002, 5_000_000_006] and values["effort"].ravel().tolist() == [2.0, -1.0]


@pytest.fixture(scope="module")
def moves():
    x = back_and_forth(0.2, 0.5, 4.0, 40.0, 600.0, FS, dwell=0.1)  # there and back, with rests: 1,709 samples
    return x, StribeckPlant().inverse(x, FS)


#: What a message of the recording may be instead of the driver's own: another publisher's, one stamped 0,
#: one without an effort, one with an effort array of another length, a NaN position, a logged-twice copy.
ODDITIES = st.lists(st.tuples(st.floats(0, 1, exclude_max=True),
                              st.sampled_from(["other", "unstamped", "no effort", "misshapen", "nan", "twice"])),
                    max_size=12)


def _recording(path, moves, oddities, names):
    x, f = moves
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        kinds = {int(at * x.size): kind for at, kind in oddities}
        for k in range(x.size):
            stamp = T0 + k * 1_000_000
            values = {"position": [x[k]] * len(names), "velocity": [0.0] * len(names), "effort": [f[k]] * len(names)}
            kind = kinds.get(k)
            if kind == "other":
                bag.write("joint_states", stamp, _serialized(stamp // 10**9, stamp % 10**9, "", ["gripper"],
                                                             {"position": [0.1], "velocity": [], "effort": [0.0]}))
            if kind == "unstamped":
                stamp_sec, stamp_nsec = 0, 0
            else:
                stamp_sec, stamp_nsec = stamp // 10**9, stamp % 10**9
            if kind == "no effort":
                values["effort"] = []
            if kind == "misshapen":
                values["effort"] = [f[k]] * (len(names) + 1)
            if kind == "nan":
                values["position"] = [float("nan")] * len(names)
            raw = _serialized(stamp_sec, stamp_nsec, "", names, values)
            bag.write("joint_states", stamp, raw)
            if kind == "twice":
                bag.write("joint_states", stamp, raw)


def _outcome(path, joint):
    try:
        ds = read_dataset(path, options=DatasetOptions(joint=joint))
    except DatasetError as exc:
        return str(exc)
    return ([(tr.trajectory_id, tr.t.tolist(), tr.r.tolist(), tr.f.tolist()) for tr in ds.trajectories],
            ds.sample_rate, ds.preprocessing)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(oddities=ODDITIES, names=st.sampled_from([["joint"], ["joint", "wrist"]]), block=st.sampled_from([97, 1024]))
def test_a_recording_reads_the_same_by_its_layouts_as_message_by_message(
        tmp_path_factory, moves, oddities, names, block, monkeypatch_module):
    path = tmp_path_factory.mktemp("layouts") / "bag"
    _recording(path, moves, oddities, names)
    joint = "joint" if len(names) > 1 or any(kind == "other" for _, kind in oddities) else None
    decoded, decode = [], bag_format._decode
    with monkeypatch_module.context() as m:
        m.setattr(bag_format, "_BLOCK_MESSAGES", block)  # runs of one layout cut by blocks, too
        m.setattr(bag_format, "_decode", lambda *a: decoded.append(1) or decode(*a))
        by_layout = _outcome(path, joint)
    # The driver's messages took their layout: only an oddity is decoded one by one (the first of a size, or
    # one that differs from its size's layout; a twice-logged copy or a NaN position matches it).
    assert len(decoded) <= len(oddities)
    with monkeypatch_module.context() as m:
        m.setattr(bag_format, "_MAX_LAYOUTS", 0)  # every message decoded by rosbags
        by_message = _outcome(path, joint)
    assert by_layout == by_message


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as m:
        yield m


def test_a_big_endian_recording_has_no_layout_and_reads_as_decoded_message_by_message(
        tmp_path, moves, monkeypatch_module):
    x, f = moves
    ts = _typestore()
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(x.size):
            stamp = T0 + k * 1_000_000
            msg = ts.deserialize_cdr(_serialized(stamp // 10**9, stamp % 10**9, "", ["joint"],
                                                 {"position": [x[k]], "velocity": [0.0], "effort": [f[k]]}),
                                     JOINT_STATE)
            bag.write("joint_states", stamp, bytes(ts.serialize_cdr(msg, JOINT_STATE, little_endian=False)))
            if k == 0:
                first = bytes(ts.serialize_cdr(msg, JOINT_STATE, little_endian=False))
    assert learn_layout(first, ts.deserialize_cdr(first, JOINT_STATE)) is None
    by_layout = _outcome(tmp_path / "bag", None)
    with monkeypatch_module.context() as m:
        m.setattr(bag_format, "_MAX_LAYOUTS", 0)
        assert _outcome(tmp_path / "bag", None) == by_layout
    assert not isinstance(by_layout, str) and by_layout[0]  # a dataset, with its trajectories
