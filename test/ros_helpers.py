# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Helpers for headless rclpy tests: a private Context, executors and deadline loops."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import uuid

import rclpy
from rclpy.executors import SingleThreadedExecutor


class RosHarness:
    """Nodes composed in one executor on a private Context, in a unique namespace."""

    def __init__(self, namespace: str | None = None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.namespace = namespace or "/t" + uuid.uuid4().hex[:10]
        self.nodes = []

    def add(self, node_cls, *, parameters: dict | None = None, name: str | None = None):
        from rclpy.parameter import Parameter

        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        kw = {"context": self.context, "namespace": self.namespace, "parameter_overrides": overrides}
        node = node_cls(name, **kw) if name else node_cls(**kw)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name: str):
        node = rclpy.create_node(name, context=self.context, namespace=self.namespace)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout: float = 20.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            self.executor.spin_once(timeout_sec=0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 10.0):
        self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout,
                        f"{count} subscriber(s) on {publisher.topic_name}")

    def handshake(self, publish, answers: list, timeout: float = 30.0) -> None:
        """Publish until an answer comes back, then forget the answers.

        Matching is not symmetric in DDS: our reader can list the node's writer
        before that writer lists our reader, and a volatile answer sent in
        between reaches nobody.  One answer proves the path both ways.
        """
        deadline = time.monotonic() + timeout
        while not answers:
            if time.monotonic() > deadline:
                raise AssertionError(f"no answer within {timeout} s")
            publish()
            retry = time.monotonic() + 0.5
            while not answers and time.monotonic() < retry:
                self.executor.spin_once(timeout_sec=0.02)
        self.spin_for(0.3)  # answers to repeated publishes
        answers.clear()

    def wait_for_publishers(self, subscription, count: int = 1, timeout: float = 10.0):
        """Until ``subscription`` is matched with ``count`` publishers (not just seen in the graph)."""
        self.spin_until(lambda: subscription.get_publisher_count() >= count, timeout,
                        f"{count} publisher(s) matched on {subscription.topic_name}")

    def close(self):
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def python_stacks(pid: int) -> str:
    """Every thread's stack of a running Python process (py-spy), to say where a process hung."""
    spy = shutil.which("py-spy", path=os.pathsep.join([os.path.dirname(sys.executable), os.environ.get("PATH", "")]))
    if spy is None:
        return "(py-spy is not installed: no stacks)"
    try:
        return subprocess.run([spy, "dump", "--native", "--pid", str(pid)], capture_output=True, text=True,
                              timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        return f"(py-spy failed: {exc})"
