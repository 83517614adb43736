# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Streaming setpoints at 1 kHz: the interval between ``commands`` messages.

    python benchmarks/bench_stream.py [--smoke]

feedforward_node (its own process, ``stream_rate_hz: 1000``) plays an 11 s
reference out on ``commands``; the client records each message's source
timestamp and measures 10 s of intervals, once with the pacing thread sleeping
between ticks at real-time priority (the default, ``stream_thread_priority:
40``, below controller_manager's 50; this machine runs the benchmarks as root,
so SCHED_FIFO is permitted; where it is refused, the row and its targets say so
and count as missed), once sleeping at normal priority
(``stream_thread_priority: 0``), once with ``stream_busy_wait: true`` (which
runs at normal priority), and once busy-waiting with ``commands`` made best
effort by the standard QoS override
(``qos_overrides./commands.publisher.reliability``; the client's reader is best
effort too).  A reliable keep-all writer's ``publish`` blocked for 1.5-4.5 ms
now and then while thousands of its samples waited for acknowledgement; the
package's Fast DDS profile (``config/fastdds_large_messages.xml``) has readers
acknowledge every 20 ms instead of every 3 s (benchmarks/README.md has the
counts from the 2-core machine).  The
baseline, in the same run, is an rclpy timer of 1 ms in the executor, popping
one sample per tick (a bare node doing only that, through the package's Fast DDS
profile, which the node applies to itself).  A sample counts as missed
when it is not received, or sent more than 0.5 ms after its slot (an interval
over 1.5 ms).

The platform's own floor, also in the same run: a bare Python loop in a
process of its own, no ROS, on the same 1 ms grid through the package's
:func:`~pgnn_ffw_ros.nodes.pacing.paced` (the pacer's ``sleep_until``),
sleeping, sleeping at the same real-time priority, and busy-waiting.  Its
late intervals are the operating system's wake-ups alone.  For each of them
the loop also tells whether its thread spent it waiting for a CPU (Linux's
schedstat run-queue time): one that did not was woken late (the timer's
interrupt, or a virtual CPU the host was not running), which no scheduling
policy in the guest removes; one that did queued behind the machine's other
threads.  The platform line gives the kernel, its preemption model and whether
it runs under a hypervisor.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, percentiles, private_domain, ros_client, table  # noqa: E402

from pgnn_ffw_ros.nodes.pacing import DEFAULT_PRIORITY  # noqa: E402

TIMER_STREAM = """
import sys, rclpy
from collections import deque
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray
from pgnn_ffw_ros.nodes.qos import STREAM_QOS
n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("timer_stream")
pub = node.create_publisher(Float64MultiArray, "commands", STREAM_QOS)
queue = deque(range(n))
started = [False]
def tick():
    if not started[0]:
        started[0] = pub.get_subscription_count() > 0
        return
    if queue:
        pub.publish(Float64MultiArray(data=[float(queue.popleft())]))
node.create_timer(0.001, tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
except Exception:
    if rclpy.ok():  # else Ctrl-C shut the context down under spin, as run_node allows too
        raise
"""

# Beside each tick's time, the thread's total time runnable but not running (schedstat's second field, ns;
# a pread costs about 2 us): a late interval with no such wait was not queued behind the guest's other
# threads, so its wake-up itself came late (the timer's interrupt, or the virtual CPU not running).
BARE_LOOP = """
import json, os, sys, time
from pgnn_ffw_ros.nodes.pacing import paced, set_realtime_priority
n, busy, priority = int(sys.argv[1]), sys.argv[2] == "busy", int(sys.argv[3])
refused = set_realtime_priority(priority) if priority else None
try:
    fd = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
    waited = lambda: int(os.pread(fd, 128, 0).split()[1])
    waited()
except (OSError, ValueError, IndexError):  # no CONFIG_SCHED_INFO, or not Linux
    waited = lambda: -1
stamps, waits = [], []
paced(n, 1000.0, lambda k: (stamps.append(time.perf_counter_ns()), waits.append(waited())), busy_wait=busy)
print(json.dumps({"stamps": stamps, "waits": waits, "refused": refused}))
"""


# The stream thread's real-time priority: the node's default, below ros2_control's controller_manager (50).
PRIORITY = DEFAULT_PRIORITY
# An interval longer than this is a late (missed) sample [ns]: 0.5 ms after its slot.
LATE_NS = 1_500_000
# A late interval with more run-queue wait than this [ns] was delayed by the guest's scheduler.
QUEUED_NS = 100_000


def _bare_loop(n: int, skip: int, env: dict, refused: list, *, busy: bool, priority: int = 0) -> dict:
    out = subprocess.run([sys.executable, "-c", BARE_LOOP, str(n), "busy" if busy else "sleep", str(priority)],
                         env=env, capture_output=True, text=True, check=True, timeout=n / 1000.0 + 60)
    res = json.loads(out.stdout)
    if res["refused"]:
        refused.append(priority)
    summary = _summary(np.array(res["stamps"], dtype=np.int64), n, skip)
    waits = np.array(res["waits"][skip:], dtype=np.int64)
    late = np.diff(np.array(res["stamps"][skip:], dtype=np.int64)) > LATE_NS
    # How many late intervals held more than QUEUED_NS of waiting for a CPU (None: the kernel keeps no schedstat).
    summary["queued"] = None if waits.size and waits[0] < 0 else int(np.sum(np.diff(waits)[late] > QUEUED_NS))
    return summary


def _fifo_wait_ns(pid: int) -> int | None:
    """The run-queue wait so far [ns] of a process's SCHED_FIFO threads (the pacing thread).

    None where it has none, or the kernel keeps no schedstat.
    """
    total, found = 0, False
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[41 - 3]) != os.SCHED_FIFO:  # stat's field 41 is the policy; the split starts at field 3
                continue
            total += int((task / "schedstat").read_text().split()[1])
            found = True
        except (OSError, ValueError, IndexError):  # a thread that ended meanwhile, or no schedstat
            continue
    return total if found else None


def _collect(n: int, env: dict, start_node, reference, *, best_effort: bool = False, probe=None) -> np.ndarray:
    """The source timestamps of ``n`` samples on ``commands``; ``probe("before")`` and ``probe("after")`` round them."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from pgnn_ffw_ros.nodes.qos import STREAM_QOS

    qos = QoSProfile(depth=n, reliability=ReliabilityPolicy.BEST_EFFORT) if best_effort else STREAM_QOS

    stamps = []
    with ros_client("stream_client", env["ROS_DOMAIN_ID"]) as (node, ex):
        sub = node.create_subscription(Float64MultiArray, "commands",
                                       lambda m, info: stamps.append(info["source_timestamp"]), qos)
        stop = start_node()
        try:
            deadline = time.monotonic() + 60
            while sub.get_publisher_count() < 1 and time.monotonic() < deadline:  # matched, not just in the graph
                ex.spin_once(timeout_sec=0.05)
            if probe is not None:
                probe("before")
            if reference is not None:
                reference(node, ex)
            end = time.monotonic() + n / 1000.0 + 10
            while len(stamps) < n and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            if probe is not None:
                probe("after")
        finally:
            stop()
    return np.array(stamps, dtype=np.int64)


def _send_reference(n: int):
    def send(node, ex):
        from trajectory_msgs.msg import JointTrajectory

        from pgnn_ffw_ros.nodes.qos import REFERENCE_QOS
        from pgnn_ffw_ros.core.trajectory_codec import encode_joint_trajectory

        pub = node.create_publisher(JointTrajectory, "reference", REFERENCE_QOS)
        while pub.get_subscription_count() < 1:
            ex.spin_once(timeout_sec=0.05)
        ns = np.arange(n, dtype=np.int64) * 1_000_000
        r = 0.5 * (1 - np.cos(2 * np.pi * np.arange(n) / n))
        pub.publish(encode_joint_trajectory(stamp_sec=0, stamp_nanosec=0, frame_id="", joint_names=["joint"],
                                            sec=ns // 10**9, nanosec=ns % 10**9, positions=r[:, None]))
    return send


def _summary(stamps: np.ndarray, n: int, skip: int) -> dict:
    dt = np.diff(stamps[skip:]) * 1e-6  # ms
    out = percentiles(dt)
    out.update(received=int(stamps.size), expected=n, missed=int(np.sum(dt > LATE_NS * 1e-6)))
    return out


def _queued(s: dict) -> str:
    """How many of a bare loop's late intervals were spent waiting for a CPU ("" for the others)."""
    if "queued" not in s:
        return ""
    return "n/a (no schedstat)" if s["queued"] is None else str(s["queued"])


def _waited(s: dict) -> str:
    """The pacing thread's whole wait for a CPU over the stream, where it was measured."""
    if "waited_ms" not in s:
        return ""
    return f"; the pacing thread waited for a CPU {s['waited_ms']:.2f} ms in all, over {s['received']} wake-ups"


def _platform() -> str:
    """The kernel, its preemption model and whether it runs under a hypervisor: what the floor depends on."""
    import platform

    release, version = platform.release(), platform.version()
    try:
        cmdline = Path("/proc/cmdline").read_text().split()
    except OSError:
        cmdline = []
    preempt = next((a.split("=", 1)[1] for a in cmdline if a.startswith("preempt=")), None)
    model = "PREEMPT_RT" if "PREEMPT_RT" in version else "PREEMPT_DYNAMIC" if "PREEMPT_DYNAMIC" in version else \
        "PREEMPT" if "PREEMPT" in version else "no forced preemption"
    try:
        guest = " hypervisor " in f" {Path('/proc/cpuinfo').read_text()} ".replace("\n", " ")
    except OSError:
        guest = False
    return (f"Linux {release}, {model}{f' (preempt={preempt})' if preempt else ''}, "
            f"{'a virtual machine' if guest else 'no hypervisor flag'}, {os.cpu_count()} CPUs")


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    import tempfile

    from pgnn_ffw_ros.launcher import NodeProcess

    seconds = 1.0 if args.smoke else 11.0
    n, skip = int(seconds * 1000), (100 if args.smoke else 1000)
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain()), PYTHONUNBUFFERED="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    refused: list[int] = []  # priorities this machine refused (the rows are then at normal priority)
    with tempfile.TemporaryDirectory() as d:
        from bench_transport import PROFILE, _model

        model = _model(Path(d))

        def start_node(busy_wait: bool, best_effort: bool = False, priority: int | None = None):
            """``priority`` None: the node's default."""
            qos = ["-p", "qos_overrides./commands.publisher.reliability:=best_effort"] if best_effort else []
            qos += ["-p", f"stream_thread_priority:={priority}"] if priority is not None else []
            log = Path(d) / f"ff_{busy_wait}_{best_effort}_{priority}.log"

            def start():
                p = node[0] = NodeProcess(
                    "feedforward_node", "-p", f"model_path:={model}", "-p", "stream_rate_hz:=1000.0",
                    "-p", f"stream_busy_wait:={str(busy_wait).lower()}", *qos,
                    "-p", "project_network_output:=false", env=env, log_path=log)

                def stop():
                    p.stop()
                    if "was refused" in log.read_text():
                        refused.append(priority)
                return stop
            return start

        node: list = [None]  # the node process last started
        waited: dict = {}

        def pacing_thread_wait(when: str):
            waited[when] = _fifo_wait_ns(node[0].proc.pid)

        def start_timer():
            p = subprocess.Popen([sys.executable, "-c", TIMER_STREAM, str(n)],
                                 env=dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE)))
            return lambda: (p.send_signal(2), p.wait(10))

        bare_sleep = _bare_loop(n, skip, env, refused, busy=False)
        bare_fifo = _bare_loop(n, skip, env, refused, busy=False, priority=PRIORITY)
        bare_busy = _bare_loop(n, skip, env, refused, busy=True)
        timer = _summary(_collect(n, env, start_timer, None), n, skip)
        fifo = _summary(_collect(n, env, start_node(False), _send_reference(n), probe=pacing_thread_wait), n, skip)
        if waited.get("after") is not None:  # none before: the thread came after the match, having waited 0
            fifo["waited_ms"] = (waited["after"] - (waited.get("before") or 0)) * 1e-6
        sleeping = _summary(_collect(n, env, start_node(False, priority=0), _send_reference(n)), n, skip)
        busy = _summary(_collect(n, env, start_node(True), _send_reference(n)), n, skip)
        busy_be = _summary(_collect(n, env, start_node(True, True), _send_reference(n), best_effort=True), n, skip)
    refusal = " (REFUSED here: normal priority)" if refused else ""
    rows = [[name, *(f"{s[q]:.3f}" for q in ("p1", "p50", "p99", "max")), s["missed"], _queued(s),
             f"{s['received']}/{s['expected']}"]
            for name, s in (("bare Python loop, no ROS, sleeping (the platform)", bare_sleep),
                            (f"bare Python loop, no ROS, sleeping at SCHED_FIFO {PRIORITY} (the platform){refusal}",
                             bare_fifo),
                            ("bare Python loop, no ROS, busy-waiting (the platform)", bare_busy),
                            ("rclpy timer (baseline)", timer),
                            (f"pacing thread, sleeping at SCHED_FIFO {PRIORITY} (default){refusal}", fifo),
                            ("pacing thread, sleeping at normal priority (stream_thread_priority 0)", sleeping),
                            ("pacing thread, stream_busy_wait", busy),
                            ("pacing thread, stream_busy_wait, best-effort commands", busy_be))]
    print(f"platform: {_platform()}")
    print(table(["mechanism", "p1 [ms]", "p50 [ms]", "p99 [ms]", "max [ms]", "intervals > 1.5 ms",
                 "of them waiting for a CPU", "received"], rows))
    targets = []
    for label, s, bare in (("default: real-time priority", fifo, bare_fifo), ("normal priority", sleeping, bare_sleep),
                           ("busy wait", busy, bare_busy),
                           ("busy wait, best effort", busy_be, bare_busy)):
        targets += [Target(f"1 kHz stream ({label}): p1 and p99 interval within ±0.5 ms of 1 ms",
                           f"{s['p1']:.3f}–{s['p99']:.3f} ms (timer: {timer['p1']:.3f}–{timer['p99']:.3f} ms)",
                           abs(s["p99"] - 1.0) <= 0.5 and abs(s["p1"] - 1.0) <= 0.5),
                    Target(f"1 kHz stream ({label}): no missed sample",
                           f"{s['missed']} late (timer: {timer['missed']}; the bare loop: {bare['missed']}"
                           f"{f', {_queued(bare)} of them waiting for a CPU' if bare['missed'] else ''}"
                           f"{_waited(s)}), "
                           f"{s['received']}/{n} received",
                           s["missed"] == 0 and s["received"] == n)]
        if s is fifo and refused:
            for t in targets[-2:]:
                t.figure, t.met = f"{t.figure}; SCHED_FIFO was refused here", False
    return targets


if __name__ == "__main__":
    sys.exit(emit(main))
