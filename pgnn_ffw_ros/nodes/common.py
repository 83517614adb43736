"""What every node shares: running it as a process, and reporting on /diagnostics."""

from __future__ import annotations

import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

from ..core.errors import PGNNError
from .conversions import diagnostic

__all__ = ["run_node", "report"]


def report(node, publisher, level: bytes, message: str, values: dict | None = None) -> None:
    """Log ``message`` with the node's logger and publish it on ``/diagnostics``."""
    # rclpy refuses two severities from one call site, hence the branches.
    if level == DiagnosticStatus.ERROR:
        node.get_logger().error(message)
    elif level == DiagnosticStatus.WARN:
        node.get_logger().warning(message)
    else:
        node.get_logger().info(message)
    publisher.publish(diagnostic(node.get_name(), level, message, values))


def run_node(node_class, args=None, *, threads: int = 1) -> int:
    """The ``main()`` of every node: init, spin, and a clean shutdown on Ctrl-C or external shutdown.

    Bad launch parameters (:class:`PGNNError` from the constructor) end the
    process with status 1 and a one-line reason.
    """
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = node_class()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PGNNError as exc:
        print(f"{getattr(node_class, 'default_name', node_class.__name__)}: {exc}", file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
