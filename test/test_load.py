# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Load: 1000 references of 1000 points at 200 Hz on each path, into a feedforward_node process.

Every reference must be answered, in order, with nothing lost (the QoS of nodes/qos.py: references
reliable and keep-all, setpoints reliable with a depth of 100).
"""

import os
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.launcher import NodeProcess  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import array_to_samples, samples_to_array  # noqa: E402
from pgnn_ffw_ros.nodes.qos import OUTPUT_QOS, REFERENCE_QOS  # noqa: E402
from pgnn_ffw_ros.core.trajectory_codec import decode_joint_trajectory, encode_joint_trajectory  # noqa: E402
from pgnn_ffw_ros.scenario import SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
N_REFERENCES, N_POINTS, RATE = 1000, 1000, 200.0


@pytest.fixture(scope="module")
def node(tmp_path_factory, trained_models):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = tmp_path_factory.mktemp("load") / "ff.log"
    proc = NodeProcess("feedforward_node", "-p", f"model_path:={trained_models['p']}", env=env, log_path=log)
    yield proc
    assert proc.alive(), log.read_text()
    proc.stop()


def _references():
    _, r = reference(SIMILAR)
    base = r[:N_POINTS]
    return [base + 1e-3 * k for k in range(N_REFERENCES)]  # each one different, to check the order of answers


def _drive(ros, publish, answers, n):
    """Publish n messages on a RATE grid of absolute deadlines, then wait for the answers."""
    start = time.monotonic()
    for k in range(n):
        deadline = start + k / RATE
        while time.monotonic() < deadline:
            ros.executor.spin_once(timeout_sec=max(0.0, min(0.002, deadline - time.monotonic())))
        publish(k)
    ros.spin_until(lambda: len(answers) >= n, 60, f"{n} answers")
    return time.monotonic() - start


@pytest.mark.parametrize("path", ["trajectory", "samples"])
def test_every_reference_is_answered_in_order(node, trained_models, path):
    ros = RosHarness(namespace="/")
    refs = _references()
    model = load_model(trained_models["p"])
    answers = []
    try:
        client = ros.node("load_client")
        if path == "trajectory":
            pub = client.create_publisher(JointTrajectory, "reference", REFERENCE_QOS)
            sub = client.create_subscription(JointTrajectory, "feedforward", lambda d: answers.append(
                decode_joint_trajectory(d)), OUTPUT_QOS, raw=True)
            ns = np.arange(N_POINTS, dtype=np.int64) * 1_000_000

            def publish(k):
                pub.publish(encode_joint_trajectory(stamp_sec=k, stamp_nanosec=0, frame_id="", joint_names=["joint"],
                                                    sec=ns // 10**9, nanosec=ns % 10**9, positions=refs[k][:, None]))
        else:
            pub = client.create_publisher(Float64MultiArray, "reference_samples", REFERENCE_QOS)
            sub = client.create_subscription(Float64MultiArray, "feedforward_samples", answers.append, OUTPUT_QOS)

            def publish(k):
                pub.publish(array_to_samples(refs[k][:, None]))
        ros.wait_for_subscribers(pub, 1, timeout=60)
        ros.wait_for_publishers(sub, 1, timeout=30)
        ros.handshake(lambda: publish(0), answers)
        seconds = _drive(ros, publish, answers, N_REFERENCES)
        ros.spin_for(0.5)  # nothing more may come
    finally:
        ros.close()
    assert len(answers) == N_REFERENCES, seconds
    for k in (0, 1, N_REFERENCES // 2, N_REFERENCES - 1):  # in order, and the right setpoints
        expected = model(refs[k]).f
        got = answers[k].effort[:, 0] if path == "trajectory" else samples_to_array(answers[k])[:, 0]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    if path == "trajectory":
        assert [a.stamp_sec for a in answers] == list(range(N_REFERENCES))
    else:
        firsts = np.array([samples_to_array(a)[0, 0] for a in answers[:50]])
        assert np.all(np.diff(firsts) != 0)
    print(f"\n{path}: {N_REFERENCES} references at {RATE:g} Hz answered in {seconds:.1f} s")
