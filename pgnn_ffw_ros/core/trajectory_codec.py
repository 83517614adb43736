# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""``trajectory_msgs/JointTrajectory`` to and from its serialized (CDR) form with numpy, without per-point objects.

rclpy builds one Python object per trajectory point, which costs more than the
filter itself on a long reference.  The serialized layout is fixed, so both
directions can be done on arrays (this module imports no ROS package):

* a 4-byte encapsulation header (``00 01 00 00``: CDR, little endian);
* the header: ``int32 sec, uint32 nanosec``, ``frame_id`` (``uint32`` length
  with the NUL, the bytes);
* ``joint_names``: a ``uint32`` count, then each string;
* ``points``: a ``uint32`` count, then per point four float64 sequences
  (``positions, velocities, accelerations, effort``: a ``uint32`` count, then
  the values aligned to 8 bytes) and ``time_from_start`` (``int32, uint32``).

Alignment is relative to the byte after the encapsulation header; an empty
sequence has no padding.  With the same counts in every point, the alignment of
a point's start repeats with a period of one or two points, so every field of
every point is one strided view of the buffer.  Points whose counts
differ (ragged) are refused, naming the first one.  A message in another
encoding (big endian, XCDR2) raises :class:`UnsupportedEncoding`, for the
caller to fall back to rclpy's own deserialisation.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import SignalError

__all__ = ["CodecError", "UnsupportedEncoding", "DecodedTrajectory", "decode_joint_trajectory",
           "decoded_from_message", "encode_joint_trajectory", "FIELDS"]

FIELDS = ("positions", "velocities", "accelerations", "effort")
_ENCAPSULATION = b"\x00\x01\x00\x00"
_MAX_NAME = 1 << 16


class CodecError(SignalError):
    """A serialized JointTrajectory that is malformed, truncated or ragged."""


class UnsupportedEncoding(Exception):
    """A valid message in an encoding this codec does not read (the caller falls back to rclpy)."""


@dataclass
class DecodedTrajectory:
    """A JointTrajectory as arrays: values are ``points × joints`` (or ``points × 0`` where a field is empty)."""

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    joint_names: list[str]
    sec: np.ndarray
    nanosec: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.sec.size)

    @property
    def time_from_start(self) -> np.ndarray:
        """``time_from_start`` of every point [s]."""
        return self.sec.astype(np.float64) + 1e-9 * self.nanosec.astype(np.float64)


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


def _point_layout(counts: tuple[int, ...], start: int) -> tuple[list[tuple[int, int]], int, int]:
    """The layout of a point that starts at payload offset ``start``.

    Returns, relative to ``start``: per field (count offset, data offset), the
    ``time_from_start`` offset, and the point's size.
    """
    o = start
    fields = []
    for c in counts:
        o = _align(o, 4)
        count_at = o
        o += 4
        if c:
            o = _align(o, 8)
        fields.append((count_at - start, o - start))
        o += 8 * c
    o = _align(o, 4)
    return fields, o - start, o + 8 - start


class _Run(NamedTuple):
    """Points ``index`` (a slice of ``count`` points) that start at payload offset ``start + k·stride``."""

    index: slice
    count: int
    start: int
    stride: int
    layout: tuple


def _runs(first: int, n: int, counts: tuple[int, ...]) -> tuple[list[_Run], int]:
    """The points in at most two runs of one layout each, and the payload offset just past the last point.

    With the same counts in every point, a point's alignment class (its start
    mod 8: 0 or 4) either never changes, changes once after the first point, or
    alternates; so each run is a constant stride, and a field of all its points
    is one strided numpy view.
    """
    layouts = {a: _point_layout(counts, a) for a in (0, 4)}
    size = {a: layouts[a][2] for a in (0, 4)}
    if n == 0:
        return [], first
    a0 = first % 8
    a1 = (a0 + size[a0]) % 8
    if a1 == a0:  # every point has the first point's alignment
        return [_Run(slice(0, n), n, first, size[a0], layouts[a0])], first + n * size[a0]
    if (a1 + size[a1]) % 8 == a1:  # the first point differs, then steady
        runs = [_Run(slice(0, 1), 1, first, size[a0], layouts[a0])]
        if n > 1:
            runs.append(_Run(slice(1, n), n - 1, first + size[a0], size[a1], layouts[a1]))
        return runs, first + size[a0] + (n - 1) * size[a1]
    period, n_even, n_odd = size[a0] + size[a1], (n + 1) // 2, n // 2  # alternating
    runs = [_Run(slice(0, n, 2), n_even, first, period, layouts[a0])]
    if n_odd:
        runs.append(_Run(slice(1, n, 2), n_odd, first + size[a0], period, layouts[a1]))
    return runs, first + n_even * size[a0] + n_odd * size[a1]


#: Points per block of a copy between arrays and a buffer (0.6 MB with four fields of one joint):
#: every field of a block is copied while the block is still in cache, which at 1e5 points takes
#: about 25% less time than one strided pass per field over the whole buffer.
_BLOCK_POINTS = 8192


def _blocks(run: _Run) -> list[_Run]:
    """``run`` cut into consecutive runs of at most :data:`_BLOCK_POINTS` points, of the same layout."""
    step = run.index.step or 1
    return [_Run(slice(run.index.start + k * step, run.index.start + min(k + _BLOCK_POINTS, run.count) * step, step),
                 min(_BLOCK_POINTS, run.count - k), run.start + k * run.stride, run.stride, run.layout)
            for k in range(0, run.count, _BLOCK_POINTS)]


def _view(buf, offset: int, run: _Run, dtype: str, width: int = 1) -> np.ndarray:
    """``(run.count, width)`` values of ``dtype`` at payload offset ``offset`` of each point of ``run``, no copy."""
    return np.ndarray((run.count, width), dtype=dtype, buffer=buf, offset=4 + run.start + offset,
                      strides=(run.stride, np.dtype(dtype).itemsize))


class _Reader:
    """Bounds-checked reads of the header part (a handful of values)."""

    def __init__(self, data: bytes):
        self.data, self.o = data, 4  # payload offsets are relative to byte 4

    def need(self, n: int, what: str) -> None:
        if self.o + n > len(self.data):
            raise CodecError(f"the message is truncated in {what}")

    def u32(self, what: str) -> int:
        self.o = 4 + _align(self.o - 4, 4)
        self.need(4, what)
        (v,) = struct.unpack_from("<I", self.data, self.o)
        self.o += 4
        return v

    def i32(self, what: str) -> int:
        v = self.u32(what)
        return v - (1 << 32) if v >= 1 << 31 else v

    def string(self, what: str) -> str:
        n = self.u32(what)
        if n > _MAX_NAME:
            raise CodecError(f"{what} is {n} bytes long, more than {_MAX_NAME}")
        self.need(n, what)
        raw = self.data[self.o:self.o + n]
        self.o += n
        try:
            return raw[:-1].decode("utf-8") if n else ""
        except UnicodeDecodeError:
            raise CodecError(f"{what} is not UTF-8 text") from None


def decode_joint_trajectory(data: bytes, *, max_points: int | None = None) -> DecodedTrajectory:
    """Decode a serialized JointTrajectory (see the module docstring).

    Raises
    ------
    UnsupportedEncoding
        For an encapsulation other than little-endian CDR.
    CodecError
        For a truncated or malformed message, ragged points, or more than ``max_points`` points.
    """
    data = bytes(data)
    if len(data) < 4:
        raise CodecError(f"the message has {len(data)} bytes, fewer than its encapsulation header")
    if data[:2] != _ENCAPSULATION[:2]:
        raise UnsupportedEncoding(f"encapsulation {data[:4].hex()}")
    rd = _Reader(data)
    stamp_sec, stamp_nsec = rd.i32("header.stamp"), rd.u32("header.stamp")
    frame_id = rd.string("header.frame_id")
    n_joints = rd.u32("joint_names")
    if n_joints > (len(data) - rd.o) // 4:
        raise CodecError(f"joint_names claims {n_joints} names, more than the message can hold")
    names = [rd.string(f"joint_names[{i}]") for i in range(n_joints)]
    n = rd.u32("points")
    if n > (len(data) - rd.o) // 20 + 1:
        raise CodecError(f"points claims {n} points, more than the message can hold")
    if max_points is not None and n > max_points:
        raise CodecError(f"the trajectory has {n} points, more than max_samples = {max_points}")
    first = rd.o - 4
    counts = _first_counts(data, first, n)
    runs, end = _runs(first, n, counts)
    out = _gather(data, n, runs, end, counts)
    return DecodedTrajectory(stamp_sec, stamp_nsec, frame_id, names, *out)


def decoded_from_message(msg) -> DecodedTrajectory:
    """A JointTrajectory object (rclpy's or rosbags', read by its attributes) in array form.

    One Python step per point: the fallback path, for a message this codec does not read.  Points whose
    counts differ are refused as :func:`decode_joint_trajectory` refuses them.
    """
    n = len(msg.points)
    counts = [len(getattr(msg.points[0], f)) if n else 0 for f in FIELDS]
    values = [np.empty((n, c)) for c in counts]
    sec, nsec = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    for k, p in enumerate(msg.points):
        for i, f in enumerate(FIELDS):
            v = getattr(p, f)
            if len(v) != counts[i]:
                raise CodecError(f"ragged trajectory: point {k} has {len(v)} {f}, point 0 has {counts[i]}")
            if counts[i]:
                values[i][k] = v
        sec[k], nsec[k] = p.time_from_start.sec, p.time_from_start.nanosec
    return DecodedTrajectory(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
                             list(msg.joint_names), sec, nsec, *values)


def _first_counts(data: bytes, first: int, n: int) -> tuple[int, ...]:
    """The four sequence lengths of the first point (the layout every point must have)."""
    if n == 0:
        return (0, 0, 0, 0)
    counts, o = [], first
    for name in FIELDS:
        o = _align(o, 4)
        if 4 + o + 4 > len(data):
            raise CodecError(f"the message is truncated in point 0 {name}")
        (c,) = struct.unpack_from("<I", data, 4 + o)
        if c > (len(data) - o) // 8:
            raise CodecError(f"point 0 claims {c} {name}, more than the message can hold")
        o += 4
        if c:
            o = _align(o, 8) + 8 * c
        counts.append(c)
    return tuple(counts)


def _gather(data: bytes, n: int, runs: list[_Run], end: int, counts: tuple[int, ...]):
    if 4 + end > len(data):
        raise CodecError(f"the message is truncated: {n} points of {list(counts)} values need {4 + end} bytes, "
                         f"it has {len(data)}")
    for i, (name, c) in enumerate(zip(FIELDS, counts)):  # every count first: a ragged point shifts what follows
        ragged = []
        for run in runs:
            found = _view(data, run.layout[0][i][0], run, "<u4")[:, 0]
            bad = np.flatnonzero(found != c)
            if bad.size:
                ragged.append((run.index.start + int(bad[0]) * (run.index.step or 1), int(found[bad[0]])))
        if ragged:
            k, got = min(ragged)
            raise CodecError(f"ragged trajectory: point {k} has {got} {name}, point 0 has {c}")
    values = [np.empty((n, c)) for c in counts]
    sec, nanosec = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    for run in (block for whole in runs for block in _blocks(whole)):
        fields, tfs, _ = run.layout
        for i, c in enumerate(counts):
            if c:
                values[i][run.index] = _view(data, fields[i][1], run, "<f8", c)
        sec[run.index] = _view(data, tfs, run, "<i4")[:, 0]
        nanosec[run.index] = _view(data, tfs + 4, run, "<u4")[:, 0]
    return (sec, nanosec, *values)


def _encode_string(out: bytearray, text: str) -> None:
    raw = text.encode("utf-8") + b"\0"
    out += b"\0" * (_align(len(out) - 4, 4) - (len(out) - 4))
    out += struct.pack("<I", len(raw)) + raw


def encode_joint_trajectory(*, stamp_sec: int, stamp_nanosec: int, frame_id: str, joint_names, sec, nanosec,
                            positions=None, velocities=None, accelerations=None, effort=None) -> bytes:
    """Serialize a JointTrajectory whose points all carry the same fields (``points × joints`` arrays)."""
    sec = np.asarray(sec, dtype=np.int64)
    nanosec = np.asarray(nanosec, dtype=np.int64)
    n = sec.size
    arrays = []
    for name, a in zip(FIELDS, (positions, velocities, accelerations, effort)):
        a = np.empty((n, 0)) if a is None else np.asarray(a, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != n:
            raise CodecError(f"{name} must be points × joints with {n} points, got shape {a.shape}")
        arrays.append(a)
    head = bytearray(_ENCAPSULATION)
    head += struct.pack("<iI", int(stamp_sec), int(stamp_nanosec))
    _encode_string(head, frame_id)
    head += b"\0" * (_align(len(head) - 4, 4) - (len(head) - 4))
    head += struct.pack("<I", len(joint_names))
    for name in joint_names:
        _encode_string(head, name)
    head += b"\0" * (_align(len(head) - 4, 4) - (len(head) - 4))
    head += struct.pack("<I", n)
    counts = tuple(a.shape[1] for a in arrays)
    runs, end = _runs(len(head) - 4, n, counts)
    buf = np.empty(4 + end, dtype=np.uint8)  # every byte is written below
    buf[:len(head)] = np.frombuffer(head, dtype=np.uint8)
    _write_counts(buf, runs, end, counts)
    for run in (block for whole in runs for block in _blocks(whole)):
        fields, tfs, _ = run.layout
        for (_, data_at), a, c in zip(fields, arrays, counts):
            if c:
                _view(buf, data_at, run, "<f8", c)[...] = a[run.index]
        # int32 sec as its two's complement: the cast is modulo 2**32
        np.copyto(_view(buf, tfs, run, "<u4")[:, 0], sec[run.index], casting="unsafe")
        np.copyto(_view(buf, tfs + 4, run, "<u4")[:, 0], nanosec[run.index], casting="unsafe")
    return buf.tobytes()


def _write_counts(buf: np.ndarray, runs: list[_Run], end: int, counts: tuple[int, ...]) -> None:
    """Every point's sequence counts and zero padding (the values and times are written over the zeros).

    From the last run's first point on, the bytes repeat with that run's
    stride (:func:`_runs`), so the points up to one stride past it are written
    one by one and the rest is copied from them in doublings: log₂ N
    contiguous copies (14 at 1e4 points) instead of one strided pass per field.
    """
    if not runs:
        return
    repeat_from, period = runs[-1].start, runs[-1].stride
    written = min(repeat_from + period, end)
    buf[4 + runs[0].start:4 + written] = 0
    for run in runs:
        for start in range(run.start, written, run.stride)[:run.count]:
            for (count_at, _), c in zip(run.layout[0], counts):
                struct.pack_into("<I", buf, 4 + start + count_at, c)
    done = written - repeat_from  # a whole period, unless the points end sooner
    while repeat_from + done < end:
        k = min(done, end - repeat_from - done)
        at = 4 + repeat_from
        buf[at + done:at + done + k] = buf[at:at + k]
        done += k
