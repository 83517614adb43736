# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Conversions between ROS messages and the arrays of the numerical core.

Two message shapes carry whole references and setpoint sequences:

* ``trajectory_msgs/JointTrajectory`` with uniform ``time_from_start`` (the
  convention of ros2_control and MoveIt): one point per sample, positions,
  velocities, accelerations or effort per joint.  Its array form is
  :class:`~pgnn_ffw_ros.core.trajectory_codec.DecodedTrajectory`, whether it
  came from the numpy codec or, here, from rclpy's objects; both go through
  :func:`reference_values`.  A planner's waypoints (non-uniform times) become
  a reference through :func:`waypoint_values`, where a node allows it.
* ``std_msgs/Float64MultiArray``, the samples path: row-major, samples × joints,
  with ``layout.dim[0].label == "samples"`` and ``layout.dim[1].label ==
  "joints"``.  It carries no time, so its sample rate is the model's.
"""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Duration
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.checks import DEFAULT_MAX_SAMPLES, finite_array
from ..core.errors import SignalError
from ..core.timebase import NANOSECOND, nanoseconds, nanoseconds_to_sec_nanosec, uniform_sample_rate
from ..core.waypoints import ResampledWaypoints, resample_unless_sampled
from ..core.trajectory_codec import FIELDS, DecodedTrajectory, decoded_from_message

__all__ = [
    "MessageError",
    "decoded_from_message",
    "decoded_from_arrays",
    "message_from_decoded",
    "reference_values",
    "optional_values",
    "waypoint_values",
    "grid_time_from_start",
    "is_waypoints",
    "trajectory_to_array",
    "array_to_trajectory",
    "samples_to_array",
    "array_to_samples",
    "components_message",
]


class MessageError(SignalError):
    """A message that cannot be turned into a reference."""


def message_from_decoded(d: DecodedTrajectory) -> JointTrajectory:
    """A JointTrajectory object from the array form (the fallback path)."""
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(d.stamp_sec), int(d.stamp_nanosec)
    msg.header.frame_id = d.frame_id
    msg.joint_names = list(d.joint_names)
    arrays = [getattr(d, f) for f in FIELDS]
    points = []
    for k in range(d.n_points):
        p = JointTrajectoryPoint()
        for f, a in zip(FIELDS, arrays):
            if a.shape[1]:
                setattr(p, f, array.array("d", a[k].tobytes()))
        p.time_from_start = Duration(sec=int(d.sec[k]), nanosec=int(d.nanosec[k]))
        points.append(p)
    msg.points = points
    return msg


def _joint_values(d: DecodedTrajectory, field: str, max_points: int | None) -> np.ndarray:
    """``field`` (points × joints) of a trajectory with unique joints, at least 2 points and finite values."""
    names = list(d.joint_names)
    if not names:
        raise MessageError("the trajectory names no joints")
    if len(set(names)) != len(names):
        raise MessageError(f"joint names repeat: {names[:8]}")
    n = d.n_points
    if n < 2:
        raise MessageError(f"the trajectory has {n} point(s); at least 2 are needed to know its sample rate")
    if max_points is not None and n > max_points:
        raise MessageError(f"the trajectory has {n} points, more than max_samples = {max_points}")
    values = getattr(d, field)
    if values.shape[1] != len(names):
        raise MessageError(f"point 0 has {values.shape[1]} {field} for {len(names)} joint(s)")
    return finite_array(values, field, ndim=2, error=MessageError,
                        where=lambda i: f"point {i // len(names)}, joint {names[i % len(names)]!r}")


def optional_values(d: DecodedTrajectory, field: str, *, max_samples: int | None = None) -> np.ndarray | None:
    """``field`` (points × joints) where the points give it, ``None`` where none does; else :class:`MessageError`.

    A field given for some joints only, or with NaN or inf, is refused (naming the point), never ignored.
    """
    return _joint_values(d, field, max_samples) if getattr(d, field).shape[1] else None


def reference_values(d: DecodedTrajectory, *, field: str = "positions", max_samples: int | None = None,
                     hint: str = "") -> tuple[np.ndarray, np.ndarray, float]:
    """``(t, values, f_s)`` of a trajectory: ``values`` is samples × joints of ``field``.

    Raises :class:`MessageError` for no or repeated joints, fewer than 2 points,
    more than ``max_samples``, a point with the wrong number of values,
    non-increasing or non-uniform ``time_from_start`` (followed by ``hint``),
    or NaN/inf values (naming the point and joint).
    """
    values = _joint_values(d, field, max_samples)
    t = d.time_from_start
    fs = uniform_sample_rate(t, name="time_from_start", where=lambda i: f"point {i}", resolution=2 * NANOSECOND,
                             error=MessageError, hint=hint)
    return t, values, fs


def waypoint_values(d: DecodedTrajectory, *, sample_rate: float,
                    max_samples: int | None = None) -> tuple[np.ndarray, np.ndarray, ResampledWaypoints | None]:
    """``(t, positions)`` of a trajectory at ``sample_rate``, its waypoints resampled where they are not.

    A trajectory already uniform at ``sample_rate`` is returned as it is, with
    ``None``; any other is sampled on the spline through its waypoints
    (:func:`~pgnn_ffw_ros.core.waypoints.resample_waypoints`, with the
    velocities and accelerations it gives), which is returned too.
    """
    positions = _joint_values(d, "positions", max_samples)
    t = d.time_from_start
    derivatives = {f: _joint_values(d, f, max_samples) for f in ("velocities", "accelerations")
                   if getattr(d, f).shape[1]}
    resampled = resample_unless_sampled(t, positions, sample_rate=sample_rate, joint_names=list(d.joint_names),
                                        max_samples=DEFAULT_MAX_SAMPLES if max_samples is None else max_samples,
                                        resolution=2 * NANOSECOND, **derivatives)
    if resampled is None:
        return t, positions, None
    return resampled.time, resampled.positions, resampled


def grid_time_from_start(d: DecodedTrajectory, resampled: ResampledWaypoints) -> tuple[np.ndarray, np.ndarray]:
    """The resampled grid ``t₀ + k/f_s`` as ``time_from_start`` ``(sec, nanosec)``.

    In integer nanoseconds from the first point's: uniform to the nanosecond however late ``t₀`` is.
    """
    first_ns = nanoseconds(int(d.sec[0]), int(d.nanosec[0]))
    steps = np.rint(np.arange(resampled.time.size) * (1e9 / resampled.sample_rate)).astype(np.int64)
    return nanoseconds_to_sec_nanosec(first_ns + steps)


def is_waypoints(d: DecodedTrajectory) -> bool:
    """Whether ``time_from_start`` increases but not uniformly: a planner's waypoints, not samples."""
    t = d.time_from_start
    if t.size < 2 or not np.all(np.diff(t) > 0):
        return False
    try:
        uniform_sample_rate(t, name="time_from_start", resolution=2 * NANOSECOND, error=MessageError)
    except MessageError:
        return True
    return False


def trajectory_to_array(msg: JointTrajectory, *, field: str = "positions") -> tuple[np.ndarray, np.ndarray, float]:
    """``(t, values, f_s)`` of a JointTrajectory object (see :func:`reference_values`)."""
    return reference_values(decoded_from_message(msg), field=field)


def array_to_trajectory(header, joint_names, t: np.ndarray, **fields) -> JointTrajectory:
    """A JointTrajectory with one point per row of the given fields (samples × joints arrays)."""
    return message_from_decoded(decoded_from_arrays(header.stamp.sec, header.stamp.nanosec, header.frame_id,
                                                    joint_names, t, **fields))


def decoded_from_arrays(stamp_sec: int, stamp_nanosec: int, frame_id: str, joint_names, t: np.ndarray,
                        **fields) -> DecodedTrajectory:
    """The array form of a trajectory with times ``t`` [s] and fields given as samples × joints arrays."""
    sec, nsec = nanoseconds_to_sec_nanosec(np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64))
    n = sec.size
    arrays = {f: np.asarray(fields[f], dtype=np.float64) if fields.get(f) is not None else np.empty((n, 0))
              for f in FIELDS}
    return DecodedTrajectory(int(stamp_sec), int(stamp_nanosec), frame_id, list(joint_names), sec, nsec, **arrays)


def samples_to_array(msg: Float64MultiArray, *, n_joints: int | None = None,
                     max_samples: int | None = None) -> np.ndarray:
    """The samples × joints array of a Float64MultiArray in the documented layout."""
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].label != "samples" or dims[1].label != "joints":
        labels = [d.label for d in dims][:4]
        raise MessageError(f"layout must have dims ['samples', 'joints'], got {labels}")
    n, j = int(dims[0].size), int(dims[1].size)
    strides = (int(dims[0].stride), int(dims[1].stride))
    if any(given not in (0, row_major) for given, row_major in zip(strides, (n * j, j))):
        # Another packing (column-major, padded rows) would be read as the wrong samples, silently.
        raise MessageError(f"layout strides {list(strides)} are not those of row-major samples × joints "
                           f"({[n * j, j]}; 0 means unset)")
    if n_joints is not None and j != n_joints:
        raise MessageError(f"the message has {j} joint column(s), expected {n_joints}")
    if max_samples is not None and n > max_samples:
        raise MessageError(f"the message has {n} samples, more than max_samples = {max_samples}")
    data = np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.float64)
    off = int(msg.layout.data_offset)
    if data.size != off + n * j:
        raise MessageError(f"layout says {n} × {j} samples (offset {off}) but data holds {data.size} values")
    values = data[off:].reshape(n, j)
    finite_array(values, "samples", ndim=2, error=MessageError,
                 where=lambda i: f"sample {i // max(j, 1)}, joint column {i % max(j, 1)}")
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


def components_message(f_m: np.ndarray, f_c: np.ndarray) -> Float64MultiArray:
    """``f_M, f_C`` as components × samples × joints."""
    n, j = f_m.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="components", size=2, stride=2 * n * j),
                      MultiArrayDimension(label="samples", size=n, stride=n * j),
                      MultiArrayDimension(label="joints", size=j, stride=j)]
    msg.data = array.array("d", np.concatenate([f_m.ravel(), f_c.ravel()]).tobytes())
    return msg
