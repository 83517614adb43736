# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Datasets ``D = {r_j, f̂_j}``: the data model, its checks, its file formats and its conditioning.

==================  ==========================================================
module              what
==================  ==========================================================
``dataset``         :class:`Trajectory`, :class:`Dataset`
``validation``      the checks every dataset passes (uniform time, one rate, Assumption 3)
``csv_format``      CSV files, read column-wise
``bag_format``      rosbag2: JointState recordings and JointTrajectory pairs
``bag_recovery``    the messages of a bag that was never closed, into a new bag
``recording``       cutting a machine's recording into trajectories
``preprocessing``   zero-phase low-pass and decimation
==================  ==========================================================
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import DatasetError
from .bag_format import STORAGES, BagWriter, read_bag_dataset, write_pairs_bag, write_recording_bag
from .bag_recovery import Recovery, recover_bag, recovered_path
from .csv_format import read_csv_dataset, read_reference_csv, write_csv_dataset, write_reference_csv
from .dataset import Dataset, Trajectory
from .preprocessing import preprocess
from .recording import DatasetOptions, segment_recording
from .validation import assemble, validate_for_basis

__all__ = [
    "DATASET_FORMATS", "BagWriter", "Dataset", "DatasetOptions", "Recovery", "Trajectory", "assemble", "preprocess",
    "read_dataset", "read_reference_csv", "recover_bag", "recovered_path", "segment_recording",
    "validate_for_basis", "write_dataset", "write_recording_bag", "write_reference_csv",
]

DATASET_FORMATS = ("csv", *STORAGES)


def format_of(path: Path, fmt: str | None = None) -> str:
    """The format of ``path``: ``fmt`` if given, else from the path (a directory is a bag)."""
    if fmt is not None:
        if fmt not in DATASET_FORMATS:
            raise DatasetError(f"unknown dataset format {fmt!r}; choose from {list(DATASET_FORMATS)}")
        return fmt
    if path.is_dir():
        return "mcap" if list(path.glob("*.mcap")) else "sqlite3"
    if path.suffix == ".mcap":
        return "mcap"
    if path.suffix in (".db3", ".sqlite3"):
        return "sqlite3"
    return "csv"


def read_dataset(path: "str | os.PathLike", *, format: str | None = None,
                 options: DatasetOptions | None = None) -> Dataset:
    """Read and validate a dataset: a CSV file or a rosbag2 directory (MCAP or sqlite3).

    ``options`` says how (CSV columns; the bag's topic and joint; how a
    recording is cut into trajectories).
    """
    path = Path(path)
    options = options or DatasetOptions()
    if not path.exists():
        # exists() follows links, and says False for a missing target or a loop of links
        why = "a symbolic link to no file (its target is missing, or the links loop)" if path.is_symlink() \
            else "no such file or directory"
        raise DatasetError(f"{path}: {why}")
    fmt = format_of(path, format)
    if fmt == "csv":
        return read_csv_dataset(path, columns=options.columns)
    return read_bag_dataset(path if path.is_dir() else path.parent, options)


def write_dataset(dataset: Dataset, path: "str | os.PathLike", *, format: str = "csv") -> None:
    """Write a dataset as CSV (atomically) or as a new rosbag2 directory (``mcap`` or ``sqlite3``, pairs layout)."""
    path = Path(path)
    if format not in DATASET_FORMATS:
        raise DatasetError(f"unknown dataset format {format!r}; choose from {list(DATASET_FORMATS)}")
    for tr in dataset.trajectories:
        if tr.f is None:
            raise DatasetError(f"trajectory {tr.trajectory_id!r} has no input f to write")
    if format == "csv":
        write_csv_dataset(dataset, path)
    else:
        write_pairs_bag(dataset, path, format)
