# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Recovering a rosbag2 bag that does not read: what it holds, written into a new, complete bag.

A recorder killed with SIGKILL (or by a power cut) leaves a bag directory
without ``metadata.yaml``, and an MCAP file without its summary and footer,
often cut inside a record.  No rosbag2 reader opens it, and PyPI has no
``ros2 bag reindex``.  A bag that was closed can stop reading later: a copy
that stopped, a disk that filled, a bad sector.  :func:`recover_bag` reads
every whole record of the storage files, in the order written, and writes the
messages into a new bag through :class:`~pgnn_ffw_ros.core.data.BagWriter`,
so that ``ros2 bag info`` and this package read it.  The bag it reads is left
as it was; one that has its ``metadata.yaml`` and reads whole is refused, as
there is nothing to recover.

* **MCAP**: the records are walked from the file's start.  The walk ends at the
  data section's end, or at a record cut short with no whole chunk after it:
  what comes after is the part that was lost.  Chunks are decompressed
  (none, ``zstd`` or ``lz4``) and checked against their CRC where they have one
  (:class:`BagWriter` writes it).  A record that is damaged (a chunk that
  fails its CRC, a record that does not parse) is left out, named with its
  byte offset and the log times it held; so are bytes that are not records (a
  damaged opcode or length).  The walk goes on at the next whole chunk, so the
  messages before and after the damage are recovered.  A chunk's extent is
  the one its own fields give, so a damaged record length field loses
  nothing.  A closed file's summary section defines the channels again, for
  the messages after a damaged first chunk, which held their definitions.
  A chunk of the same times and records as one read before is a copy that
  damage left, and is named, not read twice; so are message records
  between the chunks of a file whose messages are in chunks, which have no
  CRC to check (a writer puts every message in a chunk, or none).
* **sqlite3**: the database is copied with its journal and opened, so that
  SQLite rolls back the transaction that was open; what was committed stays.
  A copy cut short is cut to whole pages and its header's page count set to
  match (SQLite refuses every query of it otherwise).  Where damage stops the
  scan of the messages, the ids after it are looked up one by one until one
  reads, and the scan goes on from there.  The rows SQLite still cannot reach
  (the interior pages of the table's b-tree damaged, or cut off) are read
  from the leaf pages that hold them, without SQLite, and written in their
  place among the others.  Damage that SQLite reads without an error (a cell
  pointer into a page's free space, a page overwritten with a copy of
  another) shows as rows out of the table's sequence of ids, which rosbag2
  numbers 1, 2, 3, ...; the count in ``metadata.yaml``, where the bag has
  it, is the sequence's end.  Where the file's first page (its header and
  schema) or its topics table is damaged, the topics are read from their
  leaf page, or from ``metadata.yaml`` where it lists one.  So only the rows
  on damaged or missing leaf pages are lost, and each is named.

For a bag that was closed, :attr:`Recovery.missing` gives, per topic, the
messages its ``metadata.yaml`` counts that the new bag lacks, however they
were lost.

What a killed recorder loses is what it had not yet made durable:
:meth:`BagWriter.sync <pgnn_ffw_ros.core.data.BagWriter.sync>`, which
recorder_node calls every ``flush_period_sec``, bounds it.
"""

from __future__ import annotations

import mmap
import os
import re
import shutil
import sqlite3
import struct
import tempfile
import zlib
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import DatasetError
from ..files import missing_directory

__all__ = ["recover_bag", "recovered_path", "Recovery"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_CHUNK_INDEX, _OP_DATA_END = \
    0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x0F
#: An MCAP chunk record's head: opcode, record length, first and last log time, its records' size and CRC-32
#: (0: not computed).  Its compression's name (a uint32-prefixed string) and its records (uint64-prefixed) follow.
_CHUNK_HEAD = struct.Struct("<BQQQQI")
_RECORD_NAMES = {_OP_SCHEMA: "schema", _OP_CHANNEL: "channel", _OP_MESSAGE: "message", _OP_CHUNK: "chunk"}
_LAST_OPCODE = 0x10  # MCAP's opcodes run from 0x01 to 0x0F; any other byte is not a record
# A record longer than this in a file that a recorder wrote is not one: its length field is torn.
_MAX_RECORD = 1 << 34


@dataclass
class Recovery:
    """What :func:`recover_bag` wrote and what it could not.

    Attributes
    ----------
    out : Path
        The new bag.
    counts : dict
        Messages written, per topic.
    skipped : dict
        Topics not written, with why (a type neither standard nor defined in the bag, or defined incompletely).
    lost_bytes : int
        Bytes past the last whole record of an MCAP file: the part of a record a killed writer had
        begun (0 for sqlite3, whose open transaction SQLite discards).
    damaged : list of str
        The damaged records of an MCAP file, or rows of a sqlite3 database, that were left out, each
        with its file and where it was; messages on a channel whose definition was among them are
        counted there.
    unreadable : str
        For a bag that was closed (it has its ``metadata.yaml``) but does not read: why.  Its
        storage files were walked as those of a bag left open; ``""`` for a bag left open.
    notes : list of str
        How messages were got back where the usual way failed (rows of a sqlite3 database read
        from its pages without SQLite).
    missing : dict
        Per topic, the messages that the bag's ``metadata.yaml`` counts and the new bag lacks (a
        closed bag only): what was lost, however it was.
    """

    out: Path
    counts: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    lost_bytes: int = 0
    damaged: list[str] = field(default_factory=list)
    unreadable: str = ""
    notes: list[str] = field(default_factory=list)
    missing: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: how many messages went where, and what was left behind."""
        total = sum(self.counts.values())
        text = f"recovered {total} message(s) into {self.out}: {self.counts}"
        if self.unreadable:
            text += f"; the bag was closed but does not read ({self.unreadable}), so its storage was walked"
        for note in self.notes:
            text += f"; {note}"
        if self.lost_bytes:
            text += f"; {self.lost_bytes} byte(s) at the end were a record cut short, and are lost"
        for topic, why in self.skipped.items():
            text += f"; not recovered: {topic} ({why})"
        for what in self.damaged:
            text += f"; left out, damaged: {what}"
        for topic, n in self.missing.items():
            text += f"; {n} message(s) on {topic} that metadata.yaml counts are not in the new bag"
        return text


def recovered_path(path: "str | Path") -> Path:
    """Where ``pgnn-ffw recover BAG`` writes by default: ``BAG_recovered`` beside it."""
    path = Path(path)
    return path.with_name(path.name + "_recovered")


def _split_index(path: Path) -> tuple[int, str]:
    """Sort key of a bag's storage files: rosbag2 names its splits ``<bag>_0``, ``<bag>_1`` and so on."""
    m = re.search(r"_(\d+)$", path.stem)
    return (int(m.group(1)) if m else -1, path.name)


def _storage_files(path: Path) -> tuple[str, list[Path]]:
    if not path.is_dir():
        raise DatasetError(f"{path}: not a directory; a rosbag2 bag is a directory")
    mcap = sorted((p for p in path.glob("*.mcap") if p.is_file()), key=_split_index)
    db3 = sorted((p for p in path.glob("*.db3") if p.is_file()), key=_split_index)
    if mcap and db3:
        raise DatasetError(f"{path}: holds both MCAP ({mcap[0].name}) and sqlite3 ({db3[0].name}) files; a bag "
                           "has one storage")
    if not mcap and not db3:
        raise DatasetError(f"{path}: holds no .mcap or .db3 file, so there is no bag to recover")
    return ("mcap", mcap) if mcap else ("sqlite3", db3)


# ------------------------------------------------------------------------------------------------- MCAP

def _string(body: memoryview, at: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, at)
    return bytes(body[at + 4:at + 4 + n]).decode("utf-8"), at + 4 + n


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # Python 3.14
        except ImportError:
            from backports import zstd  # rosbags' own dependency before 3.14, as lz4 is
        return zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"chunk compression {compression!r} is not known")


class _McapWalk:
    """The whole records of one MCAP file, in the order written; schemas and channels as they come."""

    def __init__(self, path: Path):
        self.path = path
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id: (name, encoding, definition)
        self.channels: dict[int, tuple[str, int]] = {}  # id: (topic, schema id)
        self.end = 0  # one past the last whole record, or where bytes that are not records begin
        self.damaged: list[str] = []  # the records left out, described
        self.chunks: dict[tuple[int, int, int, int], str] = {}  # (start, end, size, CRC) of each chunk read: where
        self.complete = False  # the data section ends as it should: what follows is the summary, not data
        self.size = path.stat().st_size

    @staticmethod
    def _frame(data, at: int) -> tuple[int, int] | None:
        """The opcode and length of the record at byte ``at``, or ``None`` where no whole record starts.

        A chunk's length is the one its own fields give (its records' length
        and its compression's name, after the fixed ones), not its record
        length field, so that damage to that field loses nothing.
        """
        if at + 9 > len(data):
            return None
        op, length = data[at], struct.unpack_from("<Q", data, at + 1)[0]
        name_at = at + _CHUNK_HEAD.size  # where a chunk's compression's name begins, after its length
        if op == _OP_CHUNK and name_at + 4 <= len(data):
            (n_name,) = struct.unpack_from("<I", data, name_at)
            if n_name <= 16 and name_at + 4 + n_name + 8 <= len(data):
                records = struct.unpack_from("<Q", data, name_at + 4 + n_name)[0]
                length = name_at + 4 + n_name + 8 + records - (at + 9)
        if not 0 < op < _LAST_OPCODE or length > _MAX_RECORD or at + 9 + length > len(data):
            return None  # a record cut short, or what a torn write or damage left
        return op, length

    @classmethod
    def _whole_chunk(cls, data, at: int) -> bool:
        """Whether a whole chunk record starts at byte ``at``.

        Whole: its compression is known, and its records decompress to their
        size and, where it has one, their CRC.
        """
        frame = cls._frame(data, at)
        name_at = at + _CHUNK_HEAD.size
        if frame is None or frame[0] != _OP_CHUNK or name_at + 4 > len(data):
            return False
        _, _, start, end, size, crc = _CHUNK_HEAD.unpack_from(data, at)
        (n_name,) = struct.unpack_from("<I", data, name_at)
        name = bytes(data[name_at + 4:name_at + 4 + n_name])
        if start > end or name not in (b"", b"zstd", b"lz4"):
            return False
        try:
            records = _decompress(bytes(data[name_at + 4 + n_name + 8:at + 9 + frame[1]]), name.decode())
        except Exception:  # a decompressor's own errors: not a chunk
            return False
        return len(records) == size and (not crc or zlib.crc32(records) == crc)

    def _next_chunk(self, data, start: int) -> int | None:
        """Where the first whole chunk at or after byte ``start`` begins, or ``None``.

        The walk goes on there past bytes that are not records (a damaged
        length or opcode), so that one damaged place loses one chunk.
        """
        at = start
        while (at := data.find(bytes([_OP_CHUNK]), at)) >= 0:
            if self._whole_chunk(data, at):
                return at
            at += 1
        return None

    def _messages_in(self, op: int, body: bytes, where: str, *,
                     in_chunk: bool = False) -> Iterator[tuple[int, int, bytes]]:
        view = memoryview(body)
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", view, 0)
            name, at = _string(view, 2)
            encoding, at = _string(view, at)
            (n,) = struct.unpack_from("<I", view, at)
            self.schemas[sid] = (name, encoding, bytes(view[at + 4:at + 4 + n]).decode("utf-8"))
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", view, 0)
            topic, _ = _string(view, 4)
            self.channels[cid] = (topic, sid)
        elif op == _OP_MESSAGE:
            if len(view) < 22:  # channel, sequence, log time and publish time come before the data
                raise ValueError("a message record shorter than its header")
            cid, _, log_time = struct.unpack_from("<HIQ", view, 0)
            yield cid, log_time, bytes(view[22:])
        elif op == _OP_CHUNK and not in_chunk:
            start, end, size, crc = struct.unpack_from("<QQQI", view, 0)  # the body: _CHUNK_HEAD after its length
            compression, at = _string(view, 28)
            (n,) = struct.unpack_from("<Q", view, at)
            records = _decompress(bytes(view[at + 8:at + 8 + n]), compression)
            if len(records) != size or (crc and zlib.crc32(records) != crc):
                raise ValueError(f"{where}: a chunk's records do not match its size or CRC")
            # a chunk of the same times and records is a copy that damage left (a block written twice)
            key = (start, end, size, crc or zlib.crc32(records))
            if key in self.chunks:
                raise ValueError(f"a copy of the chunk at {self.chunks[key]}, whose messages were recovered there")
            self.chunks[key] = where.rpartition(": ")[2]
            inner = memoryview(records)
            k = 0
            while k < len(inner):
                inner_op, length = inner[k], struct.unpack_from("<Q", inner, k + 1)[0]
                if k + 9 + length > len(inner):
                    raise ValueError("a record runs past its chunk's end")
                yield from self._messages_in(inner_op, bytes(inner[k + 9:k + 9 + length]), where, in_chunk=True)
                k += 9 + length

    def _summary(self) -> Iterator[tuple[int, memoryview]]:
        """``(opcode, body)`` of each record of the summary section a closed MCAP file ends with; none if damaged."""
        footer = 9 + 20 + len(_MAGIC)  # opcode and length, summary start and its offsets' start, CRC; magic
        if self.size < 8 + footer:
            return
        with open(self.path, "rb") as fh:
            fh.seek(self.size - footer)
            tail = fh.read(footer)
            if tail[0] != _OP_FOOTER or not tail.endswith(_MAGIC):
                return
            start, offsets = struct.unpack_from("<QQ", tail, 9)
            end = offsets or self.size - footer
            if not 8 <= start <= end <= self.size - footer:
                return
            fh.seek(start)
            summary = memoryview(fh.read(end - start))
        at = 0
        while at + 9 <= len(summary):
            op, length = summary[at], struct.unpack_from("<Q", summary, at + 1)[0]
            body = summary[at + 9:at + 9 + length]
            if len(body) < length:
                return
            yield op, body
            at += 9 + length

    def summary_definitions(self) -> tuple[dict[int, tuple[str, str, str]], dict[int, tuple[str, int]]]:
        """The schemas and channels of the summary section that a closed MCAP file ends with.

        They define the channels of a file whose first chunk, which holds
        their records in the data, fails its CRC.  None for a file left open,
        or where its footer or summary is damaged.
        """
        schemas: dict[int, tuple[str, str, str]] = {}
        channels: dict[int, tuple[str, int]] = {}
        for op, body in self._summary():
            try:
                if op == _OP_SCHEMA:
                    (sid,) = struct.unpack_from("<H", body, 0)
                    name, k = _string(body, 2)
                    encoding, k = _string(body, k)
                    (n,) = struct.unpack_from("<I", body, k)
                    schemas[sid] = (name, encoding, bytes(body[k + 4:k + 4 + n]).decode("utf-8"))
                elif op == _OP_CHANNEL:
                    cid, sid = struct.unpack_from("<HH", body, 0)
                    channels[cid] = (_string(body, 4)[0], sid)
            except (struct.error, UnicodeDecodeError):
                pass  # a damaged record of the summary defines nothing
        return schemas, channels

    def misindexed_chunk(self) -> str | None:
        """Where the summary's index of a chunk does not match the chunk at the place it gives, or ``None``.

        A reader finds the chunks of a closed file by that index and checks
        each against its CRC.  A block of the file written over with a copy of
        another chunk passes that check, so its messages would be read twice,
        and the ones it replaced not at all, without an error.  The chunk's
        own head says what it holds: its opcode, its length and the log times
        of its first and last messages must be the ones indexed.
        """
        with open(self.path, "rb") as fh:
            for op, body in self._summary():
                if op != _OP_CHUNK_INDEX or len(body) < 32:
                    continue
                first, last, offset, length = struct.unpack_from("<QQQQ", body, 0)
                head = os.pread(fh.fileno(), _CHUNK_HEAD.size, offset) if 8 <= offset < self.size else b""
                indexed = (_OP_CHUNK, length - 9, first, last)
                if len(head) < _CHUNK_HEAD.size or _CHUNK_HEAD.unpack(head)[:4] != indexed:
                    return (f"{self.path}: the chunk that the summary indexes at byte {offset} (messages logged "
                            f"{first / 1e9:.3f}–{last / 1e9:.3f} s) is not there: a block of the file was written "
                            "over, or the summary is damaged")
        return None

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """``(channel id, log time [ns], serialized message)`` of every whole record, in file order.

        A record that does not parse is described in :attr:`damaged` and left
        out, and so are bytes that are not records; the walk goes on at the next
        whole chunk, or past the record by its length.  What follows the last
        whole record, where no whole chunk follows, is the part a killed writer
        had begun: :attr:`end` says where it starts.
        """
        with open(self.path, "rb") as fh:
            magic = fh.read(8)
            if magic != _MAGIC:
                if _MAGIC.startswith(magic):  # its writer stopped before the header was on disk
                    return
                raise DatasetError(f"{self.path}: does not start as an MCAP file")
            self.end = 8
            if self.size < 8 + 9:
                return
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
                at = 8
                # a writer puts every message in a chunk or none (MCAP's own, rosbags, rosbag2): in a file of
                # chunks, a message record outside them is bytes that damage copied there, without a CRC
                chunked, stray = self._next_chunk(data, at) is not None, []
                try:
                    while at < len(data):
                        frame = self._frame(data, at)
                        if frame is None:
                            resumed = self._next_chunk(data, at + 1)
                            if resumed is None:
                                return
                            self.damaged.append(f"{self.path}: bytes {at}–{resumed - 1}: not records (a damaged "
                                                f"length or opcode); the walk went on at the chunk at byte {resumed}")
                            at = resumed
                            continue
                        op, length = frame
                        if op == _OP_DATA_END:
                            self.end, self.complete = at + 9 + length, True
                            break
                        if op == _OP_MESSAGE and chunked:
                            stray.append(at)
                            at = self.end = at + 9 + length
                            continue
                        body, given = bytes(data[at + 9:at + 9 + length]), 0
                        following = at + 9 + length
                        try:
                            for message in self._messages_in(op, body, f"{self.path}: byte {at}"):
                                yield message
                                given += 1
                        except Exception as exc:  # struct.error, UnicodeDecodeError, a decompressor's own errors
                            kept = f", after its first {given} message(s), which were recovered" if given else ""
                            self.damaged.append(f"{self.path}: byte {at}: {_described(op, body)}{kept} ({exc})")
                            # its length may be what was damaged: a whole chunk before the end it gives goes on
                            resumed = self._next_chunk(data, at + 1)
                            following = following if resumed is None else min(following, resumed)
                        at = self.end = following
                finally:
                    if stray:
                        self.damaged.append(f"{self.path}: {len(stray)} message record(s) outside the chunks, from "
                                            f"byte {stray[0]} on, of a file whose messages are in chunks: bytes "
                                            "that damage copied there, without a CRC to check")


def _described(op: int, body: bytes) -> str:
    """A damaged record as a user can place it: its kind, size, and for a chunk the log times it held."""
    text = f"a {_RECORD_NAMES.get(op, f'record of opcode {op:#04x}')} of {len(body) + 9} bytes"
    if op == _OP_CHUNK and len(body) >= 16:
        start, end = struct.unpack_from("<QQ", body, 0)
        text += f" holding the messages logged {start / 1e9:.3f}–{end / 1e9:.3f} s"
    elif op == _OP_MESSAGE and len(body) >= 14:
        text += f" logged at {struct.unpack_from('<Q', body, 6)[0] / 1e9:.3f} s"
    return text


def _recover_mcap(files: list[Path], writer, recovery: Recovery) -> None:
    for path in files:
        walk = _McapWalk(path)
        summary_schemas, summary_channels = walk.summary_definitions()
        topics: dict[int, str | None] = {}
        undefined: dict[int, int] = {}  # channel id: messages on it that no whole record before them defines
        for cid, log_time, data in walk.messages():
            topic = topics.get(cid, "")
            if topic == "":
                # the data's own records first: the summary is what a closed file's writer wrote last
                if cid in walk.channels:
                    (name, sid), schemas = walk.channels[cid], walk.schemas
                elif cid in summary_channels:
                    (name, sid), schemas = summary_channels[cid], summary_schemas
                else:
                    undefined[cid] = undefined.get(cid, 0) + 1
                    continue
                msgtype, encoding, text = schemas.get(sid, ("", "", ""))
                topic = _add_topic(writer, name, msgtype, recovery, (text, encoding))
                topics[cid] = topic
            if topic is None:
                continue
            writer.write(topic, log_time, data)
            recovery.counts[topic] += 1
        recovery.damaged += walk.damaged
        recovery.damaged += [f"{path}: {n} message(s) on channel {cid}, which no whole record before them, nor the "
                             "file's summary, defines"
                             for cid, n in undefined.items()]
        recovery.lost_bytes += 0 if walk.complete else walk.size - walk.end


# ---------------------------------------------------------------------------------------------- sqlite3

def _sqlite3_definitions(con) -> dict[str, tuple[str, str]]:
    """The message definitions a rosbag2 database holds (schema 4 on: Iron, Jazzy), by type."""
    if not con.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'message_definitions'").fetchone():
        return {}
    rows = con.execute("SELECT topic_type, encoded_message_definition, encoding FROM message_definitions").fetchall()
    return {t: (text, encoding) for t, text, encoding in rows if all(isinstance(x, str) for x in (t, text, encoding))}


_ROW = "SELECT id, topic_id, timestamp, data FROM messages"
#: What reading a damaged row gives: SQLite's own error, or a value stored as text that is not UTF-8.
_ROW_DAMAGE = (sqlite3.DatabaseError, UnicodeDecodeError)
#: Ids in a row that do not read, after which a damaged table is taken to hold no more rows: more than the
#: rows under an interior page of the table's b-tree.  In a file cut short, the pages of the last ids went
#: with its end (rosbag2 only appends), so a shorter run tells.
_UNREADABLE_RUN, _UNREADABLE_RUN_CUT_SHORT = 100_000, 2_000
#: What SQLite says where it cannot find a table at all: the schema, or the file's first page, damaged.
_NO_TABLE = ("file is not a database", "malformed database schema", "no such table")
#: The cause of a loss that SQLite did not report: rows out of the table's sequence of ids (1, 2, 3, ...), or
#: rows in their place whose topic, timestamp or data is not a message's.
_DAMAGED_ROWS = "SQLite read damaged rows there without an error"


def _id_ranges(ids: list[int]) -> str:
    """``[3, 4, 5, 9]`` as ``3–5, 9``."""
    runs: list[list[int]] = []
    for i in ids:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in runs)


@dataclass
class _Lost:
    """The message rows of a database that SQLite could not read."""

    ids: list[int] = field(default_factory=list)  # ids that did not read, before the last one that did
    after: int | None = None  # the rows after this id, if there are any, did not read either
    cause: Exception | str | None = None  # SQLite's first error, or what else showed the damage
    top: int | None = None  # the largest id, where metadata.yaml counts the file's messages

    def describe(self, path: Path) -> list[str]:
        """The losses as :attr:`Recovery.damaged` names them."""
        text = [f"{path}: message row(s) {_id_ranges(self.ids)}, on damaged pages ({self.cause})"] if self.ids else []
        if self.after is not None and self.top is not None and self.top > self.after:
            text.append(f"{path}: message row(s) {self.after + 1}–{self.top} of the {self.top} its metadata.yaml "
                        f"counts, on damaged or missing pages ({self.cause})")
        elif self.after is not None and self.top is None:
            text.append(f"{path}: the message rows after id {self.after}, if any, on damaged or missing pages "
                        f"({self.cause})")
        return text


def _sqlite3_rows(con, lost: _Lost, plausible, *, cut_short: bool) -> Iterator[tuple]:
    """``(id, topic id, timestamp, data)`` of every message row SQLite reads, in id order; the others in ``lost``.

    The rows are read in one scan; where damage stops it, the ids after the
    last row read are looked up one by one, through the table's b-tree, until
    one reads, and the scan goes on from there.  So only the rows on damaged
    pages are lost, and the time taken grows with the damage, not with the
    table.  rosbag2 numbers its rows from 1 without gaps, so the look-ups end
    at the largest id (the one ``metadata.yaml`` counts, ``lost.top``, where
    the bag has it), or, where damage hides it, after ``_UNREADABLE_RUN`` ids
    in a row that do not read (``_UNREADABLE_RUN_CUT_SHORT`` in a file
    ``cut_short``).  For the same reason a row out of that sequence is a
    damaged cell or page that SQLite read without noticing (a cell pointer
    into a page's free space reads as a row of id 0 and NULLs; a page
    overwritten with another gives that one's rows again): a row is taken
    where its id is the last one's plus 1, or where the row after it follows
    it, and the ids skipped are lost.  So is a row in its place that is not
    ``plausible`` as a message's (its topic, timestamp or data damaged).  Once
    damage shows, the rows after the last one taken are lost too, if there
    are any, unless the largest id was taken.  So no row is left out unsaid.
    """
    longest_run = _UNREADABLE_RUN_CUT_SHORT if cut_short else _UNREADABLE_RUN
    top = lost.top
    try:
        (largest,) = con.execute("SELECT max(id) FROM messages").fetchone()
        top = largest if top is None else top
    except _ROW_DAMAGE as exc:
        lost.cause = exc
        if isinstance(exc, sqlite3.OperationalError) or any(m in str(exc) for m in _NO_TABLE):
            lost.after = 0  # SQLite cannot find the table: every row is to be read from the leaf pages
            return
    last = 0

    def top_ahead() -> bool:  # a largest id, near enough to look its rows up, lies after the last row taken
        return isinstance(top, int) and last < top <= last + longest_run

    def skip_to(rowid: int) -> None:  # the ids between the last row taken and ``rowid`` did not read
        if rowid > last + 1:
            lost.ids.extend(range(last + 1, rowid))
            lost.cause = lost.cause or _DAMAGED_ROWS

    def take(row) -> Iterator[tuple]:
        nonlocal last
        skip_to(row[0])
        if plausible(row):
            yield row
        else:
            lost.ids.append(row[0])
            lost.cause = lost.cause or _DAMAGED_ROWS
        last = row[0]

    def the_rest_is_lost() -> None:
        if top_ahead():
            skip_to(top + 1)
        elif lost.cause is not None and not (isinstance(top, int) and last >= top and lost.top is not None):
            lost.after = last

    while True:
        held = None  # a row after a gap in the ids: taken if the next one follows it
        try:
            for row in con.execute(f"{_ROW} WHERE id > ? ORDER BY id", (last,)):
                if held is None and row[0] == last + 1 and plausible(row):  # an undamaged table: every row
                    yield row
                    last = row[0]
                    continue
                if held is not None and row[0] == held[0] + 1:
                    yield from take(held)
                elif held is not None:
                    lost.cause = lost.cause or _DAMAGED_ROWS
                held = None
                if row[0] == last + 1:
                    yield from take(row)
                elif row[0] > last + 1:
                    held = row
                else:
                    lost.cause = lost.cause or _DAMAGED_ROWS
        except _ROW_DAMAGE as exc:
            lost.cause = lost.cause or exc
        else:  # the scan reached the table's end
            if held is not None and top_ahead() and held[0] == top:
                yield from take(held)
            elif held is not None:
                lost.cause = lost.cause or _DAMAGED_ROWS
            the_rest_is_lost()
            break
        found, probe = None, last
        while found is None and probe - last < longest_run and (probe < top if top_ahead() else True):
            probe += 1
            try:
                found = con.execute(f"{_ROW} WHERE id = ?", (probe,)).fetchone()
            except _ROW_DAMAGE:
                pass
        if found is None:  # no row after `last` reads: the rest of the table is lost, or there is none
            the_rest_is_lost()
            break
        yield from take(found)


def _varint(buf, at: int) -> tuple[int, int]:
    """The SQLite varint at byte ``at`` of ``buf``: its value, and where the next field starts."""
    value = 0
    for k in range(8):
        byte = buf[at + k]
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, at + k + 1
    return (value << 8) | buf[at + 8], at + 9


#: The bytes of SQLite's integer serial types: 1 to 6, and 8 and 9, the constants 0 and 1, in none.
_INT_BYTES = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8, 8: 0, 9: 0}


def _message_record(payload: bytes) -> tuple[int, int, bytes] | None:
    """``(topic id, timestamp, data)`` of a record shaped as a rosbag2 message row, else ``None``.

    The row is ``(id, topic_id, timestamp, data)``: the id, an alias of the
    row id, is stored as NULL, the next two as integers, the data as a blob;
    the header's sizes must add up to the payload exactly.
    """
    size, at = _varint(payload, 0)
    types = []
    while at < size and len(types) < 5:
        t, at = _varint(payload, at)
        types.append(t)
    if at != size or len(types) != 4 or types[0] != 0 or types[1] not in _INT_BYTES or \
            types[2] not in _INT_BYTES or types[3] < 12 or types[3] % 2:
        return None
    n_topic, n_stamp, n_data = _INT_BYTES[types[1]], _INT_BYTES[types[2]], (types[3] - 12) // 2
    if size + n_topic + n_stamp + n_data != len(payload):
        return None

    def integer(serial_type: int, start: int, n: int) -> int:
        return int.from_bytes(payload[start:start + n], "big", signed=True) if n else serial_type - 8

    return (integer(types[1], size, n_topic), integer(types[2], size + n_topic, n_stamp),
            bytes(payload[size + n_topic + n_stamp:]))


def _topic_record(payload: bytes) -> tuple[str, str] | None:
    """``(name, type)`` of a record shaped as a rosbag2 topics row, else ``None``.

    The row is ``(id, name, type, serialization_format, ...)``: the id stored
    as NULL, then text, the type of the form ``package/msg/Name``.  A
    ``message_definitions`` row, ``(id, type, encoding, ...)``, is not one.
    """
    size, at = _varint(payload, 0)
    types = []
    while at < size and len(types) < 8:
        t, at = _varint(payload, at)
        types.append(t)
    if at != size or len(types) < 4 or types[0] != 0 or not all(t >= 13 and t % 2 for t in types[1:4]):
        return None
    name_end = size + (types[1] - 13) // 2
    type_end = name_end + (types[2] - 13) // 2
    if type_end > len(payload):
        return None
    try:
        name, msgtype = payload[size:name_end].decode(), payload[name_end:type_end].decode()
    except UnicodeDecodeError:
        return None
    return (name, msgtype) if name and _TYPE_NAME.fullmatch(msgtype) else None


#: A ROS 2 type's name as rosbag2 stores it.
_TYPE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*/(msg|srv|action)/[A-Za-z][A-Za-z0-9_]*")
_PAGE_TYPES = (0x02, 0x05, 0x0A, 0x0D)  # b-tree pages: index interior, table interior, index leaf, table leaf


def _page_geometry(data) -> tuple[int, int]:
    """The database's page size and the bytes it reserves at each page's end: its header's, or the likeliest.

    Where the header is damaged, no bytes are reserved (SQLite's default),
    and the page size is the largest at which about as many pages begin as
    b-tree pages do (their first byte a b-tree page's type, the cell count at
    bytes 3–4 within the page) as at any size.
    """
    (page,) = struct.unpack_from(">H", data, 16)
    page = 65536 if page == 1 else page
    if 512 <= page <= 65536 and not page & (page - 1) and data[18] in (1, 2) and data[19] in (1, 2):
        return page, data[20]
    sample = min(len(data), 1 << 26)  # 64 MB tell as well as the whole file

    def looks_like_pages(size: int) -> int:
        return sum(1 for start in range(size, sample - size + 1, size) if data[start] in _PAGE_TYPES
                   and struct.unpack_from(">H", data, start + 3)[0] <= size // 4)

    # every multiple of the page size is also one of each smaller size: of those near the most, the largest
    counts = {1 << k: looks_like_pages(1 << k) for k in range(9, 17)}
    return max(size for size, n in counts.items() if n >= 0.75 * max(counts.values())), 0


def _leaf_rows(path: Path, wanted, record=None) -> Iterator[tuple[int, tuple]]:
    """``(row id, record(payload))`` of the rows on the table-leaf pages of the file ``path``.

    ``record`` is :func:`_message_record` by default: ``(row id, (topic id, timestamp, data))`` of the message rows.

    What SQLite cannot reach when the interior pages of the table's b-tree
    are damaged or cut off: every page is read, and a row is taken where it
    has the shape ``record`` parses (it gives ``None`` for any other), its id
    is the one its place on the page gives (rosbag2 numbers its rows without
    gaps), and ``wanted`` accepts it.  A row whose overflow pages are missing or out
    of the file is not taken.  The rows come in the order of their pages, and
    an id can come twice: rows stay in pages SQLite freed as copies of ones it
    moved (rarely: rosbag2 only appends).  :class:`_Spill` settles those.
    """
    record = record or _message_record
    if path.stat().st_size < 1024:
        return  # not two pages
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
        page, reserved = _page_geometry(data)
        usable = page - reserved
        max_local, min_local = usable - 35, (usable - 12) * 32 // 255 - 23
        for start in range(0, len(data) - page + 1, page):
            head = start + (100 if start == 0 else 0)
            if data[head] != 0x0D:  # a table b-tree's leaf
                continue
            (cells,) = struct.unpack_from(">H", data, head + 3)
            heads = []  # each cell's payload size, row id, and where its payload starts
            for c in range(min(cells, (page - 8) // 2)):
                try:
                    (offset,) = struct.unpack_from(">H", data, head + 8 + 2 * c)
                    size, at = _varint(data, start + offset)
                    heads.append((size, *_varint(data, at)))
                except (IndexError, struct.error):
                    heads.append((0, -1, 0))
            # rosbag2 numbers its rows without gaps, so a leaf holds consecutive ids, in order: a cell whose id
            # is not the page's first plus its place is damaged (or the page is another table's)
            steps = sorted(rowid - c for c, (_, rowid, _) in enumerate(heads))
            first = steps[len(steps) // 2] if steps else 0
            for c, (size, rowid, at) in enumerate(heads):
                if rowid != first + c or not wanted(rowid):
                    continue
                try:
                    local = size
                    if size > max_local:
                        local = min_local + (size - min_local) % (usable - 4)
                        local = local if local <= max_local else min_local
                    if at + local + (4 if local < size else 0) > start + page:
                        continue
                    payload = bytearray(data[at:at + local])
                    next_page = struct.unpack_from(">I", data, at + local)[0] if local < size else 0
                    while len(payload) < size and 0 < next_page <= len(data) // page:
                        o = (next_page - 1) * page
                        next_page = struct.unpack_from(">I", data, o)[0]
                        payload += data[o + 4:o + 4 + min(usable - 4, size - len(payload))]
                    row = record(bytes(payload)) if len(payload) == size else None
                except (IndexError, struct.error):
                    continue
                if row is not None:
                    yield rowid, row


def _mend_short_database(copy: Path, path: Path, damaged: list[str]) -> bool:
    """Let SQLite read the copy of a database file that was cut short (a copy that stopped).

    Its header then counts more pages than the file holds, and SQLite refuses
    every query.  The copy is cut to whole pages and its header told so; the
    rows on the pages that are gone are then what is lost.  Whether it was.
    """
    with open(copy, "r+b") as fh:
        head = fh.read(100)
        if len(head) < 100 or not head.startswith(b"SQLite format 3\x00"):
            return False
        (page,) = struct.unpack_from(">H", head, 16)
        page = 65536 if page == 1 else page
        changes, pages, valid_for = (struct.unpack_from(">I", head, at)[0] for at in (24, 28, 92))
        size = copy.stat().st_size
        if valid_for != changes or pages * page <= size or page < 512:
            return False  # SQLite does not trust the count, or the file holds every page it counts
        whole = size // page
        fh.truncate(whole * page)
        fh.seek(28)
        fh.write(struct.pack(">I", whole))
    damaged.append(f"{path}: the file ends {pages * page - size} byte(s) before the {pages} pages its header "
                   "counts: it was cut short, and the rows on the missing pages are lost")
    return True


class _Spill:
    """Message rows held in a scratch file, to be written in id order.

    Once damage is met, the rows SQLite still reads and the rows read from
    leaf pages come in two orders; they wait here, their bytes on disk and
    only their ids, topic ids, timestamps and places in memory (41 bytes a
    row), so that recovering a large bag needs the memory of a small one.
    """

    def __init__(self, directory: Path):
        self._file = tempfile.TemporaryFile(dir=directory)
        self._buffer = bytearray()  # written to the file a megabyte at a time
        self._data_view: mmap.mmap | None = None
        self._end = 0
        # per row: id, topic id, timestamp, where its bytes start, how many, and 1 if it was read from a page
        self._ids, self._topic_ids, self._stamps = array("q"), array("q"), array("q")
        self._starts, self._sizes, self._from_page = array("Q"), array("Q"), array("b")
        self._order: np.ndarray | None = None

    def close(self) -> None:
        if self._data_view is not None:
            self._data_view.close()
        self._file.close()

    def add(self, rowid: int, topic_id: int, stamp: int, data: bytes, *, from_page: bool) -> None:
        """Hold a row: one SQLite read (its topic and timestamp checked), or one from a leaf page."""
        self._ids.append(rowid)
        self._topic_ids.append(topic_id)
        self._stamps.append(stamp)
        self._starts.append(self._end)
        self._sizes.append(len(data))
        self._from_page.append(from_page)
        self._end += len(data)
        self._buffer += data
        if len(self._buffer) >= 1 << 20:
            self._file.write(self._buffer)
            self._buffer.clear()

    def _data(self, k: int) -> bytes:
        start = self._starts[k]
        return self._data_view[start:start + self._sizes[k]] if self._data_view is not None else b""

    def _settle(self) -> np.ndarray:
        """The rows to write, in id order: of an id read from pages in copies that differ, none."""
        if self._order is None:
            self._file.write(self._buffer)
            self._file.flush()
            self._buffer.clear()
            if self._end:
                self._data_view = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
            ids = np.frombuffer(self._ids, dtype=np.int64).copy()  # the array stays resizable
            order = np.argsort(ids, kind="stable")
            ids = ids[order]
            keep = np.ones(len(ids), dtype=bool)
            keep[1:] = ids[1:] != ids[:-1]  # the first row of each id
            for start in np.flatnonzero(keep[:-1] & ~keep[1:]):  # an id held more than once
                end = start + 1
                while end < len(ids) and ids[end] == ids[start]:
                    end += 1
                copies = {(self._topic_ids[k], self._stamps[k], self._data(k)) for k in order[start:end]}
                keep[start] = len(copies) == 1
            self._order = order[keep]
        return self._order

    def page_ids(self) -> set[int]:
        """The ids of the rows read from pages that are written."""
        return {self._ids[k] for k in self._settle() if self._from_page[k]}

    def rows(self) -> Iterator[tuple[int, int, int, bytes]]:
        """``(id, topic id, timestamp, data)`` of every row to write, in id order."""
        for k in self._settle():
            yield self._ids[k], self._topic_ids[k], self._stamps[k], self._data(k)


def _read_past_the_b_tree(copy: Path, path: Path, lost: _Lost, plausible, spill: _Spill, recovery: Recovery) -> None:
    """Add the ``plausible`` rows of ``lost`` that the file's leaf pages hold to ``spill``; note them, name the rest."""
    wanted = set(lost.ids)
    after = lost.after
    for rowid, row in _leaf_rows(copy, lambda rowid: rowid in wanted or (after is not None and rowid > after)):
        if plausible((rowid, *row)):
            spill.add(rowid, *row, from_page=True)
    found = spill.page_ids()
    beyond = [rowid for rowid in found if lost.after is not None and rowid > lost.after]
    if beyond:  # the ids between the last row SQLite read and the last one found here are rows too
        wanted |= set(range(lost.after + 1, max(beyond)))
        lost.after = max(beyond)
    lost.ids = sorted(wanted - found)
    if found:
        recovery.notes.append(f"{path}: {len(found)} message row(s) that SQLite no longer reaches, its table's "
                              "b-tree being damaged or cut, were read from the leaf pages that hold them")
    recovery.damaged += lost.describe(path)


def _bag_metadata(bag: Path) -> dict:
    """What ``metadata.yaml`` of ``bag`` says; ``{}`` where it is missing or does not parse."""
    import yaml

    try:
        with open(bag / "metadata.yaml", encoding="utf-8") as fh:
            info = yaml.safe_load(fh)["rosbag2_bagfile_information"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, LookupError, TypeError):
        return {}
    return info if isinstance(info, dict) else {}


def _count(value) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else None


def _counted_messages(info: dict) -> dict[str, int]:
    """The messages ``metadata.yaml`` (``info``) counts in each storage file, by name.

    A sqlite3 file's rows are numbered from 1 without gaps, so its count is
    its largest id.  Only the per-file counts (metadata version 5 on) are
    taken, or the bag's count where it has one file.
    """
    try:
        entries = [(Path(f["path"]).name, _count(f["message_count"])) for f in info.get("files") or []]
        if not entries and len(info.get("relative_file_paths") or []) == 1:
            entries = [(Path(info["relative_file_paths"][0]).name, _count(info["message_count"]))]
    except (LookupError, TypeError, AttributeError):
        return {}  # damaged: it counts nothing
    return {name: count for name, count in entries if count is not None}


def _counted_per_topic(info: dict) -> dict[str, int]:
    """The messages ``metadata.yaml`` (``info``) counts on each topic; ``{}`` where it does not say."""
    try:
        entries = [(t["topic_metadata"]["name"], _count(t["message_count"]))
                   for t in info.get("topics_with_message_count") or []]
    except (LookupError, TypeError, AttributeError):
        return {}
    return {name: n for name, n in entries if isinstance(name, str) and n is not None}


def _listed_topics(info: dict) -> list[tuple[str, str]]:
    """``(name, type)`` of the topics ``metadata.yaml`` (``info``) lists; ``[]`` where it lists none whole."""
    try:
        topics = [(t["topic_metadata"]["name"], t["topic_metadata"]["type"])
                  for t in info.get("topics_with_message_count") or []]
    except (LookupError, TypeError, AttributeError):
        return []
    return topics if all(isinstance(n, str) and isinstance(t, str) and _TYPE_NAME.fullmatch(t)
                         for n, t in topics) else []


def _leaf_topics(path: Path) -> list[tuple[int, str, str]]:
    """``(id, name, type)`` of the topics rows on the leaf pages of the file ``path``, where SQLite cannot read them.

    An id found twice with different rows is left out.
    """
    found: dict[int, tuple[str, str] | None] = {}
    for rowid, row in _leaf_rows(path, lambda rowid: True, _topic_record):
        found[rowid] = row if found.get(rowid, row) == row else None
    return [(rowid, *row) for rowid, row in sorted(found.items()) if row is not None]


def _recover_sqlite3(files: list[Path], writer, recovery: Recovery, scratch: Path, info: dict) -> None:
    counted, listed = _counted_messages(info), _listed_topics(info)
    for path in files:
        copy = scratch / path.name
        shutil.copyfile(path, copy)
        for suffix in ("-journal", "-wal"):  # what SQLite needs to roll back, or to replay, the last writes
            side = path.with_name(path.name + suffix)
            if side.is_file():
                shutil.copyfile(side, copy.with_name(copy.name + suffix))
        cut_short = _mend_short_database(copy, path, recovery.damaged)
        spill = None
        try:
            con = sqlite3.connect(copy)
            try:
                try:
                    rows = con.execute("SELECT id, name, type FROM topics ORDER BY id").fetchall()
                    if not all(isinstance(tid, int) and isinstance(name, str) and isinstance(msgtype, str)
                               and _TYPE_NAME.fullmatch(msgtype) for tid, name, msgtype in rows):
                        raise ValueError("a topic's id, name or type is not one")
                    definitions = _sqlite3_definitions(con)
                except (sqlite3.Error, UnicodeDecodeError, ValueError) as exc:
                    rows, definitions, source = _leaf_topics(copy), {}, "the leaf pages that hold them"
                    if not rows and len(listed) == 1:  # rosbag2 numbers its topics from 1
                        rows, source = [(1, *listed[0])], "metadata.yaml, which lists one, taken as id 1"
                    if not rows:
                        raise
                    recovery.notes.append(f"{path}: its topics table does not read ({type(exc).__name__}: {exc}); "
                                          f"its {len(rows)} topic(s) were read from {source}")
                topics = {tid: _add_topic(writer, name, msgtype, recovery, definitions.get(msgtype))
                          for tid, name, msgtype in rows}

                def plausible(row) -> bool:  # damage inside a page gives NULL, text or a number in a field's place
                    _, tid, stamp, data = row
                    return (isinstance(tid, int) and tid in topics and isinstance(stamp, int) and stamp >= 0
                            and isinstance(data, bytes))

                def write(row_id: int, tid: int, stamp: int, data: bytes) -> None:
                    topic = topics[tid]
                    if topic is None:
                        return  # a topic left out: Recovery.skipped says why
                    if spill is not None:
                        spill.add(row_id, tid, stamp, data, from_page=False)
                    else:
                        writer.write(topic, stamp, data)
                        recovery.counts[topic] += 1

                lost = _Lost(top=counted.get(path.name))
                for row in _sqlite3_rows(con, lost, plausible, cut_short=cut_short):
                    if lost.cause is not None and spill is None:
                        spill = _Spill(scratch)  # rows read from pages may come before this one
                    write(*row)
                if lost.cause is not None:
                    spill = spill or _Spill(scratch)
                    _read_past_the_b_tree(copy, path, lost, plausible, spill, recovery)
                    pending, spill = spill, None
                    for row in pending.rows():
                        write(*row)
            finally:
                con.close()
                if spill is not None:
                    spill.close()
        except (sqlite3.Error, UnicodeDecodeError, ValueError, TypeError) as exc:
            # SQLite's own errors, and what damage inside a page gives: text that is not UTF-8, a wrong type
            raise DatasetError(f"{path}: cannot be read as a rosbag2 sqlite3 database, or it is damaged "
                               f"({type(exc).__name__}: {exc})") from None


def _add_topic(writer, topic: str, msgtype: str, recovery: Recovery, definition: tuple[str, str] | None) -> str | None:
    """Register ``topic`` in the new bag; its name, or ``None`` if it is left out.

    ``definition`` is the old bag's ``(text, encoding)`` of the topic's type.
    """
    from .bag_format import known_type, parse_definition

    if topic in recovery.counts:
        return topic
    try:
        definitions = None
        if not known_type(msgtype):
            if not definition or not definition[0]:
                raise DatasetError(f"type {msgtype or 'not given'} is not one of ROS 2 Jazzy's standard messages, "
                                   "and the bag holds no definition of it")
            definitions = parse_definition(msgtype, *definition)
        writer.add_topic(topic, msgtype, definitions=definitions)
    except DatasetError as exc:
        recovery.skipped[topic] = f"{exc}; the original bag still holds it"
        return None
    recovery.counts[topic] = 0
    return topic


def recover_bag(path: "str | Path", out: "str | Path", *, storage: str | None = None) -> Recovery:
    """Write the whole messages of a bag that was never closed, or does not read, into the new bag ``out``.

    Parameters
    ----------
    path : path-like
        The bag directory: one without ``metadata.yaml``, or one with it that
        does not read (:attr:`Recovery.unreadable` says why).  It is only read.
    out : path-like
        The bag to create; it must not exist.
    storage : {"mcap", "sqlite3"}, optional
        The new bag's storage (default: the old bag's).

    Returns
    -------
    Recovery
        The messages written per topic, the topics left out and why, and the bytes lost.

    Raises
    ------
    DatasetError
        ``path`` is not a bag, reads whole (nothing to recover) or holds no
        whole message, or ``out`` exists.  Nothing is left at ``out`` then.
        Damaged MCAP records and sqlite3 rows are not refused: they are left
        out and listed in :attr:`Recovery.damaged`.
    """
    from .bag_format import BagWriter

    from .bag_format import read_failure

    path, out = Path(path), Path(out)
    kind, files = _storage_files(path)
    unreadable = ""
    if (path / "metadata.yaml").exists():
        unreadable = read_failure(path) or ""
        if not unreadable:
            raise DatasetError(f"{path}: has its metadata.yaml and every message of it reads, so there is "
                               "nothing to recover: it is read as it is")
    if out.exists() or out.is_symlink():
        raise DatasetError(f"{out}: exists already; the recovered bag is always written new")
    if not out.parent.is_dir():
        raise DatasetError(missing_directory(out))
    recovery = Recovery(out, unreadable=unreadable)
    info = _bag_metadata(path) if unreadable else {}
    writer = BagWriter(out, storage=storage or kind)
    try:
        if kind == "mcap":
            _recover_mcap(files, writer, recovery)
        else:
            with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as scratch:
                _recover_sqlite3(files, writer, recovery, Path(scratch), info)
        if not any(recovery.counts.values()) and not recovery.skipped:
            if recovery.damaged:
                raise DatasetError(f"{path}: holds no whole message to recover: every record that held one is "
                                   f"damaged ({'; '.join(recovery.damaged[:3])})")
            raise DatasetError(f"{path}: holds no whole message to recover: its writer stopped before it put any "
                               "on disk")
        writer.close()
    except BaseException:
        writer.abort()
        raise
    recovery.missing = {topic: n - recovery.counts.get(topic, 0) for topic, n in _counted_per_topic(info).items()
                        if n > recovery.counts.get(topic, 0) and topic not in recovery.skipped}
    return recovery
