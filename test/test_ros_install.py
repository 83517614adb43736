# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The colcon install tree, and the installed executables run as separate processes."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pgnn_ffw_ros.core.control import FeedbackGains, simulate_loop  # noqa: E402
from pgnn_ffw_ros.core.model_file import load_model  # noqa: E402
from pgnn_ffw_ros.core.plant import StribeckPlant  # noqa: E402
from pgnn_ffw_ros.core.signals import discrete_derivatives  # noqa: E402
from pgnn_ffw_ros.launcher import NodeProcess, find_executable, package_prefix  # noqa: E402
from pgnn_ffw_ros.nodes.conversions import array_to_trajectory, samples_to_array  # noqa: E402
from pgnn_ffw_ros.scenario import SIMILAR, reference  # noqa: E402

from ros_helpers import RosHarness, python_stacks  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "pipeline.yaml")
NODES = ("feedforward_node", "plant_node", "trainer_node", "reference_node", "recorder_node")
EXECUTABLES = NODES + ("pgnn-ffw",)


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
    env["PYTHONUNBUFFERED"] = "1"  # the nodes keep torch to one thread by themselves (threads.py)
    return env


def test_colcon_sees_an_ament_python_package(install_tree):
    assert "(ros.ament_python)" in install_tree[1]


def test_install_tree_layout(install_tree):
    prefix = install_tree[0] / "pgnn_ffw_ros"
    for exe in EXECUTABLES:
        p = prefix / "lib" / "pgnn_ffw_ros" / exe
        assert p.is_file() and os.access(p, os.X_OK), p
    assert (prefix / "share/ament_index/resource_index/packages/pgnn_ffw_ros").is_file()
    for f in ("package.xml", "config/pipeline.yaml", "config/fastdds_large_messages.xml", "launch/pipeline_launch.py"):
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
    """reference → feedforward → plant (closed loop, as config/pipeline.yaml sets it), each its own process."""
    ros = RosHarness(namespace="/")  # the default names, so the params file's sections apply
    procs = []
    try:
        procs.append(NodeProcess("feedforward_node", "--params-file", PARAMS,
                                 "-p", f"model_path:={trained_models['p']}",
                                 env=ros_env, log_path=tmp_path / "ff.log"))
        procs.append(NodeProcess("plant_node", "--params-file", PARAMS, "-p", "realtime_factor:=0.0", env=ros_env,
                                 log_path=tmp_path / "plant.log"))
        tester = ros.node("tester")
        pub = tester.create_publisher(JointTrajectory, "reference", 10)
        errors = []
        sub = tester.create_subscription(Float64MultiArray, "tracking_error", errors.append, 10)
        ros.wait_for_subscribers(pub, 1, timeout=60)
        ros.spin_until(lambda: tester.count_subscribers("feedforward") >= 1 and sub.get_publisher_count() >= 1, 60,
                       "plant process")
        _, r = reference(SIMILAR)

        def send(samples: np.ndarray, stamp: int) -> None:
            header = Header()
            header.stamp.sec = stamp
            pub.publish(array_to_trajectory(header, ["joint"], np.arange(samples.size) / 1000.0,
                                            positions=samples[:, None]))

        # feedforward's writer may match plant's reader after we see both: a short reference until one comes through
        ros.handshake(lambda: send(r[:500], 1), errors, timeout=60)
        send(r, 42)
        ros.spin_until(lambda: any(m.layout.dim[0].size == r.size for m in errors), 60,
                       "tracking_error from the plant process")
        e = samples_to_array(next(m for m in errors if m.layout.dim[0].size == r.size))
        assert e.shape == (r.size, 1)
        # FB + J_P tracks far better than FB + M_θ through the same loop
        gains = FeedbackGains(kp=4934.802200544679, kd=219.9114857512855)
        d = discrete_derivatives(r, 1000.0, 1)
        model_only = simulate_loop(StribeckPlant(), r, d[1], load_model(trained_models["model"])(r).f, 1000.0,
                                   gains=gains)
        assert np.sqrt(np.mean(e ** 2)) <= 0.1 * model_only.report()["rms"]
        for p in procs:
            assert p.alive(), p.log_path.read_text()
    finally:
        codes = [p.stop() for p in procs]
        ros.close()
    assert all(c == 0 for c in codes), codes  # ended cleanly by SIGINT


BAD_PARAMETERS = [
    ("trainer_node", ["lam:=-1.0"], "parameter lam must be >= 0"),
    ("trainer_node", ["decimate:=0"], "parameter decimate must be >= 1"),
    ("trainer_node", ["seed:=-1", "region:=auto"], "parameter seed must be >= 0"),
    ("feedforward_node", ["stream_rate_hz:=-1.0"], "parameter stream_rate_hz must be >= 0"),
    ("feedforward_node", ["project_network_output:=maybe"], "parameter project_network_output must be one of"),
    ("feedforward_node", ["model_path:=x", "joint_names:=[a]", "model_paths:=[b]"], "not both"),
    ("plant_node", ["mass:=0.0"], "parameter mass must be > 0"),
    ("plant_node", ["mass:=abc"], "parameter mass must be a number"),
    ("reference_node", ["max_velocity:=1e-9"], "max_samples"),
    ("feedforward_node", ["qos_overrides./commands.publisher.reliability:=sometimes"], "`reliability`: `sometimes`"),
    ("plant_node", ["qos_overrides./joint_states.publisher.depth:=deep"],
     "qos_overrides./joint_states.publisher.depth"),
    ("feedforward_node", ["qos_overrides./commands.publisher.depth:=-1"], "depth must be >= 1 with keep_last"),
]


def test_bad_parameters_stop_the_process_with_one_line(ros_env, tmp_path):
    """Out-of-range or mistyped parameters: exit status 2 and one line naming the parameter."""
    procs = []
    for k, (exe, params, _) in enumerate(BAD_PARAMETERS):
        args = [a for p in params for a in ("-p", p)]
        procs.append(NodeProcess(exe, *args, env=ros_env, log_path=tmp_path / f"{k}.log"))
    try:
        for p, (exe, params, _) in zip(procs, BAD_PARAMETERS):
            try:
                p.proc.wait(60)
            except subprocess.TimeoutExpired:
                pytest.fail(f"{exe} {params} did not exit within 60 s; its log:\n{p.log_path.read_text()}\n"
                            f"its threads:\n{python_stacks(p.proc.pid)}")
    finally:
        for p in procs:
            p.stop()
    for k, (p, (exe, params, needle)) in enumerate(zip(procs, BAD_PARAMETERS)):
        log = (tmp_path / f"{k}.log").read_text()
        lines = [line for line in log.splitlines() if line.strip()]
        assert p.proc.returncode == 2, (exe, params, log)
        assert needle in log and "Traceback" not in log, (exe, params, log)
        assert len(lines) == 1 and lines[0].startswith(f"{exe}: "), log


# feedforward_node as installed, but started where safetensors (no rosdep key: the README has pip install it)
# is not installed: importing it raises ModuleNotFoundError.
WITHOUT_SAFETENSORS = """
import sys
sys.modules["safetensors"] = sys.modules["safetensors.numpy"] = None
from pgnn_ffw_ros.nodes.feedforward_node import main
sys.exit(main())
"""


def test_a_node_without_a_dependency_exits_with_one_line_that_says_what_to_install(ros_env, trained_models):
    from pgnn_ffw_ros.core.errors import MISSING_DEPENDENCY_STATUS

    run = subprocess.run([sys.executable, "-c", WITHOUT_SAFETENSORS, "--ros-args", "-p",
                          f"model_path:={trained_models['model']}"], env=ros_env, capture_output=True, text=True,
                         timeout=60)
    lines = [line for line in (run.stdout + run.stderr).splitlines() if line.strip()]
    assert run.returncode == MISSING_DEPENDENCY_STATUS, (run.returncode, lines)
    assert len(lines) == 1 and lines[0].startswith("feedforward_node: safetensors, which pgnn_ffw_ros needs, is not "
                                                   "installed") and "README" in lines[0], lines


TORCH_FREE_CHECK = """
import importlib, json, sys
import rclpy
from rclpy.parameter import Parameter
from pgnn_ffw_ros.core.errors import OptionError
module, cls, name, value = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
node_class = getattr(importlib.import_module(module), cls)
rclpy.init()
try:
    node_class(parameter_overrides=[Parameter(name, value=value)])
except OptionError as exc:
    print("refused:", exc)
else:
    print("accepted")
print(sorted(m for m in ("torch", "pgnn_ffw_ros.core.model", "pgnn_ffw_ros.core.model_file",
                         "pgnn_ffw_ros.core.training") if m in sys.modules))
rclpy.try_shutdown()
"""


@pytest.mark.parametrize("module, cls, name, value", [
    ("pgnn_ffw_ros.nodes.feedforward_node", "FeedforwardNode", "compute_threads", 0),
    ("pgnn_ffw_ros.nodes.trainer_node", "TrainerNode", "lam", -1.0),
])
def test_a_node_checks_its_parameters_before_it_imports_torch(module, cls, name, value):
    """torch loads with the first model or training: a bad parameter is refused without the seconds it takes."""
    out = subprocess.run([sys.executable, "-c", TORCH_FREE_CHECK, module, cls, name, str(value)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("refused:") and name in lines[0], out.stdout
    assert lines[-1] == "[]", out.stdout


@pytest.mark.slow  # real-time runs of several node processes
def test_a_second_sigint_during_shutdown_ends_every_node_cleanly(ros_env, tmp_path):
    """`ros2 launch` forwards the terminal's SIGINT, so each node gets two: exit 0, no traceback."""
    procs = [NodeProcess(exe, "--params-file", PARAMS, "-p", "out:=" + str(tmp_path / "bag"), env=ros_env,
                         log_path=tmp_path / f"{exe}.log", cwd=tmp_path) for exe in NODES]
    ros = RosHarness(namespace="/")
    try:
        seen = set()
        node = ros.node("watch")
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen.update(s.name for s in m.status), 50)
        ros.spin_until(lambda: {n for n in NODES if any(s.endswith(n) for s in seen)} == set(NODES), 60,
                       "every node's status")
        for p in procs:
            os.killpg(p.proc.pid, signal.SIGINT)
        time.sleep(0.05)  # the second signal arrives while the nodes are shutting down
        for p in procs:
            if p.alive():
                os.killpg(p.proc.pid, signal.SIGINT)
        codes = []
        for exe, p in zip(NODES, procs):
            try:
                codes.append(p.proc.wait(30))
            except subprocess.TimeoutExpired:
                pytest.fail(f"{exe} did not exit within 30 s of two SIGINTs; its threads:\n{python_stacks(p.proc.pid)}")
    finally:
        for p in procs:
            p.stop()
        ros.close()
    for exe, code in zip(NODES, codes):
        log = (tmp_path / f"{exe}.log").read_text()
        assert code == 0 and "Traceback" not in log, (exe, code, log)
        # no Fast DDS setting in the environment: each node sends through the installed large-message profile
        assert "large-message profile" in log and "share/pgnn_ffw_ros/config/fastdds_large_messages.xml" in log, log
    assert (tmp_path / "bag" / "metadata.yaml").exists()  # the recorder closed its bag


@pytest.mark.slow
def test_the_live_loop_of_the_launch_file_as_processes(ros_env, tmp_path):
    """excite → record → train → load → serve, with the nodes and parameters of pipeline_launch.py.

    Where launch_ros is importable, test_launch_file_runs_the_live_loop runs the launch file itself; here
    the same nodes start as processes with the same parameters file.  Overrides make it quicker: a shorter
    excitation, played at four times real time (the recorder takes 4,000 joint states a second, in batches),
    a recorder that closes the bag after 2 s without one, and a quarter of the training's iterations.
    """
    fast = ["-p", "realtime_factor:=4.0", "-p", "excitation_moves:=3", "-p", "stop_after_idle_sec:=2.0",
            "-p", "lbfgs_iterations:=100"]
    procs = [NodeProcess(exe, "--params-file", PARAMS, *fast, env=ros_env, log_path=tmp_path / f"{exe}.log",
                         cwd=tmp_path) for exe in NODES]
    ros = RosHarness(namespace="/")
    statuses = []
    try:
        node = ros.node("watch")
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: statuses.extend(m.status), 200)
        reports = lambda: [s for s in statuses if s.name.endswith("plant_node") and "tracking of" in s.message]  # noqa
        ros.spin_until(lambda: len(reports()) >= 3, 170, "the excitation and two test moves tracked",
                       )
    finally:
        for p in procs:
            p.stop()
        ros.close()
    logs = {exe: (tmp_path / f"{exe}.log").read_text() for exe in NODES}
    errors = [s.message for s in statuses if s.level == DiagnosticStatus.ERROR]
    assert not errors, errors
    for exe, log in logs.items():
        assert "Traceback" not in log and "[ERROR]" not in log, (exe, log[-2000:])
    shares = [float({kv.key: kv.value for kv in s.values}["feedback_share"]) for s in reports()]
    assert shares[0] == pytest.approx(1.0)  # the excitation: feedback only
    assert max(shares[1:]) < 0.2  # the test moves: the learnt feedforward does most of the work
    assert (tmp_path / "pgnn_model.safetensors").exists() and list(tmp_path.glob("pgnn_recording_*/metadata.yaml"))


def test_launch_file_runs_the_live_loop(install_tree):
    pytest.importorskip("launch_ros", reason="launch is not on PyPI; checked on a full ROS install")
    import launch
    import importlib.util

    spec = importlib.util.spec_from_file_location("pipeline_launch", ROOT / "launch" / "pipeline_launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    description = mod.generate_launch_description()
    assert isinstance(description, launch.LaunchDescription)
    assert {a.node_executable for a in description.entities if hasattr(a, "node_executable")} == set(NODES)
