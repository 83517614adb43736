# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 nodes: thin adapters between messages and :mod:`pgnn_ffw_ros.core`."""
