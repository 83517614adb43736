# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every node shares: running it as a process, with a clean start and a clean end.

:func:`run_node` is every node's ``main()``:

* bad parameters at start-up end the process with one line naming the
  parameter and its range, and the exit status of the error contract
  (:mod:`~pgnn_ffw_ros.core.errors`): 2 for a usage error, 1 for bad data;
* Ctrl-C or an external shutdown ends it with status 0.  Signals are ignored
  from then on, so a second SIGINT (``ros2 launch`` forwards the one the
  terminal already sent) cannot interrupt the cleanup with a traceback;
* the process keeps freed memory for reuse (:func:`reuse_freed_memory`), and
  what its start-up allocated is frozen out of the garbage collector's passes;
* under Fast DDS with no configuration of its own, the process sends through
  the package's large-message profile (:func:`use_large_message_profile`);
* in a node that computes with torch (its class sets ``uses_torch``), torch
  computes in one thread unless the environment says otherwise
  (:func:`one_torch_thread`): a node's parallelism is its parameters' to set.
  The other nodes never import torch.

:func:`guarded` wraps a callback so that nothing it raises kills the node: a
:class:`~pgnn_ffw_ros.core.errors.PGNNError` is the caller's to report, and
anything else is reported in one line by
:func:`~pgnn_ffw_ros.core.errors.failure_text`: a dependency this install
lacks, or an internal error.
"""

from __future__ import annotations

import faulthandler
import functools
import gc
import os
import signal
import sys
import time

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos_overriding_options import InvalidQosOverridesError

from ..allocator import reuse_freed_memory
from ..threads import THREAD_VARIABLES, one_torch_thread
from ..core.errors import USAGE_ERROR_STATUS, PGNNError, failure_status, failure_text
from .qos import overridable

RCLError = _rclpy.RCLError
UnknownROSArgsError = _rclpy.UnknownROSArgsError
# What rmw_fastrtps says when a write timed out on a full history (and only then).
_HISTORY_FULL = "cannot publish data"
_RETRY_PAUSE_SEC = 1e-3

__all__ = ["run_node", "guarded", "ignore_signals", "interrupt_once", "reuse_freed_memory", "use_large_message_profile",
           "one_torch_thread", "other_nodes", "LARGE_MESSAGE_PROFILE", "THREAD_VARIABLES"]

#: The package's Fast DDS profile for large messages (under ``share/pgnn_ffw_ros``).
LARGE_MESSAGE_PROFILE = "config/fastdds_large_messages.xml"
#: Environment variables by which a user configures Fast DDS: when one is set, the choice is theirs.
_FASTDDS_SETTINGS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "FASTDDS_BUILTIN_TRANSPORTS")
#: Profiles that Fast DDS loads from the working directory by itself.
_FASTDDS_LOCAL_PROFILES = ("DEFAULT_FASTRTPS_PROFILES.xml", "DEFAULT_FASTDDS_PROFILES.xml")
_FASTDDS_RMWS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def use_large_message_profile(environ: "dict | None" = None) -> "str | None":
    """Point Fast DDS at the package's large-message profile, unless the user configured Fast DDS.

    Fast DDS's default shared-memory segment is 0.5 MB, and a message that does
    not fit takes a slower path: a JointTrajectory answer of 1e4 points (0.72 MB)
    had a p99 of 18.2 ms end to end with the default and 6.5 ms with the
    profile's 32 MB segment (benchmarks/bench_transport.py).  The segment belongs
    to the process that sends, so each node process applies the profile itself.
    The profile's writers also send their heartbeat every 20 ms instead of 3 s,
    so that a 1 kHz keep-all stream does not hold thousands of unacknowledged
    samples, which made its publish block for milliseconds now and then.
    Nothing changes when the rmw is not Fast DDS, when one of
    ``FASTRTPS_DEFAULT_PROFILES_FILE``, ``FASTDDS_DEFAULT_PROFILES_FILE`` or
    ``FASTDDS_BUILTIN_TRANSPORTS`` is set (``FASTDDS_BUILTIN_TRANSPORTS=DEFAULT``
    keeps Fast DDS's own transports), or when the working directory holds a
    profile that Fast DDS loads by itself.  Must run before ``rclpy.init``.
    Returns the profile's path if it applied.
    """
    from ..launcher import installed_file

    env = os.environ if environ is None else environ
    if env.get("RMW_IMPLEMENTATION", _FASTDDS_RMWS[0]) not in _FASTDDS_RMWS or any(
            env.get(name) for name in _FASTDDS_SETTINGS) or any(map(os.path.isfile, _FASTDDS_LOCAL_PROFILES)):
        return None
    path = installed_file(LARGE_MESSAGE_PROFILE, env)
    if path is None:
        return None
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return str(path)


def interrupt_once() -> None:
    """Let the first SIGINT raise KeyboardInterrupt, and ignore every later one.

    ``ros2 launch`` forwards the terminal's Ctrl-C, so a node can get two in a row: the second, raised
    between the first one's ``except`` and :func:`ignore_signals`, broke into the cleanup with a
    traceback.  Installed before ``rclpy.init``, whose own handler calls this one after its own work.
    """
    interrupted = []

    def handler(signum, frame):
        if interrupted:
            return
        interrupted.append(signum)
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGINT, handler)
    except (ValueError, OSError):  # not the main thread: the embedding program handles its signals
        pass


def ignore_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (the cleanup must not be interrupted)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):  # not the main thread
            pass


#: How long one publish may wait for readers that hold a reliable keep-all writer back [s]: longer than
#: Fast DDS's 3 s heartbeat period, short enough that a reader which stopped (a paused or dead process
#: that DDS has not unmatched yet) is reported rather than waited for without end.
HELD_BACK_LIMIT_SEC = 10.0


class DeliveryError(PGNNError):
    """A sample not delivered: its topic's readers held the writer back longer than the limit."""


def publish_blocking(publisher, msg, *, limit_sec: float | None = None) -> int:
    """Publish ``msg``, waiting while the topic's readers hold the writer back; returns the retries.

    A reliable keep-all writer keeps every sample until each reader has
    acknowledged it.  With 5,000 unacknowledged samples (Fast DDS's default
    history) its write blocks for 100 ms and then *fails*, dropping the sample,
    whenever a reader falls behind (a recorder on a loaded machine, a paused
    process).  Retrying turns that into what the QoS promises: the writer
    waits for the readers, and no sample is lost.

    Raises
    ------
    DeliveryError
        If the readers held the writer back for more than ``limit_sec``
        (default :data:`HELD_BACK_LIMIT_SEC`).
    """
    limit_sec = HELD_BACK_LIMIT_SEC if limit_sec is None else limit_sec
    retries, deadline = 0, None
    while True:
        try:
            publisher.publish(msg)
            return retries
        except RCLError as exc:
            if _HISTORY_FULL not in str(exc):  # a shut-down context or a destroyed publisher: no retry
                raise
            now = time.monotonic()
            deadline = deadline if deadline is not None else now + limit_sec
            if now >= deadline:
                raise DeliveryError(f"{publisher.topic_name}: its readers have not acknowledged for "
                                    f"{limit_sec:g} s, a sample was dropped ({exc})") from None
            retries += 1
            time.sleep(_RETRY_PAUSE_SEC)  # Fast DDS blocks 100 ms itself, unless a profile sets no blocking time


def advertise(node, msg_type, topic: str, profile):
    """``node.create_publisher`` with overridable QoS, reporting incompatible subscriptions.

    The overrides are :func:`~.qos.overridable`'s; an incompatible peer is an
    ERROR event on ``/diagnostics`` through ``node.status``.
    """
    events = PublisherEventCallbacks(
        incompatible_qos=lambda info: node.status.report_incompatible_qos(node.resolve_topic_name(topic),
                                                                          "publisher", info))
    return node.create_publisher(msg_type, topic, **overridable(profile), event_callbacks=events)


def listen(node, msg_type, topic: str, callback, profile, *, raw: bool = False):
    """``node.create_subscription`` like :func:`advertise`: overridable QoS, incompatible publishers reported."""
    events = SubscriptionEventCallbacks(
        incompatible_qos=lambda info: node.status.report_incompatible_qos(node.resolve_topic_name(topic),
                                                                          "subscription", info))
    return node.create_subscription(msg_type, topic, callback, **overridable(profile), event_callbacks=events,
                                    raw=raw)


def other_nodes(node, executor, wait: float) -> list[str]:
    """The other nodes in ``node``'s domain (``namespace/name``), listening up to ``wait`` seconds for them.

    Used to find a ROS domain no other program uses before taking it.  Another
    program's node of the same name counts: only one entry of ``node``'s own
    name is ``node``.
    """
    me = f"{node.get_namespace().rstrip('/')}/{node.get_name()}"
    deadline = time.monotonic() + wait
    while True:
        names = [f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()]
        if me in names:
            names.remove(me)
        if names or time.monotonic() >= deadline:
            return names
        executor.spin_once(timeout_sec=0.05)


def is_qos_override_error(exc: BaseException) -> bool:
    """Whether ``exc`` is rclpy refusing a ``qos_overrides.…`` parameter (a usage error, not a bug).

    rclpy raises a bare ``RuntimeError`` for a policy value it cannot parse.
    """
    return isinstance(exc, InvalidQosOverridesError) or (
        isinstance(exc, RuntimeError) and str(exc).startswith("Unexpected QoS override"))


#: How long a node's teardown (destroy_node, then rclpy's shutdown) may take [s] before the process ends anyway.
#: It takes well under a second; ``ros2 launch`` sends SIGKILL 10 s after its SIGINT.
TEARDOWN_LIMIT_SEC = 8.0


def run_node(node_class, args=None) -> int:
    """Init, spin until Ctrl-C or shutdown, and clean up; returns the exit status.

    One thread spins: a node's long work has its own daemon thread (the trainer's training), so no
    executor pool's non-daemon worker can hold the interpreter's exit after Ctrl-C.
    """
    name = getattr(node_class, "default_name", node_class.__name__)
    reuse_freed_memory()
    if getattr(node_class, "uses_torch", False):  # torch itself loads with the node's first model or training
        one_torch_thread(before_import=True)
    profile = use_large_message_profile()
    interrupt_once()
    try:
        rclpy.init(args=args)
    except (RCLError, UnknownROSArgsError) as exc:  # a malformed or unknown --ros-args
        print(f"{name}: bad ROS arguments: {exc}", file=sys.stderr)
        return USAGE_ERROR_STATUS
    except KeyboardInterrupt:
        return 0
    # Built in two steps so that a constructor that refuses its parameters still leaves its node to destroy:
    # its rcl node, services and publishers then go before the context does, as rclpy orders a clean exit,
    # not in whatever order the interpreter's exit collects them.
    node, built, status = node_class.__new__(node_class), False, 0
    try:
        node.__init__()
        built = True
        if profile:
            node.get_logger().info(f"Fast DDS: the package's large-message profile {profile} (set "
                                   "FASTDDS_BUILTIN_TRANSPORTS=DEFAULT or FASTRTPS_DEFAULT_PROFILES_FILE to choose)")
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # The start-up's objects (torch, rclpy, the messages' types) are never garbage: freezing them keeps
        # the collector off them, so that a full collection, should one come, does not stall a callback or
        # the streaming thread (156 ms for one with feedforward_node's imports, 0.001 ms frozen).
        gc.freeze()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PGNNError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        status = exc.exit_status
    except ParameterException as exc:  # a parameter of the wrong type, before our own check could run
        print(f"{name}: bad parameter: {exc}", file=sys.stderr)
        status = USAGE_ERROR_STATUS
    except Exception as exc:
        if not rclpy.ok():  # Ctrl-C while the node was starting: rclpy shut the context down under it
            pass
        elif is_qos_override_error(exc):
            print(f"{name}: bad parameter: {exc}", file=sys.stderr)
            status = USAGE_ERROR_STATUS
        else:  # a dependency this install lacks, or a bug: still one line, and a status that says which
            print(f"{name}: {failure_text(exc)}", file=sys.stderr)
            status = failure_status(exc)
    finally:
        ignore_signals()
        # The middleware's teardown once hung for good (Fast DDS deleting a participant, holding the GIL, after
        # two SIGINTs to five nodes at once). faulthandler's watchdog is a thread of its own that needs no GIL:
        # past the limit it writes every thread's stack to stderr and ends the process with status 1.
        faulthandler.dump_traceback_later(TEARDOWN_LIMIT_SEC, exit=True)
        try:
            _destroy(node, built)
        finally:
            rclpy.try_shutdown()
            faulthandler.cancel_dump_traceback_later()
    return status


def _destroy(node: Node, built: bool) -> None:
    """Destroy ``node``; one whose constructor failed loses what ``Node.__init__`` created, if anything."""
    if built:
        node.destroy_node()
        return
    try:
        Node.destroy_node(node)  # the subclass's own clean-up would meet attributes its constructor never set
    except Exception:  # Node.__init__ itself failed, or the context is gone: the exit is the one clean-up left
        pass


def shutting_down(node) -> bool:
    """Whether ``node``'s context is shut down.

    A failure then is the shutdown's (a publisher whose context is gone), not
    the message's, and is not reported as a rejection.
    """
    try:
        return not node.context.ok()
    except Exception:  # the context itself is gone
        return True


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
