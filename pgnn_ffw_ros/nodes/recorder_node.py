# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""recorder_node: records topics into a standard rosbag2 (MCAP) bag without ``ros2 bag``.

Where ROS is installed, ``ros2 bag record joint_states`` does the same.  This
node exists because PyPI has no ``ros2 bag``: it subscribes to each topic as
serialized messages and writes them unchanged with ``rosbags``
(:class:`~pgnn_ffw_ros.core.data.BagWriter`), so the bag has the standard layout
(``metadata.yaml``) and ``ros2 bag info`` reads it.

It stops at ``duration`` seconds, on SIGINT/SIGTERM, or (``stop_after_idle_sec``)
once messages stopped coming for that long, and closes the bag in every case.
On closing it announces the bag's path on ``recording_done`` (for the trainer's
``train_on_recording``).  Every ``flush_period_sec`` it puts what it wrote on
disk (:meth:`BagWriter.sync <pgnn_ffw_ros.core.data.BagWriter.sync>`): a
recorder killed with SIGKILL, or a machine that loses power, leaves a bag
without ``metadata.yaml`` that the dataset reader refuses with that reason, and
``pgnn-ffw recover`` writes all but its last ``flush_period_sec`` into a new bag.
"""

from __future__ import annotations

import functools
import importlib
import queue
import sys
import threading
import time
from dataclasses import dataclass

from rclpy.node import Node
from rclpy.qos import HistoryPolicy
from std_msgs.msg import String

from ..core.data import BagWriter
from ..core.data.bag_format import installed_definitions, known_type
from ..core.errors import DatasetError, OptionError
from ..core.options import option, validate_fields
from .common import advertise, listen, run_node
from .parameters import declare_options, read_options
from .qos import ANNOUNCE_QOS, STREAM_QOS
from .status import ERROR, OK, WARN, StatusReporter

__all__ = ["RecorderNode", "RecorderParameters", "main", "message_class"]

#: Messages taken from a reader per executor wake-up beyond the first: a bound, so that the timer (the
#: stop rules, new topics) and the status keep being served under any stream.
TAKE_PER_WAKE = 1000
#: How long the executor waits after a wake-up that took messages [s]: at 1 kHz, five messages gather, and
#: their bag times are their reception times.  Only for a keep-all reader (STREAM_QOS): one overridden to
#: keep-last could drop what gathers beyond its depth, so it is taken as fast as the executor wakes.
WAKE_PERIOD_SEC = 0.005


def _received_ns(info: dict) -> int:
    """The middleware's reception time of a message [ns since the epoch], or now if it gives none."""
    return info.get("received_timestamp") or time.time_ns()


@dataclass(frozen=True)
class RecorderParameters:
    """The parameters of recorder_node."""

    out: str = option("recording", "the bag to create, a directory that must not exist (strftime fields such as "
                                   "%Y%m%d_%H%M%S are filled in)", "text")
    topics: tuple[str, ...] = option(("joint_states",), "topics to record (relative names resolve in the node's "
                                                        "namespace)", "texts")
    storage: str = option("mcap", "bag storage", "choice", choices=("mcap", "sqlite3"))
    duration: float = option(0.0, "stop after this many seconds (0: until stopped)", "float", low=0.0)
    stop_after_idle_sec: float = option(0.0, "stop once no message came for this long after the first one (0: off)",
                                        "float", low=0.0)
    flush_period_sec: float = option(1.0, "put what was recorded on disk this often, so that a killed recorder "
                                          "loses at most this much (0: only when the bag is closed)", "float",
                                     low=0.0)

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)
        if not self.topics:
            raise OptionError("topics must name at least one topic", option="topics")


def message_class(type_name: str):
    """The message class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.partition("/msg/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(Node):
    default_name = "recorder_node"

    def __init__(self, node_name: str = "recorder_node", **kwargs):
        super().__init__(node_name, **kwargs)
        declare_options(self, RecorderParameters)
        self.params = read_options(self, RecorderParameters)
        self.bag = BagWriter(time.strftime(self.params.out), storage=self.params.storage)
        self._lock = threading.Lock()
        self._started = time.monotonic()
        self._last_message: float | None = None
        self._subscribed: dict[str, str] = {}
        self._readers: dict = {}  # topic: its subscription
        self._gather_sec: dict[str, float] = {}  # topic: the wait after each wake-up (WAKE_PERIOD_SEC or 0)
        self.finished = threading.Event()
        # The callback only queues: writing to the bag happens in its own thread, so that the executor takes
        # the next message at once and the reader's queue never fills (nodes/qos.py: STREAM_QOS).
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.write_error: str | None = None  # the first failed write; the bag is then incomplete
        self.lost = 0
        self._sync_warned = False
        self._writer = threading.Thread(target=self._drain, name="bag writer", daemon=True)
        self._writer.start()
        self.status = StatusReporter(self, self._summary)
        self._pub_done = advertise(self, String, "recording_done", ANNOUNCE_QOS)
        self._timer = self.create_timer(0.05, self._tick)

    def _summary(self):
        counts = dict(self.bag.counts)
        missing = [t for t in self.params.topics if self.resolve_topic_name(t) not in self._subscribed]
        if self.write_error is not None:
            return ERROR, f"recording into {self.bag.path} failed: {self.write_error}; {self.lost} message(s) " \
                          "lost", counts
        level = WARN if missing else OK
        return level, f"recording {sum(counts.values())} message(s) into {self.bag.path}" + (
            f"; waiting for topic(s) {missing}" if missing else ""), counts

    def _tick(self) -> None:
        """Subscribe to topics as they appear (their type comes from the graph), and stop when it is time."""
        types = dict(self.get_topic_names_and_types())
        for topic in self.params.topics:
            name = self.resolve_topic_name(topic)
            if name in self._subscribed or name not in types:
                continue
            type_name = types[name][0]
            try:
                cls = message_class(type_name)
            except (ImportError, AttributeError):
                self.status.event(ERROR, f"cannot record {name}: message type {type_name} is not installed")
                self._subscribed[name] = type_name
                continue
            try:
                # A type outside the standard messages (a machine's own) goes into the bag with its installed
                # definition, as `ros2 bag record` puts it there.
                definitions = None if known_type(type_name) else installed_definitions(type_name)
                with self._lock:
                    self.bag.add_topic(name, type_name, definitions=definitions)
            except DatasetError as exc:  # no usable definition: the other topics are recorded
                self.status.event(ERROR, f"cannot record {name}: {exc}")
                self._subscribed[name] = type_name
                continue
            reader = listen(self, cls, name, functools.partial(self._write, name), STREAM_QOS, raw=True)
            keeps_all = reader.qos_profile.history == HistoryPolicy.KEEP_ALL
            self._readers[name], self._gather_sec[name] = reader, WAKE_PERIOD_SEC if keeps_all else 0.0
            self._subscribed[name] = type_name
            self.status.event(OK, f"recording {name} ({type_name})")
        now = time.monotonic()
        p = self.params
        if (p.duration and now - self._started >= p.duration) or (
                p.stop_after_idle_sec and self._last_message is not None
                and now - self._last_message >= p.stop_after_idle_sec):
            self.finish()

    def _write(self, topic: str, data: bytes, info: dict) -> None:
        """Queue this message, then every other one the topic's reader holds (up to :data:`TAKE_PER_WAKE`).

        One executor wake-up per message costs far more than the message (rclpy builds its wait set in
        Python each time): a 1 kHz stream kept a core busy and fell behind on a loaded machine.  So each
        wake-up takes what the reader holds, then leaves a keep-all stream :data:`WAKE_PERIOD_SEC` to gather.  The
        bag time is the middleware's reception time, which neither the wait nor a backlog moves.
        """
        self._queue.put((topic, _received_ns(info), data))
        reader = self._readers[topic]
        for _ in range(TAKE_PER_WAKE):
            with reader.handle:
                taken = reader.handle.take_message(reader.msg_type, reader.raw)
            if taken is None:
                break
            self._queue.put((topic, _received_ns(taken[1]), taken[0]))
        self._last_message = time.monotonic()
        if self._gather_sec[topic]:
            time.sleep(self._gather_sec[topic])

    def _sync_if_due(self, due: float) -> float:
        """Sync the bag if ``due`` (monotonic) has come; the next time due."""
        period = self.params.flush_period_sec
        if not period or time.monotonic() < due:
            return due
        failed = None
        with self._lock:
            try:
                synced = self.bag.closed or self.write_error is not None or self.bag.sync()
            except Exception as exc:  # a full disk: what follows would be lost as a failed write is
                synced, failed = True, f"{type(exc).__name__}: {exc}"
                self.write_error = failed
        if failed is not None:
            self.status.event(ERROR, f"cannot put {self.bag.path} on disk ({failed}); the recording is incomplete "
                                     "and will not be announced")
        if not synced and not self._sync_warned:
            self._sync_warned = True
            self.status.event(WARN, f"cannot put {self.bag.path} on disk before it is closed with this version of "
                                    "rosbags: a recorder killed before closing it loses the recording")
        return time.monotonic() + period

    def _drain(self) -> None:
        period = self.params.flush_period_sec
        due = time.monotonic() + period
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, due - time.monotonic()) if period else None)
            except queue.Empty:
                due = self._sync_if_due(due)
                continue
            if item is None:
                return
            due = self._sync_if_due(due)
            with self._lock:
                if self.bag.closed:
                    continue
                if self.write_error is not None:
                    self.lost += 1
                    continue
                try:
                    self.bag.write(*item)
                except Exception as exc:  # a full disk, a removed directory: the bag is incomplete from here
                    self.write_error, self.lost = f"{type(exc).__name__}: {exc}", 1
            if self.lost == 1 and self.write_error is not None:
                self.status.event(ERROR, f"cannot write to {self.bag.path} ({self.write_error}); the recording "
                                         "is incomplete and will not be announced")

    def _close(self) -> None:
        """Write what is queued, then close the bag (once)."""
        if self._writer.is_alive():
            self._queue.put(None)
            self._writer.join()
        with self._lock:
            self.bag.close()

    def finish(self) -> None:
        """Close the bag (once) and announce it."""
        if self.bag.closed:
            return
        self._close()
        self._timer.cancel()
        total = sum(self.bag.counts.values())
        if self.write_error is not None:
            self.status.event(ERROR, f"closed {self.bag.path} incomplete: {total} message(s) written, {self.lost} "
                                     f"lost after {self.write_error}; not announced")
        else:
            self.status.event(OK, f"closed {self.bag.path}: {total} message(s) {dict(self.bag.counts)}")
            self._pub_done.publish(String(data=str(self.bag.path)))
        self.finished.set()

    def destroy_node(self):
        self._close()
        return super().destroy_node()


def record(out: str, topics, *, duration: float = 0.0, storage: str = "mcap", flush_period_sec: float | None = None,
           args=None) -> dict[str, int]:
    """Record ``topics`` into the bag ``out`` until ``duration`` or a signal; returns the message counts.

    The command line's ``pgnn-ffw record``: the bag is closed whatever ends the recording.
    ``flush_period_sec`` (default: the node's) is how often it is put on disk.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from .common import ignore_signals

    rclpy.init(args=args)
    node = None
    try:
        overrides = [Parameter("out", value=str(out)), Parameter("topics", value=list(topics)),
                     Parameter("duration", value=float(duration)), Parameter("storage", value=storage)]
        if flush_period_sec is not None:
            overrides.append(Parameter("flush_period_sec", value=float(flush_period_sec)))
        node = RecorderNode(parameter_overrides=overrides)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.finished.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ignore_signals()
        counts = {}
        if node is not None:
            node.destroy_node()
            counts = dict(node.bag.counts)
        rclpy.try_shutdown()
    return counts


def main(args=None):
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
