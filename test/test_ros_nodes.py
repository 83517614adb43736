"""In-process integration: the nodes composed in one executor on a private Context."""


import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import array_to_samples, array_to_trajectory, samples_to_array, trajectory_to_array  # noqa: E402
from pgnn_ffw_ros.nodes.feedforward_node import MODEL_UPDATED_QOS, FeedforwardNode  # noqa: E402
from pgnn_ffw_ros.nodes.plant_node import PlantNode  # noqa: E402
from pgnn_ffw_ros.nodes.reference_node import ReferenceNode  # noqa: E402
from pgnn_ffw_ros.nodes.trainer_node import TrainerNode  # noqa: E402
from pgnn_ffw_ros.scenario import SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness  # noqa: E402

pytestmark = pytest.mark.ros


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


def _errors(diags: Collector, node_name: str):
    return [s.message for m in diags.msgs for s in m.status if s.name == node_name and s.level == b"\x02"]


def test_end_to_end_hot_reload_and_setpoints_equal_predict(ros, trained_models):
    # the node's defaults: every network output projected with Π₂
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    plant = ros.add(PlantNode)
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    pub_model = tester.create_publisher(String, "model_updated", MODEL_UPDATED_QOS)
    out = Collector(ros, JointTrajectory, "feedforward")
    ros.wait_for_subscribers(pub, 2)
    _, r = reference(SIMILAR)

    pub.publish(_traj(r, 1000.0, 1))
    ros.spin_until(lambda: len(plant.results) == 1, 30, "tracking error of the model-only filter")
    # hot reload between two references: neither may be lost
    pub_model.publish(String(data=str(trained_models["p"])))
    ros.spin_until(lambda: ff.model_for("joint").cost == "p", 10, "reload to the J_P model")
    pub.publish(_traj(r, 1000.0, 2))
    ros.spin_until(lambda: len(plant.results) == 2, 30, "tracking error of the J_P filter")
    ros.spin_until(lambda: len(out.msgs) == 2, 10, "both feedforward messages")
    rms_model, rms_p = plant.results[0]["rms"], plant.results[1]["rms"]
    assert rms_p <= 0.1 * rms_model, (rms_model, rms_p)
    assert [m.header.stamp.sec for m in out.msgs] == [1, 2]

    # the published setpoints are what `pgnn-ffw predict --project-network-output true` computes
    expected = load_model(trained_models["p"])(r, project_network_output=True).f
    _, effort, fs = trajectory_to_array(out.msgs[1], field="effort")
    np.testing.assert_allclose(effort[:, 0], expected, rtol=0, atol=1e-12)
    assert fs == pytest.approx(1000.0)
    assert [p.time_from_start for p in out.msgs[1].points] == [p.time_from_start for p in _traj(r, 1000.0, 2).points]


def test_bad_references_are_rejected_and_the_next_one_is_served(ros, trained_models):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    out = Collector(ros, JointTrajectory, "feedforward")
    diags = Collector(ros, DiagnosticArray, "/diagnostics")
    ros.wait_for_subscribers(pub, 1)
    _, r = reference(SIMILAR)
    bad_nan = r.copy()
    bad_nan[100] = np.nan
    pub.publish(_traj(bad_nan, 1000.0, 1))
    pub.publish(_traj(r[::2], 500.0, 2))            # wrong sample rate
    pub.publish(_traj(r[:3], 1000.0, 3))            # too few samples for the basis
    pub.publish(_traj(r, 1000.0, 4))
    ros.spin_until(lambda: len(out.msgs) == 1 and len(_errors(diags, ff.get_name())) >= 3, 20, "3 rejections and 1 answer")
    errs = _errors(diags, ff.get_name())
    assert "nan" in errs[0].lower() and "point 100" in errs[0]
    assert "500 Hz" in errs[1] and "1000 Hz" in errs[1]
    assert "at least 4 samples, got 3" in errs[2]
    assert out.msgs[0].header.stamp.sec == 4
    assert ff.n_rejected == 3 and ff.n_answered == 1


def test_samples_fast_path_keeps_pairing_after_a_rejection(ros, trained_models):
    ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    plant = ros.add(PlantNode)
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
    # paired with the right reference: the model-only filter tracks it to its usual accuracy, not garbage
    model = load_model(trained_models["model"])
    from pgnn_ffw_ros.core.plant import StribeckPlant

    y = StribeckPlant().simulate(model(r).f, 1000.0, initial_position=r[0])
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
    assert not fut.result().success and "keeping the previous model" in fut.result().message
    assert ff.model_for("joint").cost == "model"


def test_parameters_are_validated(ros, trained_models):
    ff = ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"])})
    res = ff.set_parameters([Parameter("joint_names", value=["a"]), Parameter("model_paths", value=["x"])])
    assert not res[0].successful and "not both" in res[0].reason
    res = ff.set_parameters([Parameter("stream_rate_hz", value=-1.0)])
    assert not res[0].successful
    plant = ros.add(PlantNode)
    assert not plant.set_parameters([Parameter("mass", value=-1.0)])[0].successful
    ref = ros.add(ReferenceNode, parameters={"start_delay": 100.0})
    res = ref.set_parameters([Parameter("format", value="video")])
    assert not res[0].successful and "format" in res[0].reason
    trainer = ros.add(TrainerNode)
    res = trainer.set_parameters([Parameter("cost", value="magic")])
    assert not res[0].successful and "unknown cost" in res[0].reason
    res = trainer.set_parameters([Parameter("theta_init", value="random")])
    assert not res[0].successful and "theta_init" in res[0].reason
    res = trainer.set_parameters([Parameter("fixed_theta", value="0,1")])
    assert not res[0].successful and "fixed_theta has 2 entries" in res[0].reason
    res = trainer.set_parameters([Parameter("fixed_theta", value="0,one,5")])
    assert not res[0].successful and "comma-separated" in res[0].reason
    assert trainer.set_parameters([Parameter("fixed_theta", value="0,1,5")])[0].successful
    assert trainer.options()[0].fixed_theta == (0.0, 1.0, 5.0)
    res = trainer.set_parameters([Parameter("region", value="speed=0:1")])
    assert not res[0].successful and "not a network input" in res[0].reason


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
    np.testing.assert_allclose(effort[:, 0], load_model(trained_models["p"])(r, project_network_output=True).f, atol=1e-12)
    np.testing.assert_allclose(effort[:, 1], load_model(trained_models["model"])(0.5 * r).f, atol=1e-12)


def test_streaming_plays_setpoints_and_plant_steps(ros, trained_models):
    ros.add(FeedforwardNode, parameters={"model_path": str(trained_models["model"]), "stream_rate_hz": 500.0})
    ros.add(PlantNode)
    tester = ros.node("tester")
    pub = tester.create_publisher(JointTrajectory, "reference", 10)
    from sensor_msgs.msg import JointState

    cmds = Collector(ros, Float64MultiArray, "commands")
    states = Collector(ros, JointState, "joint_states")
    ros.wait_for_subscribers(pub, 2)
    _, r = reference(SIMILAR)
    pub.publish(_traj(r[:300], 1000.0, 1))
    ros.spin_until(lambda: len(states.msgs) >= 50, 20, "50 streamed joint states")
    assert len(cmds.msgs[0].data) == 1
    expected = load_model(trained_models["model"])(r[:300]).f
    np.testing.assert_allclose([m.data[0] for m in cmds.msgs[:50]], expected[:50], atol=1e-12)
    assert np.isfinite(states.msgs[-1].position[0])


def test_trainer_node_trains_without_blocking_and_announces(ros, tmp_path, small_csv):
    trainer = ros.add(TrainerNode, parameters={"dataset_path": str(small_csv), "model_path": str(tmp_path / "m.safetensors"),
                                               "cost": "p", "max_iterations": 100, "region": "dr=-0.6:0.6",
                                               "outside_weight": 2.0})
    tester = ros.node("tester")
    got = []
    tester.create_subscription(String, "model_updated", got.append, MODEL_UPDATED_QOS)
    client = tester.create_client(Trigger, f"{ros.namespace}/trainer_node/train")
    assert client.wait_for_service(timeout_sec=10)
    fut = client.call_async(Trigger.Request())
    ros.spin_until(fut.done, 10, "train response")
    assert fut.result().success and "started" in fut.result().message
    # answered while the worker trains; a second request is refused while busy
    fut2 = client.call_async(Trigger.Request())
    ros.spin_until(fut2.done, 10, "second train response")
    if trainer.busy():
        assert not fut2.result().success
    ros.spin_until(lambda: got, 120, "model_updated")
    assert got[0].data == str(tmp_path / "m.safetensors")
    model = load_model(got[0].data)
    assert model.cost == "p"
    # issue 4's options reach the model file
    assert model.metadata["training"]["region"] == "dr=-0.6:0.6"
    assert model.metadata["options"]["outside_weight"] == 2.0


def test_reference_node_publishes_make4_reference(ros):
    ref = ros.add(ReferenceNode, parameters={"start_delay": 0.2, "format": "samples"})
    got = Collector(ros, Float64MultiArray, "reference_samples")
    ros.spin_until(lambda: got.msgs, 10, "a reference")
    r = samples_to_array(got.msgs[0])[:, 0]
    _, expected = reference(SIMILAR)
    np.testing.assert_array_equal(r, expected)
    assert ref.sent == 1
