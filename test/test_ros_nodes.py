# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""In-process integration: the nodes composed in one executor on a private Context, in a unique namespace."""

import copy
import json
import sys

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.control import FeedbackGains, simulate_loop  # noqa: E402
from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.core.plant import StribeckPlant  # noqa: E402
from pgnn_ffw_ros.core.signals import discrete_derivatives  # noqa: E402
from pgnn_ffw_ros.core.waypoints import resample_waypoints  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import (MessageError, array_to_samples, array_to_trajectory,  # noqa: E402
                                            decoded_from_message, samples_to_array, trajectory_to_array)
from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardNode  # noqa: E402
from pgnn_ffw_ros.nodes.pacing import DEFAULT_PRIORITY  # noqa: E402
from pgnn_ffw_ros.nodes.plant_node import PlantNode  # noqa: E402
from pgnn_ffw_ros.nodes.qos import ANNOUNCE_QOS, DEPTH, STREAM_QOS  # noqa: E402
from pgnn_ffw_ros.nodes.reference_node import ReferenceNode  # noqa: E402
from pgnn_ffw_ros.nodes.trainer_node import TrainerNode  # noqa: E402
from pgnn_ffw_ros.scenario import DISSIMILAR, SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness  # noqa: E402

pytestmark = pytest.mark.ros
PD = {"kp": 4934.8, "kd": 219.9}  # the 5 Hz PD of config/pipeline.yaml
FAST = {"realtime_factor": 0.0}


@pytest.fixture
def ros():
    h = RosHarness()
    yield h
    h.close()


def _traj(r: np.ndarray, fs: float, stamp_sec: int, joint="joint") -> JointTrajectory:
    header = Header()
    header.stamp.sec = stamp_sec
    return array_to_trajectory(header, [joint], np.arange(r.size) / fs, positions=r[:, None])


class Collector:
    def __init__(self, ros, msg_type, topic, qos=10):
        self.msgs = []
        self.sub = ros.node("collector_" + topic.strip("/").replace("/", "_")).create_subscription(
            msg_type, topic, self.msgs.append, qos)

    def statuses(self, node_name: str, level: bytes | None = None):
        return [s for m in self.msgs for s in m.status if s.name.endswith(node_name)
                and (level is None or s.level == level)]


def test_closed_loop_end_to_end_with_a_hot_reload(ros, trained_models):
    """reference → feedforward (positions, velocities, accelerations, effort) → plant in closed loop, by itself."""
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    plant = ros.add(PlantNode, parameters={**PD, **FAST})
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    pub_model = tester.create_publisher(String, "model_updated", ANNOUNCE_QOS)
    out = Collector(ros, JointTrajectory, "feedforward")
    ros.wait_for_subscribers(pub, 1)
    _, r = reference(SIMILAR)
    pub.publish(_traj(r, 1000.0, 1))
    ros.spin_until(lambda: len(plant.results) == 1, 30, "tracking of the model-only filter")
    pub_model.publish(String(data=str(trained_models["p"])))  # same directory as the configured model: allowed
    ros.spin_until(lambda: ff.model_for("joint").cost == "p", 10, "reload to the J_P model")
    pub.publish(_traj(r, 1000.0, 2))
    ros.spin_until(lambda: len(plant.results) == 2 and len(out.msgs) == 2, 30, "tracking of the J_P filter")
    first, second = plant.results[0], plant.results[1]
    assert second["rms"] <= 0.5 * first["rms"] and second["feedback_share"] < first["feedback_share"]
    assert [m.header.stamp.sec for m in out.msgs] == [1, 2]
    # one message carries everything: the reference, its derivatives (eq. 3) and the setpoints of predict
    msg = out.msgs[1]
    _, pos, fs = trajectory_to_array(msg, field="positions")
    d = discrete_derivatives(r, 1000.0, 2)
    np.testing.assert_array_equal(pos[:, 0], r)
    np.testing.assert_allclose([p.velocities[0] for p in msg.points], d[1], atol=1e-12)
    np.testing.assert_allclose([p.accelerations[0] for p in msg.points], d[2], atol=1e-12)
    _, effort, _ = trajectory_to_array(msg, field="effort")
    expected = load_model(trained_models["p"])(r, project_network_output=ff.params.project_network_output).f
    np.testing.assert_allclose(effort[:, 0], expected, rtol=0, atol=1e-12)
    # the plant ran exactly the core's loop on that message
    loop = simulate_loop(StribeckPlant(), r, d[1], expected, 1000.0, gains=FeedbackGains(**PD))
    assert second["rms"] == pytest.approx(loop.report()["rms"], rel=1e-12)


def _serving_trajectories(ros, model_path, **parameters):
    """feedforward_node on ``model_path``, a publisher on ``reference``, and collectors of its answers and events."""
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(model_path), **parameters})
    pub = ros.node("tester").create_publisher(JointTrajectory, "reference", 10)
    out = Collector(ros, JointTrajectory, "feedforward")
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.wait_for_subscribers(pub, 1)
    return ff, pub, out, diags


def test_bad_references_are_rejected_counted_and_the_next_one_is_served(ros, trained_models):
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["model"], max_samples=6000)
    _, r = reference(SIMILAR)
    bad_nan = r.copy()
    bad_nan[100] = np.nan
    ragged = _traj(r[:50], 1000.0, 5)
    ragged.points[7].positions = [1.0, 2.0]
    pub.publish(_traj(bad_nan, 1000.0, 1))
    pub.publish(_traj(r[::2], 500.0, 2))            # wrong sample rate
    pub.publish(_traj(r[:3], 1000.0, 3))            # too few samples for the basis
    pub.publish(_traj(np.concatenate([r, r]), 1000.0, 4))  # more than max_samples
    pub.publish(ragged)
    pub.publish(_traj(r, 1000.0, 6))
    ros.spin_until(lambda: len(out.msgs) == 1 and len(diags.statuses("feedforward_node", DiagnosticStatus.ERROR)) >= 5,
                   20, "5 rejections and 1 answer")
    errs = [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.ERROR)]
    assert "nan" in errs[0].lower() and "point 100" in errs[0]
    assert "500 Hz" in errs[1] and "1000 Hz" in errs[1]
    assert "at least 4 samples, got 3" in errs[2]
    assert "max_samples = 6000" in errs[3]
    assert "ragged trajectory: point 7" in errs[4]
    assert out.msgs[0].header.stamp.sec == 6
    assert ff.counts.snapshot() == {"received": 6, "answered": 1, "rejected": 5, "warned": 0, "resampled": 0,
                                    "late": 0, "fallback": 0, "held_back": 0, "stream_dropped": 0}


def test_durations_give_the_last_and_the_longest_of_each_status_period():
    from pgnn_ffw_ros.nodes.status import Durations

    d = Durations("answer")
    for seconds in (0.002, 0.0125, 0.001):
        d.add(seconds)
    assert d.values() == {"answer_ms_last": "1.000", "answer_ms_max": "12.500"}
    assert d.values() == {"answer_ms_last": "1.000", "answer_ms_max": "none"}
    d.add(0.0005)
    assert d.values() == {"answer_ms_last": "0.500", "answer_ms_max": "0.500"}


def test_the_status_gives_the_last_answer_time_and_the_longest_since_the_status_before(ros, trained_models):
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["model"])
    assert ff.answer_times.values() == {"answer_ms_last": "none", "answer_ms_max": "none"}
    _, r = reference(SIMILAR)
    pub.publish(_traj(r, 1000.0, 1))
    ros.spin_until(lambda: len(out.msgs) == 1, 20, "the answer")

    def answer_times():
        for status in reversed(diags.statuses("feedforward_node", DiagnosticStatus.OK)):
            values = {kv.key: kv.value for kv in status.values}
            if values.get("answer_ms_last", "none") != "none":
                return values
        return None

    ros.spin_until(lambda: answer_times() is not None, 5, "a status with the answer's time")
    last = answer_times()["answer_ms_last"]
    assert 0.0 < float(last) < 20_000.0
    bad = r.copy()
    bad[10] = np.nan
    pub.publish(_traj(bad, 1000.0, 2))
    ros.spin_until(lambda: ff.counts["rejected"] == 1, 20, "the rejection")
    ff.answer_times.values()  # a status period ends; in the next, nothing was answered
    assert ff.answer_times.values() == {"answer_ms_last": last, "answer_ms_max": "none"}  # a rejection is no answer


def _reference_warnings(diags) -> list[str]:
    """feedforward_node's warnings about the references themselves.

    Left out: "answered … after it was sent", which a loaded machine raises for any reference
    (one answer took 0.538 s against late_after_sec 0.5 in a suite run); it is counted as late, not warned.
    """
    return [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.WARN)
            if "after it was sent" not in s.message]


def test_a_reference_that_starts_moving_is_answered_as_eq_3_defines_it_and_warned_of(ros, trained_models):
    """A piece cut from the middle of a move: its first acceleration is a velocity times f_s, a force spike."""
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["model"])
    _, r = reference(SIMILAR)
    moving = r[np.argmax(np.abs(np.diff(r))):]  # from where it moves fastest
    pub.publish(_traj(moving, 1000.0, 1))
    ros.spin_until(lambda: len(out.msgs) == 1 and _reference_warnings(diags), 20, "the answer and its warning")
    (warning,) = _reference_warnings(diags)
    assert "joint 'joint'" in warning and "does not start at rest" in warning and "d2r jumps to" in warning
    _, effort, _ = trajectory_to_array(out.msgs[0], field="effort")
    expected = load_model(trained_models["model"])(moving)
    np.testing.assert_allclose(effort[:, 0], expected.f, rtol=0, atol=1e-12)
    assert expected.warnings and abs(expected.f[1]) > 10 * np.max(np.abs(expected.f[3:]))  # the spike itself
    assert ff.counts.snapshot()["warned"] == 1 and ff.counts.snapshot()["rejected"] == 0


def test_a_reference_beyond_the_training_data_is_answered_and_warned_of_one_like_the_data_is_not(ros, trained_models):
    """The paper's dissimilar reference (5 m/s, 100 m/s²) against data of at most 1 m/s and 3 m/s²."""
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["p"])
    _, similar = reference(SIMILAR)
    _, dissimilar = reference(DISSIMILAR)
    pub.publish(_traj(similar, 1000.0, 1))
    pub.publish(_traj(dissimilar, 1000.0, 2))
    ros.spin_until(lambda: len(out.msgs) == 2 and _reference_warnings(diags), 20, "both answers and one warning")
    (warning,) = _reference_warnings(diags)
    assert "joint 'joint'" in warning and "leaves the range of the training data" in warning
    assert "dr spans -5 … 5" in warning and "d2r spans -100 … 100" in warning
    model = load_model(trained_models["p"])
    for msg, r in zip(out.msgs, (similar, dissimilar)):
        _, effort, _ = trajectory_to_array(msg, field="effort")
        np.testing.assert_allclose(effort[:, 0], model(r).f, rtol=0, atol=1e-12)
    counts = ff.counts.snapshot()
    assert (counts["answered"], counts["warned"], counts["rejected"]) == (2, 1, 0)


def _waypoints(r: np.ndarray, stamp_sec: int, *fields: str) -> JointTrajectory:
    """The reference at 16 irregular instants, as a planner's waypoints with the derivatives in ``fields``."""
    index = np.unique(np.concatenate([[0, r.size - 1], np.random.default_rng(stamp_sec).choice(r.size, 14)]))
    derivatives = discrete_derivatives(r, 1000.0, 2)
    given = {f: derivatives[k][index, None] for k, f in ((1, "velocities"), (2, "accelerations")) if f in fields}
    header = Header()
    header.stamp.sec = stamp_sec
    return array_to_trajectory(header, ["joint"], 0.1 + index / 1000.0, positions=r[index, None], **given)


def test_waypoints_are_refused_by_default_and_sampled_on_the_spline_when_allowed(ros, trained_models):
    """Non-uniform ``time_from_start`` → the spline JointTrajectoryController runs, sampled at the model's rate."""
    _, r = reference(SIMILAR)
    quintic = _waypoints(r, 1, "velocities", "accelerations")
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["p"])
    pub.publish(quintic)
    ros.spin_until(lambda: diags.statuses("feedforward_node", DiagnosticStatus.ERROR), 20, "the refusal")
    (refusal,) = [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.ERROR)]
    assert "not uniform" in refusal and "resample_waypoints: true" in refusal
    ff.set_parameters([Parameter("resample_waypoints", value=True)])
    pub.publish(quintic)
    pub.publish(_traj(r, 1000.0, 2))  # already uniform at the model's rate: answered on its own points
    ros.spin_until(lambda: len(out.msgs) == 2, 20, "both answers")
    t, positions, fs = trajectory_to_array(out.msgs[0])
    d = decoded_from_message(quintic)
    expected = resample_waypoints(d.time_from_start, d.positions, velocities=d.velocities,
                                  accelerations=d.accelerations, sample_rate=1000.0)
    assert fs == pytest.approx(1000.0, rel=1e-9) and t[0] == pytest.approx(0.1, abs=1e-9)
    np.testing.assert_array_equal(positions[:, 0], expected.positions[:, 0])
    _, effort, _ = trajectory_to_array(out.msgs[0], field="effort")
    filt = load_model(trained_models["p"])(expected.positions[:, 0], project_network_output="auto")
    np.testing.assert_allclose(effort[:, 0], filt.f, rtol=0, atol=1e-12)
    assert [p.time_from_start for p in out.msgs[1].points] == [p.time_from_start for p in _traj(r, 1000.0, 2).points]
    late = _waypoints(r, 1, "velocities", "accelerations")
    for p in late.points:  # the same waypoints 31 years on: float seconds resolve only 0.12 µs there
        p.time_from_start.sec += 1_000_000_000
    pub.publish(late)
    ros.spin_until(lambda: len(out.msgs) == 3, 20, "the late answer")
    ns = np.array([p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in out.msgs[2].points])
    assert ns[0] == (1_000_000_000 * 10**9 + 100_000_000) and np.all(np.diff(ns) == 1_000_000)
    counts = ff.counts.snapshot()
    assert (counts["resampled"], counts["answered"], counts["rejected"], counts["warned"]) == (2, 3, 1, 0)


def test_waypoints_with_positions_only_are_interpolated_linearly_and_warned_of(ros, trained_models):
    ff, pub, out, diags = _serving_trajectories(ros, trained_models["model"], resample_waypoints=True)
    _, r = reference(SIMILAR)
    pub.publish(_waypoints(r, 3))
    ros.spin_until(lambda: len(out.msgs) == 1 and diags.statuses("feedforward_node", DiagnosticStatus.WARN), 20,
                   "the answer and its warning")
    warnings = [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.WARN)]
    assert any("interpolated linearly" in w for w in warnings)
    assert ff.counts.snapshot()["resampled"] == 1


def test_the_plant_runs_waypoints_on_its_grid_and_refuses_a_field_given_for_some_joints(ros):
    """As JointTrajectoryController: the spline through the waypoints at the loop's rate, effort between them."""
    plant = ros.add(PlantNode, parameters={**PD, **FAST, "sample_rate": 500.0})
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "feedforward", 10)
    response = Collector(ros, JointTrajectory, "response")
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.wait_for_subscribers(pub, 1)
    _, r = reference(SIMILAR)
    waypoints = _waypoints(r, 4, "velocities")
    d = decoded_from_message(waypoints)
    effort = 5.0 * d.velocities[:, 0]  # some feedforward on the waypoints
    for point, e in zip(waypoints.points, effort):
        point.effort = [float(e)]
    pub.publish(waypoints)
    ros.spin_until(lambda: len(plant.results) == 1 and len(response.msgs) == 1, 30, "the waypoints' run")
    grid = resample_waypoints(d.time_from_start, d.positions, velocities=d.velocities, sample_rate=500.0)
    x = grid.positions[:, 0]
    loop = simulate_loop(StribeckPlant(), x, discrete_derivatives(x, 500.0, 1)[1],
                         np.interp(grid.time, d.time_from_start, effort), 500.0, gains=FeedbackGains(**PD))
    assert plant.results[0]["n_samples"] == x.size
    assert plant.results[0]["rms"] == pytest.approx(float(np.sqrt(np.mean(loop.error ** 2))), rel=1e-12)
    t, y, fs = trajectory_to_array(response.msgs[0])
    assert fs == pytest.approx(500.0, rel=1e-9) and t[0] == pytest.approx(d.time_from_start[0], abs=1e-9)
    np.testing.assert_allclose(y[:, 0], loop.y, rtol=0, atol=1e-12)
    header = Header()
    two = array_to_trajectory(header, ["a", "b"], np.arange(r.size) / 1000.0, positions=np.c_[r, r])
    for point in two.points:
        point.effort = [1.0]  # one effort for two joints: refused, never run as feedback only
    pub.publish(two)
    ros.spin_until(lambda: diags.statuses("plant_node", DiagnosticStatus.ERROR), 20, "the refusal")
    (refusal,) = [s.message for s in diags.statuses("plant_node", DiagnosticStatus.ERROR)]
    assert "point 0 has 1 effort for 2 joint(s)" in refusal and len(plant.results) == 1


def test_joints_whose_models_differ_in_rate_cannot_share_a_resampled_grid(ros, trained_models):
    ff = ros.add(FeedforwardNode, parameters={"joint_names": ["x", "y"], "resample_waypoints": True,
                                              "model_paths": [str(trained_models["model"]), str(trained_models["p"])]})
    assert ff._sample_rate_for(["y", "x"]) == 1000.0
    slow = copy.copy(ff.model_for("y"))
    slow.sample_rate = 500.0
    ff._models["y"] = slow
    with pytest.raises(MessageError, match="'x': 1000 Hz, 'y': 500 Hz"):
        ff._sample_rate_for(["x", "y"])


def test_the_object_path_gives_the_same_setpoints_as_the_codec(ros, trained_models):
    codec = ros.add(FeedforwardNode, name="ff_codec", parameters={"model_path": str(trained_models["p"])})
    objects = ros.add(FeedforwardNode, name="ff_objects", parameters={"model_path": str(trained_models["p"]),
                                                                      "use_codec": False})
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    out = Collector(ros, JointTrajectory, "feedforward")
    ros.wait_for_subscribers(pub, 2)
    _, r = reference(SIMILAR)
    pub.publish(_traj(r, 1000.0, 9))
    ros.spin_until(lambda: len(out.msgs) == 2, 20, "both answers")
    a, b = out.msgs
    for field in ("positions", "velocities", "accelerations", "effort"):
        assert [list(getattr(p, field)) for p in a.points] == [list(getattr(p, field)) for p in b.points], field
    assert [p.time_from_start for p in a.points] == [p.time_from_start for p in b.points]
    assert codec.counts["answered"] == objects.counts["answered"] == 1


def test_samples_path_keeps_pairing_after_a_rejection(ros, trained_models):
    ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    plant = ros.add(PlantNode, parameters=FAST)
    tester = ros.node("tester")
    pub = tester.create_publisher(Float64MultiArray, "reference_samples", 10)
    out = Collector(ros, Float64MultiArray, "feedforward_samples")
    ros.wait_for_subscribers(pub, 2)
    _, r = reference(SIMILAR)
    bad = r.copy()
    bad[5] = np.inf
    pub.publish(array_to_samples(bad[:, None]))
    pub.publish(array_to_samples(r[:, None]))
    ros.spin_until(lambda: len(plant.results) == 1 and len(out.msgs) == 2, 30, "the valid samples reference")
    assert [samples_to_array(m).shape[0] for m in out.msgs] == [0, r.size]
    # paired with the right reference: the open-loop plant tracks it to the model's usual accuracy
    y = StribeckPlant().simulate(load_model(trained_models["model"])(r).f, 1000.0, initial_position=r[0])
    assert plant.results[0]["rms"] == pytest.approx(float(np.sqrt(np.mean((r - y) ** 2))), rel=1e-9)


def test_reload_failure_keeps_the_previous_model(ros, trained_models, tmp_path):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    tester = ros.node("tester")
    client = tester.create_client(Trigger, f"{ros.namespace}/feedforward_node/reload_model")
    assert client.wait_for_service(timeout_sec=10)
    broken = tmp_path / "broken.safetensors"
    broken.write_bytes(b"garbage")
    assert ff.set_parameters([Parameter("model_path", value=str(broken))])[0].successful
    fut = client.call_async(Trigger.Request())
    ros.spin_until(fut.done, 10, "reload_model response")
    assert not fut.result().success and "not a readable safetensors" in fut.result().message
    assert ff.model_for("joint").cost == "model"


def test_model_updated_outside_the_allowed_directory_is_refused(ros, trained_models, tmp_path):
    """Any participant can publish model_updated: it may name only files under model_directory."""
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    tester = ros.node("tester")
    pub = tester.create_publisher(String, "model_updated", ANNOUNCE_QOS)
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    elsewhere = tmp_path / "p.safetensors"
    elsewhere.write_bytes(trained_models["p"].read_bytes())
    ros.wait_for_subscribers(pub, 1)
    pub.publish(String(data=str(elsewhere)))
    ros.spin_until(lambda: diags.statuses("feedforward_node", DiagnosticStatus.ERROR), 10, "the refusal")
    errors = diags.statuses("feedforward_node", DiagnosticStatus.ERROR)
    assert "not under the allowed model directory" in errors[0].message
    assert ff.model_for("joint").cost == "model"


def test_a_node_without_a_model_says_so_every_second(ros, tmp_path):
    ros.add(FeedforwardNode, parameters={"model_path": str(tmp_path / "missing.safetensors")})
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.spin_until(lambda: len(diags.statuses("feedforward_node", DiagnosticStatus.WARN)) >= 2, 5,
                   "two periodic statuses")
    status = diags.statuses("feedforward_node", DiagnosticStatus.WARN)[-1]
    values = {kv.key: kv.value for kv in status.values}
    assert "no model loaded" in status.message and "no such model file" in values["last_error"]
    assert values["received"] == "0" and values["rejected"] == "0"


def test_a_node_started_without_a_model_says_once_what_it_waits_for(ros):
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.add(FeedforwardNode)
    ros.spin_until(lambda: diags.statuses("feedforward_node", DiagnosticStatus.WARN), 5, "a periodic status")
    said = [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.OK)]
    assert [m for m in said if m.startswith("no model configured yet")] == said[:1] and len(said) == 1, said


@pytest.mark.parametrize("on_recording, said", [
    (False, "idle until ~/train is called (no dataset_path set yet)"),
    (True, "idle until a bag is announced on recording_done")])
def test_a_trainer_says_once_what_starts_a_training(ros, on_recording, said):
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.add(TrainerNode, parameters={"train_on_recording": on_recording})
    ros.spin_until(lambda: len(diags.statuses("trainer_node", DiagnosticStatus.WARN)) + len(
        diags.statuses("trainer_node", DiagnosticStatus.OK)) >= 2, 5, "the event and a periodic status")
    events = [s.message for s in diags.statuses("trainer_node", DiagnosticStatus.OK) if s.message.startswith("idle")]
    assert len(events) == 1 and events[0].startswith(said), events


def test_parameters_are_validated_by_the_core(ros, trained_models):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    res = ff.set_parameters([Parameter("joint_names", value=["a"]), Parameter("model_paths", value=["x"])])
    assert not res[0].successful and "not both" in res[0].reason
    res = ff.set_parameters([Parameter("stream_rate_hz", value=-1.0)])
    assert not res[0].successful and "parameter stream_rate_hz must be >= 0" in res[0].reason
    res = ff.set_parameters([Parameter("project_network_output", value="maybe")])
    assert not res[0].successful and "must be one of" in res[0].reason
    plant = ros.add(PlantNode)
    assert not plant.set_parameters([Parameter("mass", value=-1.0)])[0].successful
    assert plant.set_parameters([Parameter("mass", value=6)])[0].successful  # an integer is a valid double
    assert plant.plant.mass == 6.0
    ref = ros.add(ReferenceNode, parameters={"start_delay": 100.0})
    res = ref.set_parameters([Parameter("format", value="video")])
    assert not res[0].successful and "format" in res[0].reason
    res = ref.set_parameters([Parameter("max_velocity", value=1e-9)])
    assert not res[0].successful and "max_samples" in res[0].reason  # would be 7 TiB of samples
    trainer = ros.add(TrainerNode)
    for name, value, needle in [("cost", "magic", "must be one of"), ("theta_init", "random", "theta_init"),
                                ("fixed_theta", "0,1", "fixed_theta has 2 entries"),
                                ("fixed_theta", "0,one,5", "must be a number"), ("seed", -1, "seed must be >= 0"),
                                ("tolerance", 0.0, "tolerance must be > 0"), ("adam_lr", 0.0, "adam_lr must be > 0"),
                                ("region", "speed=0:1", "not a network input"), ("lam", "abc", "must be a number")]:
        res = trainer.set_parameters([Parameter(name, value=value)])
        assert not res[0].successful and needle in res[0].reason, (name, res[0].reason)
    assert trainer.set_parameters([Parameter("fixed_theta", value="0,1,5")])[0].successful
    assert trainer.configuration()[0].fixed_theta == (0.0, 1.0, 5.0)
    assert trainer.set_parameters([Parameter("lowpass_hz", value=0.0)])[0].successful  # 0 is off
    assert trainer.configuration()[0].lowpass_hz is None


def test_multi_joint_models(ros, trained_models):
    ros.add(FeedforwardNode, parameters={"joint_names": ["x", "y"],
                                         "model_paths": [str(trained_models["model"]), str(trained_models["p"])]})
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    out = Collector(ros, JointTrajectory, "feedforward")
    ros.wait_for_subscribers(pub, 1)
    _, r = reference(SIMILAR)
    header = Header()
    header.stamp.sec = 7
    both = np.stack([r, 0.5 * r], axis=1)
    pub.publish(array_to_trajectory(header, ["y", "x"], np.arange(r.size) / 1000.0, positions=both))
    ros.spin_until(lambda: len(out.msgs) == 1, 20, "two-joint feedforward")
    _, effort, _ = trajectory_to_array(out.msgs[0], field="effort")
    np.testing.assert_allclose(effort[:, 0], load_model(trained_models["p"])(r, project_network_output="auto").f,
                               atol=1e-12)
    np.testing.assert_allclose(effort[:, 1], load_model(trained_models["model"])(0.5 * r).f, atol=1e-12)


def test_unmodelled_joints_are_answered_with_zero_effort_and_unknown_ones_refused(ros, trained_models):
    """An arm's group with a model for one joint: the others get no feedforward, by name, not by accident."""
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]),
                                              "unmodelled_joints": ["wrist", "gripper"]})
    strict = ros.add(FeedforwardNode, name="ff_strict", parameters={"model_path": str(trained_models["model"])})
    pub = ros.node("tester").create_publisher(JointTrajectory, "reference", 10)
    out = Collector(ros, JointTrajectory, "feedforward")
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.wait_for_subscribers(pub, 2)
    _, r = reference(SIMILAR)
    header = Header()
    header.stamp.sec = 8
    three = np.stack([0.3 * r, r, -r], axis=1)
    pub.publish(array_to_trajectory(header, ["wrist", "x", "gripper"], np.arange(r.size) / 1000.0, positions=three))
    ros.spin_until(lambda: len(out.msgs) == 1 and diags.statuses("ff_strict", DiagnosticStatus.ERROR), 20,
                   "the answer and the strict node's refusal")
    _, effort, _ = trajectory_to_array(out.msgs[0], field="effort")
    assert np.all(effort[:, [0, 2]] == 0.0)
    np.testing.assert_allclose(effort[:, 1], load_model(trained_models["model"])(r).f, rtol=0, atol=1e-12)
    for k, field in ((1, "velocities"), (2, "accelerations")):  # eq. (3) for every joint, modelled or not
        _, motion, _ = trajectory_to_array(out.msgs[0], field=field)
        for j in range(3):
            np.testing.assert_array_equal(motion[:, j], discrete_derivatives(three[:, j], 1000.0, 2)[k])
    (refusal,) = [s.message for s in diags.statuses("ff_strict", DiagnosticStatus.ERROR)]
    assert "serves one joint, the reference has 3" in refusal
    assert ff.counts["answered"] == 1 and strict.counts["rejected"] == 1
    with pytest.raises(MessageError, match="every joint of the reference is in unmodelled_joints"):
        ff.compute(["wrist"], r[:, None], 1000.0)


def test_the_answers_motion_is_the_filters_own_pass_where_it_went_to_the_second_order():
    """Where a filter computed r⁽¹⁾ and r⁽²⁾ they are not computed again; else (order 1, unmodelled) they are."""
    from types import SimpleNamespace

    from pgnn_ffw_ros.nodes.feedforward_node import velocities_and_accelerations

    r = np.stack([np.sin(0.01 * np.arange(50.0)) * s for s in (1.0, 2.0, 3.0)], axis=1)
    own = np.arange(150.0).reshape(3, 50)  # not eq. (3) of r: so taking it shows
    outputs = [SimpleNamespace(derivatives=own), SimpleNamespace(derivatives=np.ones((2, 50))), None]
    velocities, accelerations = velocities_and_accelerations(r, 500.0, outputs)
    np.testing.assert_array_equal(velocities[:, 0], own[1])
    np.testing.assert_array_equal(accelerations[:, 0], own[2])
    for j in (1, 2):
        d = discrete_derivatives(r[:, j], 500.0, 2)
        np.testing.assert_array_equal(velocities[:, j], d[1])
        np.testing.assert_array_equal(accelerations[:, j], d[2])


def test_a_joint_both_modelled_and_unmodelled_is_refused():
    from pgnn_ffw_ros.core.errors import OptionError
    from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardParameters

    with pytest.raises(OptionError, match=r"joints \['x'\] are in both"):
        FeedforwardParameters(joint_names=("x", "y"), model_paths=("a", "b"), unmodelled_joints=("x", "z"))


@pytest.mark.parametrize("pacing, priority", [({}, DEFAULT_PRIORITY), ({"stream_busy_wait": True}, 0),
                                              ({"stream_thread_priority": 5}, 5), ({"stream_thread_priority": 0}, 0)])
def test_streaming_plays_every_setpoint_in_order(ros, trained_models, pacing, priority):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]), "stream_rate_hz": 500.0,
                                              **pacing})
    assert ff._pacer.busy_wait == pacing.get("stream_busy_wait", False)
    assert ff._pacer.priority == priority  # a busy-waiting thread stays at normal priority
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    cmds = Collector(ros, Float64MultiArray, "commands", STREAM_QOS)
    ros.wait_for_subscribers(pub, 1)
    _, r = reference(SIMILAR)
    pub.publish(_traj(r[:300], 1000.0, 1))
    ros.spin_until(lambda: len(cmds.msgs) >= 300, 20, "300 streamed commands")
    ros.spin_for(0.1)
    assert len(cmds.msgs) == 300 and len(cmds.msgs[0].data) == 1
    expected = load_model(trained_models["model"])(r[:300]).f
    np.testing.assert_allclose([m.data[0] for m in cmds.msgs], expected, atol=1e-12)


def test_a_refused_stream_priority_is_a_warning_naming_the_remedy(ros, trained_models, monkeypatch):
    from pgnn_ffw_ros.nodes import pacing

    def refuse(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(pacing.os, "sched_setscheduler", refuse)
    diags = Collector(ros, DiagnosticArray, "/diagnostics", 100)
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]), "stream_rate_hz": 1000.0})

    def warned():
        return [s.message for s in diags.statuses("feedforward_node", DiagnosticStatus.WARN) if "priority" in s.message]

    ros.spin_until(warned, 10, "the WARN")
    (warn,) = warned()
    assert "normal priority" in warn and f"rtprio limit of at least {DEFAULT_PRIORITY}" in warn
    assert "stream_thread_priority to 0" in warn
    assert ff._pacer.priority == DEFAULT_PRIORITY and ff._pacer.priority_error  # and it still plays
    assert ff.set_parameters([Parameter("stream_thread_priority", value=30)])[0].successful
    ros.spin_until(lambda: len(warned()) == 2, 10, "the second WARN")
    assert "at least 30" in warned()[1] and ff._pacer.priority == 30  # the stream was restarted with it
    assert ff.set_parameters([Parameter("stream_busy_wait", value=True)])[0].successful
    assert ff._pacer.busy_wait and ff._pacer.priority == 0  # spinning at real-time priority would starve DDS
    assert ff.set_parameters_atomically([Parameter("stream_busy_wait", value=False),
                                         Parameter("stream_thread_priority", value=0)]).successful
    assert not ff._pacer.busy_wait and ff._pacer.priority == 0 and ff._pacer.priority_error is None
    ros.spin_for(0.3)
    assert len(warned()) == 2  # neither asked for SCHED_FIFO


def test_qos_overrides_per_topic_the_ros_way(ros, trained_models):
    """``qos_overrides.<topic>.publisher.…`` makes one topic best effort; other topics and the shared profile don't."""
    ns = ros.namespace
    key = f"qos_overrides.{ns}/commands.publisher."
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]), "stream_rate_hz": 1000.0,
                                              key + "reliability": "best_effort", key + "depth": 7})
    graph = {topic: [i.qos_profile.reliability for i in ff.get_publishers_info_by_topic(f"{ns}/{topic}")]
             for topic in ("commands", "feedforward", "feedforward_samples")}
    assert graph == {"commands": [ReliabilityPolicy.BEST_EFFORT], "feedforward": [ReliabilityPolicy.RELIABLE],
                     "feedforward_samples": [ReliabilityPolicy.RELIABLE]}
    assert ff.get_parameter(key + "depth").value == 7
    assert STREAM_QOS.reliability == ReliabilityPolicy.RELIABLE and STREAM_QOS.depth == DEPTH
    res = ff.set_parameters([Parameter(key + "reliability", value="reliable")])
    assert not res[0].successful and "read-only" in res[0].reason
    # and the stream reaches a best-effort reader, every sample in order
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    cmds = Collector(ros, Float64MultiArray, "commands",
                     QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    ros.wait_for_subscribers(pub, 1)
    ros.spin_until(lambda: cmds.sub.get_publisher_count() == 1, 10, "the best-effort reader matched")
    _, r = reference(SIMILAR)
    pub.publish(_traj(r[:200], 1000.0, 1))
    ros.spin_until(lambda: len(cmds.msgs) >= 200, 20, "200 streamed commands")
    np.testing.assert_allclose([m.data[0] for m in cmds.msgs], load_model(trained_models["model"])(r[:200]).f,
                               atol=1e-12)


def test_a_peer_with_an_incompatible_qos_is_reported_on_diagnostics(ros, trained_models):
    """A best-effort planner publishing references to the node's reliable reader: nothing flows, and it says so."""
    ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    diag = Collector(ros, DiagnosticArray, "/diagnostics", 100)
    planner = ros.node("planner").create_publisher(JointTrajectory, "reference",
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def reported():
        return [s for s in diag.statuses("feedforward_node", DiagnosticStatus.ERROR) if "incompatible" in s.message]

    ros.spin_until(reported, 10, "the incompatible publisher reported")
    status = reported()[0]
    assert f"{ros.namespace}/reference" in status.message and "reliability" in status.message
    assert f"qos_overrides.{ros.namespace}/reference.subscription.reliability" in status.message
    assert planner.get_subscription_count() == 0
    # and the other way round: a reader that asks the node's volatile setpoints for transient-local durability
    from rclpy.qos import DurabilityPolicy

    ros.node("late_reader").create_subscription(JointTrajectory, "feedforward", lambda m: None,
                                                QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ros.spin_until(lambda: any("feedforward has" in s.message and "(durability)" in s.message for s in reported()),
                   10, "the incompatible subscription reported")


def test_an_overridden_depth_is_checked_before_the_middleware_sees_it():
    from rclpy.qos import HistoryPolicy

    from pgnn_ffw_ros.nodes.qos import check_overridden_qos

    def ok(history, depth):
        return check_overridden_qos(QoSProfile(history=history, depth=depth)).successful

    assert ok(HistoryPolicy.KEEP_LAST, 1) and ok(HistoryPolicy.KEEP_ALL, 0)
    with pytest.warns(UserWarning, match="zero depth"):  # rclpy's own warning on building such a profile
        assert not ok(HistoryPolicy.KEEP_LAST, 0)
    assert not ok(HistoryPolicy.KEEP_ALL, -1)
    reason = check_overridden_qos(QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=-1)).reason
    assert "depth must be >= 1" in reason and "-1" in reason


def test_the_components_are_published_to_a_listener_and_add_up(ros, trained_models):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["p"])})
    tester = ros.node("tester")
    pub = tester.create_publisher(Float64MultiArray, "reference_samples", 10)
    out = Collector(ros, Float64MultiArray, "feedforward_samples")
    parts = Collector(ros, Float64MultiArray, "feedforward_components")
    ros.wait_for_subscribers(pub, 1)
    ros.wait_for_subscribers(ff._pub_components, 1)  # the node publishes components only to a listener
    _, r = reference(SIMILAR)
    pub.publish(array_to_samples(r[:, None]))
    ros.spin_until(lambda: out.msgs and parts.msgs, 20, "setpoints and components")
    dims = [(d.label, d.size) for d in parts.msgs[0].layout.dim]
    assert dims == [("components", 2), ("samples", r.size), ("joints", 1)]
    f_m, f_c = np.asarray(parts.msgs[0].data).reshape(2, r.size)
    np.testing.assert_allclose(f_m + f_c, samples_to_array(out.msgs[0])[:, 0], atol=1e-12)
    assert np.abs(f_c).max() > 0  # a J_P model: the network contributes


def test_compute_threads_give_the_filter_setpoints_on_a_long_reference(ros, trained_models, monkeypatch):
    import pgnn_ffw_ros.core.model as core_model

    asked = []
    evaluate = core_model.evaluate_network
    monkeypatch.setattr(core_model, "evaluate_network",
                        lambda net, x, *, threads: asked.append(threads) or evaluate(net, x, threads=threads))
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["p"]), "compute_threads": 2})
    assert ff.params.compute_threads == 2
    tester = ros.node("tester")
    pub = tester.create_publisher(Float64MultiArray, "reference_samples", 10)
    out = Collector(ros, Float64MultiArray, "feedforward_samples")
    ros.wait_for_subscribers(pub, 1)
    t = np.arange(40_000) / 1000.0  # 40,000 samples: two blocks of the network
    r = 0.1 * np.sin(2 * np.pi * 0.25 * t)
    pub.publish(array_to_samples(r[:, None]))
    ros.spin_until(lambda: out.msgs, 30, "setpoints")
    assert asked == [2]  # the node's parameter reached the network's evaluation
    expected = load_model(trained_models["p"])(r, project_network_output=ff.params.project_network_output).f
    assert asked == [2, 1]
    # to round-off: torch's vector kernels may take a block's last rows through their scalar tail
    np.testing.assert_allclose(samples_to_array(out.msgs[0])[:, 0], expected, rtol=0,
                               atol=8 * np.spacing(np.abs(expected).max()))


def test_the_plant_records_one_joint_state_per_control_sample(ros):
    """The excitation runs with feedback only; joint_states has one stamped sample per control cycle."""
    # Paced in real time: a reader in this process may not fall 5,000 samples behind (nodes/qos.py), and
    # this executor also serves the plant; at twice real time it fell behind once on a loaded CI machine.
    plant = ros.add(PlantNode, parameters={**PD, "realtime_factor": 1.0, "encoder_resolution": 1e-6})
    # The reader is matched before the excitation starts: joint_states is volatile, so a sample published
    # before the match is not this reader's (in a slow phase of the VM, the first 116 of 7301 were not).
    states = Collector(ros, JointState, "joint_states", STREAM_QOS)
    ros.wait_for_subscribers(plant._pub_states, 1)
    ros.add(ReferenceNode, parameters={"mode": "excitation", "excitation_moves": 1, "start_delay": 0.1})
    ros.spin_until(lambda: len(plant.results) == 1, 30, "the excitation's report")
    n = plant.results[0]["n_samples"]
    try:
        ros.spin_until(lambda: len(states.msgs) >= n, 60, f"{n} joint states")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; {len(states.msgs)} arrived") from None
    assert len(states.msgs) == n
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in states.msgs])
    np.testing.assert_array_equal(np.diff(stamps), 1_000_000)  # 1 ms apart: the simulated sample time
    pos = np.array([m.position[0] for m in states.msgs])
    np.testing.assert_allclose(pos / 1e-6, np.round(pos / 1e-6), atol=1e-6)  # quantised to the encoder
    assert plant.results[0]["feedback_share"] == pytest.approx(1.0)  # no feedforward: all feedback
    assert 0 < plant.results[0]["rms"] < 0.05


def test_trainer_trains_without_blocking_announces_and_reports(ros, tmp_path, small_csv):
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(small_csv),
                                               "model_path": str(tmp_path / "m.safetensors"),
                                               "cost": "p", "lbfgs_iterations": 20, "region": "dr=-0.6:0.6",
                                               "outside_weight": 2.0})
    tester = ros.node("tester")
    got = []
    tester.create_subscription(String, "model_updated", got.append, ANNOUNCE_QOS)
    train = tester.create_client(Trigger, f"{ros.namespace}/trainer_node/train")
    status = tester.create_client(Trigger, f"{ros.namespace}/trainer_node/status")
    assert train.wait_for_service(timeout_sec=10)
    fut = train.call_async(Trigger.Request())
    ros.spin_until(fut.done, 10, "train response")
    assert fut.result().success and "started" in fut.result().message
    ros.spin_until(lambda: got, 120, "model_updated")
    assert got[0].data == str(tmp_path / "m.safetensors")
    model = load_model(got[0].data)
    assert model.cost == "p" and model.metadata["training"]["region"] == "dr=-0.6:0.6"
    assert model.metadata["options"]["outside_weight"] == 2.0
    fut = status.call_async(Trigger.Request())
    ros.spin_until(fut.done, 10, "status response")
    assert fut.result().success and json.loads(fut.result().message)["state"] == "succeeded"
    assert not trainer.busy()


def test_the_trainer_gives_freed_memory_back_after_every_training(ros, tmp_path, small_csv, monkeypatch):
    import pgnn_ffw_ros.nodes.trainer_node as trainer_module

    released = []
    monkeypatch.setattr(trainer_module, "release_freed_memory", lambda: released.append(trainer.last_result) or True)
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(small_csv), "cost": "model",
                                               "model_path": str(tmp_path / "m.safetensors")})
    for path, state in ((str(small_csv), "succeeded"), (str(tmp_path / "missing.csv"), "failed")):
        assert trainer.start_training(path)[0]
        ros.spin_until(lambda: not trainer.busy() and trainer.last_result["state"] == state, 60, state)
    assert len(released) == 2  # once per training, whatever its end


def test_a_model_path_that_would_destroy_a_file_fails_the_training_before_it_starts(
        ros, tmp_path, small_csv, monkeypatch):
    import pgnn_ffw_ros.core.training as training

    trained = []
    monkeypatch.setattr(training, "train", lambda *a, **k: trained.append(a))
    before = small_csv.read_bytes()
    other = tmp_path / "notes.txt"
    other.write_text("a user's file")
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(small_csv), "model_path": str(small_csv)})
    for path, needle in ((small_csv, "is also an input of this command"), (other, "exists and is not a model file")):
        trainer.set_parameters([Parameter("model_path", value=str(path))])
        assert trainer.start_training()[0]
        ros.spin_until(lambda: not trainer.busy(), 30, "the training's end")
        assert trainer.last_result["state"] == "failed" and needle in trainer.last_result["message"], \
            trainer.last_result
    assert trained == [] and small_csv.read_bytes() == before and other.read_text() == "a user's file"


def test_a_training_on_noisy_data_warns_on_diagnostics(ros, tmp_path, small_dataset):
    """Quantised positions with the low-pass off (``lowpass_hz: 0.0``, against the ``auto`` default)."""
    from pgnn_ffw_ros.core.data import Dataset, Trajectory, write_dataset

    q = 1e-5
    coarse = Dataset([Trajectory(t.trajectory_id, t.t, np.round(t.r / q) * q, t.f) for t in small_dataset.trajectories],
                     small_dataset.sample_rate)
    write_dataset(coarse, tmp_path / "coarse.csv")
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(tmp_path / "coarse.csv"), "cost": "model",
                                               "model_path": str(tmp_path / "m.safetensors"), "lowpass_hz": 0.0,
                                               "train_on_start": True})
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.spin_until(lambda: diags.statuses("trainer_node", DiagnosticStatus.WARN), 30, "the warning")
    # The warning goes out before the training's result and announcement: the thread must end before the
    # node is destroyed, or it reports into a destroyed node.
    trainer._worker.join(30)
    assert not trainer._worker.is_alive() and trainer.last_result["state"] == "succeeded"
    message = diags.statuses("trainer_node", DiagnosticStatus.WARN)[0].message
    assert "d2r of the training data is about" in message and "lowpass_hz" in message
    assert load_model(tmp_path / "m.safetensors").metadata["options"]["lowpass_hz"] is None


def test_a_training_whose_network_does_not_help_writes_the_model_alone_and_warns(ros, tmp_path,
                                                                                 stiff_axis_recording):
    """J_P on a recording where its network does 3.2× the model alone's held-out error: the drop, as a WARN."""
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(stiff_axis_recording), "cost": "p",
                                               "model_path": str(tmp_path / "m.safetensors"), "seed": 0,
                                               "train_on_start": True})
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    dropped = lambda: [s.message for s in diags.statuses("trainer_node", DiagnosticStatus.WARN)  # noqa: E731
                       if "it was dropped" in s.message]
    ros.spin_until(dropped, 60, "the drop's warning")
    trainer._worker.join(60)
    assert not trainer._worker.is_alive() and trainer.last_result["state"] == "succeeded"
    assert trainer.last_result["message"].startswith("trained model (the network of cost p was dropped)")
    model = load_model(tmp_path / "m.safetensors")
    assert model.cost == "model" and model.network is None and model.metadata["network_dropped"]["cost"] == "p"


def test_a_training_that_ends_after_its_node_is_destroyed_raises_nothing(ros, tmp_path, small_csv, monkeypatch):
    """A shut-down node whose training thread finishes later: its announcement must not die in the thread."""
    import threading

    from rclpy.parameter import Parameter

    raised = []
    monkeypatch.setattr(threading, "excepthook", raised.append)
    params = {"dataset_path": str(small_csv), "model_path": str(tmp_path / "m.safetensors"), "cost": "p",
              "lbfgs_iterations": 30, "train_on_start": True}
    trainer = TrainerNode(context=ros.context, namespace=ros.namespace,
                          parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    assert trainer.busy()
    trainer.destroy_node()
    trainer._worker.join(120)
    assert not trainer._worker.is_alive() and raised == []
    assert trainer.last_result["state"] == "succeeded" and (tmp_path / "m.safetensors").exists()


def test_a_failing_training_is_reported_and_the_node_lives_on(ros, tmp_path):
    garbage = tmp_path / "garbage.csv"
    garbage.write_bytes(bytes(range(256)) * 40)
    ros.add(TrainerNode, parameters={"dataset_path": str(garbage), "model_path": str(tmp_path / "m.safetensors"),
                                     "train_on_start": True})
    tester = ros.node("tester")
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    status = tester.create_client(Trigger, f"{ros.namespace}/trainer_node/status")
    ros.spin_until(lambda: diags.statuses("trainer_node", DiagnosticStatus.ERROR), 20, "the failure")
    assert "not UTF-8 text" in diags.statuses("trainer_node", DiagnosticStatus.ERROR)[0].message
    assert status.wait_for_service(timeout_sec=10)
    fut = status.call_async(Trigger.Request())
    ros.spin_until(fut.done, 10, "status response")
    state = json.loads(fut.result().message)
    assert not fut.result().success and state["state"] == "failed" and "not UTF-8" in state["message"]
    assert not (tmp_path / "m.safetensors").exists()


def test_a_failure_while_the_node_shuts_down_is_not_reported_as_a_rejection(ros, trained_models, monkeypatch):
    """Ctrl-C while the plant runs a trajectory: its publish fails with "publisher's context is invalid",
    which is the shutdown's failure, not the trajectory's, and gets no ERROR."""
    from pgnn_ffw_ros.nodes.common import RCLError

    nodes = [ros.add(PlantNode), ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})]
    failure = RCLError("Failed to publish: publisher's context is invalid, at rcl/publisher.c:423")
    errors = []
    for node in nodes:
        monkeypatch.setattr(node.status, "event", lambda level, message, values=None: errors.append(message))
        node._reject("a trajectory", failure)  # the context is up: a rejection, reported
    assert len(errors) == 2 and all(node.counts["rejected"] == 1 for node in nodes)
    monkeypatch.setattr(type(ros.context), "ok", lambda self: False)
    for node in nodes:
        node._reject("a trajectory", failure)
    assert len(errors) == 2 and all(node.counts["rejected"] == 1 for node in nodes)


def test_reference_node_publishes_make4_reference(ros):
    # The reader first, and the node's default delay before its one volatile send: in a slow phase of the VM
    # a reader took more than 0.1 s to be matched (test_the_plant_records_one_joint_state_per_control_sample).
    got = Collector(ros, Float64MultiArray, "reference_samples")
    ref = ros.add(ReferenceNode, parameters={"format": "samples"})
    ros.spin_until(lambda: got.msgs, 10, "a reference")
    np.testing.assert_array_equal(samples_to_array(got.msgs[0])[:, 0], reference(SIMILAR)[1])
    assert ref.sent == 1


def test_a_recording_whose_writes_fail_says_so_and_is_not_announced(ros, tmp_path):
    """A full disk mid-recording: an ERROR, the lost messages counted, and no recording_done for the trainer."""
    from pgnn_ffw_ros.nodes.recorder_node import RecorderNode

    recorder = ros.add(RecorderNode, parameters={"out": str(tmp_path / "bag")})
    written = []
    real_write = recorder.bag.write

    def write(*item):
        if len(written) >= 3:
            raise OSError(28, "No space left on device")
        written.append(real_write(*item))

    recorder.bag.write = write
    announced = Collector(ros, String, "recording_done", ANNOUNCE_QOS)
    pub = ros.node("machine").create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: recorder._subscribed, 10, "the recorder's subscription")
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10, "the recorder matched")
    for k in range(10):
        msg = JointState(name=["joint"], position=[float(k)], velocity=[0.0], effort=[0.0])
        pub.publish(msg)
    ros.spin_until(lambda: recorder.lost == 7, 10, "seven messages counted as lost")
    recorder.finish()
    ros.spin_for(0.5)
    assert len(written) == 3 and "No space left on device" in recorder.write_error
    assert recorder.finished.is_set() and not announced.msgs
    level, message, _ = recorder._summary()
    assert level == DiagnosticStatus.ERROR and "7 message(s) lost" in message


def test_a_recording_that_cannot_be_put_on_disk_says_so_and_is_not_announced(ros, tmp_path):
    """The periodic sync failing (a full disk at fsync): an ERROR, what follows counted lost, no announcement."""
    from pgnn_ffw_ros.nodes.recorder_node import RecorderNode

    recorder = ros.add(RecorderNode, parameters={"out": str(tmp_path / "bag"), "flush_period_sec": 0.05})
    syncs = []

    def sync():
        syncs.append(1)
        raise OSError(28, "No space left on device")

    recorder.bag.sync = sync
    announced = Collector(ros, String, "recording_done", ANNOUNCE_QOS)
    pub = ros.node("machine").create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: recorder._subscribed, 10, "the recorder's subscription")
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10, "the recorder matched")
    pub.publish(JointState(name=["joint"], position=[0.0], velocity=[0.0], effort=[0.0]))
    ros.spin_until(lambda: recorder.write_error is not None, 10, "the failed sync")
    pub.publish(JointState(name=["joint"], position=[1.0], velocity=[0.0], effort=[0.0]))
    ros.spin_until(lambda: recorder.lost >= 1, 10, "a message counted as lost")
    recorder.finish()
    ros.spin_for(0.3)
    assert len(syncs) == 1 and "No space left on device" in recorder.write_error
    assert recorder.finished.is_set() and not announced.msgs
    assert recorder._summary()[0] == DiagnosticStatus.ERROR


def test_a_type_outside_the_standard_messages_is_recorded_with_its_installed_definition(ros, tmp_path):
    """nav_msgs/Goals is installed but not in rosbags' Jazzy type store, as a machine's own message types are:
    it goes into the bag with its definition from share/nav_msgs/msg, whose hash is the one ROS computed."""
    from nav_msgs.msg import Goals
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Reader

    from pgnn_ffw_ros.nodes.recorder_node import RecorderNode

    recorder = ros.add(RecorderNode, parameters={"out": str(tmp_path / "bag"), "topics": ["goals", "joint_states"]})
    machine = ros.node("machine")
    goals = machine.create_publisher(Goals, "goals", STREAM_QOS)
    states = machine.create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: len(recorder._readers) == 2, 10, "both topics subscribed")
    ros.spin_until(lambda: goals.get_subscription_count() >= 1 and states.get_subscription_count() >= 1, 10,
                   "the recorder matched")
    sent = Goals()
    sent.header.frame_id = "map"
    goals.publish(sent)
    states.publish(JointState(name=["joint"], position=[0.0], velocity=[0.0], effort=[0.0]))
    ros.spin_until(lambda: sum(recorder.bag.counts.values()) == 2, 10, "both messages written")
    recorder.finish()
    with Reader(tmp_path / "bag") as reader:
        goal = next(c for c in reader.connections if c.topic.endswith("/goals"))
        raw = [bytes(r) for c, _, r in reader.messages() if c is goal or c.id == goal.id]
    assert raw == [bytes(serialize_message(sent))]
    # the hash ROS 2 itself computed for the type (its type description, share/nav_msgs/msg/Goals.json)
    assert goal.digest == "RIHS01_02305a51633b5c04d8979b878a7577cafd422f8a07465c878b17a920af3759e9"


def test_a_type_without_an_installed_definition_is_refused_and_the_others_are_recorded(ros, tmp_path, monkeypatch):
    from nav_msgs.msg import Goals

    from pgnn_ffw_ros.nodes import recorder_node

    # Where definitions are looked for holds none (the Python class stays importable).
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    monkeypatch.setattr(sys, "prefix", str(tmp_path))
    recorder = ros.add(recorder_node.RecorderNode, parameters={"out": str(tmp_path / "bag"),
                                                               "topics": ["goals", "joint_states"]})
    machine = ros.node("machine")
    goals = machine.create_publisher(Goals, "goals", STREAM_QOS)
    states = machine.create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: len(recorder._subscribed) == 2, 10, "both topics seen")
    ros.spin_until(lambda: states.get_subscription_count() >= 1, 10, "the recorder matched")
    goals.publish(Goals())
    states.publish(JointState(name=["joint"], position=[0.0], velocity=[0.0], effort=[0.0]))
    ros.spin_until(lambda: sum(recorder.bag.counts.values()) == 1, 10, "the joint state written")
    assert "nav_msgs/msg/Goals is not one of ROS 2 Jazzy's standard messages and no definition of it is " \
           "installed (share/<package>/msg/<Type>.msg" in recorder.status.last_error
    assert goals.get_subscription_count() == 0
    recorder.finish()
    assert _bag_topics(tmp_path / "bag") == {f"{ros.namespace}/joint_states": 1}


def _bag_topics(bag) -> dict[str, int]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def test_the_recorder_takes_a_backlog_in_few_wakeups_and_logs_each_message_at_its_reception(ros, tmp_path):
    """500 joint states sent while the recorder's executor does not spin: all in the bag, in order.

    Taken one per executor wake-up, they would need 500 spins, and their bag times would be the times of
    the spins, after the first spin began.
    """
    import time

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from pgnn_ffw_ros.nodes.recorder_node import RecorderNode

    recorder = ros.add(RecorderNode, parameters={"out": str(tmp_path / "bag")})
    pub = ros.node("machine").create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: recorder._subscribed, 10, "the recorder's subscription")
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10, "the recorder matched")
    first_sent = time.time_ns()
    for k in range(500):
        pub.publish(JointState(name=["joint"], position=[float(k)], velocity=[0.0], effort=[0.0]))
    spins, first_spin, deadline = 0, time.time_ns(), time.monotonic() + 20
    while recorder._queue.qsize() + sum(recorder.bag.counts.values()) < 500 and time.monotonic() < deadline:
        ros.executor.spin_once(timeout_sec=0.05)
        spins += 1
    recorder.finish()
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "bag") as bag:
        logged = [(t, typestore.deserialize_cdr(raw, c.msgtype).position[0]) for c, t, raw in bag.messages()]
    assert [p for _, p in logged] == [float(k) for k in range(500)]
    assert spins <= 50, spins
    times = np.array([t for t, _ in logged])
    # reception times: the first message came before the executor took any (a take time would be after)
    assert np.all(np.diff(times) >= 0) and first_sent <= times[0] < first_spin


def test_a_recorder_whose_reader_keeps_the_last_few_does_not_wait_for_a_backlog(ros, tmp_path):
    """Overridden to keep-last, the reader would drop what gathers beyond its depth during the wait."""
    from pgnn_ffw_ros.nodes.recorder_node import WAKE_PERIOD_SEC, RecorderNode

    topic = f"{ros.namespace}/joint_states"
    keep_all = ros.add(RecorderNode, parameters={"out": str(tmp_path / "all")}, name="keeps_all")
    keep_last = ros.add(RecorderNode, name="keeps_last", parameters={
        "out": str(tmp_path / "last"), f"qos_overrides.{topic}.subscription.history": "keep_last",
        f"qos_overrides.{topic}.subscription.depth": 10})
    ros.node("machine").create_publisher(JointState, "joint_states", STREAM_QOS)
    ros.spin_until(lambda: keep_all._subscribed and keep_last._subscribed, 10, "both recorders' subscriptions")
    assert keep_all._gather_sec[topic] == WAKE_PERIOD_SEC and keep_last._gather_sec[topic] == 0.0
    keep_all.finish()
    keep_last.finish()


def test_announcements_from_several_nodes_at_once_all_reach_a_listener():
    """Three trainers finishing together: the demo's client (which waits for all three) misses none."""
    import os
    import time

    from pgnn_ffw_ros.demo import _Client

    client = _Client(int(os.environ["ROS_DOMAIN_ID"]))
    try:
        writers = [client.node.create_publisher(String, "model_updated", ANNOUNCE_QOS) for _ in range(3)]
        deadline = time.monotonic() + 10
        while any(w.get_subscription_count() < 1 for w in writers) and time.monotonic() < deadline:
            client.executor.spin_once(timeout_sec=0.05)
        for k, w in enumerate(writers):  # back to back, before the listener takes any
            w.publish(String(data=f"model_{k}"))
        client.spin_until(lambda: len(client.announced["model_updated"]) >= 3, 5, "three announcements")
        assert sorted(client.announced["model_updated"]) == ["model_0", "model_1", "model_2"]
    finally:
        client.close()


# A node in the domain given, then the demo's choice of domain when its first draws (or all of them) give that one.
# In a process of its own: Fast DDS may not show a participant to one created again in the same process and domain.
QUIET_DOMAIN_PROBE = """
import sys
import rclpy
from pgnn_ffw_ros import demo
busy, mode = int(sys.argv[1]), sys.argv[2]
ctx = rclpy.Context()
rclpy.init(context=ctx, domain_id=busy)
stray = rclpy.create_node("stray_feedforward", context=ctx)
real = demo._private_domain
draws = iter([busy])
demo._private_domain = ((lambda exclude=(): busy) if mode == "all"
                        else (lambda exclude=(): next(draws, None) or real(exclude)))
demo.DOMAIN_TRIES = 1 if mode == "all" else 2  # one client per domain and process
try:
    domain, client = demo._quiet_domain()
    client.close()
    print(domain)
except RuntimeError as exc:
    print(exc)
finally:
    stray.destroy_node()
    rclpy.try_shutdown(context=ctx)
"""


def test_the_demo_does_not_take_a_domain_in_which_another_node_runs():
    """A node left running in the domain the demo draws would answer the demo's references too."""
    import os
    import subprocess
    import sys

    busy = os.environ["ROS_DOMAIN_ID"]

    def choice(mode):
        return subprocess.run([sys.executable, "-c", QUIET_DOMAIN_PROBE, busy, mode], capture_output=True, text=True,
                              timeout=60, check=True).stdout.strip()

    taken = choice("first")
    assert taken.isdigit() and taken != busy
    assert f"every ROS domain the demo drew has other nodes in it (domain {busy}: /stray_feedforward" in choice("all")
