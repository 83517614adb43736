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
* **Streams** (``commands``, ``joint_states``): reliable, keep-last
  :data:`STREAM_DEPTH` (10 s at 1 kHz), so that a recorder that pauses for a
  moment loses nothing.
* **Announcements** (``model_updated``, ``model_loaded``,
  ``recording_done``): reliable, transient-local, depth 1, so that a node that
  starts late still gets the last one.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["REFERENCE_QOS", "OUTPUT_QOS", "STREAM_QOS", "ANNOUNCE_QOS", "DEPTH", "STREAM_DEPTH"]

DEPTH = 100
STREAM_DEPTH = 10_000

REFERENCE_QOS = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
STREAM_QOS = QoSProfile(depth=STREAM_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
ANNOUNCE_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          reliability=ReliabilityPolicy.RELIABLE)
