# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The filter's inference options, without torch: adapters check them before they load a model.

feedforward_node and the command line validate these at start-up; importing
:mod:`~pgnn_ffw_ros.core.model` (torch) for them cost a node with a bad
parameter about 3 s of start-up before its one-line error.
"""

from __future__ import annotations

from .checks import as_int

__all__ = ["PROJECTION_CHOICES", "DEFAULT_PROJECTION", "MAX_THREADS", "MIN_SAMPLES_PER_THREAD", "check_threads"]

#: Whether inference projects the network output with Π₂(r): ``auto`` follows the model
#: (always for a J_P,∞ model; otherwise its recorded recommendation, else no).
PROJECTION_CHOICES = ("auto", "true", "false")
#: The one default of the node and the command line.
DEFAULT_PROJECTION = "auto"
#: Most threads one network evaluation may use.
MAX_THREADS = 64
#: Fewest samples worth a thread of their own: below that, handing a block to a thread costs more than it saves.
MIN_SAMPLES_PER_THREAD = 16_384


def check_threads(threads) -> int:
    """``threads`` as an int in ``1 … MAX_THREADS``, else :class:`OptionError` (the project's integer rule)."""
    return as_int(threads, "threads", low=1, high=MAX_THREADS)
