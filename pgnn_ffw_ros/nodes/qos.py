# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The QoS of every topic, chosen once and documented here.

* **References in** (``reference``, ``reference_samples``): reliable, keep-all.
  A reference is never overwritten in the reader's queue; when the node falls
  behind, DDS holds the writer back (reliable flow control) instead of
  dropping data silently.  The node counts every message it received, answered
  and rejected on ``/diagnostics``.
* **Setpoints out** (``feedforward``, ``feedforward_samples``,
  ``feedforward_components``) and trajectory commands: reliable, keep-last
  :data:`DEPTH`.  A subscriber more than that many messages behind loses the
  oldest; the counts on both sides show it.
* **Streams** (``commands``, ``joint_states``): reliable, keep-all.  A
  keep-last writer lets go of samples that a slow reader in another process
  has not acknowledged yet (measured on the 2-core machine: 6,859 of 8,000 samples arrived at a reader
  that took 0.3 ms per sample, whatever the depth); keep-all holds every sample
  until it is acknowledged, so a recorder that pauses loses nothing (8,000 of
  8,000 in the same run).  The price: with 5,000 samples unacknowledged (Fast
  DDS's default history limit) a write blocks for 100 ms and then fails,
  dropping its sample; the nodes publish these streams through
  :func:`~.common.publish_blocking`, which retries, so the writer pauses until
  the readers catch up (up to :data:`~.common.HELD_BACK_LIMIT_SEC`, then an
  error) and nothing is lost.  A reader acknowledges on the writer's
  heartbeat: every 20 ms in the package's Fast DDS profile, which the nodes
  apply unless the environment configures Fast DDS, and every 3 s by Fast
  DDS's default, so a recorder's idle timeout must be longer than 3 s.  With
  the default, a 1 kHz stream holds thousands of unacknowledged samples and its
  publish blocks for milliseconds now and then (benchmarks/README.md).  Within one process Fast DDS hands samples over
  directly and keeps at most 5,000 unread samples per reader (its default
  resource limit, even with keep-all): a reader composed in the same process
  must not fall 5 s behind a 1 kHz stream.  A reader that falls far behind
  does not catch up by itself: the middleware's cost per sample grows with
  the backlog (measured on the 2-core machine with JointState at 4,000/s into
  a raw subscription in another process: the take alone, under cProfile, 7 µs
  with a short queue, 0.65 ms with thousands queued; a reader spending 0.15 ms per sample
  kept up, one spending 0.3 ms received 880 samples/s, the writer held back).
  Pace a stream well below what its slowest reader takes: ``recorder_node``
  kept up with 4,000 JointStates/s by itself, and the demo paces at 2,000.
* **Overrides.** Every one of these publishers and subscriptions takes the
  standard ROS QoS overrides of reliability, history and depth, as read-only
  parameters per node and topic, e.g. in the node's YAML
  ``qos_overrides./commands.publisher.reliability: best_effort``.  Both ends of
  a topic must agree: a best-effort writer does not match a reliable reader,
  so set the subscriber's ``qos_overrides./commands.subscription.reliability``
  too.  What best effort buys on ``commands`` and what it costs is measured in
  benchmarks/bench_stream.py.
* **Announcements** (``model_updated``, ``model_loaded``,
  ``recording_done``): reliable, transient-local.  Each writer keeps depth 1,
  so that a node that starts late still gets its last one; readers keep
  :data:`DEPTH` (:data:`ANNOUNCE_READER_QOS`), because several writers can
  announce at once (trainers finishing together) and a depth-1 reader keeps
  only the newest of what arrived before it took any.
"""

from __future__ import annotations

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QosCallbackResult, QoSOverridingOptions

__all__ = ["REFERENCE_QOS", "OUTPUT_QOS", "STREAM_QOS", "ANNOUNCE_QOS", "ANNOUNCE_READER_QOS", "DEPTH", "overridable"]

DEPTH = 100

REFERENCE_QOS = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
STREAM_QOS = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
ANNOUNCE_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          reliability=ReliabilityPolicy.RELIABLE)
ANNOUNCE_READER_QOS = QoSProfile(depth=DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)


def overridable(profile: QoSProfile) -> dict:
    """``qos_profile`` and ``qos_overriding_options`` for ``create_publisher`` / ``create_subscription``.

    The profile is copied: rclpy writes the user's overrides into the profile
    object it is given, and one override must not change every other topic.
    """
    return {"qos_profile": copy.copy(profile),
            "qos_overriding_options": QoSOverridingOptions.with_default_policies(callback=check_overridden_qos)}


def check_overridden_qos(qos: QoSProfile) -> QosCallbackResult:
    """Refuse an overridden depth that the middleware would refuse later with an opaque error."""
    if qos.depth < 0 or (qos.history == HistoryPolicy.KEEP_LAST and qos.depth < 1):
        return QosCallbackResult(successful=False, reason=f"depth must be >= 1 with keep_last history, got {qos.depth}")
    return QosCallbackResult(successful=True)
