# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every node shares: running it as a process, with a clean start and a clean end.

:func:`run_node` is every node's ``main()``:

* bad parameters at start-up end the process with one line naming the
  parameter and its range, and the exit status of the error contract
  (:mod:`~pgnn_ffw_ros.core.errors`): 2 for a usage error, 1 for bad data;
* Ctrl-C or an external shutdown ends it with status 0.  Signals are ignored
  from then on, so a second SIGINT (``ros2 launch`` forwards the one the
  terminal already sent) cannot interrupt the cleanup with a traceback.

:func:`guarded` wraps a callback so that nothing it raises kills the node: a
:class:`~pgnn_ffw_ros.core.errors.PGNNError` is the caller's to report, and
anything else is reported as an internal error, in one line.
"""

from __future__ import annotations

import functools
import signal
import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

from ..core.errors import INTERNAL_ERROR_STATUS, USAGE_ERROR_STATUS, PGNNError

__all__ = ["run_node", "guarded", "ignore_signals"]


def ignore_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (the cleanup must not be interrupted)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):  # not the main thread
            pass


def run_node(node_class, args=None, *, threads: int = 1) -> int:
    """Init, spin until Ctrl-C or shutdown, and clean up; returns the exit status."""
    name = getattr(node_class, "default_name", node_class.__name__)
    rclpy.init(args=args)
    node, status = None, 0
    try:
        node = node_class()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PGNNError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        status = exc.exit_status
    except ParameterException as exc:  # a parameter of the wrong type, before our own check could run
        print(f"{name}: bad parameter: {exc}", file=sys.stderr)
        status = USAGE_ERROR_STATUS
    except Exception as exc:  # a bug: still one line, and a status that says so
        print(f"{name}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        status = INTERNAL_ERROR_STATUS
    finally:
        ignore_signals()
        try:
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return status


def guarded(report):
    """Decorate a method so that an exception becomes ``report(self, exc)`` instead of killing the node."""
    def wrap(method):
        @functools.wraps(method)
        def run(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except Exception as exc:
                try:
                    report(self, exc)
                except Exception:  # reporting itself failed (shutting down): stay alive
                    pass
                return None
        return run
    return wrap
