# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Faults, with real processes: a writer killed mid-write, a feedforward node restarted under traffic, a
recorder killed mid-recording, a plant driven to diverge."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.files import atomic_write  # noqa: E402
from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.core.errors import PGNNError  # noqa: E402
from pgnn_ffw_ros.launcher import NodeProcess  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import array_to_trajectory  # noqa: E402
from pgnn_ffw_ros.nodes.plant_node import PlantNode  # noqa: E402
from pgnn_ffw_ros.nodes.qos import STREAM_QOS  # noqa: E402
from pgnn_ffw_ros.scenario import SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness  # noqa: E402

pytestmark = pytest.mark.ros

WRITER = """
import sys, time
from pgnn_ffw_ros.core.errors import PGNNError
from pgnn_ffw_ros.core.files import atomic_write
target, a, b = sys.argv[1:4]
blobs = [open(a, "rb").read(), open(b, "rb").read()]

def slowly(blob):  # a write that takes a while, so that the kill lands inside it
    def write(fh):
        for i in range(0, len(blob), 256):
            fh.write(blob[i:i + 256])
            fh.flush()
            time.sleep(0.001)
    return write

print("ready", flush=True)
k = 0
while True:  # as trainer_node writes its model: a temporary, fsync, then rename
    atomic_write(target, slowly(blobs[k % 2]), binary=True, error=PGNNError)
    k += 1
"""


def test_a_writer_killed_fifty_times_leaves_the_old_or_the_new_model(tmp_path, trained_models):
    target = tmp_path / "model.safetensors"
    target.write_bytes(trained_models["model"].read_bytes())
    rng = np.random.default_rng(0)
    seen, mid_write = set(), 0
    for _ in range(50):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(trained_models["model"]),
                                 str(trained_models["p"])], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.03))  # kill at a random point of a write
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        seen.add(load_model(target).cost)  # always a whole model, old or new
        mid_write += any(".tmp" in p.name for p in tmp_path.iterdir())
    assert seen <= {"model", "p"}
    print(f"\n{mid_write} of 50 kills landed during a write")
    assert mid_write >= 25
    atomic_write(target, lambda fh: fh.write(trained_models["p"].read_bytes()), binary=True, error=PGNNError)
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]  # the next write removes them all
    assert load_model(target).cost == "p"


@pytest.mark.slow  # real-time runs of several node processes
def test_the_plant_recovers_when_the_feedforward_node_restarts_under_traffic(tmp_path, trained_models):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    plant = NodeProcess("plant_node", "-p", "realtime_factor:=0.0", env=env, log_path=tmp_path / "plant.log")
    ff = NodeProcess("feedforward_node", "-p", f"model_path:={trained_models['model']}", env=env,
                     log_path=tmp_path / "ff1.log")
    ros = RosHarness(namespace="/")
    reports = []
    try:
        node = ros.node("client")
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: reports.extend(
            s for s in m.status if s.name.endswith("plant_node") and "tracking of" in s.message), 100)
        pub = node.create_publisher(JointTrajectory, "reference", 10)
        _, r = reference(SIMILAR)
        r = r[:1500]
        stamp = [0]

        def send_until(condition, timeout):
            deadline, next_send = time.monotonic() + timeout, 0.0
            while time.monotonic() < deadline and not condition():
                if time.monotonic() >= next_send:  # a reference every 0.2 s, like a planner would
                    stamp[0] += 1
                    header = Header()
                    header.stamp.sec = stamp[0]
                    pub.publish(array_to_trajectory(header, ["joint"], np.arange(r.size) / 1000.0,
                                                    positions=r[:, None]))
                    next_send = time.monotonic() + 0.2
                ros.executor.spin_once(timeout_sec=0.02)
            assert condition(), "timed out"

        send_until(lambda: len(reports) >= 3, 60)
        ff.proc.send_signal(signal.SIGKILL)
        ff.proc.wait()
        before = len(reports)
        ff = NodeProcess("feedforward_node", "-p", f"model_path:={trained_models['model']}", env=env,
                         log_path=tmp_path / "ff2.log")
        send_until(lambda: len(reports) >= before + 3, 60)
        assert plant.alive()  # the plant went on without a restart of its own
    finally:
        ff.stop()
        plant.stop()
        ros.close()


def test_a_recorder_killed_mid_recording_loses_only_its_last_flush_period(tmp_path):
    """SIGKILL while joint states stream in: ``pgnn-ffw recover``'s function gets every message up to about
    ``flush_period_sec`` before the kill, in order and none missing.  Without the syncs nothing was on disk:
    rosbags gathers a chunk of 1 MB in memory, about ten seconds of a 1 kHz stream."""
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState

    from pgnn_ffw_ros.core.data import recover_bag
    from pgnn_ffw_ros.core.data.bag_format import JOINT_STATE, _typestore

    bag, env = tmp_path / "bag", dict(os.environ, PYTHONUNBUFFERED="1")
    recorder = NodeProcess("recorder_node", "-p", f"out:={bag}", "-p", "flush_period_sec:=0.2", env=env,
                           log_path=tmp_path / "recorder.log")
    ros = RosHarness(namespace="/")
    try:
        pub = ros.node("machine").create_publisher(JointState, "joint_states", STREAM_QOS)
        ros.wait_for_subscribers(pub, 1, timeout=60.0)
        sent_at, end = [], time.monotonic() + 2.0
        while time.monotonic() < end:  # about 500 joint states a second, ten at a time
            for _ in range(10):
                pub.publish(JointState(name=["joint"], position=[float(len(sent_at))], velocity=[0.0],
                                       effort=[1.0]))
                sent_at.append(time.monotonic())
            ros.executor.spin_once(timeout_sec=0.02)
        killed_at = time.monotonic()
        recorder.proc.send_signal(signal.SIGKILL)
        recorder.proc.wait(10)
    finally:
        recorder.stop()
        ros.close()
    recovery = recover_bag(bag, tmp_path / "recovered")
    ts = _typestore()
    with Reader(tmp_path / "recovered") as reader:
        positions = [ts.deserialize_cdr(raw, JOINT_STATE).position[0] for _, _, raw in reader.messages()]
    assert positions == [float(k) for k in range(len(positions))]  # a prefix of what was sent: in order, whole
    # What was sent a second before the kill (five flush periods, for delivery on a loaded machine) is on disk.
    assert recovery.counts == {"/joint_states": len(positions)}
    assert len(positions) >= int(np.searchsorted(sent_at, killed_at - 1.0)) > 0
    print(f"\n{len(positions)} of {len(sent_at)} joint states recovered; "
          f"{int(np.searchsorted(sent_at, killed_at - 0.2))} were sent before the last flush period")


def test_forces_that_diverge_the_plant_give_an_error_and_no_response(tmp_path):
    ros = RosHarness()
    try:
        plant = ros.add(PlantNode, parameters={"realtime_factor": 0.0, "kp": 1e8, "kd": 1e6})
        client = ros.node("client")
        errors, responses = [], []
        client.create_subscription(DiagnosticArray, "/diagnostics", lambda m: errors.extend(
            s.message for s in m.status if s.level == DiagnosticStatus.ERROR), 10)
        client.create_subscription(JointTrajectory, "response", responses.append, 10)
        pub = client.create_publisher(JointTrajectory, "feedforward", 10)
        ros.wait_for_subscribers(pub, 1)
        _, r = reference(SIMILAR)
        header = Header()
        header.stamp.sec = 1
        pub.publish(array_to_trajectory(header, ["joint"], np.arange(r.size) / 1000.0, positions=r[:, None]))
        ros.spin_until(lambda: errors, 20, "the divergence error")
        assert "diverged" in errors[0] and not responses and plant.counts["rejected"] == 1
        ros.spin_for(0.3)
        assert not responses
    finally:
        ros.close()


PAUSED_READER = """
import sys, time, rclpy
from sensor_msgs.msg import JointState
from pgnn_ffw_ros.nodes.qos import STREAM_QOS
topic, n = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node("paused_reader")
got = []
sub = node.create_subscription(JointState, topic, got.append, STREAM_QOS)
while sub.get_publisher_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.05)
print("ready", flush=True)
deadline = time.monotonic() + 60
while len(got) < n and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print(len(got), len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in got}), flush=True)
"""


def test_a_paused_reader_holds_the_plant_back_and_no_joint_state_is_lost():
    """A recorder that stops acknowledging (here: SIGSTOP) fills the keep-all writer's history of 5,000;
    Fast DDS then fails each write after 100 ms. The plant waits for the reader instead of losing samples."""
    ros = RosHarness()
    reader = None
    try:
        plant = ros.add(PlantNode, parameters={"realtime_factor": 0.0, "kp": 4934.8, "kd": 219.9})
        refused, write = [], plant._pub_states.publish

        def counted_write(msg):
            try:
                return write(msg)
            except Exception:
                refused.append(1)
                raise

        plant._pub_states.publish = counted_write
        _, r = reference(SIMILAR)
        r = np.concatenate([r, r[-1] + r])  # more samples than the writer's history holds
        reader = subprocess.Popen([sys.executable, "-c", PAUSED_READER, f"{ros.namespace}/joint_states",
                                   str(r.size)], stdout=subprocess.PIPE, text=True)
        assert reader.stdout.readline().strip() == "ready"
        # Matching is not symmetric: the reader lists the plant's writer, and the writer must list the
        # reader too before it stops, or the writer would not hold samples for it.
        ros.wait_for_subscribers(plant._pub_states, 1, timeout=60.0)
        reader.send_signal(signal.SIGSTOP)
        pub = ros.node("client").create_publisher(JointTrajectory, "feedforward", 10)
        ros.wait_for_subscribers(pub, 1)
        header = Header()
        header.stamp.sec = 1
        pub.publish(array_to_trajectory(header, ["joint"], np.arange(r.size) / 1000.0, positions=r[:, None]))
        # Held back while the reader is paused: waited for until a write is refused for a full history (on a
        # loaded machine the plant can take longer than a fixed pause to get there); it must wait, not drop.
        ros.spin_until(lambda: refused, 60, "a write refused while the reader is paused")
        ros.spin_for(0.5)
        assert plant.counts["joint_states"] == 0 and not plant.results
        reader.send_signal(signal.SIGCONT)
        ros.spin_until(lambda: len(plant.results) == 1, 60, "the trajectory to finish")
        received, distinct = map(int, reader.communicate(timeout=60)[0].split())
        assert received == distinct == r.size and plant.counts["rejected"] == 0
        assert plant.counts["joint_states"] == r.size and plant.counts["held_back"] > 0
    finally:
        if reader is not None and reader.poll() is None:
            reader.send_signal(signal.SIGCONT)
            reader.kill()
            reader.wait()
        ros.close()


class _FullHistory:
    """A publisher whose writes fail ``fails`` times as Fast DDS's do on a full history, then succeed."""

    topic_name = "/joint_states"

    def __init__(self, fails: int, message: str = "Failed to publish: cannot publish data, at rmw_publish.cpp:66"):
        self.fails, self.message, self.sent = fails, message, []

    def publish(self, msg):
        from pgnn_ffw_ros.nodes.common import RCLError

        if self.fails:
            self.fails -= 1
            raise RCLError(self.message)
        self.sent.append(msg)


def test_publish_blocking_retries_a_full_history_gives_up_with_a_clear_error_and_passes_other_errors():
    from pgnn_ffw_ros.nodes.common import DeliveryError, RCLError, publish_blocking

    pub = _FullHistory(3)
    assert publish_blocking(pub, "m") == 3 and pub.sent == ["m"]
    with pytest.raises(DeliveryError, match=r"/joint_states: its readers have not acknowledged for 0.05 s") as info:
        publish_blocking(_FullHistory(10**9), "m", limit_sec=0.05)
    assert isinstance(info.value, PGNNError)
    other = _FullHistory(1, "publisher's context is invalid")
    with pytest.raises(RCLError, match="context is invalid"):
        publish_blocking(other, "m")
    assert other.fails == 0 and not other.sent  # not retried


def test_a_stream_sample_that_cannot_be_delivered_is_reported_and_the_stream_goes_on(monkeypatch, trained_models):
    from std_msgs.msg import Float64MultiArray

    import pgnn_ffw_ros.nodes.common as common
    from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardNode

    monkeypatch.setattr(common, "HELD_BACK_LIMIT_SEC", 0.05)
    ros = RosHarness()
    try:
        ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]), "stream_rate_hz": 1000.0})
        real, stuck = ff._pub_commands, _FullHistory(10**9)
        errors = []
        ros.node("monitor").create_subscription(DiagnosticArray, "/diagnostics", lambda m: errors.extend(
            s.message for s in m.status if s.level == DiagnosticStatus.ERROR), 100)
        ff._pub_commands = stuck  # every write fails as on a history that never drains
        ff._pacer.extend(np.zeros((2, 1)))
        ros.spin_until(lambda: ff.counts["stream_dropped"] == 2, 10, "two undeliverable samples reported")
        ros.spin_until(lambda: len(errors) >= 2, 10, "the errors on /diagnostics")
        assert all("commands: /joint_states: its readers have not acknowledged" in e for e in errors[:2])
        sent = []
        ff._pub_commands = real
        ros.node("reader").create_subscription(Float64MultiArray, "commands", sent.append, STREAM_QOS)
        ros.spin_until(lambda: real.get_subscription_count() == 1, 10, "the reader matched")
        ff._pacer.extend(np.ones((3, 1)))
        ros.spin_until(lambda: len(sent) == 3, 10, "the stream going on")
    finally:
        ros.close()
