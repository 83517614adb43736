"""Physics-guided neural-network feedforward for ROS 2 (Kon et al.).

The public API is the numerical core, re-exported here; it never imports
rclpy.  The ROS 2 nodes live in :mod:`pgnn_ffw_ros.nodes`.
"""

from ._version import __version__
from .core import *  # noqa: F401,F403
from .core import __all__ as _core_all

__all__ = ["__version__", *_core_all]
