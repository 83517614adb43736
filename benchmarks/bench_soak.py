# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""No growth per message: feedforward_node's resident memory over 10,000 references, on both paths.

    python benchmarks/bench_soak.py [--smoke]

A client sends references of 1,000 samples one after another (each waits for
its setpoints) to feedforward_node in its own process, and reads the node's
RSS from ``/proc`` after 1,000 and after 10,000 references.  The baseline, in
the same run, is the RSS after the first 100 (the node warmed up).  The two
paths run at once, each node in a namespace of its own: a resident set does
not depend on what runs beside it, and no figure here is a time.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, private_domain, rss_mb, table  # noqa: E402


def _soak(path: str, checkpoints: list[int], env: dict, model: Path, log: Path) -> dict:
    from bench_transport import _handshake
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from pgnn_ffw_ros.launcher import NodeProcess
    from pgnn_ffw_ros.nodes.conversions import array_to_samples
    from pgnn_ffw_ros.nodes.qos import OUTPUT_QOS, REFERENCE_QOS
    from pgnn_ffw_ros.core.trajectory_codec import encode_joint_trajectory

    started = time.perf_counter()
    namespace = f"/soak_{path}"  # the other path's node, beside this one, must not answer these references
    node_proc = NodeProcess("feedforward_node", "-r", f"__ns:={namespace}", "-p", f"model_path:={model}",
                            "-p", "project_network_output:=false", env=env, log_path=log)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("soak_client", namespace=namespace, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: list = []
    r = 0.5 * (1 - np.cos(2 * np.pi * np.arange(1000) / 1000))
    if path == "samples":
        pub = node.create_publisher(Float64MultiArray, "reference_samples", REFERENCE_QOS)
        sub = node.create_subscription(Float64MultiArray, "feedforward_samples",
                                       lambda m: got.append(None), OUTPUT_QOS)
        msg = array_to_samples(r[:, None])
    else:
        pub = node.create_publisher(JointTrajectory, "reference", REFERENCE_QOS)
        sub = node.create_subscription(JointTrajectory, "feedforward", lambda m: got.append(None),
                                       OUTPUT_QOS, raw=True)
        ns = np.arange(r.size, dtype=np.int64) * 1_000_000
        msg = encode_joint_trajectory(stamp_sec=0, stamp_nanosec=0, frame_id="", joint_names=["joint"],
                                      sec=ns // 10**9, nanosec=ns % 10**9, positions=r[:, None])
    rss = {}
    try:
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:  # matched both ways
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise TimeoutError(f"{path}: feedforward_node did not come up (log: {log})")
        _handshake(ex, lambda: pub.publish(msg), got)
        for k in range(1, checkpoints[-1] + 1):
            pub.publish(msg)
            deadline = time.monotonic() + 10
            while len(got) < k:
                ex.spin_once(timeout_sec=0.01)
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{path}: reference {k} was not answered")
            if k in checkpoints:
                rss[k] = rss_mb(node_proc.proc.pid)
    finally:
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
        node_proc.stop()
    rss["seconds"] = time.perf_counter() - started
    return rss


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    from bench_transport import _model

    checkpoints = [10, 100, 200] if args.smoke else [100, 1000, 10_000]
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain()), PYTHONUNBUFFERED="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from concurrent.futures import ThreadPoolExecutor

    paths = ("samples", "trajectory")
    with tempfile.TemporaryDirectory() as d:
        model = _model(Path(d))
        with ThreadPoolExecutor(len(paths)) as pool:
            results = dict(zip(paths, pool.map(
                lambda path: _soak(path, checkpoints, env, model, Path(d) / f"{path}.log"), paths)))
    rows = [[path, *(f"{r[k]:.1f}" for k in checkpoints), f"{100 * (r[checkpoints[2]] / r[checkpoints[1]] - 1):+.2f}%",
             f"{r['seconds']:.0f}"] for path, r in results.items()]
    print(table(["path", *(f"RSS after {k:,} [MB]" for k in checkpoints), f"{checkpoints[1]:,} → {checkpoints[2]:,}",
                 "seconds"], rows))
    return [Target(f"{path}: RSS after {checkpoints[2]:,} references within 5% of that after {checkpoints[1]:,}",
                   f"{100 * (r[checkpoints[2]] / r[checkpoints[1]] - 1):+.2f}%",
                   abs(r[checkpoints[2]] / r[checkpoints[1]] - 1) < 0.05) for path, r in results.items()]


if __name__ == "__main__":
    sys.exit(emit(main))
