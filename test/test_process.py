# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every node's ``main()`` (``run_node``) and ``pgnn-ffw`` do to their process before they work."""

import ast
import os
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")

# A block of argv[1] bytes (a large message's worth, or an activation of a large training), allocated, copied
# and freed 20 times; prints whether the setting applied and the page faults per round.
PROBE = """
import resource, sys
from pgnn_ffw_ros.nodes.common import reuse_freed_memory
applied = reuse_freed_memory()
size = int(sys.argv[1])
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    bytes(bytearray(size))
before = faults()
for _ in range(20):
    buf = bytearray(size)
    out = bytes(buf)
    del buf, out
print(applied, (faults() - before) / 20)
"""


def _probe(size=7_000_000, **env):
    out = subprocess.run([sys.executable, "-c", PROBE, str(size)], env=dict(os.environ, **env), capture_output=True,
                         text=True, timeout=60, check=True).stdout.split()
    return out[0] == "True", float(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
@pytest.mark.parametrize("size", [7_000_000, 48_000_000])  # below and above glibc's largest mmap threshold, 32 MB
def test_freed_message_memory_is_reused_instead_of_faulted_in_again(size):
    applied, faults = _probe(size)
    assert applied
    # Two blocks of fresh pages would be 2 × size / 4 kB faults a round (3,400 at 7 MB); reused heap memory needs none.
    assert faults < 100


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_malloc_setting_of_the_user_is_left_alone():
    applied, faults = _probe(MALLOC_MMAP_THRESHOLD_="131072")
    assert not applied
    assert faults > 1000  # glibc's own behaviour: every large block mapped afresh
    assert not _probe(MALLOC_ARENA_MAX="2")[0] and not _probe(GLIBC_TUNABLES="glibc.malloc.tcache_count=0")[0]


# Each entry point in turn, from torch at two threads (its default on two cores, whatever this machine has):
# run_node with each node that computes with torch, on a parameter it refuses (status 2), then pgnn-ffw's main
# on a model that does not exist (status 1).  Prints torch's thread count after each.
THREAD_PROBE = """
import torch
from pgnn_ffw_ros import cli
from pgnn_ffw_ros.nodes.common import run_node
from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardNode
from pgnn_ffw_ros.nodes.trainer_node import TrainerNode
entries = [lambda: run_node(FeedforwardNode, ["--ros-args", "-p", "stream_rate_hz:=-1.0"]),
           lambda: run_node(TrainerNode, ["--ros-args", "-p", "lam:=-1.0"]),
           lambda: cli.main(["predict", "--model", "/nonexistent.safetensors", "--reference", "/nonexistent.csv",
                             "--out", "x"])]
seen = []
for entry in entries:
    torch.set_num_threads(2)
    entry()
    seen.append(torch.get_num_threads())
print(*seen)
"""


def test_the_torch_nodes_and_pgnn_ffw_compute_in_one_torch_thread():
    from pgnn_ffw_ros.threads import THREAD_VARIABLES

    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", THREAD_PROBE], env=env, capture_output=True, text=True, timeout=60,
                         check=True).stdout.split()
    assert out == ["1", "1", "1"]  # run_node's for both nodes, then pgnn-ffw's


# A node that computes with torch, refusing a parameter in a fresh process: run_node leaves torch's import to the
# node's first model, with one thread set for it.  Prints the status, whether torch was imported, the variable, then
# torch's thread count once imported.
DEFERRED_THREAD_PROBE = """
import os, sys
from pgnn_ffw_ros.nodes.common import run_node
from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardNode
print(run_node(FeedforwardNode, ["--ros-args", "-p", "stream_rate_hz:=-1.0"]), "torch" in sys.modules,
      os.environ.get("OMP_NUM_THREADS"))
import torch
print(torch.get_num_threads())
"""


def test_a_node_refusing_its_parameters_never_imports_torch_and_torch_then_loads_in_one_thread():
    from pgnn_ffw_ros.threads import THREAD_VARIABLES

    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", DEFERRED_THREAD_PROBE], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ["2", "False", "1", "1"], out.stdout + out.stderr


# The nodes that do not compute with torch, each started by run_node on a parameter it refuses (status 2):
# prints the statuses, then whether torch was imported.
NO_TORCH_PROBE = """
import sys
from pgnn_ffw_ros.nodes.common import run_node
from pgnn_ffw_ros.nodes.plant_node import PlantNode
from pgnn_ffw_ros.nodes.recorder_node import RecorderNode
from pgnn_ffw_ros.nodes.reference_node import ReferenceNode
bad = {PlantNode: "mass:=0.0", RecorderNode: "duration:=-1.0", ReferenceNode: "max_velocity:=-1.0"}
print(*(run_node(cls, ["--ros-args", "-p", param]) for cls, param in bad.items()),
      *(name in sys.modules for name in ("torch", "scipy.interpolate", "scipy.optimize")))
"""


def test_the_nodes_that_do_not_compute_with_torch_never_import_it():
    """Nor scipy's interpolation and optimisation, which only resampling waypoints and making references need:
    with them, each of these nodes took 0.5–0.8 s longer to start (and refuse)."""
    out = subprocess.run([sys.executable, "-c", NO_TORCH_PROBE], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["2", "2", "2", "False", "False", "False"], out.stdout + out.stderr


# plant_node started on good parameters: whether scipy's interpolation was loaded before and after its start.
PLANT_START_PROBE = """
import sys
import rclpy
from pgnn_ffw_ros.nodes.plant_node import PlantNode
before = "scipy.interpolate" in sys.modules
rclpy.init()
node = PlantNode()
print(before, "scipy.interpolate" in sys.modules)
node.destroy_node()
rclpy.try_shutdown()
"""


def test_plant_node_loads_the_waypoints_interpolation_when_it_starts_not_at_a_planners_first_message():
    out = subprocess.run([sys.executable, "-c", PLANT_START_PROBE], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["False", "True"], out.stdout + out.stderr


def test_a_thread_count_the_user_set_is_left_alone():
    import torch

    from pgnn_ffw_ros.threads import one_torch_thread

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert not one_torch_thread({"OMP_NUM_THREADS": "2"}) and torch.get_num_threads() == 2
        assert not one_torch_thread({"MKL_NUM_THREADS": "2"}) and torch.get_num_threads() == 2
        assert one_torch_thread({"PATH": "/usr/bin"}) and torch.get_num_threads() == 1
        torch.set_num_threads(2)
        user_set = {"OMP_NUM_THREADS": "2"}
        assert not one_torch_thread(user_set, before_import=True) and user_set == {"OMP_NUM_THREADS": "2"}
        # torch is imported here already: the variable would come too late, so the count is set directly
        unset = {"PATH": "/usr/bin"}
        assert one_torch_thread(unset, before_import=True) and torch.get_num_threads() == 1 and "OMP_NUM_THREADS" \
            not in unset
    finally:
        torch.set_num_threads(before)


# 200 blocks of 1 MB on the heap, freed, each with a small block allocated after it still held (so that none is
# at the heap's top): prints the resident MB with the blocks, once freed, and after release_freed_memory.
RELEASE_PROBE = """
from pgnn_ffw_ros.allocator import release_freed_memory, reuse_freed_memory
def rss():
    return next(int(line.split()[1]) // 1024 for line in open("/proc/self/status") if line.startswith("VmRSS"))
assert reuse_freed_memory()
pairs = [(bytearray(1 << 20), bytearray(600)) for _ in range(200)]
pins = [small for _, small in pairs]
held = rss()
del pairs
freed = rss()
assert release_freed_memory()
print(held, freed, rss())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_release_gives_freed_heap_memory_back_to_the_system():
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    held, freed, released = map(int, subprocess.run([sys.executable, "-c", RELEASE_PROBE], env=env, check=True,
                                                    capture_output=True, text=True, timeout=60).stdout.split())
    assert freed > held - 20  # kept for reuse
    assert released < held - 150


# Starts a participant and prints whether the profile applied and the largest shared-memory segment it created.
SEGMENT_PROBE = """
from pathlib import Path
from pgnn_ffw_ros.nodes.common import use_large_message_profile

def segments():
    return {p.name: p.stat().st_size for p in Path("/dev/shm").glob("fastrtps_*") if "port" not in p.name}

before = segments()
applied = use_large_message_profile()
import rclpy
from std_msgs.msg import String
ctx = rclpy.Context()
rclpy.init(context=ctx)
node = rclpy.create_node("segment_probe", context=ctx)
node.create_publisher(String, "segment_probe", 1)
print(applied is not None, max((v for k, v in segments().items() if k not in before), default=0))
node.destroy_node()
rclpy.try_shutdown(context=ctx)
"""


def test_the_large_message_profile_applies_only_where_the_user_chose_nothing(tmp_path, monkeypatch):
    from pgnn_ffw_ros.nodes.common import LARGE_MESSAGE_PROFILE, use_large_message_profile

    monkeypatch.chdir(tmp_path)
    env = {"ROS_DOMAIN_ID": "7"}
    path = use_large_message_profile(env)
    assert path is not None and path.endswith(LARGE_MESSAGE_PROFILE) and os.path.isfile(path)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == path
    assert use_large_message_profile({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}) == path
    for chosen in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}, {"FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml"},
                   {"FASTDDS_BUILTIN_TRANSPORTS": "DEFAULT"}, {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        env = dict(chosen)
        assert use_large_message_profile(env) is None and env == chosen
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")  # Fast DDS loads this one by itself
    assert use_large_message_profile({}) is None


@pytest.mark.skipif(not os.path.isdir("/dev/shm"), reason="Fast DDS's shared memory lives in /dev/shm")
def test_fast_dds_takes_the_profile_32_mb_segment():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FASTRTPS_", "FASTDDS_"))}
    run = lambda **extra: subprocess.run([sys.executable, "-c", SEGMENT_PROBE], env=dict(env, **extra),  # noqa: E731
                                         capture_output=True, text=True, timeout=60, check=True).stdout.split()
    applied, size = run()
    assert applied == "True" and int(size) >= 32 << 20
    applied, size = run(FASTDDS_BUILTIN_TRANSPORTS="DEFAULT")  # Fast DDS's own 0.5 MB segment
    assert applied == "False" and 0 < int(size) < 1 << 20


# A reliable keep-all writer, as on ``commands``, and its reader in another process, both as a node sets up
# Fast DDS: prints how long each of two bursts of samples took to be acknowledged by the reader.
ACK_PROBE = """
import signal, subprocess, sys, time
from pgnn_ffw_ros.nodes.common import use_large_message_profile
use_large_message_profile()
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray
from pgnn_ffw_ros.nodes.qos import STREAM_QOS
rclpy.init()
node = rclpy.create_node("ack_probe_" + sys.argv[1])
if sys.argv[1] == "reader":
    node.create_subscription(Float64MultiArray, "ack_probe", lambda m: None, STREAM_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0)
reader = subprocess.Popen([sys.executable, "-c", sys.argv[2], "reader", sys.argv[2]])
try:
    pub = node.create_publisher(Float64MultiArray, "ack_probe", STREAM_QOS)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    if pub.get_subscription_count() < 1:  # with no reader every sample counts as acknowledged at once
        sys.exit("the reader did not match")
    for burst in range(2):
        time.sleep(0.5)
        for k in range(20):
            pub.publish(Float64MultiArray(data=[float(k)]))
        t = time.monotonic()
        acked = pub.wait_for_all_acked(Duration(seconds=10))
        print(f"{acked} {time.monotonic() - t:.3f}", flush=True)
finally:
    reader.send_signal(signal.SIGINT)
    try:
        reader.wait(10)
    except subprocess.TimeoutExpired:
        reader.kill()
        reader.wait(10)
    node.destroy_node()
    rclpy.try_shutdown()
"""


def test_the_profile_has_readers_acknowledge_a_stream_within_milliseconds_not_seconds():
    # Fast DDS's writers send their periodic heartbeat every 3 s, and a reader acknowledges on a heartbeat:
    # a 1 kHz keep-all stream then holds thousands of unacknowledged samples, and its publish blocks now and
    # then (benchmarks/README.md). The package's profile makes it 20 ms.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FASTRTPS_", "FASTDDS_"))}

    def waits(**extra):
        out = subprocess.run([sys.executable, "-c", ACK_PROBE, "writer", ACK_PROBE], env=dict(env, **extra),
                             capture_output=True, text=True, timeout=90, check=True).stdout.split("\n")
        rows = [line.split() for line in out if line.strip()]
        assert len(rows) == 2 and all(acked == "True" for acked, _ in rows), out
        return [float(seconds) for _, seconds in rows]

    assert max(waits()) < 1.0
    assert max(waits(FASTDDS_BUILTIN_TRANSPORTS="DEFAULT")) > 1.0  # no profile: up to Fast DDS's 3 s


# A node whose start-up meets a shutdown (what Ctrl-C does between rclpy.init and the node), or a bug.
STARTUP = """
import sys
import rclpy
from rclpy.node import Node
from pgnn_ffw_ros.nodes.common import run_node

class Starting(Node):
    def __init__(self):
        if sys.argv[1] == "shutdown":
            rclpy.shutdown()  # as rclpy's SIGINT handler does
        else:
            raise ValueError("a bug")
        super().__init__("starting")

sys.exit(run_node(Starting))
"""


def test_ctrl_c_while_a_node_starts_is_a_clean_exit_and_a_bug_is_one_line():
    from pgnn_ffw_ros.core.errors import INTERNAL_ERROR_STATUS

    run = lambda how: subprocess.run([sys.executable, "-c", STARTUP, how], capture_output=True,  # noqa: E731
                                     text=True, timeout=60)
    stopped = run("shutdown")
    assert stopped.returncode == 0 and stopped.stderr == "", stopped.stderr
    bug = run("bug")
    assert bug.returncode == INTERNAL_ERROR_STATUS
    assert bug.stderr.strip() == "Starting: internal error: ValueError: a bug"


# A node that refuses its parameters after rclpy built it: what run_node destroys, in which order.
REFUSING = """
import sys
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from pgnn_ffw_ros.core.errors import OptionError
from pgnn_ffw_ros.nodes import common

class Refusing(Node):
    def __init__(self):
        super().__init__("refusing")
        self.create_publisher(String, "out", 1)
        raise OptionError("parameter x must be >= 0, got -1", option="x")

    def destroy_node(self):  # the subclass's clean-up, which a failed constructor never prepared for
        raise AssertionError("the subclass's destroy_node ran on a node it never finished building")

events = []
destroy, shutdown = Node.destroy_node, rclpy.try_shutdown
def destroy_node(self):
    events.append(("node destroyed", len(list(self.publishers))))
    return destroy(self)
def try_shutdown(*args, **kwargs):
    events.append(("context shut down",))
    return shutdown(*args, **kwargs)
Node.destroy_node, rclpy.try_shutdown = destroy_node, try_shutdown
status = common.run_node(Refusing)
print(events)
sys.exit(status)
"""


def test_a_node_that_refuses_its_parameters_is_destroyed_before_its_context():
    """What rclpy built before the refusal goes first, not in the interpreter's exit."""
    from pgnn_ffw_ros.core.errors import USAGE_ERROR_STATUS

    proc = subprocess.run([sys.executable, "-c", REFUSING], capture_output=True, text=True, timeout=60)
    assert proc.returncode == USAGE_ERROR_STATUS, proc.stderr
    assert proc.stderr.strip() == "Refusing: parameter x must be >= 0, got -1"
    events = ast.literal_eval(proc.stdout.strip())
    assert [e[0] for e in events] == ["node destroyed", "context shut down"], events
    assert events[0][1] >= 1, events  # destroyed while its own publisher still existed


def test_malformed_or_unknown_ros_arguments_are_a_usage_error_not_a_traceback():
    from pgnn_ffw_ros.core.errors import USAGE_ERROR_STATUS
    from pgnn_ffw_ros.launcher import find_executable

    for args, needle in ((["--ros-args", "-p"], "trailing -p flag"), (["--ros-args", "--bogus"], "--bogus")):
        proc = subprocess.run([str(find_executable("plant_node")), *args], capture_output=True, text=True, timeout=60)
        assert proc.returncode == USAGE_ERROR_STATUS, proc.stderr
        assert "plant_node: bad ROS arguments" in proc.stderr and needle in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr


FROZEN = """
import gc, sys
import rclpy
from rclpy.node import Node
from pgnn_ffw_ros.nodes.common import run_node

class Spinning(Node):
    def __init__(self):
        super().__init__("spinning")
        self.create_timer(0.01, self.report)

    def report(self):
        print(gc.get_freeze_count(), flush=True)
        rclpy.shutdown()

sys.exit(run_node(Spinning))
"""


def test_a_spinning_node_has_its_start_up_objects_frozen_out_of_the_collector():
    proc = subprocess.run([sys.executable, "-c", FROZEN], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.split()[0]) > 10_000  # rclpy and the node: tens of thousands of objects


# A node that sends itself Ctrl-C, and a second one at the worst moment: after the first one's
# KeyboardInterrupt was caught, before run_node's cleanup ignores signals (as `ros2 launch` can).
SECOND_SIGINT = """
import os, signal, sys
from rclpy.node import Node
from pgnn_ffw_ros.nodes import common

class Interrupted(Node):
    def __init__(self):
        super().__init__("interrupted")
        self.create_timer(0.05, lambda: os.kill(os.getpid(), signal.SIGINT))

ignore = common.ignore_signals
def second_sigint_then_ignore():
    os.kill(os.getpid(), signal.SIGINT)
    sum(range(100_000))  # bytecodes, at which Python runs a pending signal's handler
    ignore()

common.ignore_signals = second_sigint_then_ignore
sys.exit(common.run_node(Interrupted))
"""


def test_a_second_sigint_before_the_cleanup_ignores_signals_is_ignored_too():
    proc = subprocess.run([sys.executable, "-c", SECOND_SIGINT], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, (proc.returncode, proc.stderr)


# A node whose teardown hangs holding the GIL, as Fast DDS's participant deletion once did (a regular
# expression's catastrophic backtracking: C code that never releases the GIL nor returns to Python).
HUNG_TEARDOWN = """
import os, re, signal, sys
from rclpy.node import Node
from pgnn_ffw_ros.nodes import common

class HangsOnDestroy(Node):
    def __init__(self):
        super().__init__("hangs_on_destroy")
        self.create_timer(0.05, lambda: os.kill(os.getpid(), signal.SIGINT))

    def destroy_node(self):
        re.match(r"(a+)+$", "a" * 64 + "b")  # about 2**64 steps, all in C with the GIL held
        return super().destroy_node()

common.TEARDOWN_LIMIT_SEC = 1.0
sys.exit(common.run_node(HangsOnDestroy))
"""


def test_a_teardown_that_hangs_holding_the_gil_still_ends_the_process_and_names_where():
    proc = subprocess.run([sys.executable, "-c", HUNG_TEARDOWN], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "Timeout (0:00:01)" in proc.stderr, (proc.returncode, proc.stderr)
    assert "in destroy_node" in proc.stderr  # faulthandler's stack of the main thread
