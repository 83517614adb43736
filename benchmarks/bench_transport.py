# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""End-to-end latency of a reference through feedforward_node in its own process, per message path.

    python benchmarks/bench_transport.py [--smoke]

A client sends a reference, waits for its setpoints, and sends the next (200
per size and path).  Paths: ``samples`` (Float64MultiArray), ``trajectory`` (the
numpy JointTrajectory codec), ``objects`` (JointTrajectory through rclpy's
per-point objects, ``use_codec: false``; 50 messages at N = 1e4, where each
takes 0.4 s), and ``floor``: a bare echo node republishing the same
Float64MultiArray, the cost of the transport alone; at N = 1e5 also ``samples``
with ``compute_threads: 2``.  ``samples`` and
``trajectory`` go to one node and take turns, 25 messages at a time after 3
not counted, so that their ratio compares the same stretch of the machine.
A path group's sizes run one after another through the same node and client
(a pair of process starts costs more than most sizes' messages).

Every path runs with the shipped Fast DDS profile
(``config/fastdds_large_messages.xml``, a 32 MB shared-memory segment) in the
node and in the client, each measurement's client in a process of its own.
At N = 1e4 they run again with no Fast DDS setting in the environment
(``unset``): the node then applies the profile by itself
(``nodes.common.use_large_message_profile``) and the client, like any other
program, sends through Fast DDS's defaults.  Once more, the trajectory path
with ``FASTDDS_BUILTIN_TRANSPORTS=DEFAULT`` in both (``Fast DDS default``):
what the profile saves, since Fast DDS's 0.5 MB segment is smaller than a
1e4-point JointTrajectory answer with four fields.  The client keeps freed
memory for reuse, as the nodes do (``common.ros_client``).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, percentiles, private_domain, ros_client, table  # noqa: E402

ECHO = """
import rclpy, sys
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray
from pgnn_ffw_ros.nodes.qos import OUTPUT_QOS, REFERENCE_QOS
rclpy.init()
node = rclpy.create_node("echo")
pub = node.create_publisher(Float64MultiArray, "feedforward_samples", OUTPUT_QOS)
node.create_subscription(Float64MultiArray, "reference_samples", pub.publish, REFERENCE_QOS)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


PROFILE = Path(__file__).resolve().parents[1] / "config" / "fastdds_large_messages.xml"
#: Messages on the object path at N = 1e4 (0.2-0.4 s each): its p99 then lies between the two largest of 50.
OBJECT_MESSAGES = 50
#: Messages a path sends in one turn, and how many of them first warm it up (not counted).
BLOCK, WARM_UP = 25, 3
#: The samples path with ``compute_threads: 2`` (measured at N = 1e5, where the network splits).
TWO_THREADS = "samples (compute_threads 2)"


def _handshake(executor, publish, answers: list, timeout: float = 30.0) -> None:
    """Publish until an answer comes back, then forget the answers.

    DDS matching is not symmetric: our reader can list the node's writer before
    that writer lists our reader, and a volatile answer sent in between reaches
    nobody.  One answer proves the path both ways.
    """
    deadline = time.monotonic() + timeout
    while not answers:
        if time.monotonic() > deadline:
            raise TimeoutError(f"no answer within {timeout} s")
        publish()
        retry = time.monotonic() + 0.5
        while not answers and time.monotonic() < retry:
            executor.spin_once(timeout_sec=0.02)
    settle = time.monotonic() + 0.3
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.02)
    answers.clear()


def _model(directory: Path) -> Path:
    import torch

    from pgnn_ffw_ros.core.model_file import save_model
    from pgnn_ffw_ros.core.training import TrainingOptions, train
    from pgnn_ffw_ros.scenario import paper_dataset

    torch.set_num_threads(1)
    path = directory / "p.safetensors"
    save_model(train(paper_dataset(n=3), options=TrainingOptions(lbfgs_iterations=30, validation_folds=0)), path)
    return path


def _reference(n: int) -> np.ndarray:
    t = np.arange(n) / 1000.0
    return 0.5 * (1 - np.cos(2 * np.pi * t / t[-1]))


def _measure(paths: list[str], sizes: list[tuple[int, int]], env: dict, model: Path,
             log: Path) -> dict[str, list[float]]:
    """``count`` latencies per path at each ``(n, count)`` of ``sizes``, keyed ``"path n"``; one node serves them all.

    Several paths take turns in blocks of :data:`BLOCK` messages: in turns, the paths that a ratio
    compares see the same stretch of a noisy machine instead of two windows of a few seconds each.
    Each block starts with :data:`WARM_UP` messages that are not counted, so that no path is measured
    with the caches the other one left behind (one message at a time, samples would pay for the
    JointTrajectory messages around them), nor with those of the size before.  ``floor`` and
    ``objects`` need a node of their own, so each is measured alone.  The sizes run one after another
    on the same node and client: a process start costs more than the messages of a size.
    """
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from pgnn_ffw_ros.launcher import NodeProcess
    from pgnn_ffw_ros.nodes.conversions import array_to_samples
    from pgnn_ffw_ros.nodes.qos import OUTPUT_QOS, REFERENCE_QOS
    from pgnn_ffw_ros.core.trajectory_codec import encode_joint_trajectory

    if len(paths) > 1 and not set(paths) <= {"samples", "trajectory"}:
        raise ValueError(f"only the samples and trajectory paths share a node: {paths}")
    if paths == ["floor"]:
        proc = subprocess.Popen([sys.executable, "-c", ECHO], env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
        stop = lambda: (proc.send_signal(2), proc.wait(10))  # noqa: E731
    else:
        node_proc = NodeProcess("feedforward_node", "-p", f"model_path:={model}", "-p",
                                f"use_codec:={'false' if paths == ['objects'] else 'true'}", "-p",
                                f"compute_threads:={2 if paths == [TWO_THREADS] else 1}", "-p",
                                "max_samples:=1000000", "-p", "project_network_output:=false", env=env, log_path=log)
        stop = node_proc.stop

    def messages(n: int) -> dict:
        r = _reference(n)
        ns = np.arange(n, dtype=np.int64) * 1_000_000
        trajectory = encode_joint_trajectory(stamp_sec=0, stamp_nanosec=0, frame_id="", joint_names=["joint"],
                                             sec=ns // 10**9, nanosec=ns % 10**9, positions=r[:, None])
        return {path: trajectory if path in ("trajectory", "objects") else array_to_samples(r[:, None])
                for path in paths}

    got = {path: [] for path in paths}
    latencies = {}
    with ros_client("bench_client", env["ROS_DOMAIN_ID"]) as (node, ex):
        try:
            ends = {}
            for path in paths:
                answers = got[path].append
                if path in ("samples", "floor", TWO_THREADS):
                    pub = node.create_publisher(Float64MultiArray, "reference_samples", REFERENCE_QOS)
                    sub = node.create_subscription(Float64MultiArray, "feedforward_samples",
                                                   lambda m, a=answers: a(time.perf_counter()), OUTPUT_QOS)
                else:
                    pub = node.create_publisher(JointTrajectory, "reference", REFERENCE_QOS)
                    sub = node.create_subscription(JointTrajectory, "feedforward",
                                                   lambda m, a=answers: a(time.perf_counter()), OUTPUT_QOS, raw=True)
                ends[path] = (pub, sub)
            deadline = time.monotonic() + 60
            # Matched both ways (get_publisher_count, not the graph), so that no answer goes out before we listen.
            while any(pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1 for pub, sub in ends.values()):
                ex.spin_once(timeout_sec=0.05)
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{paths}: no node (log: {log})")
            for n, count in sizes:
                msgs = messages(n)
                for path, (pub, _) in ends.items():
                    _handshake(ex, lambda: pub.publish(msgs[path]), got[path])
                    latencies[f"{path} {n}"] = []
                for block in range(-(-count // BLOCK)):
                    for path in (paths if block % 2 == 0 else paths[::-1]):
                        pub, msg, answers = ends[path][0], msgs[path], got[path]
                        for k in range(WARM_UP + min(BLOCK, count - block * BLOCK)):
                            before = len(answers)
                            sent = time.perf_counter()
                            pub.publish(msg)
                            deadline = time.monotonic() + 30
                            while len(answers) == before:
                                ex.spin_once(timeout_sec=0.01)
                                if time.monotonic() > deadline:
                                    raise TimeoutError(f"{path}, N = {n}: a message of block {block} was not "
                                                       f"answered (log: {log})")
                            if k >= WARM_UP:
                                latencies[f"{path} {n}"].append(answers[-1] - sent)
        finally:
            stop()
    return latencies


def _measure_in_a_process(paths: list[str], sizes: list[tuple[int, int]], env: dict, model: Path,
                          stem: Path) -> dict[str, list[float]]:
    """:func:`_measure` with the client in a process of its own, under ``env``.

    Fast DDS reads its XML profile once per process, so a client that is to
    send through the profile's transport (or through the default one) must
    start with that environment, like the node it talks to.
    """
    out = stem.with_suffix(".json")
    cmd = [sys.executable, __file__, "--measure", ",".join(paths), json.dumps(sizes), str(model),
           str(stem.with_suffix(".log")), str(out)]
    subprocess.run(cmd, env=env, check=True, timeout=60 + sum(c for _, c in sizes) * len(paths) * 5)
    return json.loads(out.read_text())


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    import tempfile

    sizes, count = ((1000,), 5) if args.smoke else ((1000, 10_000, 100_000), 200)
    n = 10_000 if not args.smoke else sizes[0]
    base = dict(os.environ, ROS_DOMAIN_ID=str(private_domain()), PYTHONUNBUFFERED="1")
    base.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    base.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    base.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    base.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    transports = {"profile": dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE)), "unset": base,
                  "Fast DDS default": dict(base, FASTDDS_BUILTIN_TRANSPORTS="DEFAULT")}
    # (transport, paths measured together, [(size, messages), ...]): one node and one client each;
    # objects take 0.4 s a message at 1e4, so 50 there, and beyond it the other paths make the point.
    plan = [("profile", group, [(size, count) for size in sizes]) for group in (["floor"], ["samples", "trajectory"])]
    plan += [("profile", ["objects"], [(size, count if size < 10_000 else OBJECT_MESSAGES)
                                       for size in sizes if size <= 10_000])]
    if not args.smoke:
        plan += [("profile", [TWO_THREADS], [(size, count) for size in sizes if size >= 100_000]),
                 ("unset", ["samples", "trajectory"], [(n, count)]), ("Fast DDS default", ["trajectory"], [(n, count)])]
    results = {}
    with tempfile.TemporaryDirectory() as d:
        model = _model(Path(d))
        for transport, group, group_sizes in plan:
            measured = _measure_in_a_process(group, group_sizes, transports[transport], model,
                                             Path(d) / re.sub(r"\W+", "_", f"{transport}-{'-'.join(group)}"))
            for key, v in measured.items():
                path, size = key.rsplit(" ", 1)
                results[(transport, path, int(size))] = percentiles(v)
        order = {path: k for k, path in enumerate(("floor", "samples", TWO_THREADS, "trajectory", "objects"))}
        order_t = {t: k for k, t in enumerate(transports)}
        results = dict(sorted(results.items(), key=lambda kv: (order_t[kv[0][0]], kv[0][2], order[kv[0][1]])))
    rows = [[transport, path, f"{size:,}", *(f"{results[key][q] * 1e3:.2f}" for q in ("p50", "p99", "max"))]
            for key in results for transport, path, size in [key]]
    print(table(["Fast DDS", "path", "samples", "p50 [ms]", "p99 [ms]", "max [ms]"], rows))
    p99 = {(path, size): v["p99"] * 1e3 for (transport, path, size), v in results.items() if transport == "profile"}
    unset = {path: v["p99"] * 1e3 for (transport, path, size), v in results.items() if transport == "unset"}
    targets = [
        Target(f"JointTrajectory p99 ≤ 2× samples p99 at N = {n:,}",
               f"{p99[('trajectory', n)]:.2f} ms vs {p99[('samples', n)]:.2f} ms "
               f"({p99[('trajectory', n)] / p99[('samples', n)]:.2f}×)",
               p99[("trajectory", n)] <= 2 * p99[("samples", n)]),
        Target(f"JointTrajectory ≥ 10× faster than the object path at N = {n:,} (p99)",
               f"{p99[('objects', n)] / p99[('trajectory', n)]:.1f}×",
               p99[("objects", n)] >= 10 * p99[("trajectory", n)]),
        Target(f"samples p99 ≤ 3× floor + 2 ms at N = {n:,}",
               f"{p99[('samples', n)]:.2f} ms vs {3 * p99[('floor', n)] + 2:.2f} ms",
               p99[("samples", n)] <= 3 * p99[("floor", n)] + 2),
    ]
    if unset:
        fast_dds = results[("Fast DDS default", "trajectory", n)]["p99"] * 1e3
        targets.append(Target(f"the same with no Fast DDS setting in the environment at N = {n:,}",
                              f"{unset['trajectory']:.2f} ms vs {unset['samples']:.2f} ms "
                              f"({unset['trajectory'] / unset['samples']:.2f}×; Fast DDS's own transports: "
                              f"{fast_dds:.2f} ms)",
                              unset["trajectory"] <= 2 * unset["samples"]))
    if not args.smoke:
        floor = f"floor {p99[('floor', 100_000)]:.2f} ms"
        targets += [Target("samples p99 ≤ 10 ms at N = 100,000", f"{p99[('samples', 100_000)]:.2f} ms ({floor})",
                           p99[("samples", 100_000)] <= 10),
                    Target("the same with compute_threads: 2",
                           f"{p99[(TWO_THREADS, 100_000)]:.2f} ms ({floor}; one thread "
                           f"{p99[('samples', 100_000)]:.2f} ms)", p99[(TWO_THREADS, 100_000)] <= 10)]
    return targets


if __name__ == "__main__":
    if sys.argv[1:2] == ["--measure"]:
        paths, sizes, model, log, out = sys.argv[2:7]
        Path(out).write_text(json.dumps(_measure(paths.split(","), [tuple(s) for s in json.loads(sizes)],
                                                 dict(os.environ), Path(model), Path(log))))
        sys.exit(0)
    sys.exit(emit(main))
