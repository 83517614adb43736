# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Serialized ``sensor_msgs/msg/JointState`` messages of one layout, read as arrays.

A driver (ros2_control's joint_state_broadcaster, a simulator) publishes every
JointState with the same joints and the same number of positions, velocities
and efforts.  Its serialized messages then have one length and the same bytes
everywhere but in the stamp, the values and the alignment padding.  A
:class:`JointStateLayout`, learnt from one message that ``rosbags`` decoded, says
where those fields lie; :func:`match_layout` finds, among a block of messages,
those whose every other byte is the learnt message's, and
:meth:`JointStateLayout.columns` reads their stamps and values with numpy.  A
message that matches no layout is decoded by ``rosbags``, as before: the layout
only ever answers what ``rosbags`` would have, at numpy speed: a recording of
201,222 messages read in 1.0 s, against 3.7 s message by message (best of 3,
back to back, on the 2-core test machine).

The CDR walk: a 4-byte encapsulation header (little-endian CDR), then
``header.stamp`` (int32 sec, uint32 nanosec), ``header.frame_id`` (uint32
length with its NUL, the bytes), ``name`` (uint32 count, then each string, at
4-byte alignment), and ``position``, ``velocity`` and ``effort`` (each a uint32
count and, if not empty, its float64 values at 8-byte alignment).  Alignment is
counted from the end of the encapsulation header.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["JointStateLayout", "learn_layout", "match_layout", "message_sizes", "FIELDS"]

FIELDS = ("position", "velocity", "effort")
_CDR_LE = b"\x00\x01"  # representation identifier of little-endian CDR (the options bytes follow)
_STAMP = slice(4, 12)


@dataclass(frozen=True)
class JointStateLayout:
    """Where the stamp and values lie in the messages of one serialized size and structure.

    Attributes
    ----------
    size : int
        Bytes of every message of the layout.
    name : tuple of str
        The joint names every such message carries.
    counts : dict
        Values per field (``position``, ``velocity``, ``effort``).
    offsets : dict
        Byte offset of each field's first float64 (unused where its count is 0).
    fixed_at, fixed : numpy.ndarray
        The byte offsets that hold structure (the encapsulation, the frame id,
        the names, the counts) and the bytes they hold: a message of ``size``
        bytes with these bytes is of this layout.
    """

    size: int
    name: tuple[str, ...]
    counts: dict
    offsets: dict
    fixed_at: np.ndarray
    fixed: np.ndarray

    def columns(self, rows: np.ndarray) -> tuple[np.ndarray, dict]:
        """Stamps [ns] and values of the messages ``rows`` (one message of this layout per row, as uint8).

        Returns ``sec · 10⁹ + nanosec`` as int64, and per field an array of
        shape (messages, count) of float64.
        """
        stamp = np.ascontiguousarray(rows[:, _STAMP])
        sec = stamp[:, :4].copy().view("<i4").ravel().astype(np.int64)
        nanosec = stamp[:, 4:].copy().view("<u4").ravel().astype(np.int64)
        values = {}
        for field in FIELDS:
            start, n = self.offsets[field], self.counts[field]
            values[field] = np.ascontiguousarray(rows[:, start:start + 8 * n]).view("<f8").reshape(rows.shape[0], n)
        return sec * 1_000_000_000 + nanosec, values


def _walk(raw: bytes) -> tuple[list[tuple[int, int]], tuple[str, ...], dict, dict] | None:
    """The structure's byte ranges, names, counts and value offsets of one message; ``None`` if it does not parse."""
    if bytes(raw[:2]) != _CDR_LE:
        return None
    size, at, ranges = len(raw), 12, [(0, 4)]

    def align(at: int, n: int) -> int:
        return at + (-(at - 4)) % n

    def uint(at: int) -> int:
        if at + 4 > size:
            raise ValueError("past the end")
        return struct.unpack_from("<I", raw, at)[0]

    try:
        at = align(at, 4)
        n = uint(at)  # frame_id, with its NUL
        ranges.append((at, at + 4 + n))
        at += 4 + n
        at = align(at, 4)
        count = uint(at)
        ranges.append((at, at + 4))
        at += 4
        names = []
        for _ in range(count):
            at = align(at, 4)
            n = uint(at)
            if n < 1 or at + 4 + n > size:
                return None
            ranges.append((at, at + 4 + n))
            names.append(bytes(raw[at + 4:at + 3 + n]).decode("utf-8"))
            at += 4 + n
        counts, offsets = {}, {}
        for field in FIELDS:
            at = align(at, 4)
            counts[field] = uint(at)
            ranges.append((at, at + 4))
            at += 4
            if counts[field]:
                at = align(at, 8)
            offsets[field] = at
            at += 8 * counts[field]
        if at > size:
            return None
    except (ValueError, UnicodeDecodeError, struct.error):
        return None
    return ranges, tuple(names), counts, offsets


def _same_bits(a: Sequence[float], b: np.ndarray) -> bool:
    a = np.asarray(a, dtype=np.float64)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.uint64), b.view(np.uint64)))


def learn_layout(raw: bytes, msg) -> JointStateLayout | None:
    """The layout of ``raw``, checked field by field against ``msg``, ``rosbags``' decoding of it.

    ``None`` where the walk and ``msg`` disagree in anything (never a layout
    that reads a message otherwise than ``rosbags`` does).
    """
    walked = _walk(raw)
    if walked is None:
        return None
    ranges, names, counts, offsets = walked
    at = np.concatenate([np.arange(a, b) for a, b in ranges])
    template = np.frombuffer(bytes(raw), dtype=np.uint8)
    layout = JointStateLayout(len(raw), names, counts, offsets, at, template[at].copy())
    stamp, values = layout.columns(template[None, :])
    if (names != tuple(msg.name) or int(stamp[0]) != int(msg.header.stamp.sec) * 1_000_000_000
            + int(msg.header.stamp.nanosec) or any(not _same_bits(getattr(msg, f), values[f][0]) for f in FIELDS)):
        return None
    return layout


def message_sizes(raws: Sequence[bytes]) -> np.ndarray:
    """The byte length of each of ``raws``."""
    return np.fromiter(map(len, raws), dtype=np.int64, count=len(raws))


def match_layout(raws: Sequence[bytes], layouts: dict[int, "JointStateLayout | None"], *,
                 sizes: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Which of ``raws`` are of a known layout (keyed by size; ``None``: a size with none), and their bytes.

    Returns the layout's size for each message (-1 where none matches) and,
    per size, the indices of its messages and their bytes, one row each.
    ``sizes``: :func:`message_sizes` of ``raws``, where the caller has them.
    """
    sizes = message_sizes(raws) if sizes is None else sizes
    which = np.full(len(raws), -1, dtype=np.int64)
    rows = {}
    for size, layout in layouts.items():
        idx = np.flatnonzero(sizes == size)
        if layout is None or not idx.size:  # a size known to have no layout
            continue
        block = np.frombuffer(b"".join([raws[i] for i in idx.tolist()]), dtype=np.uint8).reshape(idx.size, size)
        same = (block[:, layout.fixed_at] == layout.fixed).all(axis=1)
        idx, block = idx[same], block[same]
        which[idx] = size
        rows[size] = (idx, block)
    return which, rows
