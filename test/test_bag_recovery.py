# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A bag that was never closed: what a killed writer made durable is recovered, exactly, into a new bag."""

import hashlib
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

from pgnn_ffw_ros.cli import main as cli_main
from pgnn_ffw_ros.core.data import BagWriter, read_dataset, recover_bag, recovered_path
from pgnn_ffw_ros.core.data.bag_format import JOINT_STATE, _typestore
from pgnn_ffw_ros.core.errors import DatasetError

#: A writer killed without closing its bag (os._exit: no close, no flush of Python's buffers), after a sync
#: at message SYNCED of TOTAL: what SIGKILL leaves.
KILLED_WRITER = """
import os, sys
from pgnn_ffw_ros.core.data import BagWriter
path, storage, synced, total = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
sys.path.insert(0, sys.argv[5])
from test_bag_recovery import joint_state
bag = BagWriter(path, storage=storage)
bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
for k in range(total):
    bag.write("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k))
    if k + 1 == synced:
        assert bag.sync()
os._exit(0)
"""


def joint_state(k: int) -> bytes:
    """The ``k``-th message of a 1 kHz JointState recording, serialized."""
    ts = _typestore()
    T = ts.types
    stamp = T["builtin_interfaces/msg/Time"](sec=1 + k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg = T[JOINT_STATE](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=["joint"],
                         position=np.array([np.sin(k / 100)]), velocity=np.array([0.0]),
                         effort=np.array([np.cos(k / 50)]))
    return bytes(ts.serialize_cdr(msg, JOINT_STATE))


def _killed_bag(tmp_path: Path, storage: str, synced: int, total: int) -> Path:
    path = tmp_path / "bag"
    subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path), storage, str(synced), str(total),
                    str(Path(__file__).parent)], check=True, timeout=60)
    assert not (path / "metadata.yaml").exists()
    return path


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with Reader(bag) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _digest(directory: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir())}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_killed_writer_leaves_exactly_what_it_synced_and_the_old_bag_is_untouched(tmp_path, storage):
    bag = _killed_bag(tmp_path, storage, synced=2000, total=2600)
    with pytest.raises(DatasetError, match=rf"killed before closing the bag.*pgnn-ffw recover {bag}.*"
                                           rf"{recovered_path(bag)}"):
        read_dataset(bag)
    before = _digest(bag)
    recovery = recover_bag(bag, tmp_path / "new")
    assert recovery.counts == {"joint_states": 2000} and not recovery.skipped
    expected = [("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(2000)]
    assert _messages(tmp_path / "new") == expected  # every synced message, its bag time, byte for byte
    assert _digest(bag) == before
    assert read_dataset(tmp_path / "new").preprocessing["layout"] == "recording"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_writer_killed_before_its_first_sync_leaves_nothing_to_recover_and_says_so(tmp_path, storage):
    # MCAP: not even the header left Python's buffer; sqlite3: SQLite discards the open transaction.
    bag = _killed_bag(tmp_path, storage, synced=0, total=300)
    with pytest.raises(DatasetError, match="holds no whole message to recover: its writer stopped before"):
        recover_bag(bag, tmp_path / "new")
    assert not (tmp_path / "new").exists()


def _closed_mcap(tmp_path: Path, n: int) -> Path:
    """A closed MCAP bag of ``n`` messages in chunks of 100 (a sync after each 100)."""
    path = tmp_path / "closed"
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(n):
            bag.write("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k))
            if (k + 1) % 100 == 0:
                bag.sync()
    return path


def test_an_mcap_file_cut_anywhere_gives_the_whole_chunks_before_the_cut(tmp_path):
    """A torn write: each cut recovers a prefix of the messages, which grows with the cut, and names the bytes lost."""
    closed = _closed_mcap(tmp_path, 1000)
    data = (closed / "closed.mcap").read_bytes()
    expected = [joint_state(k) for k in range(1000)]
    data_end = data.rindex(b"\x0f" + (4).to_bytes(8, "little")) + 13  # the DataEnd record: opcode, length, CRC
    rng = np.random.default_rng(0)
    cuts = sorted({9, 20, data_end - 1, data_end, len(data) - 1, len(data) // 2,
                   *rng.integers(9, len(data), 40).tolist()})
    counts = []
    for j, cut in enumerate(cuts):
        torn = tmp_path / f"torn{j}"
        torn.mkdir()
        (torn / "torn.mcap").write_bytes(data[:cut])
        try:
            recovery = recover_bag(torn, tmp_path / f"new{j}")
        except DatasetError as exc:  # cut inside the first chunk
            assert "holds no whole message" in str(exc) and not (tmp_path / f"new{j}").exists(), cut
            counts.append(0)
            continue
        got = [raw for _, _, raw in _messages(tmp_path / f"new{j}")]
        assert got and got == expected[:len(got)], cut
        # bytes lost: those after the last whole record, unless the cut fell in the summary after the data
        assert (0 < recovery.lost_bytes <= cut) if cut < data_end else recovery.lost_bytes == 0, cut
        counts.append(len(got))
    assert counts == sorted(counts) and counts[0] == 0 and counts[-1] >= 900 and counts[len(counts) // 2] > 0


def test_a_whole_mcap_file_without_its_metadata_loses_nothing(tmp_path):
    closed = _closed_mcap(tmp_path, 250)
    (closed / "metadata.yaml").unlink()
    recovery = recover_bag(closed, tmp_path / "new")
    assert recovery.counts == {"joint_states": 250} and recovery.lost_bytes == 0
    assert "lost" not in recovery.summary()


def test_zstd_chunks_are_recovered(tmp_path):
    closed = tmp_path / "closed"
    writer = Writer(closed, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conn = writer.add_connection("joint_states", JOINT_STATE, typestore=_typestore())
    for k in range(500):
        writer.write(conn, 1_000_000_000 + k * 1_000_000, joint_state(k))
    writer.close()
    torn = tmp_path / "torn"
    torn.mkdir()
    data = (closed / "closed.mcap").read_bytes()
    assert b"zstd" in data[:400]
    (torn / "torn.mcap").write_bytes(data[:len(data) - 50])  # the summary and footer cut off
    recovery = recover_bag(torn, tmp_path / "new")
    assert recovery.counts == {"joint_states": 500}
    assert [raw for _, _, raw in _messages(tmp_path / "new")] == [joint_state(k) for k in range(500)]


def _chunk_records(data: bytes, at: int) -> bytes:
    """The records of the uncompressed chunk whose record starts at byte ``at`` of an MCAP file."""
    n = int.from_bytes(data[at + 37:at + 41], "little")  # the compression's name, '' here
    size = int.from_bytes(data[at + 41 + n:at + 49 + n], "little")
    return data[at + 49 + n:at + 49 + n + size]


def _record(op: int, body: bytes) -> bytes:
    return bytes([op]) + len(body).to_bytes(8, "little") + body


def _text(s: str) -> bytes:
    return len(s.encode()).to_bytes(4, "little") + s.encode()


def _definitions() -> bytes:
    """The schema and channel records of ``/joint_states`` (ids 1)."""
    msgdef, _ = _typestore().generate_msgdef(JOINT_STATE, ros_version=2)
    return (_record(0x03, (1).to_bytes(2, "little") + _text(JOINT_STATE) + _text("ros2msg") + _text(msgdef))
            + _record(0x04, (1).to_bytes(2, "little") + (1).to_bytes(2, "little") + _text("/joint_states")
                      + _text("cdr") + (0).to_bytes(4, "little")))


def _lz4_chunk(ks, *, definitions: bool = False, bad_crc: bool = False) -> bytes:
    """A chunk record of the messages ``ks`` (log time 1 s + k ms), lz4 and with its CRC (made wrong if asked)."""
    import lz4.frame

    records = _definitions() if definitions else b""
    for k in ks:
        t = (1_000_000_000 + k * 1_000_000).to_bytes(8, "little")
        records += _record(0x05, (1).to_bytes(2, "little") + k.to_bytes(4, "little") + t + t + joint_state(k))
    packed = lz4.frame.compress(records)
    start, end = (1_000_000_000 + k * 1_000_000 for k in (ks[0], ks[-1]))
    chunk = start.to_bytes(8, "little") + end.to_bytes(8, "little") + len(records).to_bytes(8, "little")
    chunk += (zlib.crc32(records) ^ bad_crc).to_bytes(4, "little") + _text("lz4")
    return _record(0x06, chunk + len(packed).to_bytes(8, "little") + packed)


def _lz4_mcap(*chunks: bytes) -> bytes:
    """An MCAP file as another writer makes it: the given chunks, then the data's end, no footer."""
    header = _record(0x01, _text("ros2") + _text("another writer"))
    return b"\x89MCAP0\r\n" + header + b"".join(chunks) + _record(0x0F, bytes(4))


def _bag_of(tmp_path: Path, name: str, data: bytes) -> Path:
    (tmp_path / name).mkdir()
    (tmp_path / name / f"{name}.mcap").write_bytes(data)
    return tmp_path / name


def test_lz4_chunks_with_a_crc_are_recovered(tmp_path):
    recovery = recover_bag(_bag_of(tmp_path, "good", _lz4_mcap(_lz4_chunk(range(50), definitions=True))),
                           tmp_path / "new")
    assert recovery.counts == {"/joint_states": 50} and recovery.lost_bytes == 0 and recovery.damaged == []
    assert [raw for _, _, raw in _messages(tmp_path / "new")] == [joint_state(k) for k in range(50)]


def test_a_chunk_that_fails_its_crc_is_left_out_named_and_the_chunks_around_it_recovered(tmp_path, capsys):
    chunks = [_lz4_chunk(range(0, 40), definitions=True), _lz4_chunk(range(40, 80), bad_crc=True),
              _lz4_chunk(range(80, 120))]
    data = _lz4_mcap(*chunks)
    bag = _bag_of(tmp_path, "bad", data)
    recovery = recover_bag(bag, tmp_path / "new")
    assert recovery.counts == {"/joint_states": 80} and recovery.lost_bytes == 0
    assert [raw for _, _, raw in _messages(tmp_path / "new")] == [joint_state(k) for k in [*range(40), *range(80, 120)]]
    at = data.index(chunks[1])
    assert len(recovery.damaged) == 1
    assert recovery.damaged[0].startswith(f"{bag / 'bad.mcap'}: byte {at}: a chunk of {len(chunks[1])} bytes holding "
                                          "the messages logged 1.040–1.079 s (")
    assert "do not match its size or CRC" in recovery.damaged[0]
    assert "left out, damaged: " + recovery.damaged[0] in recovery.summary()
    # the command: the new bag written (status 0), the damage on stderr as a warning
    assert cli_main(["recover", str(bag), "--out", str(tmp_path / "by_command")]) == 0
    out, err = capsys.readouterr()
    assert "recovered 80 message(s)" in out and f"warning: left out, damaged: {recovery.damaged[0]}" in err


def test_a_record_that_runs_past_its_chunk_leaves_that_chunk_out_and_the_rest_is_recovered(tmp_path):
    closed = _closed_mcap(tmp_path, 300)
    data = bytearray((closed / "closed.mcap").read_bytes())
    # The first message record inside the first chunk: its length field made too long for the chunk, and the
    # chunk's CRC set to 0, as a writer that computes none leaves it (else the CRC would catch the change first).
    chunk = data.index(b"\x06")
    assert zlib.crc32(_chunk_records(bytes(data), chunk)) == int.from_bytes(data[chunk + 33:chunk + 37], "little")
    data[chunk + 33:chunk + 37] = bytes(4)
    first_message = data.index(b"\x05", chunk + 60)
    data[first_message + 1:first_message + 9] = (10 ** 6).to_bytes(8, "little")
    torn = tmp_path / "torn"
    torn.mkdir()
    (torn / "torn.mcap").write_bytes(bytes(data))
    recovery = recover_bag(torn, tmp_path / "new")
    assert [raw for _, _, raw in _messages(tmp_path / "new")] == [joint_state(k) for k in range(100, 300)]
    assert len(recovery.damaged) == 1
    assert re.fullmatch(r".*torn\.mcap: byte \d+: a chunk of \d+ bytes holding the messages logged 1\.000–1\.099 s "
                        r"\(a record runs past its chunk's end\)", recovery.damaged[0])


def test_messages_whose_channel_record_was_damaged_are_counted_and_a_bag_of_nothing_else_is_refused(tmp_path):
    chunks = [_lz4_chunk(range(0, 40), definitions=True, bad_crc=True), _lz4_chunk(range(40, 80))]
    with pytest.raises(DatasetError, match=r"holds no whole message to recover: every record that held one is "
                                           r"damaged \(.*byte \d+: a chunk .*; .*40 message\(s\) on channel 1, "
                                           "which no whole record before them, nor the file's summary, defines"):
        recover_bag(_bag_of(tmp_path, "bad", _lz4_mcap(*chunks)), tmp_path / "new")
    assert not (tmp_path / "new").exists()
    # the definitions outside the damaged chunk: everything else is recovered
    data = _lz4_mcap(_record(0x06, b"\x00" * 10), _definitions(), *chunks[1:])
    recovery = recover_bag(_bag_of(tmp_path, "defined", data), tmp_path / "new2")
    assert recovery.counts == {"/joint_states": 40}
    assert re.fullmatch(r".*defined\.mcap: byte 43: a chunk of 19 bytes \(.+\)", recovery.damaged[0])


def _chunks(data: bytes) -> list[int]:
    """Where the chunk records of an MCAP file start, walking its records from the header on."""
    at, found = 8, []
    while at + 9 <= len(data) and data[at] != 0x0F:  # up to the data's end
        if data[at] == 0x06:
            found.append(at)
        at += 9 + int.from_bytes(data[at + 1:at + 9], "little")
    return found


@pytest.mark.parametrize("damaged_chunk", [0, 1])
def test_each_chunk_carries_its_crc_so_a_changed_byte_is_caught_and_only_its_chunk_left_out(tmp_path, damaged_chunk):
    """The writer puts each chunk's CRC-32 in its header (rosbags leaves it 0); a byte changed on disk is then a
    checksum the reader refuses, naming `pgnn-ffw recover`, and the recovery of the closed bag leaves out that
    chunk alone. The first chunk holds the schema and channel records: the file's summary defines them then."""
    bag = _closed_mcap(tmp_path, 300)
    data = bytearray((bag / "closed.mcap").read_bytes())
    starts = _chunks(bytes(data))
    assert len(starts) == 3
    for at in starts:
        crc = int.from_bytes(data[at + 33:at + 37], "little")
        assert crc != 0 and crc == zlib.crc32(_chunk_records(bytes(data), at))
    assert read_dataset(bag).preprocessing["layout"] == "recording"
    at = starts[damaged_chunk]
    data[at + 49 + len(_chunk_records(bytes(data), at)) // 2] ^= 0x01  # one bit of a sample, halfway in
    (bag / "closed.mcap").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=rf"the bag is damaged \(ReaderError: Chunk checksum mismatch.*\).*"
                                           rf"`pgnn-ffw recover {bag}` writes its whole messages into a new bag"):
        read_dataset(bag)
    recovery = recover_bag(bag, tmp_path / "new")
    kept = [k for k in range(300) if k // 100 != damaged_chunk]
    assert [(t, raw) for _, t, raw in _messages(tmp_path / "new")] == [
        (1_000_000_000 + k * 1_000_000, joint_state(k)) for k in kept]
    assert recovery.counts == {"joint_states": 200} and recovery.lost_bytes == 0
    assert len(recovery.damaged) == 1 and f"byte {at}: a chunk" in recovery.damaged[0]
    assert f"logged 1.{damaged_chunk}00–1.{damaged_chunk}99 s" in recovery.damaged[0]
    assert "Chunk checksum mismatch" in recovery.unreadable
    assert "the bag was closed but does not read" in recovery.summary()


@pytest.mark.parametrize("damage, kept_chunks, skipped", [
    ("a chunk's record length torn", [0, 1, 2, 3, 4], None),  # a chunk's own fields give its length
    ("an opcode between chunks", [0, 1, 2, 3, 4], "not records"),  # a message index: not needed
    ("a chunk's records' length", [0, 2, 3, 4], "do not match its size or CRC"),
    ("zeros across two chunks", [0, 3, 4], "do not match its size or CRC"),
])
def test_damage_in_the_middle_of_an_mcap_file_loses_the_chunks_it_touches_and_the_walk_goes_on(
        tmp_path, damage, kept_chunks, skipped):
    """The walk goes on at the next whole chunk (its records decompress to their size and CRC) past bytes
    that are not records, or past a chunk that does not parse, whatever its length field says."""
    data = bytearray((_closed_mcap(tmp_path, 500) / "closed.mcap").read_bytes())
    starts = _chunks(bytes(data))
    assert len(starts) == 5
    if damage == "a chunk's record length torn":
        data[starts[1] + 1:starts[1] + 9] = (1 << 40).to_bytes(8, "little")
    elif damage == "an opcode between chunks":
        after = starts[0] + 49 + len(_chunk_records(bytes(data), starts[0]))
        assert data[after] == 0x07  # the first chunk's message index
        data[after] = 0xFF
    elif damage == "a chunk's records' length":
        data[starts[1] + 41] ^= 0x01
    else:  # the end of the second chunk's records, its message index and the third chunk's head
        end = starts[1] + 49 + len(_chunk_records(bytes(data), starts[1]))
        data[end - 100:starts[2] + 100] = bytes(starts[2] + 200 - end)
    bag = tmp_path / "torn"
    bag.mkdir()
    (bag / "torn.mcap").write_bytes(bytes(data))
    recovery = recover_bag(bag, tmp_path / "new")
    kept = [k for k in range(500) if k // 100 in kept_chunks]
    assert [(t, raw) for _, t, raw in _messages(tmp_path / "new")] == [
        (1_000_000_000 + k * 1_000_000, joint_state(k)) for k in kept]
    assert recovery.lost_bytes == 0
    if skipped is None:
        assert recovery.damaged == []
    else:  # and, where the damaged length put the walk off its records, the bytes up to the next chunk
        assert skipped in recovery.damaged[0] and len(recovery.damaged) <= 2


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_closed_bag_cut_short_after_it_was_written_is_recovered_up_to_the_cut(tmp_path, storage):
    """A copy that stopped, a disk that filled: the bag has its metadata.yaml, but its file ends early. The
    reader names the command; the recovery gives the messages before the cut, in order and byte for byte.
    sqlite3: the file is cut to whole pages and its header's page count set to match, or SQLite refuses
    every query of it."""
    bag = tmp_path / "bag"
    with BagWriter(bag, storage=storage) as writer:
        writer.add_topic("joint_states", JOINT_STATE)
        for k in range(3000):
            writer.write("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k))
            if (k + 1) % 100 == 0:
                writer.sync()
    (file,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    data = file.read_bytes()
    file.write_bytes(data[:len(data) * 6 // 10 + 7])
    with pytest.raises(DatasetError, match=rf"{bag}: .*\(if its files were cut short or damaged after it was "
                                           rf"written: `pgnn-ffw recover {bag}` writes its whole messages"):
        read_dataset(bag)
    recovery = recover_bag(bag, tmp_path / "new")
    got = [(t, raw) for _, t, raw in _messages(tmp_path / "new")]
    assert 1000 <= len(got) <= 2000  # the rows or chunks before the cut, give or take the layout of the file
    assert got == [(1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(len(got))]
    assert recovery.unreadable and "closed but does not read" in recovery.summary()
    if storage == "sqlite3":
        assert any("it was cut short, and the rows on the missing pages are lost" in d for d in recovery.damaged)
    else:
        assert recovery.lost_bytes > 0


def _closed_db3(tmp_path: Path, n: int) -> Path:
    """A closed sqlite3 bag of ``n`` messages, ``bag`` in ``tmp_path``."""
    bag = tmp_path / "bag"
    with BagWriter(bag, storage="sqlite3") as writer:
        writer.add_topic("joint_states", JOINT_STATE)
        for k in range(n):
            writer.write("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k))
    return bag


def test_a_damaged_page_of_a_sqlite3_bag_loses_only_the_rows_on_it(tmp_path):
    """A page overwritten with zeros stops SQLite's scan of the table there; each later row is then looked up
    by its id, so the rows after the damaged page are recovered too, and the lost ones are named."""
    bag = _closed_db3(tmp_path, 3000)
    data = bytearray((bag / "bag.db3").read_bytes())
    page = int.from_bytes(data[16:18], "big")
    at = len(data) // 2 // page * page
    data[at:at + page] = bytes(page)
    (bag / "bag.db3").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="pgnn-ffw recover"):
        read_dataset(bag)
    recovery = recover_bag(bag, tmp_path / "new")
    got = [(t, raw) for _, t, raw in _messages(tmp_path / "new")]
    expected = [(1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(3000)]
    assert got == [m for m in expected if m in set(got)]  # in order, each as written
    lost = 3000 - len(got)
    assert 0 < lost <= page // 40 and got[-1] == expected[-1]  # a page holds fewer rows than a 40th of its bytes
    (line,) = [d for d in recovery.damaged if "message row(s)" in d]
    assert re.search(r"message row\(s\) \d+–\d+, on damaged pages", line)


@pytest.mark.parametrize("page_size", [512, 4096, 65536])
def test_the_leaf_page_reader_gives_what_sqlite_stored(tmp_path, page_size):
    """Against SQLite's own encoding: every integer size (the constants 0 and 1 stored in no byte, 1–8 bytes,
    negative), blobs empty, local and spilled over several overflow pages, and another table beside them."""
    import sqlite3

    from pgnn_ffw_ros.core.data.bag_recovery import _leaf_rows

    rng = np.random.default_rng(0)
    stamps = [0, 1, 2, 127, -5, 2**15, 2**23, 2**31, 2**47, 1_797_000_000 * 10**9]
    rows = [(k + 1, k % 3, stamps[k % len(stamps)], rng.bytes([0, 5, 200, 3000, 70_000][k % 5])) for k in range(40)]
    path = tmp_path / "db.db3"
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA page_size = {page_size}")
    con.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL)")
    con.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT "
                "NULL, data BLOB NOT NULL)")
    con.executemany("INSERT INTO topics VALUES (?, ?, ?)", [(k, f"t{k}", "x/msg/Y") for k in range(3)])
    con.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", rows)
    con.commit()
    con.close()
    assert list(_leaf_rows(path, lambda rowid: True)) == [(i, (t, stamp, data)) for i, t, stamp, data in rows]
    assert [rowid for rowid, _ in _leaf_rows(path, lambda rowid: rowid % 2 == 0)] == list(range(2, 41, 2))
    file_bytes = bytearray(path.read_bytes())
    file_bytes[:100] = bytes(100)  # the header, with the page size, damaged: the size at which pages parse is taken
    path.write_bytes(bytes(file_bytes))
    assert list(_leaf_rows(path, lambda rowid: True)) == [(i, (t, stamp, data)) for i, t, stamp, data in rows]


def test_rows_sqlite_no_longer_reaches_are_read_from_the_leaf_pages_that_hold_them(tmp_path):
    """A zeroed root page of the messages table's b-tree hides every row from SQLite, though the leaf pages
    that hold them are whole. Those pages are read without SQLite: each row of a message row's shape is
    taken, byte for byte, so the recovered bag holds every message."""
    import sqlite3

    bag = _closed_db3(tmp_path, 3000)
    data = bytearray((bag / "bag.db3").read_bytes())
    page = int.from_bytes(data[16:18], "big")
    con = sqlite3.connect(bag / "bag.db3")
    (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
    con.close()
    assert data[(root - 1) * page] == 0x05  # an interior page: the rows are on the leaves below it
    data[(root - 1) * page:root * page] = bytes(page)
    (bag / "bag.db3").write_bytes(bytes(data))
    recovery = recover_bag(bag, tmp_path / "new")
    assert [(t, raw) for _, t, raw in _messages(tmp_path / "new")] == [
        (1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(3000)]
    assert recovery.counts == {"joint_states": 3000}
    note = (f"{bag / 'bag.db3'}: 3000 message row(s) that SQLite no longer reaches, its table's b-tree being "
            "damaged or cut, were read from the leaf pages that hold them")
    assert recovery.notes == [note] and f"; {note}" in recovery.summary()
    assert all("if any" in d for d in recovery.damaged)  # no row is known lost


def _db3_page(bag: Path, page_type: int, which: str = "middle") -> tuple[bytearray, int, int]:
    """The file's bytes, its page size, and where a page of ``page_type`` starts: the messages table's root, or
    one in the middle of the file (the messages table's, in a bag of thousands of rows)."""
    import sqlite3

    data = bytearray((bag / "bag.db3").read_bytes())
    page = int.from_bytes(data[16:18], "big")
    if which == "root":
        con = sqlite3.connect(bag / "bag.db3")
        (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
        con.close()
        assert data[(root - 1) * page] == page_type
        return data, page, (root - 1) * page
    pages = [k for k in range(len(data) // page) if data[k * page + (100 if k == 0 else 0)] == page_type]
    return data, page, pages[len(pages) // 2] * page


def _ids_in_file_order(bag: Path) -> list[int]:
    """The index of each message of a sqlite3 bag (its time in ms after the first's), in the order written."""
    import sqlite3

    (file,) = bag.glob("*.db3")
    con = sqlite3.connect(file)
    stamps = [t for (t,) in con.execute("SELECT timestamp FROM messages ORDER BY id")]
    con.close()
    return [(t - 1_000_000_000) // 1_000_000 for t in stamps]


def test_rows_read_from_leaf_pages_are_written_in_their_place_among_the_others(tmp_path):
    """One child pointer of the table's root page damaged: SQLite reaches every row but those under it, which
    are read from their leaf page. The new bag holds every message in the order written, not those 40 last."""
    bag = _closed_db3(tmp_path, 3000)
    data, page, root = _db3_page(bag, 0x05, "root")
    cells = int.from_bytes(data[root + 3:root + 5], "big")
    cell = int.from_bytes(data[root + 12 + 2 * (cells // 2):root + 14 + 2 * (cells // 2)], "big")
    data[root + cell:root + cell + 4] = (0x7FFFFF).to_bytes(4, "big")  # a page far past the file's end
    (bag / "bag.db3").write_bytes(bytes(data))
    recovery = recover_bag(bag, tmp_path / "new")
    assert _ids_in_file_order(tmp_path / "new") == list(range(3000))
    assert [raw for _, _, raw in _messages(tmp_path / "new")] == [joint_state(k) for k in range(3000)]
    assert recovery.notes and "40 message row(s) that SQLite no longer reaches" in recovery.notes[0]
    assert recovery.damaged == []


def test_a_cell_sqlite_reads_as_a_row_of_nulls_without_an_error_is_named_as_lost(tmp_path):
    """A leaf's cell pointer turned to point into the page's free space: SQLite gives a row of id 0 and NULLs
    there, without an error, and the row that cell held is missing from the table's sequence of ids. It is
    named as lost; every other row is recovered, in order."""
    bag = _closed_db3(tmp_path, 3000)
    data, page, leaf = _db3_page(bag, 0x0D)
    cells = int.from_bytes(data[leaf + 3:leaf + 5], "big")
    first_cell = int.from_bytes(data[leaf + 5:leaf + 7], "big") or 65536
    assert data[leaf + 8 + 2 * cells:leaf + first_cell] == bytes(first_cell - 8 - 2 * cells)  # free: zeros
    at = leaf + 8 + 2 * (cells // 2)
    data[at:at + 2] = (first_cell - 16).to_bytes(2, "big")
    (bag / "bag.db3").write_bytes(bytes(data))
    recovery = recover_bag(bag, tmp_path / "new")
    got = _ids_in_file_order(tmp_path / "new")
    (missing,) = set(range(3000)) - set(got)
    assert got == [k for k in range(3000) if k != missing]
    assert recovery.damaged == [f"{bag / 'bag.db3'}: message row(s) {missing + 1}, on damaged pages (SQLite read "
                                "damaged rows there without an error)"]
    assert recovery.missing == {"joint_states": 1}  # as metadata.yaml's count tells too


def _named_as_lost(damaged: list[str], n: int) -> set[int]:
    """The ids of the rows that :attr:`Recovery.damaged` names as lost, of a table of ``n`` rows."""
    named = set()
    for line in damaged:
        if after := re.search(r"the message rows after id (\d+), if any", line):
            named |= set(range(int(after.group(1)) + 1, n + 1))
        elif rows := re.search(r"message row\(s\) ((?:\d+(?:–\d+)?, )*\d+(?:–\d+)?)", line):
            for part in rows.group(1).split(", "):
                first, _, last = part.partition("–")
                named |= set(range(int(first), int(last or first) + 1))
    return named


def test_rows_sqlite_reads_out_of_order_never_start_the_scan_again(tmp_path, monkeypatch):
    """Bytes inserted into a page (a copy that went wrong) shift the rows after them: SQLite reads rows of id 1
    and 0 there, then fails. Taking such a row's id as the last one read started the scan again from the
    table's first row, at every failure, writing the same rows for ever (a bag of gigabytes from one of
    200 kB). Now each row is written once at most, and the rows lost are named."""
    bag = _closed_db3(tmp_path, 1500)
    (bag / "metadata.yaml").unlink()  # a killed recorder's bag
    data = bytearray((bag / "bag.db3").read_bytes())
    page = int.from_bytes(data[16:18], "big")
    data[8 * page + 8:8 * page + 24] = bytes(200)
    (bag / "bag.db3").write_bytes(bytes(data))
    written = set()
    write = BagWriter.write

    def write_once(self, topic, stamp, raw):
        assert stamp not in written, "a row written twice"
        written.add(stamp)
        write(self, topic, stamp, raw)

    monkeypatch.setattr(BagWriter, "write", write_once)
    recovery = recover_bag(bag, tmp_path / "new")
    got = _ids_in_file_order(tmp_path / "new")
    assert 0 < len(got) < 1500 and got == sorted(got)
    lost = set(range(1, 1501)) - {k + 1 for k in got}
    assert lost <= _named_as_lost(recovery.damaged, 1500)


@pytest.mark.parametrize("page, metadata, source", [
    ("first", True, "the leaf pages that hold them"), ("first", False, "the leaf pages that hold them"),
    ("topics", True, "metadata.yaml, which lists one, taken as id 1"), ("topics", False, None)])
def test_a_bag_whose_schema_or_topics_table_does_not_read_is_recovered_from_its_pages(
        tmp_path, page, metadata, source):
    """A page of zeros over the file's first page (its header and schema: SQLite reads nothing) or over the
    topics table's only page refused the whole bag. The topics are read from their leaf page, or, where it is
    the one damaged, from metadata.yaml where it lists one topic; the messages from theirs."""
    import sqlite3

    bag = _closed_db3(tmp_path, 3000)
    if not metadata:
        (bag / "metadata.yaml").unlink()
    con = sqlite3.connect(bag / "bag.db3")
    (topics,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'topics'").fetchone()
    con.close()
    data = bytearray((bag / "bag.db3").read_bytes())
    size = int.from_bytes(data[16:18], "big")
    at = 0 if page == "first" else (topics - 1) * size
    data[at:at + size] = bytes(size)
    (bag / "bag.db3").write_bytes(bytes(data))
    if source is None:
        with pytest.raises(DatasetError, match="cannot be read as a rosbag2 sqlite3 database, or it is damaged"):
            recover_bag(bag, tmp_path / "new")
        return
    recovery = recover_bag(bag, tmp_path / "new")
    assert [(c, t, raw) for c, t, raw in _messages(tmp_path / "new")] == [
        ("joint_states", 1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(3000)]
    assert any(f"its 1 topic(s) were read from {source}" in note for note in recovery.notes)
    # without metadata.yaml's count, whether rows followed the last one found cannot be known
    assert recovery.damaged == ([] if metadata or page == "topics" else [
        f"{bag / 'bag.db3'}: the message rows after id 3000, if any, on damaged or missing pages (file is not a "
        "database)"])


def test_a_closed_mcap_bag_cut_between_two_chunks_is_said_to_lack_what_its_metadata_counts(tmp_path, capsys):
    """Cut exactly where a chunk begins, the file holds whole records only, so the walk cannot tell the loss;
    metadata.yaml's count can, and the summary and the command say how many messages the new bag lacks."""
    from pgnn_ffw_ros.cli import main

    bag = _closed_mcap(tmp_path, 3000)
    (file,) = bag.glob("*.mcap")
    data = file.read_bytes()
    file.write_bytes(data[:_chunks(data)[5]])
    recovery = recover_bag(bag, tmp_path / "new")
    assert len(_messages(tmp_path / "new")) == 500 and recovery.lost_bytes == 0 and recovery.damaged == []
    assert recovery.missing == {"joint_states": 2500}
    assert "; 2500 message(s) on joint_states that metadata.yaml counts are not in the new bag" in recovery.summary()
    assert main(["recover", str(bag), "--out", str(tmp_path / "again")]) == 0
    assert ("warning: 2500 message(s) on joint_states that the bag's metadata.yaml counts are not in the new bag"
            in capsys.readouterr().err)


def test_a_chunk_written_twice_is_recovered_once_and_the_copy_named(tmp_path):
    """A block of the file written again further on (a chunk copied over the one two places after it) holds
    a chunk with a valid CRC: its messages are recovered once, and the copy is named, not read twice."""
    bag = _closed_mcap(tmp_path, 3000)
    # as a bag left open: closed, it reads whole (rosbags reads the copy where the summary puts the lost chunk)
    (bag / "metadata.yaml").unlink()
    (file,) = bag.glob("*.mcap")
    data = bytearray(file.read_bytes())
    a, b = _chunks(data)[2], _chunks(data)[4]
    size = 9 + int.from_bytes(data[a + 1:a + 9], "little")  # opcode, length and record
    assert data[b + 1:b + 9] == data[a + 1:a + 9]
    data[b:b + size] = data[a:a + size]
    file.write_bytes(bytes(data))
    recovery = recover_bag(bag, tmp_path / "new")
    times = [t for _, t, _ in _messages(tmp_path / "new")]
    assert times == sorted(set(times)) and len(times) == 2900
    (line,) = recovery.damaged
    assert f"byte {b}: a chunk of {size} bytes" in line and f"(a copy of the chunk at byte {a}, whose messages were " \
        "recovered there)" in line


def test_a_closed_bag_whose_chunk_was_written_over_with_another_is_refused_and_recovered(tmp_path):
    """Closed, the same damage reads whole through rosbags, which finds the chunks by the summary's index and
    checks only their CRCs: the copy's messages came where the lost chunk's belonged, without an error. The
    index is now checked against each chunk's own head, so the reader refuses the bag, naming the command; the
    recovery names the copy, and metadata.yaml's count the 100 messages lost."""
    bag = _closed_mcap(tmp_path, 3000)
    (file,) = bag.glob("*.mcap")
    data = bytearray(file.read_bytes())
    a, b = _chunks(data)[2], _chunks(data)[4]
    size = 9 + int.from_bytes(data[a + 1:a + 9], "little")
    data[b:b + size] = data[a:a + size]
    file.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=rf"the chunk that the summary indexes at byte {b} \(messages logged "
                                           r"1\.400–1\.499 s\) is not there: a block of the file was written "
                                           r"over, or the summary is damaged.*pgnn-ffw recover"):
        read_dataset(bag)
    recovery = recover_bag(bag, tmp_path / "new")
    assert len(_messages(tmp_path / "new")) == 2900 and recovery.missing == {"joint_states": 100}
    assert [d for d in recovery.damaged if f"(a copy of the chunk at byte {a}," in d]


def test_message_records_between_the_chunks_of_a_chunked_file_are_named_not_taken(tmp_path):
    """A writer puts every message in a chunk or none. In a file of chunks, message records between them are
    bytes that damage copied there (a block of a chunk's records written again), with no CRC to check: taking
    them gave messages twice, and a torn one at a time no message had. They are named and left out."""
    bag = _closed_mcap(tmp_path, 1000)
    (bag / "metadata.yaml").unlink()
    (file,) = bag.glob("*.mcap")
    data = file.read_bytes()
    at = _chunks(data)[3]
    copied = b"".join(_record(0x05, (1).to_bytes(2, "little") + bytes(4) + (1_000_000_000 + k * 1_000_000).to_bytes(
        8, "little") * 2 + joint_state(k)) for k in range(250, 260))
    file.write_bytes(data[:at] + copied + data[at:])
    recovery = recover_bag(bag, tmp_path / "new")
    assert [(t, raw) for _, t, raw in _messages(tmp_path / "new")] == [
        (1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(1000)]
    assert recovery.damaged == [f"{file}: 10 message record(s) outside the chunks, from byte {at} on, of a file "
                                "whose messages are in chunks: bytes that damage copied there, without a CRC to check"]


def test_the_message_records_of_a_file_without_chunks_are_recovered(tmp_path):
    """A writer that does not chunk (MCAP's own, told so) puts every message record at the top level."""
    records = b"".join(_record(0x05, (1).to_bytes(2, "little") + bytes(4) + (1_000_000_000 + k * 1_000_000).to_bytes(
        8, "little") * 2 + joint_state(k)) for k in range(50))
    recovery = recover_bag(_bag_of(tmp_path, "flat", _lz4_mcap(_definitions(), records)), tmp_path / "new")
    assert recovery.counts == {"/joint_states": 50} and recovery.damaged == []


@pytest.fixture(scope="module")
def small_mcap(tmp_path_factory) -> bytes:
    return (_closed_mcap(tmp_path_factory.mktemp("small"), 300) / "closed.mcap").read_bytes()


#: Bytes overwritten: where (a fraction of the file) and with what.
FLIPS = st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=5)


def _recover_mangled(root: Path, file_name: str, original: bytes, flips, cut: float, *, exact: bool):
    """``original`` cut to ``cut`` of its length with ``flips`` overwritten, recovered: a new bag of at most the
    300 messages written (``exact``: each of them one that was written, byte for byte, at its time), or a
    DatasetError that leaves nothing behind. The recovery and the messages, or None."""
    data = bytearray(original[:max(1, int(len(original) * cut))])
    for where, value in flips:
        data[int(where * len(data))] = value
    (root / "bag").mkdir()
    (root / "bag" / file_name).write_bytes(bytes(data))
    try:
        recovery = recover_bag(root / "bag", root / "new")
    except DatasetError:
        assert not (root / "new").exists()
        return None
    got = _messages(root / "new")
    assert sum(recovery.counts.values()) == len(got) <= 300
    if exact:
        written = {(1_000_000_000 + k * 1_000_000, joint_state(k)) for k in range(300)}
        assert {(t, raw) for _, t, raw in got} <= written
    return recovery, got


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=FLIPS, cut=st.floats(0.05, 1.0))
def test_a_mangled_mcap_file_is_recovered_or_refused_never_a_crash(tmp_path_factory, small_mcap, flips, cut):
    """Bytes overwritten anywhere and the file cut: a DatasetError or a new bag, nothing else, and never a
    message that was not written: each chunk carries the CRC of its records."""
    _recover_mangled(tmp_path_factory.mktemp("mangled"), "bag.mcap", small_mcap, flips, cut, exact=True)


@pytest.fixture(scope="module")
def small_db3(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("small_db3") / "bag"
    with BagWriter(path, storage="sqlite3") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(300):
            bag.write("joint_states", k + 1, joint_state(k))
    return (path / "bag.db3").read_bytes()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=FLIPS, cut=st.floats(0.05, 1.0))
def test_a_mangled_sqlite3_database_is_recovered_or_refused_never_a_crash(tmp_path_factory, small_db3, flips, cut):
    """As for MCAP; damage inside a page gave text that is not UTF-8 and a blob read as text, each once an
    exception of its own. No row is left out unsaid: each row written is recovered or named as lost, but for
    as many as came back changed (a changed byte in a row's own timestamp or data, which sqlite3 cannot show)."""
    result = _recover_mangled(tmp_path_factory.mktemp("mangled_db3"), "bag.db3", small_db3, flips, cut, exact=False)
    if result is not None and not result[0].skipped:  # a topic left out is named as one
        recovery, got = result
        written = {k + 1: joint_state(k) for k in range(300)}  # row k + 1 holds message k, at time k + 1
        whole = {t for _, t, raw in got if written.get(t) == raw}
        unsaid = set(written) - whole - _named_as_lost(recovery.damaged, 300)
        assert len(unsaid) <= len(got) - len(whole), (sorted(unsaid), recovery.damaged)


@pytest.mark.parametrize("plugin", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_a_machines_own_types_are_recovered_with_the_bags_definitions_and_broken_ones_named(tmp_path, plugin):
    path = tmp_path / "bag"
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    known = writer.add_connection("joint_states", JOINT_STATE, typestore=_typestore())
    custom = writer.add_connection("gripper", "acme_msgs/msg/Grip", msgdef="float64 width\nstd_msgs/Header header",
                                   rihs01="RIHS01_" + "0" * 64)
    broken = writer.add_connection("vision", "acme_msgs/msg/Blob", msgdef="float64 width\nno_such_pkg/Type x",
                                   rihs01="RIHS01_" + "1" * 64)
    for k in range(5):
        writer.write(known, k + 1, joint_state(k))
        writer.write(custom, k + 1, bytes([0, 1, 0, 0]) + bytes(8) + bytes([k]) * 8)
        writer.write(broken, k + 1, bytes(12))
    writer.close()
    (path / "metadata.yaml").unlink()
    recovery = recover_bag(path, tmp_path / "new")
    assert recovery.counts == {"joint_states": 5, "gripper": 5}
    assert "acme_msgs/msg/Blob is not complete" in recovery.skipped["vision"]
    assert "not recovered: vision" in recovery.summary()
    with Reader(tmp_path / "new") as reader:
        grip = next(c for c in reader.connections if c.topic == "gripper")
        assert grip.msgtype == "acme_msgs/msg/Grip" and grip.msgdef.data.startswith("float64 width")
        payloads = [bytes(raw) for c, _, raw in reader.messages() if c.topic == "gripper"]
    assert payloads == [bytes([0, 1, 0, 0]) + bytes(8) + bytes([k]) * 8 for k in range(5)]


@pytest.mark.parametrize("case, match", [
    ("closed", "has its metadata.yaml and every message of it reads, so there is nothing to recover"),
    ("empty", "holds no .mcap or .db3 file"),
    ("file", "not a directory"),
    ("not mcap", "does not start as an MCAP file"),
    ("out exists", "exists already"),
])
def test_what_is_not_a_bag_left_open_is_refused(tmp_path, case, match):
    bag, out = tmp_path / "bag", tmp_path / "new"
    if case == "closed":
        with BagWriter(bag) as writer:
            writer.add_topic("joint_states", JOINT_STATE)
    elif case == "file":
        bag.write_text("x")
    else:
        bag.mkdir()
        if case == "not mcap":
            (bag / "bag.mcap").write_bytes(b"not an mcap file")
        if case == "out exists":
            (bag / "bag.mcap").write_bytes(b"\x89MCAP0\r\n")
            out.mkdir()
    with pytest.raises(DatasetError, match=match):
        recover_bag(bag, out)
    assert case == "out exists" or not out.exists()


def test_the_command_writes_beside_the_bag_by_default(tmp_path, capsys):
    bag = _killed_bag(tmp_path, "mcap", synced=100, total=150)
    assert cli_main(["recover", str(bag)]) == 0
    assert f"recovered 100 message(s) into {tmp_path / 'bag_recovered'}" in capsys.readouterr().out
    assert len(_messages(tmp_path / "bag_recovered")) == 100
    assert cli_main(["recover", str(bag)]) != 0  # never over an earlier recovery
    assert "exists already" in capsys.readouterr().err
    assert cli_main(["recover", str(bag), "--out", str(tmp_path / "as_db3"), "--storage", "sqlite3"]) == 0
    assert list((tmp_path / "as_db3").glob("*.db3")) and len(_messages(tmp_path / "as_db3")) == 100


def test_sync_is_idempotent_and_a_closed_bag_reads_as_before(tmp_path):
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        assert bag.sync()  # nothing written yet: only flushed
        for k in range(10):
            bag.write("joint_states", k + 1, joint_state(k))
            assert bag.sync() and bag.sync()
    assert not bag.sync()  # closed
    assert [raw for _, _, raw in _messages(tmp_path / "bag")] == [joint_state(k) for k in range(10)]
    assert os.path.exists(tmp_path / "bag" / "metadata.yaml")


def test_installed_definitions_follow_the_types_a_type_uses_and_name_the_one_missing(tmp_path, monkeypatch):
    from pgnn_ffw_ros.core.data.bag_format import installed_definitions

    share = tmp_path / "share" / "acme_msgs" / "msg"
    share.mkdir(parents=True)
    (share / "Grip.msg").write_text("float64 width\nacme_msgs/Finger[2] fingers\nstd_msgs/Header header\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    with pytest.raises(DatasetError, match="acme_msgs/msg/Finger, which acme_msgs/msg/Grip uses, is not one of .* "
                                           "no definition of it is installed"):
        installed_definitions("acme_msgs/msg/Grip")
    (share / "Finger.msg").write_text("float64 force\n")
    definitions = installed_definitions("acme_msgs/msg/Grip")
    assert set(definitions) == {"acme_msgs/msg/Grip", "acme_msgs/msg/Finger"}  # std_msgs/Header is standard
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("grip", "acme_msgs/msg/Grip", definitions=definitions)
        bag.write("grip", 1, bytes([0, 1, 0, 0]) + bytes(8 + 16 + 8 + 4 + 4))
    with Reader(tmp_path / "bag") as reader:
        assert "MSG: acme_msgs/Finger" in reader.connections[0].msgdef.data
    (share / "Finger.msg").write_text("float64[ force\n")
    with pytest.raises(DatasetError, match="definition of acme_msgs/msg/Finger does not parse"):
        installed_definitions("acme_msgs/msg/Grip")
