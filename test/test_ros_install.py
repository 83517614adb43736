"""The colcon install tree, and the installed executables run as separate processes."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from std_msgs.msg import Float64MultiArray, Header  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.core.plant import StribeckPlant  # noqa: E402
from pgnn_ffw_ros.launcher import NodeProcess, find_executable, package_prefix  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import array_to_trajectory, samples_to_array  # noqa: E402
from pgnn_ffw_ros.scenario import SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ("feedforward_node", "plant_node", "trainer_node", "reference_node", "pgnn-ffw")


@pytest.fixture(scope="session")
def install_tree(tmp_path_factory):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        colcon = shutil.which("colcon")
    if not colcon:
        pytest.skip("colcon is not installed")
    base = tmp_path_factory.mktemp("colcon")
    proc = subprocess.run([str(colcon), "--log-base", str(base / "log"), "build", "--base-paths", str(ROOT),
                           "--build-base", str(base / "build"), "--install-base", str(base / "install")],
                          cwd=base, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    listed = subprocess.run([str(colcon), "list", "--base-paths", str(ROOT)], capture_output=True, text=True, cwd=base)
    return base / "install", listed.stdout


@pytest.fixture(scope="session")
def ros_env(install_tree):
    install, _ = install_tree
    prefix = install / "pgnn_ffw_ros"
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(filter(None, [str(prefix), env.get("AMENT_PREFIX_PATH", "")]))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH", "")]))
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_colcon_sees_an_ament_python_package(install_tree):
    assert "(ros.ament_python)" in install_tree[1]


def test_install_tree_layout(install_tree):
    prefix = install_tree[0] / "pgnn_ffw_ros"
    for exe in EXECUTABLES:
        p = prefix / "lib" / "pgnn_ffw_ros" / exe
        assert p.is_file() and os.access(p, os.X_OK), p
    assert (prefix / "share/ament_index/resource_index/packages/pgnn_ffw_ros").is_file()
    for f in ("package.xml", "config/pipeline.yaml", "launch/pipeline_launch.py"):
        assert (prefix / "share/pgnn_ffw_ros" / f).is_file(), f
    assert (prefix / "share/pgnn_ffw_ros/hook/ament_prefix_path.dsv").is_file()  # what makes `ros2 run` find it


def test_ros2_run_lookup_resolves_to_the_install_tree(ros_env, install_tree):
    prefix = package_prefix(env=ros_env)
    assert prefix == install_tree[0] / "pgnn_ffw_ros"
    assert find_executable("feedforward_node", ros_env) == prefix / "lib/pgnn_ffw_ros/feedforward_node"


def test_installed_cli_runs(ros_env):
    exe = find_executable("pgnn-ffw", ros_env)
    proc = subprocess.run([str(exe), "--version"], env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "pgnn-ffw" in proc.stdout


def test_installed_nodes_as_processes(ros_env, trained_models, tmp_path):
    """reference → feedforward → plant → tracking error, each node its own installed process."""
    params = str(ROOT / "config" / "pipeline.yaml")
    # Default names and namespace, so the params file's sections apply; the
    # session's private ROS_DOMAIN_ID keeps other traffic out.
    ros = RosHarness(namespace="/")
    procs = []
    try:
        procs.append(NodeProcess("feedforward_node", "--params-file", params,
                                 "-p", f"model_path:={trained_models['p']}", env=ros_env,
                                 log_path=tmp_path / "ff.log"))
        procs.append(NodeProcess("plant_node", "--params-file", params, env=ros_env,
                                 log_path=tmp_path / "plant.log"))
        tester = ros.node("tester")
        pub = tester.create_publisher(JointTrajectory, "reference", 10)
        errors = []
        tester.create_subscription(Float64MultiArray, "tracking_error", errors.append, 10)
        ros.wait_for_subscribers(pub, 2, timeout=60)
        ros.spin_until(lambda: tester.count_publishers("tracking_error") >= 1, 30, "plant publisher")
        _, r = reference(SIMILAR)
        header = Header()
        header.stamp.sec = 42
        pub.publish(array_to_trajectory(header, ["joint"], np.arange(r.size) / 1000.0, positions=r[:, None]))
        ros.spin_until(lambda: errors, 60, "tracking_error from the plant process")
        e = samples_to_array(errors[0])
        assert e.shape == (r.size, 1)
        # the J_P filter, projected as config/pipeline.yaml says, tracks within 0.1x of the
        # model-only filter (issue 3's criterion; measured 9.1e-4 m against 1.4e-2 m)
        model_only = load_model(trained_models["model"])
        y_model = StribeckPlant().simulate(model_only(r).f, 1000.0)
        assert np.sqrt(np.mean(e**2)) <= 0.1 * np.sqrt(np.mean((r - y_model) ** 2))
        for p in procs:
            assert p.alive(), p.log_path.read_text()
    finally:
        codes = [p.stop() for p in procs]
        ros.close()
    assert all(c in (0, -2, 130) for c in codes), codes  # ended cleanly by SIGINT


def test_bad_parameters_stop_the_process_with_a_reason(ros_env, tmp_path):
    proc = NodeProcess("feedforward_node", "-p", "model_path:=x", "-p", "joint_names:=[a]", "-p", "model_paths:=[b]",
                       env=ros_env, log_path=tmp_path / "ff.log")
    try:
        proc.proc.wait(30)
    finally:
        proc.stop()
    assert proc.proc.returncode != 0
    assert "not both" in (tmp_path / "ff.log").read_text()


def test_launch_description_builds(install_tree):
    pytest.importorskip("launch_ros", reason="launch is not on PyPI; checked on a full ROS install")
    import launch
    import importlib.util

    spec = importlib.util.spec_from_file_location("pipeline_launch", ROOT / "launch" / "pipeline_launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert isinstance(mod.generate_launch_description(), launch.LaunchDescription)
