# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The network's architecture options, without torch: adapters check them before they import it.

trainer_node validates its training options at start-up; importing
:mod:`~pgnn_ffw_ros.core.model` (torch) for these names cost a node with a bad
parameter about 3 s of start-up before its one-line error.
"""

from __future__ import annotations

__all__ = ["ACTIVATION_NAMES", "MAX_HIDDEN_LAYERS", "MAX_LAYER_WIDTH"]

#: The activations ``σ`` of Definition 2 that :class:`~pgnn_ffw_ros.core.model.Approximator` offers.
ACTIVATION_NAMES: tuple[str, ...] = ("tanh", "relu", "sigmoid")
#: Bounds on the architecture: far above any feedforward network, far below what exhausts memory.
MAX_HIDDEN_LAYERS = 16
MAX_LAYER_WIDTH = 1024
