# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A machine's recording as a dataset: one joint's stamped samples cut into trajectories.

A ros2_control machine logs ``sensor_msgs/JointState`` once per control sample
while it moves, many moves in one recording.  By Definition 1 of the paper the
input that produced the measured output satisfies ``aᵀỹ + g(ỹ) = f`` whatever
controller produced it, so ``r := y`` (measured position) and ``f := u``
(applied effort) is a dataset for the inverse dynamics.

:func:`segment_recording` turns the stamps into uniform trajectories:

* the sample period ``T`` is the median interval of the stamps;
* each interval must lie within ``grid_tolerance · T`` of a whole number of
  periods (real stamps jitter); otherwise the stamp is refused, naming it;
* an interval of two or more periods splits the recording there: a missing
  sample (up to ``max_gap`` periods) or a gap between moves;
* a rest longer than ``split_at_rest`` seconds, where velocity and effort are
  both at noise level, splits it too, keeping half of that rest on either side
  (so each trajectory starts and ends at rest, as eq. 3 assumes);
* a sample whose position or effort is NaN or inf (a sensor's "not measured")
  is left out, and splits the recording as a missing sample does;
* segments with fewer than ``min_samples`` samples are dropped, each named by
  its start time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import DatasetError
from ..options import option, validate_fields

__all__ = ["DatasetOptions", "Segmentation", "segment_recording", "noise_level"]


@dataclass(frozen=True)
class DatasetOptions:
    """How a dataset file is read; every field is an option of ``pgnn-ffw`` and of ``trainer_node``."""

    columns: str | None = option(None, "CSV: the column of each role, ROLE=COLUMN[,...] with roles trajectory_id, t, "
                                       "r, f (default: those names)", "text", off="", ros_name="dataset_columns")
    topic: str = option("joint_states", "bag: topic of a sensor_msgs/JointState recording (with or without '/')",
                        "text", ros_name="dataset_topic")
    joint: str | None = option(None, "bag: the joint whose measured position is r and effort is f; needed when the "
                                     "messages name more than one", "text", off="", ros_name="dataset_joint")
    max_gap: float = option(5.0, "recording: a jump in the stamps longer than this many sample periods separates "
                                 "two moves", "float", low=1.0, low_open=True, ros_name="dataset_max_gap")
    split_at_rest: float | None = option(0.5, "recording: split at rests longer than this [s], where velocity and "
                                              "effort are at noise level", "float", low=0.0, low_open=True, off=0.0,
                                         ros_name="dataset_split_at_rest")
    grid_tolerance: float = option(0.1, "recording: how far a stamp may lie from the uniform grid, as a fraction of "
                                        "a period", "float", low=0.0, high=0.5, high_open=True,
                                   ros_name="dataset_grid_tolerance")
    min_samples: int = option(200, "recording: drop segments with fewer samples", "int", low=2, high=10**9,
                              ros_name="dataset_min_samples")

    def __post_init__(self) -> None:
        validate_fields(self)

    def replace(self, **changes) -> "DatasetOptions":
        return replace(self, **changes)


@dataclass
class Segmentation:
    """The result of :func:`segment_recording`."""

    sample_rate: float
    segments: list[tuple[int, int]]  # [start, stop) indices of the samples
    notes: list[str] = field(default_factory=list)  # what was split or dropped, one line each


def noise_level(x: np.ndarray) -> float:
    """A robust noise level of ``x``: ``max(4σ, 2q)``.

    ``σ = 1.4826 · median|Δx| / √2`` is the standard deviation of white noise
    on ``x`` (differences cancel the slow signal), and ``q`` the smallest
    nonzero step, the quantum of quantised data.
    """
    d = np.abs(np.diff(x))
    if d.size == 0:
        return 0.0
    sigma = 1.4826 * float(np.median(d)) / math.sqrt(2.0)
    tiny = 1e-12 * max(float(np.max(np.abs(x))), 1e-300)
    steps = d[d > tiny]
    quantum = float(steps.min()) if steps.size else 0.0
    return max(4.0 * sigma, 2.0 * quantum, tiny)


def _grid_breaks(stamps_ns: np.ndarray, options: DatasetOptions, name: str) -> tuple[float, np.ndarray, list[str]]:
    """The period [ns] and the indices after which the grid breaks (missing samples or gaps)."""
    d = np.diff(stamps_ns).astype(np.float64)
    back = np.flatnonzero(d <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise DatasetError(f"{name}: the stamps go backwards or repeat at t = {stamps_ns[i] * 1e-9:.9f} s "
                           f"(sample {i}, after {stamps_ns[i - 1] * 1e-9:.9f} s)")
    period = float(np.median(d))
    q = d / period
    k = np.rint(q)
    off = np.flatnonzero(np.abs(q - k) > options.grid_tolerance)
    if off.size:
        i = int(off[0]) + 1
        raise DatasetError(f"{name}: the stamp at t = {stamps_ns[i] * 1e-9:.9f} s lies {abs(q[i - 1] - k[i - 1]):.0%} "
                           f"of a period off the uniform grid of {1e9 / period:.6g} Hz "
                           f"(tolerance {options.grid_tolerance:.0%}); the stamps are not a sampled signal")
    breaks = np.flatnonzero(k >= 2)
    notes = []
    for i in breaks:
        missing = int(k[i]) - 1
        if k[i] <= options.max_gap:
            notes.append(f"{missing} missing sample(s) at t = {stamps_ns[i] * 1e-9:.6f} s: split there")
    return period, breaks, notes


def _rests(velocity: np.ndarray, effort: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of at least ``min_len`` samples where velocity and effort are at noise level.

    Velocity is at noise level sample by sample.  Effort is judged on the middle
    half of the run, where a feedback loop has settled: it must stay within twice
    its noise level of its median (a constant load, such as gravity, is a rest;
    a force that changes while the axis stands still, such as a push against a
    stop, is not).
    """
    still = np.abs(velocity) <= noise_level(velocity)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    f_noise = 2.0 * noise_level(effort)
    out = []
    for a, b in zip(edges[::2], edges[1::2]):
        quarter = (b - a) // 4
        middle = effort[a + quarter:b - quarter]
        if b - a >= min_len and np.max(np.abs(middle - np.median(middle))) <= f_noise:
            out.append((int(a), int(b)))
    return out


def segment_recording(stamps_ns, position, effort, velocity=None, *, options: DatasetOptions | None = None,
                      name: str = "recording") -> Segmentation:
    """Cut one joint's samples into trajectories (see the module docstring).

    Parameters
    ----------
    stamps_ns : array_like of int
        The samples' stamps in nanoseconds.
    position, effort : array_like
        ``r`` and ``f`` of each sample.
    velocity : array_like, optional
        Measured velocity, used to find rests; else the backward difference of position.
    """
    options = options or DatasetOptions()
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if stamps.size < 2:
        raise DatasetError(f"{name}: {stamps.size} sample(s); a recording needs at least 2")
    period, breaks, notes = _grid_breaks(stamps, options, name)
    fs = 1e9 / period
    position, effort = np.asarray(position, dtype=np.float64), np.asarray(effort, dtype=np.float64)
    pieces = np.split(np.arange(stamps.size), breaks + 1)
    bad, left_out = ~(np.isfinite(position) & np.isfinite(effort)), None
    if bad.any():  # a sensor's NaN or inf is a sample the machine did not measure: a missing sample
        good = [piece[~bad[piece]] for piece in pieces]
        pieces = [run for g in good if g.size for run in np.split(g, np.flatnonzero(np.diff(g) > 1) + 1)]
        first = int(np.flatnonzero(bad)[0])
        left_out = (f"left out {int(bad.sum())} sample(s) whose position or effort is not finite (the first at "
                    f"t = {(stamps[first] - stamps[0]) * 1e-9:.3f} s), splitting the recording there")
        notes.append(left_out)
    segments: list[tuple[int, int]] = []
    if velocity is None or not np.all(np.isfinite(velocity)):
        with np.errstate(invalid="ignore"):
            velocity = fs * np.diff(position, prepend=position[0])
    for piece in pieces:
        a, b = int(piece[0]), int(piece[-1]) + 1
        if options.split_at_rest is None:
            segments.append((a, b))
            continue
        min_len = max(2, int(round(options.split_at_rest * fs)))
        keep = min_len // 2
        v = np.asarray(velocity[a:b])
        if not np.all(np.isfinite(v)):  # the difference across a left-out sample: this piece's own
            v = fs * np.diff(position[a:b], prepend=position[a])
        rests = _rests(v, effort[a:b], min_len)
        start = a
        for ra, rb in rests:
            if ra > 0:  # a move before this rest: it ends half a rest into it
                segments.append((start, a + ra + keep))
            start = a + rb - keep
        if not rests or rests[-1][1] < b - a:  # a move after the last rest
            segments.append((start, b))
        if rests:
            notes.append(f"split at {len(rests)} rest(s) longer than {options.split_at_rest:g} s")
    kept = []
    for a, b in segments:
        if b - a < options.min_samples:
            notes.append(f"dropped the segment at t = {(stamps[a] - stamps[0]) * 1e-9:.3f} s: {b - a} samples, "
                         f"fewer than min_samples = {options.min_samples}")
        else:
            kept.append((a, b))
    if not kept:
        longest = max(b - a for a, b in segments) if segments else 0
        raise DatasetError(f"{name}: no segment long enough: {len(segments)} segment(s), the longest has {longest} "
                           f"samples, min_samples is {options.min_samples}{'; ' + left_out if left_out else ''}")
    return Segmentation(fs, kept, notes)
