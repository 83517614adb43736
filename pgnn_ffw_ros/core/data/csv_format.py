# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""CSV datasets: a header and one row per sample, read column-wise into float64 arrays.

The default columns are ``trajectory_id,t,r,f``; ``columns`` maps these roles
to other names (``r=measured_position,f=force`` for a machine's log).  Without
a ``trajectory_id`` column the file is one trajectory, ``"0"``.

Reading keeps about 40 bytes per row: ``numpy.loadtxt`` parses every row,
its ids as short byte strings beside its numbers, in one pass, and the ids are
kept as runs of equal ids.  Ids that pass does not settle (long, non-ASCII,
with spaces or quotes) are found by a numpy scan of the raw bytes instead.
Files neither fast path can take (quoted ids, blank lines, a bad field) are
read again by the ``csv`` module, row by row, which names the row and column of
the first problem.
"""

from __future__ import annotations

import csv
import itertools
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import DatasetError, OptionError, SignalError
from ..files import atomic_write
from ..waypoints import resample_unless_sampled
from .dataset import Dataset, Trajectory
from .validation import assemble

__all__ = ["read_csv_dataset", "read_reference_csv", "write_csv_dataset", "write_reference_csv", "csv_writer",
           "parse_columns", "ROLES"]

#: The roles a column can play, and their default names.  ``dr`` and ``d2r`` are a reference file's
#: optional waypoint velocities and accelerations (``read_reference_csv`` with ``sample_rate``).
ROLES = ("trajectory_id", "t", "r", "f", "dr", "d2r")
_DATASET_ROLES = ("trajectory_id", "t", "r", "f")
#: Follows the refusal of a dataset whose ``t`` is not uniform: where jittered stamps are read instead.
CSV_GRID_HINT = ("a CSV dataset holds samples on one grid, t = t₀ + k/f_s; a logger's jittered stamps are read from "
                 "a rosbag2 JointState recording, which puts them on the loop's grid")
#: Follows a grid refusal in a file without the id column, where two trajectories written one after the other
#: read as one whose time jumps back or skips.
NO_ID_HINT = "the file has no {column} column, so it reads as one trajectory: give each trajectory its own {column}"
#: How a dataset with other column names is read (the dataset option ``columns``: ``--columns`` on the command
#: line, ``dataset_columns`` for trainer_node).
COLUMNS_HINT = "name the file's own columns with the dataset option columns, ROLE=COLUMN, e.g. r=position,f=force"
_NUMERIC = ("t", "r", "f", "dr", "d2r")
#: The longest header a refusal quotes [characters]: a binary file's first "line" can be a megabyte.
_SHOWN_HEADER = 300
_CHUNK = 100_000
# Bytes per block of the id scan, and the longest id it compares as bytes.  A block and its scan's arrays
# stay in a core's cache and under glibc's trim threshold, so no block pays fresh pages: the scan of a
# 177 MB file took 0.34-0.36 s in blocks of 256 kB, against 0.56-0.58 s in 4 MB (three each, one process).
_BLOCK = 1 << 18
_ID_WIDTH = 64
# The id field's bytes in the one-pass read: twice the widest id of the file's first lines (ids that grow
# from "run_9" to "run_10" still fit), at least this, at most _ID_WIDTH, plus one byte that only a longer
# (cut) id reaches, rounded up to whole 8-byte words.  Ids of up to 7 bytes at first cost 16 per row.
_PARSED_ID_BYTES = 8
# The file's first bytes whose ids set that width.
_ID_SAMPLE = 1 << 16
_NEWLINE, _CR, _COMMA, _QUOTE, _SPACE, _TAB = (ord(c) for c in "\n\r,\" \t")
# A field as long as a whole file is not a number; the csv module's own limit, stated here.
_FIELD_LIMIT = 1 << 17


def parse_columns(text: str | None) -> dict[str, str]:
    """``"r=measured_position,f=force"`` → the column name of every role (defaults for the rest)."""
    names, given = {role: role for role in ROLES}, set()
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        role, sep, column = item.partition("=")
        role, column = role.strip(), column.strip()
        if not sep or role not in ROLES or not column:
            raise OptionError(f"columns item {item!r} is not ROLE=COLUMN with ROLE one of {list(ROLES)}",
                              option="columns")
        names[role] = column
        given.add(role)
    # Two roles read from one column is a slip (f := r); the waypoint roles count only where given.
    used = [role for role in ROLES if role in given or role in _DATASET_ROLES]
    shared = [(a, b) for a, b in itertools.combinations(used, 2) if names[a] == names[b]]
    if shared:
        a, b = shared[0]
        raise OptionError(f"columns gives roles {a} and {b} the same column {names[a]!r}; each role needs its own",
                          option="columns")
    return names


@dataclass
class _Table:
    """The columns of a CSV file: numbers as arrays, ids as runs, and the file line of each row."""

    numbers: dict[str, np.ndarray]
    runs: list[tuple[str, int, int]]  # (id, first row, one past the last row)
    lines: np.ndarray | None  # file line of each row; None: row i is on line i + 2


def _open(path: Path):
    try:
        if not stat.S_ISREG(path.stat().st_mode) and not path.is_dir():
            # Opening a FIFO waits for a writer (a node's training would hang), and a device never ends.
            raise DatasetError(f"{path}: not a regular file (a FIFO, a device or a socket), so not a CSV file")
        return open(path, newline="", encoding="utf-8-sig")
    except IsADirectoryError:
        raise DatasetError(f"{path}: is a directory, expected a CSV file") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot open ({exc.strerror or exc})") from None


def _header(path: Path, roles: dict[str, str], required: Sequence[str],
            missing_hint: str = "") -> tuple[list[str], dict[str, int]]:
    with _open(path) as fh:
        try:
            first = fh.readline(_FIELD_LIMIT)
        except UnicodeDecodeError as exc:
            raise DatasetError(f"{path}: line 1 is not UTF-8 text ({exc.reason})") from None
    if not first.strip():
        raise DatasetError(f"{path}: the file is empty")
    try:
        header = [h.strip() for h in next(csv.reader([first]))]
    except csv.Error as exc:
        raise DatasetError(f"{path}: line 1: {exc}") from None
    missing = [roles[r] for r in required if roles[r] not in header]
    if missing:
        other = [sep for sep in ";\t|" if len(header) == 1 and sep in header[0]]
        why = f" (separated by {other[0]!r}? the columns must be separated by commas)" if other else ""
        cased = [h for h in header if h.casefold() in {m.casefold() for m in missing}][:3]
        why = why or (f" (column names are case-sensitive: the file has {cased})" if cased else "")
        why = why or (f" ({missing_hint})" if missing_hint else "")
        shown = repr(header) if len(repr(header)) <= _SHOWN_HEADER else repr(header)[:_SHOWN_HEADER] + "…"
        raise DatasetError(f"{path}: missing column(s) {missing}; the header is {shown}{why}")
    twice = sorted({name for name in roles.values() if header.count(name) > 1})
    if twice:
        raise DatasetError(f"{path}: column {twice[0]!r} appears {header.count(twice[0])} times in the header, so "
                           "which one is meant is not known: rename the others")
    index = {role: header.index(name) for role, name in roles.items() if name in header}
    return header, index


def _id_runs(path: Path, id_col: int | None, n_columns: int) -> list[tuple[str, int, int]] | None:
    """Runs of equal ids (id, first row, one past the last row); ``None`` if the file needs the csv module.

    Blocks of whole lines are scanned as bytes with numpy (newlines, commas,
    and the id field of every line compared with the next); a block with
    anything the scan does not settle (quotes, whitespace-only or blank lines
    before data, spaces in ids, long or non-UTF-8 ids) is left to
    :func:`_id_runs_by_line`.
    """
    runs: list[tuple[str, int, int]] = []
    current, start, k, ended = None, 0, 0, False
    with open(path, "rb") as fh:
        fh.readline()  # the header
        tail = b""
        while True:
            block = fh.read(_BLOCK)
            buf = tail + block
            if block:
                cut = buf.rfind(b"\n") + 1
                if cut == 0:
                    if len(buf) > 64 * _BLOCK:
                        return _id_runs_by_line(path, id_col, n_columns)
                    tail = buf
                    continue
                buf, tail = buf[:cut], buf[cut:]
            elif not buf:
                break
            else:
                buf, tail = buf + b"\n", b""  # a last line without its newline
            ids = _block_ids(buf, id_col, n_columns, ended)
            if ids is None:
                return _id_runs_by_line(path, id_col, n_columns)
            names, firsts, n_rows, ended = ids
            for name, first in zip(names, firsts):
                if name == current and first == 0:
                    continue  # the run goes on from the previous block
                if current is not None:
                    runs.append((current, start, k + first))
                current, start = name, k + first
            k += n_rows
            if not block:
                break
    if current is not None:
        runs.append((current, start, k))
    return runs


def _block_ids(buf: bytes, id_col: int | None, n_columns: int, ended: bool):
    """``(ids, first row of each, rows, ended)`` of a block of whole lines, or ``None`` if unsure."""
    if b'"' in buf:
        return None
    a = np.frombuffer(buf, dtype=np.uint8)
    newline = np.flatnonzero(a == _NEWLINE)
    starts = np.concatenate(([0], newline[:-1] + 1))
    ends = newline - ((newline > starts) & (a[np.maximum(newline - 1, 0)] == _CR))
    blank = ends == starts
    if blank.any():  # blank lines may only close the file (loadtxt skips them; row numbers must stay right)
        first_blank = int(np.argmax(blank))
        if ended and first_blank > 0 or not blank[first_blank:].all():
            return None
        starts, ends, newline = starts[:first_blank], ends[:first_blank], newline[:first_blank]
        ended = True
    elif ended and newline.size:
        return None
    n_rows, per_line = int(newline.size), n_columns - 1
    commas = np.flatnonzero(a == _COMMA)  # none past the kept lines: what follows them is blank
    if commas.size != n_rows * per_line:
        return None
    commas = commas.reshape(n_rows, per_line)
    # The lines partition the block and the commas are sorted, so with the total right, every line has
    # exactly per_line commas when each line holds its own row of them.
    if per_line and ((commas[:, 0] < starts).any() or (commas[:, -1] >= newline).any()):
        return None
    if id_col is None or n_rows == 0:
        return (["0"] if n_rows else []), ([0] if n_rows else []), n_rows, ended
    lo = starts if id_col == 0 else commas[:, id_col - 1] + 1
    hi = ends if id_col == n_columns - 1 else commas[:, id_col]
    width = hi - lo
    if (width <= 0).any() or (width > _ID_WIDTH).any():
        return None
    # An id differs from the line before's if its width does, or one of its bytes: one column of bytes at a
    # time, each position k read only where the id has it (zero elsewhere, as past the block's end).
    differs = width[1:] != width[:-1]
    for k in range(int(width.max())):
        inside = width > k
        byte = np.where(inside, a[np.minimum(lo + k, a.size - 1)], 0)
        if ((byte == _SPACE) | (byte == _TAB)).any():
            return None
        differs |= byte[1:] != byte[:-1]
    change = np.flatnonzero(differs) + 1
    firsts = [0, *change.tolist()]
    try:
        names = [buf[lo[i]:hi[i]].decode("utf-8") for i in firsts]
    except UnicodeDecodeError:
        return None
    return names, firsts, n_rows, ended


def _id_runs_by_line(path: Path, id_col: int | None, n_columns: int) -> list[tuple[str, int, int]] | None:
    """Runs of equal ids by splitting lines on commas; ``None`` if the file needs the csv module."""
    runs: list[tuple[str, int, int]] = []
    current, start, k = None, 0, 0
    trailing_blank = False
    with _open(path) as fh:
        next(fh)
        for line in fh:
            if not line.strip():
                trailing_blank = True  # loadtxt skips it; row numbers stay right only if nothing follows
                continue
            if trailing_blank or '"' in line or line.count(",") != n_columns - 1:
                return None
            tid = "0" if id_col is None else line.split(",", id_col + 1)[id_col].strip()
            if tid != current:
                if current is not None:
                    runs.append((current, start, k))
                current, start = tid, k
            k += 1
    if current is not None:
        runs.append((current, start, k))
    return runs


def _data_lines(path: Path) -> int | None:
    """Lines after the header, less the blank lines that close the file; ``None`` for a NUL byte or a lone CR.

    ``loadtxt`` skips blank lines, so its rows are the file's lines after the header
    only if this count equals them.  A NUL byte would vanish from a ``bytes`` id
    (numpy pads with NULs), and a lone CR ends a line for ``loadtxt`` but not here.
    """
    newlines, size, last, cr_before = 0, 0, b"", False
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            if b"\0" in block:
                return None
            a = np.frombuffer(block, dtype=np.uint8)
            newline = a == _NEWLINE
            newlines += int(np.count_nonzero(newline))  # 4x faster than bytes.count
            cr = a == _CR
            if cr_before and not newline[0] or cr[:-1].any() and (cr[:-1] & ~newline[1:]).any():
                return None
            cr_before, size, last = bool(cr[-1]), size + len(block), block
        if not size or cr_before:
            return None
        fh.seek(max(0, size - _ID_SAMPLE))
        lines = fh.read().split(b"\n")
    n_lines = newlines + (0 if last.endswith(b"\n") else 1)
    if last.endswith(b"\n"):
        lines.pop()  # what follows the last newline is no line
    blank_tail = 0
    while len(lines) > 1 and lines[-1] in (b"", b"\r"):
        lines.pop()
        blank_tail += 1
    return n_lines - 1 - blank_tail


def _id_field_width(widest: int) -> int:
    """The id field's bytes when the file's first ids are ``widest`` bytes long (see :data:`_PARSED_ID_BYTES`).

    An id that fills the field may have been cut, so ids up to one byte less are read.
    """
    return -(-(min(_ID_WIDTH, max(_PARSED_ID_BYTES, 2 * widest)) + 1) // 8) * 8


def _parsed_id_width(path: Path, id_col: int) -> int:
    """The id field's width for :func:`_one_pass_table`, from the ids of the file's first :data:`_ID_SAMPLE` bytes."""
    with open(path, "rb") as fh:
        fh.readline()
        sample = fh.read(_ID_SAMPLE).split(b"\n")[:-1]
    widest = max((len(line.split(b",", id_col + 1)[id_col]) for line in sample if line.count(b",") >= id_col),
                 default=0)
    return _id_field_width(widest)


def _one_pass_table(path: Path, header, index, roles) -> _Table | None:
    """The table from one ``loadtxt`` pass, the ids parsed as bytes; ``None`` if it does not settle the file.

    Every column of the header is a field, so a row with more or fewer fields than
    the header is refused by ``loadtxt`` itself.  Each run of equal ids is checked by
    its first id (the others equal it): not empty, not cut at the field's width, and
    printable ASCII without spaces or quotes.  Anything else is left to
    :func:`_fast_table`'s byte scan, which reads those ids too.
    """
    numeric = [r for r in _NUMERIC if r in index]
    id_col = index.get("trajectory_id")
    try:  # a file gone or unreadable since its header was read: the csv module's path names it
        n_rows = _data_lines(path)
        if n_rows is None:
            return None
        if n_rows == 0:
            return _Table({r: np.empty(0) for r in numeric}, [], None)
        # Whole 8-byte words for the id (its field is padded to them anyway) and aligned numbers: each column
        # is then a view with a stride of whole float64s, as torch.from_numpy and numpy's fast loops want.
        width = _parsed_id_width(path, id_col) if id_col is not None else 0
    except OSError:
        return None
    role_of = {index[r]: r for r in numeric}
    fields = [(role_of[k], np.float64) if k in role_of else
              ("trajectory_id", f"S{width}") if k == id_col else (f"unused {k}", "S1") for k in range(len(header))]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, comments=None, dtype=np.dtype(fields, align=True),
                          ndmin=1, encoding="utf-8-sig")
    except (ValueError, UnicodeError, OSError):
        return None
    if data.shape[0] != n_rows:
        return None
    numbers = {r: data[r] for r in numeric}
    if id_col is None:
        return _Table(numbers, [("0", 0, n_rows)], None)
    ids = data["trajectory_id"]
    firsts = [0, *(np.flatnonzero(ids[1:] != ids[:-1]) + 1).tolist()]
    names = [bytes(ids[k]) for k in firsts]
    if any(not name or len(name) == width or not all(0x21 <= b < 0x7f and b != _QUOTE for b in name)
           for name in names):
        return None
    ends = [*firsts[1:], n_rows]
    return _Table(numbers, [(name.decode("ascii"), a, b) for name, a, b in zip(names, firsts, ends)], None)


def _fast_table(path: Path, header, index, roles) -> _Table | None:
    numeric = [r for r in _NUMERIC if r in index]
    try:
        runs = _id_runs(path, index.get("trajectory_id"), len(header))
        if runs is None:
            return None
        n_rows = runs[-1][2] if runs else 0
        if n_rows == 0:
            return _Table({r: np.empty(0) for r in numeric}, [], None)
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[index[r] for r in numeric], comments=None,
                          dtype=np.float64, ndmin=2, encoding="utf-8-sig")
    except (ValueError, UnicodeDecodeError, OSError):
        return None
    if data.shape[0] != n_rows or any(not tid for tid, _, _ in runs):
        return None
    return _Table({r: data[:, i] for i, r in enumerate(numeric)}, runs, None)


def _number_error(path: Path, column: str, values, lines) -> DatasetError:
    for text, line in zip(values, lines):
        try:
            float(text)
        except ValueError:
            return DatasetError(f"{path}: row {line}, column {column}: {text[:40]!r} is not a number")
    return DatasetError(f"{path}: column {column} holds a value that is not a number")


def _slow_table(path: Path, header, index, roles) -> _Table:
    """Row by row with the csv module, in chunks: exact messages for every kind of bad row."""
    numeric = [r for r in _NUMERIC if r in index]
    parts = {r: [] for r in numeric}
    lines_all, runs = [], []
    current, start, k = None, 0, 0
    with _open(path) as fh:
        reader = csv.reader(fh)
        try:
            next(reader)
            while True:
                chunk = list(itertools.islice(reader, _CHUNK))
                if not chunk:
                    break
                first_line = reader.line_num - len(chunk) + 1
                rows, lines = [], []
                for j, row in enumerate(chunk):
                    if not row or all(not c.strip() for c in row):
                        continue
                    if len(row) != len(header):
                        raise DatasetError(f"{path}: row {first_line + j} has {len(row)} fields, "
                                           f"the header has {len(header)}")
                    rows.append(row)
                    lines.append(first_line + j)
                if not rows:
                    continue
                cols = list(zip(*rows))
                for r in numeric:
                    try:
                        parts[r].append(np.array(cols[index[r]], dtype=np.float64))
                    except ValueError:
                        raise _number_error(path, roles[r], cols[index[r]], lines) from None
                ids = cols[index["trajectory_id"]] if "trajectory_id" in index else ("0",) * len(rows)
                for tid, line in zip(ids, lines):
                    tid = tid.strip()
                    if not tid:
                        raise DatasetError(f"{path}: row {line} has an empty {roles['trajectory_id']}")
                    if tid != current:
                        if current is not None:
                            runs.append((current, start, k))
                        current, start = tid, k
                    k += 1
                lines_all.append(np.array(lines, dtype=np.int64))
        except csv.Error as exc:
            raise DatasetError(f"{path}: line {reader.line_num}: {exc}") from None
        except UnicodeDecodeError as exc:
            raise DatasetError(f"{path}: line {reader.line_num + 1} is not UTF-8 text ({exc.reason})") from None
    if current is not None:
        runs.append((current, start, k))
    numbers = {r: np.concatenate(p) if p else np.empty(0) for r, p in parts.items()}
    return _Table(numbers, runs, np.concatenate(lines_all) if lines_all else np.empty(0, dtype=np.int64))


def _read_table(path: Path, roles: dict[str, str], required: Sequence[str],
                missing_hint: str = "") -> tuple[_Table, dict[str, int]]:
    header, index = _header(path, roles, required, missing_hint)
    old_limit = csv.field_size_limit()
    csv.field_size_limit(_FIELD_LIMIT)
    try:
        table = (_one_pass_table(path, header, index, roles) or _fast_table(path, header, index, roles)
                 or _slow_table(path, header, index, roles))
    finally:
        csv.field_size_limit(old_limit)
    return table, index


def _trajectories(path: Path, table: _Table, need_f: bool) -> tuple[list[Trajectory], dict, dict]:
    """Group the rows into trajectories by id, in order of first appearance; also their ``dr``, ``d2r``."""
    order: dict[str, list[tuple[int, int]]] = {}
    for tid, a, b in table.runs:
        order.setdefault(tid, []).append((a, b))
    trajs, row_of, derivatives = [], {}, {}
    for tid, spans in order.items():
        idx = np.concatenate([np.arange(a, b) for a, b in spans]) if len(spans) > 1 else None
        pick = (lambda x, a=spans[0][0], b=spans[0][1]: x[a:b]) if idx is None else (lambda x, idx=idx: x[idx])
        f = pick(table.numbers["f"]) if need_f else None
        trajs.append(Trajectory(tid, pick(table.numbers["t"]), pick(table.numbers["r"]), f))
        derivatives[tid] = {role: pick(table.numbers[role]) for role in ("dr", "d2r") if role in table.numbers}
        row = (lambda i, a=spans[0][0]: a + i) if idx is None else (lambda i, idx=idx: int(idx[i]))
        line_of = (lambda i, row=row: f"row {row(i) + 2}") if table.lines is None else \
            (lambda i, row=row, lines=table.lines: f"row {int(lines[row(i)])}")
        row_of[tid] = line_of
    return trajs, row_of, derivatives


def _grid_hint(hint: str, index: dict[str, int], roles: dict[str, str]) -> str:
    """``hint``, and :data:`NO_ID_HINT` where the file has no id column."""
    if "trajectory_id" in index:
        return hint
    return "; ".join(filter(None, (hint, NO_ID_HINT.format(column=roles["trajectory_id"]))))


def read_csv_dataset(path: "str | os.PathLike", *, columns: str | None = None) -> Dataset:
    """Read and validate a CSV dataset (``trajectory_id,t,r,f`` unless ``columns`` says otherwise)."""
    path = Path(path)
    roles = {k: v for k, v in parse_columns(columns).items() if k in _DATASET_ROLES}
    table, index = _read_table(path, roles, ("t", "r", "f"), COLUMNS_HINT)
    trajs, row_of, _ = _trajectories(path, table, need_f=True)
    return assemble(trajs, source=str(path), row_of=row_of, need_input=True,
                    hint=_grid_hint(CSV_GRID_HINT, index, roles))


def read_reference_csv(path: "str | os.PathLike", *, columns: str | None = None,
                       sample_rate: float | None = None, hint: str = "") -> Dataset:
    """Read references to run the filter on: a CSV with ``t,r`` and optionally ``trajectory_id``.

    With ``sample_rate``, a trajectory that is not uniform at it is taken as
    waypoints, with the optional columns ``dr`` and ``d2r`` as their velocities
    and accelerations, and sampled at it on the spline JointTrajectoryController
    runs (:func:`~pgnn_ffw_ros.core.waypoints.resample_waypoints`).  What was
    resampled is in ``preprocessing["resampled"]``: per trajectory, the number
    of waypoints, the method and the warnings.  ``hint`` follows the refusal of
    a ``t`` that is not uniform (what the caller offers for waypoints).

    Returns a :class:`Dataset` whose trajectories have ``f = None``.
    """
    path = Path(path)
    roles = parse_columns(columns)
    if sample_rate is None:
        roles = {k: v for k, v in roles.items() if k in _DATASET_ROLES}
    table, index = _read_table(path, roles, ("t", "r"))
    trajs, row_of, derivatives = _trajectories(path, table, need_f=False)
    resampled = {}
    if sample_rate is not None:
        for k, tr in enumerate(trajs):
            given = derivatives[tr.trajectory_id]
            try:
                w = resample_unless_sampled(tr.t, tr.r, sample_rate=sample_rate, velocities=given.get("dr"),
                                            accelerations=given.get("d2r"))
            except SignalError as exc:
                # A second trajectory without its own id, maybe (not where t itself is not finite).
                backwards = bool(np.all(np.isfinite(tr.t)) and np.any(tr.t[1:] < tr.t[:-1]))
                no_id = _grid_hint("", index, roles) if backwards else ""
                raise DatasetError(f"{path}: trajectory {tr.trajectory_id!r}: {exc}"
                                   + (f"; {no_id}" if no_id else "")) from None
            if w is not None:
                trajs[k] = Trajectory(tr.trajectory_id, w.time, w.positions[:, 0], None)
                row_of.pop(tr.trajectory_id, None)  # its samples are no longer the file's rows
                resampled[tr.trajectory_id] = {"waypoints": tr.t.size, "method": w.method,
                                               "warnings": list(w.warnings)}
    ds = assemble(trajs, source=str(path), row_of=row_of, need_input=False, hint=_grid_hint(hint, index, roles))
    ds.preprocessing["has_trajectory_id"] = "trajectory_id" in index
    ds.preprocessing["resampled"] = resampled
    return ds


def csv_writer(fh):
    r"""The csv module's writer with ``\n`` line ends, not its default ``\r\n`` (the readers take both)."""
    return csv.writer(fh, lineterminator="\n")


def write_reference_csv(path: "str | os.PathLike", t, r, *, trajectory_id: str | None = None) -> None:
    """Write one reference as a ``t,r`` CSV (with ``trajectory_id`` if given), atomically."""
    def write(fh):
        w = csv_writer(fh)
        w.writerow((["trajectory_id"] if trajectory_id is not None else []) + ["t", "r"])
        for ti, ri in zip(np.asarray(t), np.asarray(r)):
            w.writerow(([trajectory_id] if trajectory_id is not None else []) + [repr(float(ti)), repr(float(ri))])

    atomic_write(path, write, error=DatasetError)


def write_csv_dataset(dataset: Dataset, path: "str | os.PathLike") -> None:
    """Write a dataset as ``trajectory_id,t,r,f`` rows, atomically (full float64 precision)."""
    def write(fh):
        w = csv_writer(fh)
        w.writerow(["trajectory_id", "t", "r", "f"])
        for tr in dataset.trajectories:
            for row in zip(tr.t, tr.r, tr.f):
                w.writerow([tr.trajectory_id] + [repr(float(x)) for x in row])

    atomic_write(path, write, error=DatasetError)
