# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Physics-guided neural-network feedforward for ROS 2 (Kon et al.).

The public API is the numerical core, re-exported here (lazily, so that
importing a part of it loads only what that part needs); it never imports
rclpy.  The ROS 2 nodes live in :mod:`pgnn_ffw_ros.nodes`.
"""

from ._version import __version__
from . import core as _core

__all__ = ["__version__", *_core.__all__]


def __getattr__(name: str):
    if name in _core.__all__:
        return getattr(_core, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
