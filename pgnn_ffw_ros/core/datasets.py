"""Datasets ``D = {r_j, f̂_j}`` of references and optimal inputs: files and checks.

Two formats, both documented in the README:

* **CSV**: a header ``trajectory_id,t,r,f`` and one row per sample.
* **rosbag2** (MCAP or sqlite3, through the ``rosbags`` library, no ROS
  install needed): each trajectory is a ``trajectory_msgs/msg/JointTrajectory``
  on topic ``reference`` (one point per sample, ``positions[0] = r``) and a
  JointTrajectory on topic ``input`` with ``effort[0] = f`` at the same
  points, paired by ``header.stamp``.  A trajectory's id in a bag is its
  ``header.frame_id`` when set, else its index in stamp order.

Validation names the trajectory and, where it applies, the row (CSV line) or
point.  It checks increasing, uniform time (from which ``f_s`` follows), equal
lengths, finite values, and one sample rate for the whole dataset;
:func:`validate_for_basis` adds ``N_j > N_θ`` and full column rank of
``M(r_j)`` (Assumption 3).
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .errors import DatasetError, SignalError
from .signals import Basis, check_full_rank, regressor

__all__ = [
    "Trajectory",
    "Dataset",
    "read_dataset",
    "write_dataset",
    "read_reference_csv",
    "write_reference_csv",
    "validate_for_basis",
    "preprocess",
    "DATASET_FORMATS",
]

DATASET_FORMATS = ("csv", "mcap", "sqlite3")
_UNIFORM_RTOL = 1e-6


@dataclass
class Trajectory:
    """One reference ``r_j`` with its optimal input ``f̂_j``, sampled at times ``t``."""

    trajectory_id: str
    t: np.ndarray
    r: np.ndarray
    f: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.r.size)


@dataclass
class Dataset:
    """Trajectories that share one sample rate ``f_s``."""

    trajectories: list[Trajectory]
    sample_rate: float
    source: str = ""
    preprocessing: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.trajectories)

    @property
    def n_samples(self) -> int:
        return sum(len(tr) for tr in self.trajectories)

    def fingerprint(self) -> str:
        """SHA-256 of the sample rate, ids and samples: names the data a model was trained on."""
        h = hashlib.sha256()
        h.update(repr(float(self.sample_rate)).encode())
        for tr in self.trajectories:
            h.update(tr.trajectory_id.encode() + b"\0")
            h.update(np.ascontiguousarray(tr.r, dtype="<f8").tobytes())
            if tr.f is not None:
                h.update(np.ascontiguousarray(tr.f, dtype="<f8").tobytes())
        return h.hexdigest()


def sample_rate_of(t: np.ndarray, *, name: str, row_of=lambda i: f"sample {i}") -> float:
    """``f_s = 1/Δt`` of strictly increasing, uniform times, or a :class:`DatasetError` naming the row."""
    if t.size < 2:
        raise DatasetError(f"{name}: needs at least 2 samples to know its sample rate, got {t.size}")
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        i = int(bad[0]) + 1
        raise DatasetError(f"{name}: time is not increasing at {row_of(i)} (t = {float(t[i])!r} after {float(t[i - 1])!r})")
    # The median step is robust to the one bad step the message should point at.
    step = float(np.median(dt))
    dev = np.abs(dt - step)
    bad = np.flatnonzero(dev > _UNIFORM_RTOL * step + 1e-12 * max(1.0, abs(t[-1])))
    if bad.size:
        i = int(bad[0]) + 1
        raise DatasetError(
            f"{name}: sampling is not uniform at {row_of(i)} (step {float(dt[i - 1]):.9g} s, expected {step:.9g} s)"
        )
    # f_s from the whole span: more accurate than one rounded step.
    return (t.size - 1) / float(t[-1] - t[0])


def _finite(values: np.ndarray, *, name: str, column: str, row_of) -> None:
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"{name}: {column} is {float(values[i])!r} at {row_of(i)}; NaN and inf are not allowed")


def _assemble(trajectories: list[Trajectory], *, source: str, rows: dict[str, list[int]] | None,
              need_input: bool) -> Dataset:
    if not trajectories:
        raise DatasetError(f"{source}: the dataset holds no trajectories")
    rates = []
    for tr in trajectories:
        name = f"{source}: trajectory {tr.trajectory_id!r}"
        if rows is not None:
            lines = rows[tr.trajectory_id]
            row_of = lambda i, lines=lines: f"row {lines[i]}"  # noqa: E731
        else:
            row_of = lambda i: f"point {i}"  # noqa: E731
        if need_input and tr.f is None:
            raise DatasetError(f"{name}: no input samples f")
        if tr.f is not None and tr.f.size != tr.r.size:
            raise DatasetError(f"{name}: {tr.r.size} reference samples but {tr.f.size} input samples")
        _finite(tr.t, name=name, column="t", row_of=row_of)
        _finite(tr.r, name=name, column="r", row_of=row_of)
        if tr.f is not None:
            _finite(tr.f, name=name, column="f", row_of=row_of)
        rates.append(sample_rate_of(tr.t, name=name, row_of=row_of))
    fs = rates[0]
    for tr, rate in zip(trajectories, rates):
        if abs(rate - fs) > 1e-6 * fs:
            raise DatasetError(
                f"{source}: trajectory {tr.trajectory_id!r} is sampled at {rate:.9g} Hz but "
                f"trajectory {trajectories[0].trajectory_id!r} at {fs:.9g} Hz; one dataset needs one rate"
            )
    return Dataset(trajectories, float(fs), source=source)


# --------------------------------------------------------------------- CSV

def _read_csv_columns(path: Path, required: Sequence[str], optional: Sequence[str] = ()):
    try:
        fh = open(path, newline="")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot open ({exc.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise DatasetError(f"{path}: the file is empty") from None
        missing = [c for c in required if c not in header]
        if missing:
            raise DatasetError(f"{path}: missing column(s) {missing}; the header is {header}")
        idx = {c: header.index(c) for c in list(required) + [c for c in optional if c in header]}
        records: list[tuple[int, list[str]]] = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise DatasetError(f"{path}: row {lineno} has {len(row)} fields, the header has {len(header)}")
            records.append((lineno, row))
    return idx, records


def _number(text: str, *, path: Path, lineno: int, column: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise DatasetError(f"{path}: row {lineno}, column {column}: {text!r} is not a number") from None


def _group_csv(path: Path, idx, records, columns: Sequence[str]):
    groups: dict[str, dict[str, list]] = {}
    for lineno, row in records:
        tid = row[idx["trajectory_id"]].strip() if "trajectory_id" in idx else "0"
        if not tid:
            raise DatasetError(f"{path}: row {lineno} has an empty trajectory_id")
        g = groups.setdefault(tid, {"rows": [], **{c: [] for c in columns}})
        g["rows"].append(lineno)
        for c in columns:
            g[c].append(_number(row[idx[c]], path=path, lineno=lineno, column=c))
    return groups


def _read_csv(path: Path) -> Dataset:
    idx, records = _read_csv_columns(path, ("trajectory_id", "t", "r", "f"))
    groups = _group_csv(path, idx, records, ("t", "r", "f"))
    trajs = [Trajectory(tid, np.array(g["t"]), np.array(g["r"]), np.array(g["f"])) for tid, g in groups.items()]
    return _assemble(trajs, source=str(path), rows={tid: g["rows"] for tid, g in groups.items()}, need_input=True)


def read_reference_csv(path: "str | os.PathLike") -> Dataset:
    """Read references to run the filter on: a CSV with ``t,r`` and optionally ``trajectory_id``.

    Returns a :class:`Dataset` whose trajectories have ``f = None``.
    """
    path = Path(path)
    idx, records = _read_csv_columns(path, ("t", "r"), ("trajectory_id",))
    groups = _group_csv(path, idx, records, ("t", "r"))
    trajs = [Trajectory(tid, np.array(g["t"]), np.array(g["r"])) for tid, g in groups.items()]
    ds = _assemble(trajs, source=str(path), rows={tid: g["rows"] for tid, g in groups.items()}, need_input=False)
    ds.preprocessing["has_trajectory_id"] = "trajectory_id" in idx
    return ds


def _atomic_text(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", newline="") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_reference_csv(path: "str | os.PathLike", t, r, *, trajectory_id: str | None = None) -> None:
    """Write one reference as a ``t,r`` CSV (with ``trajectory_id`` if given)."""
    path = Path(path)

    def write(fh):
        w = csv.writer(fh)
        w.writerow((["trajectory_id"] if trajectory_id is not None else []) + ["t", "r"])
        for ti, ri in zip(np.asarray(t), np.asarray(r)):
            w.writerow(([trajectory_id] if trajectory_id is not None else []) + [repr(float(ti)), repr(float(ri))])

    _atomic_text(path, write)


def _write_csv(dataset: Dataset, path: Path) -> None:
    def write(fh):
        w = csv.writer(fh)
        w.writerow(["trajectory_id", "t", "r", "f"])
        for tr in dataset.trajectories:
            for row in zip(tr.t, tr.r, tr.f):
                w.writerow([tr.trajectory_id] + [repr(float(x)) for x in row])

    _atomic_text(path, write)


# ------------------------------------------------------------------ rosbag2

_TOPIC_REFERENCE = "reference"
_TOPIC_INPUT = "input"
_MSGTYPE = "trajectory_msgs/msg/JointTrajectory"


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _trajectory_msg(ts, stamp_ns: int, frame_id: str, joint: str, t: np.ndarray, values: np.ndarray, field_name: str):
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Header = T["std_msgs/msg/Header"]
    Point = T["trajectory_msgs/msg/JointTrajectoryPoint"]
    Msg = T[_MSGTYPE]
    empty = np.empty(0, dtype=np.float64)
    t_rel = t - t[0]
    points = []
    for ti, vi in zip(t_rel, values):
        sec = int(math.floor(ti))
        nsec = int(round((ti - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        arr = np.array([vi], dtype=np.float64)
        kw = {"positions": empty, "velocities": empty, "accelerations": empty, "effort": empty}
        kw[field_name] = arr
        points.append(Point(**kw, time_from_start=Duration(sec=sec, nanosec=nsec)))
    header = Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000), frame_id=frame_id)
    return Msg(header=header, joint_names=[joint], points=points)


def _write_bag(dataset: Dataset, path: Path, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    if path.exists():
        raise DatasetError(f"{path}: exists already; rosbag2 writers only create new bags")
    ts = _typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        c_ref = writer.add_connection(_TOPIC_REFERENCE, _MSGTYPE, typestore=ts)
        c_in = writer.add_connection(_TOPIC_INPUT, _MSGTYPE, typestore=ts)
        for j, tr in enumerate(dataset.trajectories):
            # One second apart per trajectory, so stamps are unique and ordered.
            stamp = (j + 1) * 1_000_000_000
            ref = _trajectory_msg(ts, stamp, tr.trajectory_id, "joint", tr.t, tr.r, "positions")
            inp = _trajectory_msg(ts, stamp, tr.trajectory_id, "joint", tr.t, tr.f, "effort")
            writer.write(c_ref, stamp, ts.serialize_cdr(ref, _MSGTYPE))
            writer.write(c_in, stamp, ts.serialize_cdr(inp, _MSGTYPE))


def _read_bag(path: Path) -> Dataset:
    from rosbags.rosbag2 import Reader

    ts = _typestore()
    try:
        reader_cm = Reader(path)
        reader_cm.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise DatasetError(f"{path}: cannot read as rosbag2 ({exc})") from None
    refs: dict[int, object] = {}
    inputs: dict[int, object] = {}
    try:
        conns = [c for c in reader_cm.connections if c.topic.lstrip("/") in (_TOPIC_REFERENCE, _TOPIC_INPUT)]
        for c in conns:
            if c.msgtype != _MSGTYPE:
                raise DatasetError(f"{path}: topic {c.topic!r} has type {c.msgtype}, expected {_MSGTYPE}")
        for conn, _, raw in reader_cm.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            target = refs if conn.topic.lstrip("/") == _TOPIC_REFERENCE else inputs
            if key in target:
                raise DatasetError(f"{path}: two messages on {conn.topic!r} share header.stamp {key} ns")
            target[key] = msg
    finally:
        reader_cm.close()
    if not refs:
        raise DatasetError(f"{path}: no JointTrajectory messages on topic {_TOPIC_REFERENCE!r}")
    trajs = []
    for j, key in enumerate(sorted(refs)):
        ref = refs[key]
        tid = ref.header.frame_id or str(j)
        name = f"{path}: trajectory {tid!r} (stamp {key} ns)"
        if key not in inputs:
            raise DatasetError(f"{name}: no message on {_TOPIC_INPUT!r} with the same header.stamp")
        inp = inputs[key]
        t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in ref.points])
        r = _single_values(ref.points, "positions", name)
        f = _single_values(inp.points, "effort", name)
        if len(inp.points) != len(ref.points):
            raise DatasetError(f"{name}: {len(ref.points)} reference points but {len(inp.points)} input points")
        t_in = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in inp.points])
        off = np.flatnonzero(np.abs(t_in - t) > 1e-9)
        if off.size:
            raise DatasetError(f"{name}: point {int(off[0])} has a different time_from_start in 'input'")
        trajs.append(Trajectory(tid, t, r, f))
    extra = sorted(set(inputs) - set(refs))
    if extra:
        raise DatasetError(f"{path}: input message with header.stamp {extra[0]} ns has no reference")
    return _assemble(trajs, source=str(path), rows=None, need_input=True)


def _single_values(points, field_name: str, name: str) -> np.ndarray:
    out = np.empty(len(points))
    for i, p in enumerate(points):
        vals = getattr(p, field_name)
        if len(vals) != 1:
            raise DatasetError(f"{name}: point {i} has {len(vals)} {field_name}, expected 1 (one joint)")
        out[i] = vals[0]
    return out


# ------------------------------------------------------------------ public

def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in DATASET_FORMATS:
            raise DatasetError(f"unknown dataset format {fmt!r}; choose from {list(DATASET_FORMATS)}")
        return fmt
    if path.is_dir():
        mcaps = list(path.glob("*.mcap"))
        return "mcap" if mcaps else "sqlite3"
    if path.suffix == ".mcap":
        return "mcap"
    if path.suffix in (".db3", ".sqlite3"):
        return "sqlite3"
    return "csv"


def read_dataset(path: "str | os.PathLike", *, format: str | None = None) -> Dataset:
    """Read and validate a dataset from CSV or a rosbag2 directory (MCAP or sqlite3).

    The format follows from the path unless given: a directory is a bag.
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or directory")
    fmt = _format_of(path, format)
    if fmt == "csv":
        if path.is_dir():
            raise DatasetError(f"{path}: is a directory, expected a CSV file")
        return _read_csv(path)
    bag = path if path.is_dir() else path.parent
    return _read_bag(bag)


def write_dataset(dataset: Dataset, path: "str | os.PathLike", *, format: str = "csv") -> None:
    """Write a dataset as CSV (atomically) or as a new rosbag2 directory (``mcap`` or ``sqlite3``)."""
    path = Path(path)
    if format not in DATASET_FORMATS:
        raise DatasetError(f"unknown dataset format {format!r}; choose from {list(DATASET_FORMATS)}")
    for tr in dataset.trajectories:
        if tr.f is None:
            raise DatasetError(f"trajectory {tr.trajectory_id!r} has no input f to write")
    if format == "csv":
        _write_csv(dataset, path)
    else:
        _write_bag(dataset, path, format)


def validate_for_basis(dataset: Dataset, basis: "Basis | str | Iterable[str]") -> list[np.ndarray]:
    """Check Assumption 3 for every trajectory and return the regressors ``M(r_j)``.

    Raises :class:`DatasetError` naming the trajectory when ``N_j ≤ N_θ`` or
    ``M(r_j)`` is rank deficient.
    """
    basis = Basis.parse(basis)
    out = []
    for tr in dataset.trajectories:
        M = regressor(tr.r, dataset.sample_rate, basis)
        try:
            check_full_rank(M, basis, name=f"trajectory {tr.trajectory_id!r}")
        except SignalError as exc:
            raise DatasetError(f"{dataset.source}: {exc}") from None
        out.append(M)
    return out


def preprocess(dataset: Dataset, *, lowpass_hz: float | None = None, decimate: int = 1,
               filter_order: int = 4) -> Dataset:
    """Optional conditioning of measured data before differentiation.

    ``lowpass_hz`` applies a zero-phase Butterworth low-pass (``filtfilt``) of
    ``filter_order`` to ``r`` and ``f``; ``decimate`` keeps every K-th sample
    after a zero-phase anti-aliasing filter (``scipy.signal.decimate``).
    """
    from scipy import signal

    if decimate is None:
        decimate = 1
    if int(decimate) != decimate or decimate < 1:
        raise DatasetError(f"decimate must be a positive integer, got {decimate!r}")
    decimate = int(decimate)
    fs = dataset.sample_rate
    if lowpass_hz is not None:
        if not (math.isfinite(lowpass_hz) and 0 < lowpass_hz < fs / 2):
            raise DatasetError(f"lowpass cut-off must be in (0, f_s/2) = (0, {fs / 2:g}) Hz, got {lowpass_hz!r}")
    if lowpass_hz is None and decimate == 1:
        return dataset
    sos = signal.butter(filter_order, lowpass_hz, fs=fs, output="sos") if lowpass_hz is not None else None
    out = []
    for tr in dataset.trajectories:
        r, f, t = tr.r, tr.f, tr.t
        try:
            if sos is not None:
                r = signal.sosfiltfilt(sos, r)
                f = signal.sosfiltfilt(sos, f) if f is not None else None
            if decimate > 1:
                r = signal.decimate(r, decimate, ftype="iir", zero_phase=True)
                f = signal.decimate(f, decimate, ftype="iir", zero_phase=True) if f is not None else None
                t = t[::decimate]
        except ValueError as exc:
            raise DatasetError(f"trajectory {tr.trajectory_id!r}: too short to filter ({exc})") from None
        out.append(Trajectory(tr.trajectory_id, t, r, f))
    ds = Dataset(out, fs / decimate, source=dataset.source,
                 preprocessing={"lowpass_hz": lowpass_hz, "decimate": decimate, "filter_order": filter_order})
    return ds
