# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""rosbag2 datasets (MCAP or sqlite3, through ``rosbags``: no ROS install needed), in two layouts.

* **Recording** (what a ros2_control machine logs): ``sensor_msgs/msg/JointState``
  on a topic (default ``joint_states``), one message per control sample.  One
  joint's measured position is ``r`` and its effort ``f``; the samples are cut
  into trajectories by :func:`~pgnn_ffw_ros.core.data.recording.segment_recording`.
* **Pairs** (what ``pgnn-ffw dataset --format mcap`` writes): each trajectory is
  a ``trajectory_msgs/msg/JointTrajectory`` on ``reference`` (one point per
  sample, ``positions[0] = r``) and one on ``input`` (``effort[0] = f``),
  paired by ``header.stamp``; ``header.frame_id`` holds the trajectory id.

:func:`read_bag_dataset` finds out which layout a bag holds and says so in its
errors.  :class:`BagWriter` writes serialized messages as they come (the
recorder), and closes the bag so that ``ros2 bag info`` and this reader read it.
"""

from __future__ import annotations

import functools
import itertools
import os
import shutil
import sys
import zlib
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..files import missing_directory
from .bag_recovery import _CHUNK_HEAD, _OP_CHUNK, _McapWalk, recovered_path
from ..trajectory_codec import FIELDS as TRAJECTORY_FIELDS
from ..trajectory_codec import (CodecError, DecodedTrajectory, UnsupportedEncoding, decode_joint_trajectory,
                                decoded_from_message, encode_joint_trajectory)
from .dataset import Dataset, Trajectory
from .joint_state_layout import FIELDS, JointStateLayout, learn_layout, match_layout, message_sizes
from .recording import DatasetOptions, segment_recording
from .validation import assemble

__all__ = ["read_bag_dataset", "write_pairs_bag", "write_recording_bag", "BagWriter", "JOINT_STATE", "TRAJECTORY",
           "STORAGES", "known_type", "installed_definitions", "parse_definition"]

JOINT_STATE = "sensor_msgs/msg/JointState"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
STORAGES = ("mcap", "sqlite3")
_REFERENCE, _INPUT = "reference", "input"


@functools.lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def known_type(msgtype: str) -> bool:
    """Whether the type store of ROS 2 Jazzy's standard messages holds ``msgtype`` (``pkg/msg/Type``)."""
    return msgtype in _typestore().types


def parse_definition(msgtype: str, text: str, encoding: str = "ros2msg") -> dict:
    """The types that a message definition declares, as parse trees for a type store.

    ``text`` is ``ros2msg`` (with its dependencies after ``MSG:`` lines, as
    bags store it) or ``ros2idl``.  A :class:`DatasetError` if it does not parse.
    """
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    try:
        return get_types_from_idl(text) if encoding == "ros2idl" else get_types_from_msg(text, msgtype)
    except Exception as exc:  # the parsers raise their own grammar errors
        raise DatasetError(f"the definition of {msgtype} does not parse ({type(exc).__name__}: {exc})") from None


def _used_types(field_type) -> list[str]:
    """The message types a parse tree's field uses (``(Nodetype, payload)``; arrays and sequences nest)."""
    from rosbags.interfaces import Nodetype

    kind, payload = field_type
    if kind == Nodetype.NAME:
        return [payload]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _used_types(payload[0])
    return []


def installed_definitions(msgtype: str) -> dict:
    """``msgtype`` and the types it uses, parsed from their installed definitions.

    A ROS 2 install keeps each package's definitions in ``share/<pkg>/msg/<Type>.msg`` (or ``.idl``) under
    the prefixes of ``AMENT_PREFIX_PATH``; a PyPI install, under the interpreter's prefix.  Types the standard
    type store holds are not read again.  A :class:`DatasetError` names a type whose definition is missing
    or does not parse.
    """
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    found, pending = {}, [(msgtype, None)]  # (type, the type that uses it)
    while pending:
        name, user = pending.pop()
        if name in found or known_type(name):
            continue
        pkg, sep, type_name = name.partition("/msg/")
        files = [prefix / "share" / pkg / "msg" / f"{type_name}{ext}" for prefix in prefixes if sep
                 for ext in (".msg", ".idl")]
        path = next((f for f in files if f.is_file()), None)
        if path is None:
            used_by = "" if user is None else f", which {user} uses,"
            raise DatasetError(f"{name}{used_by} is not one of ROS 2 Jazzy's standard messages and no definition "
                               "of it is installed (share/<package>/msg/<Type>.msg under AMENT_PREFIX_PATH or "
                               "this Python's prefix)")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise DatasetError(f"{path}: cannot read the definition of {name} ({exc})") from None
        types = parse_definition(name, text, "ros2idl" if path.suffix == ".idl" else "ros2msg")
        if name not in types:
            raise DatasetError(f"{path}: does not define {name}")
        found.update(types)
        pending += [(used, owner) for owner, (_, fields) in types.items() for _, field_type in fields
                    for used in _used_types(field_type)]
    return found


def _has_storage(path: Path) -> bool:
    return path.is_dir() and (any(path.glob("*.mcap")) or any(path.glob("*.db3")))


def _recover_hint(path: Path, cause: str) -> str:
    """`` (CAUSE: `pgnn-ffw recover PATH` writes …)``: the command that gets a bag's whole messages back."""
    return (f" ({cause}: `pgnn-ffw recover {path}` writes its whole messages into a new bag, "
            f"{recovered_path(path)})" if _has_storage(path) else "")


def _failure(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):  # what a length field that damage made huge gives
        return "MemoryError: a length in the file is beyond this machine's memory, so the file is damaged"
    return f"{type(exc).__name__}: {exc}"


def _open_reader(path: Path, *, hint: bool = True):
    """A rosbags reader of the bag ``path``, opened; ``hint``: a refusal names ``pgnn-ffw recover`` where it helps."""
    from rosbags.rosbag2 import Reader

    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise DatasetError(f"{path}: no metadata.yaml, so not a complete rosbag2 bag" + _recover_hint(
            path, "a recorder that was killed before closing the bag leaves this"))
    # The reader opens its files blocking: a FIFO among them would wait for a writer for ever.
    odd = sorted(p.name for p in path.iterdir() if not p.is_dir() and not p.is_file()) if path.is_dir() else []
    if odd:
        raise DatasetError(f"{path}: {odd[0]} is not a regular file (a FIFO, a device, a socket or a broken "
                           "link), so the directory is not a rosbag2 bag")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise DatasetError(f"{path}: cannot read as rosbag2 ({_failure(exc)})"
                           + (_recover_hint(path, _DAMAGED_AFTER) if hint else "")) from None
    # rosbags finds an MCAP file's chunks by its summary's index and checks only their CRCs
    for file in sorted(path.glob("*.mcap")) if path.is_dir() else []:
        misindexed = _McapWalk(file).misindexed_chunk()
        if misindexed:
            reader.close()
            raise DatasetError(f"{path}: cannot read as rosbag2 ({misindexed})"
                               + (_recover_hint(path, _DAMAGED_AFTER) if hint else ""))
    return reader


#: When a closed bag does not read: what may have happened to it, before the command that helps.
_DAMAGED_AFTER = "if its files were cut short or damaged after it was written"


def _decode(raw, msgtype: str, where: str):
    try:
        return _typestore().deserialize_cdr(raw, msgtype)
    except Exception as exc:  # a corrupt payload: SerdeError, struct.error, IndexError, ...
        raise DatasetError(f"{where}: cannot decode the {msgtype} message ({type(exc).__name__})") from None


#: What a bag's reader may give as a message's serialized bytes, and as its bag time [ns].
_SERIALIZED = (bytes, bytearray, memoryview)
_BAG_TIME = (int, np.integer)


def _messages(reader, connections, path: Path, *, hint: bool = True):
    """The reader's ``(connection, bag time, bytes)``; a damaged bag is a DatasetError.

    ``hint``: as for :func:`_open_reader`.
    """
    try:
        for k, message in enumerate(reader.messages(connections=connections)):
            # A damaged sqlite3 row can hold NULL, text or a number where the bytes and the bag time belong.
            if not isinstance(message[2], _SERIALIZED) or not isinstance(message[1], _BAG_TIME):
                raise DatasetError(f"{path}: the bag is damaged: message {k} on {message[0].topic!r} has "
                                   f"{type(message[2]).__name__} for its data and {message[1]!r} for its bag time "
                                   "(a message is serialized bytes at an integer time)"
                                   + (_recover_hint(path, "to read the messages that are whole") if hint else ""))
            yield message
    except DatasetError:
        raise
    except Exception as exc:
        raise DatasetError(f"{path}: the bag is damaged ({_failure(exc)})"
                           + (_recover_hint(path, "to read the messages that are whole") if hint else "")) from None


def read_failure(path: "str | Path") -> str | None:
    """Why the closed bag ``path`` does not read whole, or ``None`` if every message of it reads.

    What :func:`~pgnn_ffw_ros.core.data.recover_bag` asks before it walks the
    storage files of a bag that has its ``metadata.yaml``.
    """
    path = Path(path)
    try:
        reader = _open_reader(path, hint=False)
        try:
            for _ in _messages(reader, reader.connections, path, hint=False):
                pass
        finally:
            reader.close()
    except DatasetError as exc:
        return str(exc)
    return None


def _topics(reader) -> dict[str, list]:
    out: dict[str, list] = {}
    for c in reader.connections:
        out.setdefault(c.topic.lstrip("/"), []).append(c)
    return out


def read_bag_dataset(path: Path, options: DatasetOptions | None = None) -> Dataset:
    """Read a bag in either layout (see the module docstring)."""
    options = options or DatasetOptions()
    reader = _open_reader(path)
    try:
        topics = _topics(reader)
        wanted = options.topic.lstrip("/")
        listing = ", ".join(f"{t} ({c[0].msgtype})" for t, c in sorted(topics.items())) or "none"
        if wanted in topics:
            return _read_recording(reader, path, topics[wanted], options)
        if _REFERENCE in topics and _INPUT in topics:
            return _read_pairs(reader, path, topics[_REFERENCE] + topics[_INPUT])
        raise DatasetError(f"{path}: holds neither a JointState recording on {wanted!r} nor JointTrajectory pairs "
                           f"on {_REFERENCE!r} and {_INPUT!r}; its topics: {listing}")
    finally:
        reader.close()


# --------------------------------------------------------------- recording

def _joint_index(names, joint: str | None, where: str) -> int:
    """The index of ``joint`` in a message's names that hold it, or of the one joint a message names."""
    names = list(names)
    if joint is not None:
        return names.index(joint)
    if len(names) != 1:
        raise DatasetError(f"{where}: the messages name {len(names)} joints {names[:8]}; choose one with --joint "
                           "(parameter dataset_joint)")
    return 0


#: Messages read and matched against the learnt layouts at a time: a block of a 1 kHz recording's messages
#: stays in a few MB.
_BLOCK_MESSAGES = 1 << 16
#: Layouts learnt per recording, at most (each a size of message; a topic of many publishers has a few).
_MAX_LAYOUTS = 8


class _Columns:
    """Named columns appended a message or a run of messages at a time, in order; numpy arrays at the end.

    Single messages (those decoded one by one) gather in lists until a run or the end comes, so that a
    recording of no learnt layout keeps a few Python numbers a message, not an array per column.
    """

    def __init__(self, **dtypes):
        self._dtypes = dtypes
        self._chunks: dict[str, list[np.ndarray]] = {name: [] for name in dtypes}
        self._single: dict[str, list] = {name: [] for name in dtypes}
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def extend(self, **arrays) -> None:
        n = len(arrays["k"])
        if n == 1:
            for name in self._dtypes:
                self._single[name].append(arrays[name][0])
        else:
            self._flush()
            for name, dtype in self._dtypes.items():
                self._chunks[name].append(np.asarray(arrays[name], dtype=dtype))
        self._size += n

    def _flush(self) -> None:
        if self._single["k"]:
            for name, dtype in self._dtypes.items():
                self._chunks[name].append(np.array(self._single[name], dtype=dtype))
                self._single[name] = []

    def arrays(self) -> dict[str, np.ndarray]:
        self._flush()
        return {name: np.concatenate(chunks) for name, chunks in self._chunks.items()}


def _learn_sizes(raws, sizes: np.ndarray, layouts: dict) -> None:
    """Learn a layout for each size of message in ``raws`` (``sizes``) that has none yet, from its first message.

    Every size is tried before the block is matched, so that a first message of another publisher's does
    not leave the driver's messages after it to be decoded one by one.  A size whose message has no layout
    (another byte order) is kept as ``None``, so that it is tried once.
    """
    unique, first = np.unique(sizes, return_index=True)
    for size, i in zip(unique.tolist(), first.tolist()):
        if size in layouts or len(layouts) >= _MAX_LAYOUTS:
            continue
        try:
            msg = _typestore().deserialize_cdr(raws[i], JOINT_STATE)
        except Exception:  # a bad message: its own decoding, in message order, says so
            continue
        layouts[size] = learn_layout(raws[i], msg)


def _read_recording(reader, path: Path, connections, options: DatasetOptions) -> Dataset:
    for c in connections:
        if c.msgtype != JOINT_STATE:
            raise DatasetError(f"{path}: topic {c.topic!r} has type {c.msgtype}, expected {JOINT_STATE}")
    topic = connections[0].topic
    joint_name, first_where = options.joint, None
    # Several publishers may share the topic (an arm's broadcaster and a gripper's driver on joint_states):
    # with --joint, the messages that do not name it belong to another publisher and are left out, counted.
    skipped, skipped_names = 0, []
    misshapen: dict[str, tuple[int, int]] = {}  # per field, the first (values, names) of an array of another length
    # Per kept sample: its message index and bag time (to name a message without keeping its text), its stamp,
    # whether it was stamped, the joint's values, and whether the message lacked a position or an effort.
    columns = _Columns(k=np.int64, t_log=np.int64, stamp=np.int64, stamped=np.bool_, pos=np.float64,
                       vel=np.float64, eff=np.float64, lacks_position=np.bool_, lacks_effort=np.bool_)
    layouts: dict[int, JointStateLayout | None] = {}  # the messages' layouts learnt so far, by size
    # Messages that do not decode (damaged on disk: a bag without checksums): left out, their samples missing.
    undecodable, first_undecodable = 0, None

    def where_of(k: int, t_log: int) -> str:
        return f"{path}: topic {topic!r}, message {k} (bag time {t_log * 1e-9:.6f} s)"

    def add(k0: int, names, counts: dict, stamps: np.ndarray, t_logs: np.ndarray, values: dict) -> None:
        """Messages k0, k0 + 1, … that share their names and counts: what each of them adds, at once."""
        nonlocal skipped, joint_name, first_where
        if options.joint is not None and options.joint not in names:
            skipped += stamps.size
            if len(skipped_names) < 3 and list(names) not in skipped_names:
                skipped_names.append(list(names)[:8])
            return
        where = where_of(k0, int(t_logs[0]))
        j = _joint_index(names, options.joint, where)
        if joint_name is not None and names[j] != joint_name:  # one name each, but not the same one
            raise DatasetError(f"{where}: names joint {names[j]!r}, but {first_where} names {joint_name!r}; "
                               "choose one with --joint (parameter dataset_joint)")
        joint_name, first_where = names[j], first_where or f"message {k0}"
        # A message without the joint's position or effort is a missing sample, as a sensor's NaN is:
        # filled or split where the recording is cut (segment_recording), and counted.  So is an array
        # without one value per name, which JointState does not allow: whose value is whose is not known.
        n, out = len(names), {}
        for field_name, key in (("position", "pos"), ("velocity", "vel"), ("effort", "eff")):
            usable = counts[field_name] == n
            out[key] = values[field_name][:, j] if usable else np.full(stamps.size, np.nan)
            if field_name != "velocity":
                out[f"lacks_{field_name}"] = np.full(stamps.size, not usable)
                if counts[field_name] and not usable:
                    misshapen.setdefault(field_name, (counts[field_name], n))
        columns.extend(k=np.arange(k0, k0 + stamps.size), t_log=t_logs, stamped=stamps > 0,
                       stamp=np.where(stamps > 0, stamps, t_logs),  # an unstamped message: its bag time
                       **out)

    messages = enumerate(_messages(reader, connections, path))
    while block := list(itertools.islice(messages, _BLOCK_MESSAGES)):
        raws = [raw for _, (_, _, raw) in block]
        t_logs = np.fromiter((t for _, (_, t, _) in block), dtype=np.int64, count=len(block))
        sizes = message_sizes(raws)
        _learn_sizes(raws, sizes, layouts)
        which, rows = match_layout(raws, layouts, sizes=sizes)
        at_row = {size: np.searchsorted(idx, np.arange(len(raws))) for size, (idx, _) in rows.items()}
        # Runs of messages of one layout (or of none) keep the order in which the first of anything is named.
        cuts = np.flatnonzero(np.diff(which)) + 1
        for lo, hi in zip([0, *cuts.tolist()], [*cuts.tolist(), len(raws)]):
            k0, size = block[lo][0], int(which[lo])
            if size < 0:
                for i in range(lo, hi):
                    k, t_log = block[i][0], int(t_logs[i])
                    try:
                        msg = _decode(raws[i], JOINT_STATE, where_of(k, t_log))
                    except DatasetError as exc:
                        undecodable, first_undecodable = undecodable + 1, first_undecodable or exc
                        continue
                    fields = {f: np.asarray(getattr(msg, f), dtype=np.float64)[None, :] for f in FIELDS}
                    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                    add(k, list(msg.name), {f: v.shape[1] for f, v in fields.items()}, np.array([stamp]),
                        t_logs[i:i + 1], fields)
                continue
            layout, (_, block_rows) = layouts[size], rows[size]
            stamps, values = layout.columns(block_rows[at_row[size][lo]:at_row[size][hi - 1] + 1])
            add(k0, layout.name, layout.counts, stamps, t_logs[lo:hi], values)
    if not len(columns) and first_undecodable:
        raise first_undecodable  # no message decodes: the type is not what the bag says, not a damaged message
    if not len(columns) and skipped:
        raise DatasetError(f"{path}: no message on {topic!r} names joint {options.joint!r}; its {skipped} messages "
                           f"name {skipped_names}")
    if not len(columns):
        raise DatasetError(f"{path}: topic {topic!r} holds no messages")
    c = columns.arrays()
    # Among stamped messages, one stamped 0 (a simulation's before its clock ran) has no time on their clock:
    # its bag time is another clock's, and would put it decades away.
    keep = c["stamped"].copy()
    unstamped = int(np.count_nonzero(~keep))
    if not unstamped or not keep.any():
        keep[:] = True
    ks, ts = c["k"][keep], c["t_log"][keep]
    i = int(np.argmin(c["stamped"]))  # the first message stamped 0
    first_unstamped = where_of(int(c["k"][i]), int(c["t_log"][i])) if unstamped else ""
    stamps_a, pos_a, vel_a, eff_a = (c[key][keep] for key in ("stamp", "pos", "vel", "eff"))
    lacking = {f: c[f"lacks_{f}"][keep] for f in ("position", "effort")}
    first_lacking = {f: where_of(int(ks[i]), int(ts[i])) for f, lack in lacking.items() if lack.any()
                     for i in [int(np.argmax(lack))]}
    lacking = {f: int(np.count_nonzero(lack)) for f, lack in lacking.items() if lack.any()}

    def why(field_name: str) -> str:
        return (" (joint_state_broadcaster publishes effort only for hardware that exports an effort state "
                "interface)" if field_name == "effort" else "")

    for field_name, n in lacking.items():
        if n == stamps_a.size and field_name in misshapen:
            values, names = misshapen[field_name]
            raise DatasetError(f"{first_lacking[field_name]}: no message gives joint {joint_name!r} a usable "
                               f"{field_name}: the first holds {values} value(s) for {names} names, and JointState "
                               "needs one per name (or none)")
        if n == stamps_a.size:
            raise DatasetError(f"{first_lacking[field_name]}: joint {joint_name!r} has no {field_name}, nor in any "
                               f"message after it; a recording for training needs position and "
                               f"effort{why(field_name)}")
    for field_name, values in (("position", pos_a), ("effort", eff_a)):
        if not np.isfinite(values).any():  # a driver that fills the field with NaN: as good as none
            raise DatasetError(f"{path}: joint {joint_name!r} on {topic!r}: the {field_name} is NaN or inf in every "
                               f"one of its {values.size} messages; a recording for training needs position and "
                               f"effort{why(field_name)}")
    name = f"{path}: joint {joint_name!r} on {topic!r}"
    seg = segment_recording(stamps_a, pos_a, eff_a, vel_a, options=options, name=name)
    trajs, named = [], set()
    for s in seg.segments:
        start = (s.start_ns - stamps_a[0]) * 1e-9
        t = start + np.arange(s.position.size) / seg.sample_rate
        tid = f"{joint_name}@{start:.3f}s"
        # After a clock set back, a later move can start at an earlier move's time: the id must still be its own.
        tid = next(f"{tid}#{n}" for n in itertools.count(2) if f"{tid}#{n}" not in named) if tid in named else tid
        named.add(tid)
        trajs.append(Trajectory(tid, t, s.position, s.effort))
    ds = assemble(trajs, source=str(path), row_of=None, need_input=True)
    notes = ([f"left out {skipped} message(s) on {topic!r} that do not name joint {joint_name!r} (another "
              f"publisher's: they name {skipped_names})"] if skipped else [])
    notes += [f"{n} message(s) carry no {field_name} for joint {joint_name!r} (the first: "
              f"{first_lacking[field_name]}): missing samples" for field_name, n in lacking.items()]
    if unstamped and unstamped < c["stamped"].size:
        notes.append(f"left out {unstamped} message(s) stamped 0 among stamped ones (the first: {first_unstamped}): "
                     "a simulation's before its clock ran, with no time on the others' clock")
    elif unstamped:
        notes.append("no message is stamped (header.stamp 0): their bag times are taken, which carry the "
                     "recorder's delivery jitter")
    notes += list(seg.notes)
    warnings = list(seg.warnings)
    if undecodable:
        warnings.insert(0, f"left out {undecodable} message(s) on {topic!r} that do not decode (the first: "
                           f"{first_undecodable}): the bag is damaged, and the samples they held are missing")
    ds.preprocessing.update(layout="recording", topic=topic, joint=joint_name, notes=notes,
                            **({"warnings": warnings} if warnings else {}),
                            sample_rate_from_stamps=seg.sample_rate, messages_left_out=skipped)
    return ds


# ------------------------------------------------------------------- pairs

def _decoded_pair_message(raw, where: str) -> DecodedTrajectory:
    """A pairs-layout JointTrajectory as arrays: numpy's codec, or rosbags' objects in another encoding."""
    try:
        try:
            return decode_joint_trajectory(raw)
        except UnsupportedEncoding:
            return decoded_from_message(_decode(raw, TRAJECTORY, where))
    except CodecError as exc:
        raise DatasetError(f"{where}: {exc}") from None


def _single_values(d: DecodedTrajectory, field_name: str, name: str) -> np.ndarray:
    values = getattr(d, field_name)
    if d.sec.size and values.shape[1] != 1:
        raise DatasetError(f"{name}: point 0 has {values.shape[1]} {field_name}, expected 1 (one joint)")
    return values.reshape(d.sec.size)


def _read_pairs(reader, path: Path, connections) -> Dataset:
    for c in connections:
        if c.msgtype != TRAJECTORY:
            raise DatasetError(f"{path}: topic {c.topic!r} has type {c.msgtype}, expected {TRAJECTORY} "
                               "(the reference/input layout)")
    found: dict[str, dict[int, DecodedTrajectory]] = {_REFERENCE: {}, _INPUT: {}}
    for k, (conn, t_log, raw) in enumerate(_messages(reader, connections, path)):
        topic = conn.topic.lstrip("/")
        msg = _decoded_pair_message(raw, f"{path}: topic {conn.topic!r}, message {k}")
        key = msg.stamp_sec * 1_000_000_000 + msg.stamp_nanosec
        if key in found[topic]:
            raise DatasetError(f"{path}: two messages on {conn.topic!r} share header.stamp {key} ns")
        found[topic][key] = msg
    refs, inputs = found[_REFERENCE], found[_INPUT]
    if not refs:
        raise DatasetError(f"{path}: no JointTrajectory messages on topic {_REFERENCE!r}")
    # A message whose partner is missing (a bag cut short, or recovered, ends so) is left out and warned of;
    # only a bag in which no trajectory has both is refused.
    unpaired = [f"trajectory {refs[key].frame_id or str(j)!r} (stamp {key} ns): no message on {_INPUT!r} with "
                "the same header.stamp" for j, key in enumerate(sorted(refs)) if key not in inputs]
    extra = sorted(set(inputs) - set(refs))
    unpaired += [f"the input message with header.stamp {key} ns: no reference" for key in extra]
    if len(unpaired) == len(refs) + len(extra):
        raise DatasetError(f"{path}: {unpaired[0]}, and no trajectory has both a reference and an input")
    trajs = []
    for j, key in enumerate(sorted(refs)):
        ref = refs[key]
        tid = ref.frame_id or str(j)
        name = f"{path}: trajectory {tid!r} (stamp {key} ns)"
        if key not in inputs:
            continue
        inp = inputs[key]
        if inp.sec.size != ref.sec.size:
            raise DatasetError(f"{name}: {ref.sec.size} reference points but {inp.sec.size} input points")
        t = ref.time_from_start
        off = np.flatnonzero(np.abs(inp.time_from_start - t) > 1e-9)
        if off.size:
            raise DatasetError(f"{name}: point {int(off[0])} has a different time_from_start in 'input'")
        trajs.append(Trajectory(tid, t, _single_values(ref, "positions", name), _single_values(inp, "effort", name)))
    ds = assemble(trajs, source=str(path), row_of=None, need_input=True, resolution=2e-9)
    ds.preprocessing["layout"] = "pairs"
    if unpaired:
        ds.preprocessing["warnings"] = [f"left out {len(unpaired)} message(s) whose partner is missing (the first: "
                                        f"{unpaired[0]}): a bag cut short or recovered ends so; the trajectories "
                                        "they held are not in the dataset"]
    return ds


# ----------------------------------------------------------------- writing

class BagWriter:
    """A new rosbag2 bag that takes serialized (CDR) messages as they come; :meth:`close` finishes it.

    Until :meth:`close` has run, the bag has no ``metadata.yaml`` and this
    package's reader refuses it with that reason.  :meth:`sync` makes what was
    written so far durable, so that a writer killed before :meth:`close` leaves
    it for :func:`~pgnn_ffw_ros.core.data.recover_bag`.
    """

    def __init__(self, path: "str | Path", *, storage: str = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if storage not in STORAGES:
            raise DatasetError(f"unknown bag storage {storage!r}; choose from {list(STORAGES)}")
        if self.path.exists():
            raise DatasetError(f"{self.path}: exists already; a bag is always written new")
        if not self.path.parent.is_dir():
            raise DatasetError(missing_directory(self.path))
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except Exception as exc:
            raise DatasetError(f"{self.path}: cannot create the bag ({exc})") from None
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.closed = False
        self._reread: int | None = None  # a read-only descriptor of the MCAP file, to check a chunk's header
        self._checksum_chunks()

    def add_topic(self, topic: str, msgtype: str, *, definitions: dict | None = None) -> None:
        """Register ``topic`` of ``msgtype``.

        ``definitions`` (:func:`parse_definition`) declare a type that is not
        one of ROS 2 Jazzy's standard messages, and the types it uses.
        """
        store = _typestore()
        if not known_type(msgtype):
            if not definitions or msgtype not in definitions:
                raise DatasetError(f"{topic}: type {msgtype} is not one of ROS 2 Jazzy's standard messages and "
                                   "no definition of it is given, so it cannot go into the bag")
            store = self._own_store
            try:
                store.register({k: v for k, v in definitions.items() if k not in store.types})
                store.generate_msgdef(msgtype, ros_version=2)
            except Exception as exc:  # a definition that uses a type it does not declare, or declares one twice
                raise DatasetError(f"{topic}: the definition of {msgtype} is not complete ({exc})") from None
        self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=store)
        self.counts[topic] = 0

    @functools.cached_property
    def _own_store(self):
        """A type store of this bag's own: the standard messages and the definitions given to :meth:`add_topic`."""
        from rosbags.typesys import Stores, get_typestore

        return get_typestore(Stores.ROS2_JAZZY)

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], int(stamp_ns), data)
        self.counts[topic] += 1

    def sync(self) -> bool:
        """Put every message written so far on disk; ``False`` if this version of rosbags gives no way to.

        MCAP: the pending chunk (rosbags gathers up to 1 MB in memory) is
        closed and the file flushed and fsynced.  sqlite3: the transaction
        (rosbags keeps one open until :meth:`close`) is committed.  A sync
        costs a chunk's index or a commit, so a recorder calls it about once a second.
        """
        storage = getattr(self._writer, "storage", None)
        if self.closed or storage is None:
            return False
        conn = getattr(storage, "conn", None)
        if conn is not None and hasattr(conn, "commit"):
            conn.commit()
            return True
        chunk, bio = getattr(storage, "chunk", None), getattr(storage, "bio", None)
        if not (hasattr(storage, "close_chunk") and hasattr(chunk, "msgs") and hasattr(bio, "flush")):
            return False
        if chunk.msgs:  # a chunk of schemas and channels alone stays pending: its messages will follow it
            storage.close_chunk()
        bio.flush()
        os.fsync(bio.fileno())
        return True

    def _checksum_chunks(self) -> None:
        """Give each MCAP chunk the CRC-32 of its records, which rosbags leaves at 0 ("not computed").

        With it a reader, and :func:`~pgnn_ffw_ros.core.data.recover_bag`, tell a
        chunk whose bytes changed after it was written (a bad disk, a copy cut
        or mangled) from a whole one; without it a changed payload byte is a
        changed sample, read as if it were measured.  The field is written in
        place after rosbags has written the chunk, and only where the header
        read back is the one expected, so that another layout of rosbags'
        writer leaves the field at 0.
        """
        storage = getattr(self._writer, "storage", None)
        close_chunk = getattr(storage, "close_chunk", None)
        bio, chunk = getattr(storage, "bio", None), getattr(storage, "chunk", None)
        if close_chunk is None or not all(hasattr(bio, a) for a in ("seek", "tell", "flush", "name")) \
                or not hasattr(getattr(chunk, "bio", None), "getbuffer"):
            return

        def close_chunk_with_crc() -> None:
            with storage.chunk.bio.getbuffer() as records:
                size, crc = len(records), zlib.crc32(records)
            start = bio.tell()
            close_chunk()
            end = bio.tell()
            bio.flush()
            if self._reread is None:
                self._reread = os.open(bio.name, os.O_RDONLY)
            head = os.pread(self._reread, _CHUNK_HEAD.size, start)
            if len(head) < _CHUNK_HEAD.size:
                return
            op, _, _, _, records_size, written_crc = _CHUNK_HEAD.unpack(head)
            if op == _OP_CHUNK and records_size == size and written_crc == 0:
                bio.seek(start + _CHUNK_HEAD.size - 4)
                bio.write(crc.to_bytes(4, "little"))
                bio.seek(end)

        storage.close_chunk = close_chunk_with_crc

    def _forget_reread(self) -> None:
        if self._reread is not None:
            os.close(self._reread)
            self._reread = None

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self._writer.close()
            finally:
                self._forget_reread()

    def abort(self) -> None:
        """Give the bag up: close it unfinished and remove its directory."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.abort()
            finally:
                self._forget_reread()
                shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _pair_message(stamp_ns: int, frame_id: str, t: np.ndarray, values: np.ndarray, field_name: str) -> bytes:
    """One trajectory's JointTrajectory of the pairs layout, serialized: one point per sample, one joint."""
    n = t.size
    total = np.rint((t - t[0]) * 1e9).astype(np.int64) if n else np.empty(0, dtype=np.int64)
    arrays = {name: np.empty((n, 0)) for name in TRAJECTORY_FIELDS}
    arrays[field_name] = np.asarray(values, dtype=np.float64).reshape(n, 1)
    return encode_joint_trajectory(stamp_sec=stamp_ns // 1_000_000_000, stamp_nanosec=stamp_ns % 1_000_000_000,
                                   frame_id=frame_id, joint_names=["joint"], sec=total // 1_000_000_000,
                                   nanosec=total % 1_000_000_000, **arrays)


def write_pairs_bag(dataset: Dataset, path: Path, storage: str) -> None:
    """Write ``dataset`` in the pairs layout as a new bag."""
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic(_REFERENCE, TRAJECTORY)
        bag.add_topic(_INPUT, TRAJECTORY)
        for j, tr in enumerate(dataset.trajectories):
            stamp = (j + 1) * 1_000_000_000  # one second apart, so stamps are unique and ordered
            for topic, values, field_name in ((_REFERENCE, tr.r, "positions"), (_INPUT, tr.f, "effort")):
                bag.write(topic, stamp, _pair_message(stamp, tr.trajectory_id, tr.t, values, field_name))


def write_recording_bag(path: Path, stamps_ns, names, position, velocity, effort, *, topic: str = "joint_states",
                        storage: str = "mcap", bag_times_ns=None) -> None:
    """Write a JointState recording (samples × joints arrays) as a new bag, one message per sample.

    ``bag_times_ns``: when each message was logged (default: its stamp), as a
    recorder on another clock than the stamps' logs them.
    """
    ts = _typestore()
    T = ts.types
    Time, Header, Msg = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[JOINT_STATE]
    arrays = [np.atleast_2d(np.asarray(a, dtype=np.float64).T).T if a is not None else None
              for a in (position, velocity, effort)]
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic(topic, JOINT_STATE)
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        logged = stamps if bag_times_ns is None else np.asarray(bag_times_ns, dtype=np.int64)
        for k, (stamp, t_log) in enumerate(zip(stamps.tolist(), logged.tolist())):
            header = Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id="")
            row = [a[k] if a is not None else np.empty(0) for a in arrays]
            msg = Msg(header=header, name=list(names), position=row[0], velocity=row[1], effort=row[2])
            bag.write(topic, t_log, ts.serialize_cdr(msg, JOINT_STATE))
