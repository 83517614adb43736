"""Conversions between ROS messages and the arrays of the numerical core.

Two message shapes carry whole references and setpoint sequences:

* ``trajectory_msgs/JointTrajectory`` with uniform ``time_from_start`` (the
  convention of ros2_control and MoveIt): one point per sample, positions or
  effort per joint.
* ``std_msgs/Float64MultiArray``, the fast path: row-major, samples × joints,
  with ``layout.dim[0].label == "samples"`` and ``layout.dim[1].label ==
  "joints"``.  It carries no time, so its sample rate is the model's.
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.errors import SignalError

__all__ = [
    "MessageError",
    "trajectory_to_array",
    "array_to_trajectory",
    "samples_to_array",
    "array_to_samples",
    "duration_to_seconds",
    "diagnostic",
]

# Two samples closer than this fraction of the step count as uniform.
_UNIFORM_RTOL = 1e-6


class MessageError(SignalError):
    """A message that cannot be turned into a reference."""


def duration_to_seconds(d) -> float:
    return d.sec + 1e-9 * d.nanosec


def seconds_to_duration(t: float) -> Duration:
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Duration(sec=int(sec), nanosec=nsec)


def trajectory_to_array(msg: JointTrajectory, *, field: str = "positions") -> tuple[np.ndarray, np.ndarray, float]:
    """``(t, values, f_s)`` of a JointTrajectory: ``values`` is samples × joints.

    Raises :class:`MessageError` for no joints, fewer than 2 points, a point
    with the wrong number of values, non-increasing or non-uniform
    ``time_from_start``, or NaN/inf values (naming the point and joint).
    """
    n_joints = len(msg.joint_names)
    if n_joints == 0:
        raise MessageError("the trajectory names no joints")
    if len(set(msg.joint_names)) != n_joints:
        raise MessageError(f"joint names repeat: {list(msg.joint_names)}")
    n = len(msg.points)
    if n < 2:
        raise MessageError(f"the trajectory has {n} point(s); at least 2 are needed to know its sample rate")
    values = np.empty((n, n_joints))
    t = np.empty(n)
    for k, p in enumerate(msg.points):
        v = getattr(p, field)
        if len(v) != n_joints:
            raise MessageError(f"point {k} has {len(v)} {field} for {n_joints} joint(s)")
        values[k] = v
        t[k] = duration_to_seconds(p.time_from_start)
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        k, j = bad[0]
        raise MessageError(f"point {k}, joint {msg.joint_names[j]!r}: {field} is {float(values[k, j])!r} (NaN and inf are not allowed)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise MessageError(f"time_from_start is not increasing at point {k}")
    step = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - step) > _UNIFORM_RTOL * step + 2e-9)
    if off.size:
        k = int(off[0]) + 1
        raise MessageError(f"time_from_start is not uniform at point {k} (step {dt[k - 1]:.9g} s, expected {step:.9g} s)")
    return t, values, (n - 1) / float(t[-1] - t[0])


def array_to_trajectory(header, joint_names, t: np.ndarray, *, effort: np.ndarray | None = None,
                        positions: np.ndarray | None = None, time_from_start=None) -> JointTrajectory:
    """A JointTrajectory with one point per row of ``effort``/``positions`` (samples × joints).

    ``time_from_start`` may give the original Duration messages so that they
    are copied exactly instead of being rebuilt from ``t``.
    """
    msg = JointTrajectory()
    msg.header = header
    msg.joint_names = list(joint_names)
    pts = []
    for k in range(len(t)):
        p = JointTrajectoryPoint()
        if effort is not None:
            p.effort = array.array("d", effort[k].tobytes())
        if positions is not None:
            p.positions = array.array("d", positions[k].tobytes())
        p.time_from_start = time_from_start[k] if time_from_start is not None else seconds_to_duration(float(t[k]))
        pts.append(p)
    msg.points = pts
    return msg


def samples_to_array(msg: Float64MultiArray, *, n_joints: int | None = None) -> np.ndarray:
    """The samples × joints array of a Float64MultiArray in the documented layout."""
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].label != "samples" or dims[1].label != "joints":
        labels = [d.label for d in dims]
        raise MessageError(f"layout must have dims ['samples', 'joints'], got {labels}")
    n, j = int(dims[0].size), int(dims[1].size)
    if n_joints is not None and j != n_joints:
        raise MessageError(f"the message has {j} joint column(s), expected {n_joints}")
    data = np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) else np.asarray(msg.data, dtype=np.float64)
    off = int(msg.layout.data_offset)
    if data.size != off + n * j:
        raise MessageError(f"layout says {n} × {j} samples (offset {off}) but data holds {data.size} values")
    values = data[off:].reshape(n, j)
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        k, c = bad[0]
        raise MessageError(f"sample {k}, joint column {c}: value is {float(values[k, c])!r} (NaN and inf are not allowed)")
    return values.copy()


def array_to_samples(values: np.ndarray) -> Float64MultiArray:
    """A Float64MultiArray (samples × joints, row-major) from a 2-D array."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    n, j = values.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="samples", size=n, stride=n * j),
                      MultiArrayDimension(label="joints", size=j, stride=j)]
    msg.layout.data_offset = 0
    # array.array from raw bytes is the fast path through rclpy (no per-element conversion).
    msg.data = array.array("d", values.tobytes())
    return msg


def diagnostic(node_name: str, level: bytes, message: str, values: dict | None = None) -> DiagnosticArray:
    """A DiagnosticArray with one status for ``node_name``."""
    status = DiagnosticStatus()
    status.level = level  # DiagnosticStatus.OK, WARN or ERROR (bytes)
    status.name = node_name
    status.hardware_id = node_name
    status.message = message[:1000]
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    arr = DiagnosticArray()
    arr.status = [status]
    return arr
