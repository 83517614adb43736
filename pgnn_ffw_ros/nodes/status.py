# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What a node reports on ``/diagnostics``: events as they happen, and a status every second.

Every node has a :class:`StatusReporter`.  :meth:`StatusReporter.event` logs a
line and publishes it at once (a rejected reference, a loaded model, a
finished training).  A timer publishes the node's status at 1 Hz, as
diagnostic_updater does, so that a monitor that joins late still sees that a
node has no model, how many messages it received, answered and rejected, and
its last error.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["StatusReporter", "OK", "WARN", "ERROR", "diagnostic", "Counters", "Durations"]

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
_MAX_MESSAGE = 1000


def diagnostic(name: str, level: bytes, message: str, values: dict | None = None) -> DiagnosticArray:
    """A DiagnosticArray with one status; ``values`` become key-value pairs."""
    status = DiagnosticStatus(level=level, name=name, hardware_id=name, message=message[:_MAX_MESSAGE])
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    arr = DiagnosticArray()
    arr.status = [status]
    return arr


class Counters:
    """Thread-safe event counts (received, answered, rejected, ...), reported with every status."""

    def __init__(self, *names: str):
        self._lock = threading.Lock()
        self._counts = {n: 0 for n in names}

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] = self._counts.get(name, 0) + n

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._counts.get(name, 0)

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)


class Durations:
    """How long one kind of work took: the last time, and the longest since the status before (thread-safe).

    :meth:`values` gives ``NAME_ms_last`` and ``NAME_ms_max`` for the periodic
    status (``none`` before the first, and for a period without any) and starts
    the next period, as controller_manager reports its execution times.
    """

    def __init__(self, name: str):
        self._name = name
        self._lock = threading.Lock()
        self._last: float | None = None
        self._longest: float | None = None

    def add(self, seconds: float) -> None:
        with self._lock:
            self._last = seconds
            self._longest = seconds if self._longest is None else max(self._longest, seconds)

    def values(self) -> dict[str, str]:
        with self._lock:
            last, longest, self._longest = self._last, self._longest, None

        def ms(seconds: float | None) -> str:
            return "none" if seconds is None else f"{seconds * 1e3:.3f}"
        return {f"{self._name}_ms_last": ms(last), f"{self._name}_ms_max": ms(longest)}


class StatusReporter:
    """Events and a periodic status for ``node`` on ``/diagnostics`` (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
    summary : callable
        ``summary() -> (level, message, values)``: the node's state for the periodic status.
    period : float
        Seconds between two statuses.
    """

    def __init__(self, node, summary: Callable[[], tuple[bytes, str, dict]], *, period: float = 1.0):
        self._node = node
        self._summary = summary
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._lock = threading.Lock()
        self.last_error = ""
        self.last_error_time = 0.0
        self._timer = node.create_timer(period, self.publish_status)

    @property
    def name(self) -> str:
        return self._node.get_fully_qualified_name().lstrip("/")

    def event(self, level: bytes, message: str, values: dict | None = None) -> None:
        """Log ``message`` once and publish it now."""
        logger = self._node.get_logger()
        # rclpy refuses two severities from one call site, hence the branches.
        if level == ERROR:
            logger.error(message)
            with self._lock:
                self.last_error, self.last_error_time = message, time.time()
        elif level == WARN:
            logger.warning(message)
        else:
            logger.info(message)
        self._publish(level, message, values)

    def report_incompatible_qos(self, topic: str, side: str, info) -> None:
        """An ERROR event for a peer on ``topic`` whose QoS cannot match ours (rclpy itself only logs it).

        ``side`` is ``"publisher"`` or ``"subscription"``; ``info`` is rclpy's
        incompatible-QoS status, naming the last policy that did not match.
        """
        policy = str(getattr(info.last_policy_kind, "name", info.last_policy_kind)).lower()
        policy = policy.removeprefix("rmw_qos_policy_")
        peer = "subscription" if side == "publisher" else "publisher"
        # Only reliability, history and depth have override parameters (qos.overridable).
        hint = f", e.g. with qos_overrides.{topic}.{side}.{policy}" if policy in ("reliability", "history") else ""
        self.event(ERROR, f"a {peer} on {topic} has a QoS incompatible with this {side}'s ({policy}); nothing flows "
                          f"between them: make them agree{hint}",
                   {"topic": topic, "policy": policy, "incompatible_count": info.total_count})

    def publish_status(self) -> None:
        level, message, values = self._summary()
        with self._lock:
            if self.last_error:
                values = dict(values, last_error=self.last_error[:300],
                              last_error_age_sec=f"{time.time() - self.last_error_time:.1f}")
        self._publish(level, message, values)

    def _publish(self, level: bytes, message: str, values: dict | None) -> None:
        try:
            self._pub.publish(diagnostic(self.name, level, message, values))
        except Exception:  # the context is shutting down: nothing to report to
            pass
