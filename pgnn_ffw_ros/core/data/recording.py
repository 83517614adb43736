# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A machine's recording as a dataset: one joint's stamped samples cut into trajectories.

A ros2_control machine logs ``sensor_msgs/JointState`` once per control sample
while it moves, many moves in one recording.  By Definition 1 of the paper the
input that produced the measured output satisfies ``aᵀỹ + g(ỹ) = f`` whatever
controller produced it, so ``r := y`` (measured position) and ``f := u``
(applied effort) is a dataset for the inverse dynamics.

:func:`segment_recording` turns the stamps into uniform trajectories:

* samples logged after later-stamped ones (messages delivered late: the
  stamps step back by up to ``max_gap`` periods) are put in stamp order, with
  a note, where so ordered they lie on their grid; a step back that leaves two
  samples less than a period apart (a clock set back by a few periods) is
  refused;
* a sample that repeats the one before it, stamp and values, is a message
  logged twice and is left out (counted in a note); one stamp with two sets of
  values is refused;
* stamps that go back by more (a clock set back, a simulation restarted)
  separate two stretches, as a gap does, with a note: no sample is lost;
* a continuous joint's angle that its driver wraps to one turn is unwrapped
  (:func:`unwrap_turns`);
* each interval is rounded to a whole number of periods ``T``, the median
  interval: real stamps jitter.  A sample stamped more than
  ``grid_tolerance · T`` off the grid between neighbours on it (a control loop
  that ran late) is taken as missing; other intervals that far off are rounded
  all the same and counted, and more than :data:`MAX_OFF_GRID_SHARE` of them is
  refused as not a sampled signal;
* the sample rate is :func:`recorded_rate`: the least-squares slope of the
  stamps on their grid index, taken as a whole number of Hz where it is one
  within three standard errors (controller_manager's ``update_rate`` is an
  integer).  The median interval of jittered stamps is off by about 1e-4 (10 µs
  of jitter at 1 kHz), and a model trained at 999.909 Hz refused every
  reference at 1 kHz;
* an interval of more than ``max_gap`` periods separates two stretches (a
  gap between moves, or a pause of the recorder);
* a hole, that is missing samples (an interval of 2 to ``max_gap`` periods) or
  samples whose position or effort is NaN or inf (a sensor's "not measured"),
  is filled when it is at most ``max_gap − 1`` samples long: cubic in position
  through the 3 samples on either side, linear in effort.  A longer hole splits.
  A split inside a move would start the next trajectory moving, and eq. (3)
  assumes rest before the first sample: its first acceleration would be a
  velocity times ``f_s``, which wrecks the estimate of the mass;
* so each stretch starts where the axis is first still for
  :data:`REST_AT_START` samples (:func:`still_samples`: the velocity, resolved
  to 0.1% of its peak, at its noise level or under 0.1% of the peak); what
  moves before is left out, a stretch that never rests starts at its first
  reversal, and one that neither rests nor reverses is dropped, each with a
  note;
* a rest longer than ``split_at_rest`` seconds, where the axis is still and
  the effort constant, splits a stretch, keeping half of that rest on either
  side (so each trajectory starts and ends at rest);
* a piece in which the axis never moves (a rest cut off by holes) is left
  out, counted in a note: it does not excite the basis (Assumption 3);
* segments with fewer than ``min_samples`` samples are dropped, each named by
  its start time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import DatasetError
from ..options import option, validate_fields
from .preprocessing import SHORTEST_FILTERABLE

__all__ = ["DatasetOptions", "Segment", "Segmentation", "segment_recording", "noise_level", "recorded_rate",
           "unwrap_turns"]

#: Valid samples on either side of a hole that its interpolation passes through.
FILL_NEIGHBOURS = 3
#: Samples at rest that a trajectory starts with: eq. (3) assumes the system at rest before its first sample.
REST_AT_START = 5
#: Steps of a velocity or an effort below this fraction of its largest value are round-off, not a quantum.  A
#: velocity that a driver or this reader computes as ``f_s · Δposition`` carries round-off of about
#: ``eps · |position| · f_s`` (1e-12 m/s at 1 m and 4 kHz, ~1e-12 of a 1 m/s peak); a real quantum, an encoder
#: count times ``f_s``, is 1e-7 m/s for a 1 nm encoder at 100 Hz, 1e-8 of a 10 m/s peak.
ROUNDOFF = 1e-9
#: The axis is still below this fraction of its peak velocity, or below its velocity's noise (:func:`still_samples`).
STILL_FRACTION = 1e-3
#: The peak velocity is this percentile of |v|: one glitch (an encoder's wrap, a bad sample) must not set it.
PEAK_PERCENTILE = 99.9
#: A warning when more than this share of the grid's samples within the stretches is missing or not finite: a
#: recorder that loses messages.  Filled holes are interpolated, and a move cut by a longer hole is left out after
#: it: on the test machine's recording, 10% lost moved the model-only mass by 0.2%, 20% by 0.4%, 30% by up to 1.4%,
#: 40% by up to 7% (README, *Dataset formats*).
MISSING_WARNING = 0.1
#: A warning when the motion left out (after a hole that splits a move, or before the first rest) is more than
#: this share of it and of what is kept: few samples lost, a recorder that stalls now and then for ``max_gap``
#: periods or more, can leave most of the moves out without the warning of :data:`MISSING_WARNING`.
MOTION_LEFT_OUT_WARNING = 0.25
#: ``max_gap``'s default [sample periods].  A hole of up to ``MAX_GAP − 1`` samples is filled; a longer one splits
#: a move, and what moves after it before the next rest is left out (a trajectory starts at rest).  On 60
#: simulated closed-loop recordings (100 Hz–4 kHz, 10–40% of the messages lost at random, or bursts of 5–9
#: lost; a script outside the repository) the model-only mass came out within 2% of the plant's in 47 with 10,
#: in 38 with 5 (within 10%: 56 and 50), and 1.0–20× more samples reached training in the 46 where they differed.
MAX_GAP = 10.0
#: The longest average [s] that resolves the velocity: short against a rest (``split_at_rest``, 0.5 s by default).
MAX_VELOCITY_WINDOW = 0.02


@dataclass(frozen=True)
class DatasetOptions:
    """How a dataset file is read; every field is an option of ``pgnn-ffw`` and of ``trainer_node``."""

    columns: str | None = option(None, "CSV: the column of each role, ROLE=COLUMN[,...] with roles trajectory_id, t, "
                                       "r, f (default: those names)", "text", off="", ros_name="dataset_columns")
    topic: str = option("joint_states", "bag: topic of a sensor_msgs/JointState recording (with or without '/')",
                        "text", ros_name="dataset_topic")
    joint: str | None = option(None, "bag: the joint whose measured position is r and effort is f; needed when the "
                                     "messages name more than one", "text", off="", ros_name="dataset_joint")
    max_gap: float = option(MAX_GAP, "recording: a jump in the stamps longer than this many sample periods "
                                     "separates two moves; shorter ones, and runs of up to max_gap - 1 NaN samples, "
                                     "are filled, and samples stamped up to this many periods before the one logged "
                                     "before them are put in stamp order",
                            "float", low=1.0, low_open=True, ros_name="dataset_max_gap")
    split_at_rest: float | None = option(0.5, "recording: split at rests longer than this [s], where the axis is "
                                              "still and the effort constant", "float", low=0.0, low_open=True, off=0.0,
                                         ros_name="dataset_split_at_rest")
    grid_tolerance: float = option(0.25, "recording: how far an interval of the stamps may lie from a whole number of "
                                         "periods, as a fraction of a period (a late sample beyond it is taken as "
                                         "missing)", "float", low=0.0, high=0.5, high_open=True,
                                   ros_name="dataset_grid_tolerance")
    # What the filters take is data.  A count of 200 dropped every move under 2 s at 100 Hz: on the 18 of 45
    # simulated closed-loop recordings at 100 Hz where keeping them (from 28 or 32 samples) changed the data, J_P's
    # error on the test moves went from 0.046 to 0.026 (geometric mean of 30; 18 better, 9 worse, one 8.1×), the
    # model alone's from 0.049 to 0.048; at 200 Hz–8 kHz (114 recordings) nothing changed, and of 60 lossy
    # ones (100 Hz–4 kHz) one changed (CHANGELOG).  A script outside the repository, 2026-12-25.
    min_samples: int = option(SHORTEST_FILTERABLE, "recording: drop segments with fewer samples (by default, "
                                                   "fewer than the zero-phase filters take)", "int", low=2,
                              high=10**9, ros_name="dataset_min_samples")

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.columns is not None:
            from .csv_format import parse_columns  # csv_format reads with these options: no import at the top

            parse_columns(self.columns)  # a bad mapping is refused with the options, not at the first read

    def replace(self, **changes) -> "DatasetOptions":
        return replace(self, **changes)


@dataclass(frozen=True)
class Segment:
    """One trajectory of a recording, on the uniform grid: ``position[k]`` and ``effort[k]`` at ``start_ns + kT``."""

    start_ns: int
    position: np.ndarray
    effort: np.ndarray


@dataclass
class Segmentation:
    """The result of :func:`segment_recording`."""

    sample_rate: float
    segments: list[Segment]
    notes: list[str] = field(default_factory=list)  # what was filled, split or dropped, one line each
    #: What can make θ wrong, one line each (:data:`MISSING_WARNING`).
    warnings: list[str] = field(default_factory=list)


def noise_level(x: np.ndarray, *, lag: int = 1, order: int = 1) -> float:
    """A robust noise level of ``x``: ``max(4σ, 2q)``.

    ``σ = 1.4826 · median|Δⁿ x| / √C(2n, n)`` is the standard deviation of
    white noise on ``x``, from its ``n``-th differences at ``lag`` (``order``
    ``n``: differences cancel the slow signal, a second one also a steady
    slope, such as a velocity's while the axis accelerates; a ``lag`` as long
    as a moving average's window compares independent values), and ``q`` the
    smallest step between neighbours above round-off (:data:`ROUNDOFF` of
    ``max|x|``), the quantum of quantised data.
    """
    if x.size <= order * lag:
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # values near the largest float: inf, as large as they are
        diff = x
        for _ in range(order):
            diff = diff[lag:] - diff[:-lag]
        diff = np.where(np.isnan(diff), np.inf, np.abs(diff))  # inf − inf: as large as they are
        sigma = 1.4826 * float(np.median(diff)) / math.sqrt(math.comb(2 * order, order))
        d = np.abs(np.diff(x))
    tiny = ROUNDOFF * max(float(np.max(np.abs(x))), 1e-300)
    steps = d[d > tiny]
    quantum = float(steps.min()) if steps.size else 0.0
    return max(4.0 * sigma, 2.0 * quantum, tiny)


def still_samples(velocity: np.ndarray, fs: float) -> np.ndarray:
    """Where the axis is still: ``|v̄| ≤ max(noise level of v̄, STILL_FRACTION · peak)``.

    ``v̄`` is the velocity averaged, centred, over ``w`` samples.  A velocity
    measured as ``f_s · Δposition`` steps in ``q · f_s`` for an encoder of
    quantum ``q``: 0.05 m/s for 10 µm at 5 kHz, as fast as the slow phases of
    a move, which would pass for rests.  Over ``w`` samples its mean steps in
    ``q · f_s / w``, and so does its noise, so ``w = ⌈2 · noise level(v) /
    (STILL_FRACTION · peak)⌉`` (at most :data:`MAX_VELOCITY_WINDOW` seconds)
    brings the noise to half the threshold.  The floor ``STILL_FRACTION ·
    peak`` is what "still" means where there is no noise at all (a simulation),
    so that a velocity decaying towards zero is still before it underflows.
    The noise levels come from second differences (:func:`noise_level`):
    first differences of a stretch that is mostly motion (one cut off by holes)
    measure its acceleration, which passed 0.04 m/s for still, and a trajectory
    started moving.
    """
    v = np.asarray(velocity, dtype=np.float64)
    peak = float(np.percentile(np.abs(v), PEAK_PERCENTILE)) if v.size else 0.0
    if peak == 0.0:
        return np.abs(v) == 0.0
    floor = STILL_FRACTION * peak
    if not 0.0 < floor < math.inf:  # a peak so small that its fraction underflows (a damaged file's), or infinite
        return np.abs(v) <= peak
    ratio = 2.0 * noise_level(v, order=2) / floor
    # At least 1: a stretch of one sample has no noise level (0), and a window of 0 would compare nothing.
    w = max(1, min(math.ceil(ratio) if math.isfinite(ratio) else v.size, max(1, int(MAX_VELOCITY_WINDOW * fs)),
                   v.size))
    if w > 1:
        # A direct sum over full windows (not a running sum: its round-off would grow with the recording),
        # the edges held at the nearest full window's mean so that every value steps in q · f_s / w.
        mean = np.convolve(v, np.full(w, 1.0 / w), mode="valid")
        v = np.concatenate([np.full((w - 1) // 2, mean[0]), mean, np.full(w // 2, mean[-1])])
    return np.abs(v) <= max(noise_level(v, lag=w, order=2), floor)


#: A recording with more intervals off the grid than this share is refused: its stamps are not a sampled signal.
MAX_OFF_GRID_SHARE = 0.05


def _off_grid(d: np.ndarray, period: float, options: DatasetOptions) -> np.ndarray:
    """Which intervals ``d`` [ns] lie more than ``grid_tolerance`` off a whole number of periods (gaps aside)."""
    q = d / period
    # A gap of more than max_gap periods separates two stretches and need not fall on the grid: thousands of
    # periods of a pause carry the median period's error times thousands.
    return (np.abs(q - np.rint(q)) > options.grid_tolerance) & (q <= options.max_gap)


def _late_samples(stamps: np.ndarray, columns: list, options: DatasetOptions) -> tuple[np.ndarray, list, int]:
    """Leave out each sample stamped off the grid between neighbours on it (a control loop that ran late).

    Such a sample makes two intervals off the grid, ``1 + δ`` and ``1 − δ``
    periods, whose sum is on it; left out, it is a missing sample, which the
    hole filling interpolates from its neighbours (its value was read at the
    late time, not at the grid's).  A first or last sample off the grid is left
    out too.  Returns the stamps and columns without them, and their number.
    """
    d = np.diff(stamps).astype(np.float64)
    if d.size < 2:
        return stamps, columns, 0
    period = float(np.median(d))
    off = _off_grid(d, period, options) & (d > 0)  # a step back is _grid_steps's: a break or a refusal
    if not off.any():
        return stamps, columns, 0
    merged = _off_grid(d[:-1] + d[1:], period, options)
    late = np.zeros(stamps.size, dtype=bool)
    late[1:-1] = off[:-1] & off[1:] & ~merged
    late[0] = off[0] and not off[1]
    late[-1] = off[-1] and not off[-2]
    # two late samples in a row are not one late sample: leave those intervals to _grid_steps
    late[1:] &= ~late[:-1]
    if not late.any():
        return stamps, columns, 0
    keep = ~late
    return stamps[keep], [None if c is None else c[keep] for c in columns], int(late.sum())


def unwrap_turns(position: np.ndarray) -> tuple[np.ndarray, int]:
    """A continuous joint's angle wrapped to one turn, unwrapped; returns it and the number of wraps undone.

    A position that spans at most one turn (2π, as ``[-π, π)`` or ``[0, 2π)``)
    and jumps by more than half a turn between two samples is an angle that a
    driver wraps: each such jump is taken back by whole turns (``numpy.unwrap``).
    Left wrapped, each jump is a velocity of 2π·f_s, whose derivatives wreck θ
    (a simulated rotary joint trained a mass of 0.0 for 0.01).  NaN samples are
    skipped; anything else is returned as it is, with 0.
    """
    finite = np.isfinite(position)
    x = position[finite]
    if x.size < 2 or np.ptp(x) > 2 * np.pi * (1 + 1e-9):
        return position, 0
    wraps = int(np.count_nonzero(np.abs(np.diff(x)) > np.pi))
    if not wraps:
        return position, 0
    out = position.copy()
    out[finite] = np.unwrap(x)
    return out, wraps


def _grid_steps(stamps_ns: np.ndarray, options: DatasetOptions,
                name: str) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The median period [ns], each interval in whole periods (at least 1), and where the grid breaks.

    Returns the period, the steps, the indices of the intervals off the grid,
    and those of the steps back (each a break: more than ``max_gap`` periods).

    A step is 1 on the grid and 2 or more past missing samples.  An interval
    more than ``grid_tolerance`` off a whole number of periods that no late
    sample explains (:func:`_late_samples`) is rounded all the same: splitting
    there would cut a move, and the pieces of a jittered recording, ending
    mid-move, took a model-only mass of 5 to 4.3 (one of them to -0.02).  More
    than :data:`MAX_OFF_GRID_SHARE` of the intervals off the grid is refused.
    """
    d = np.diff(stamps_ns).astype(np.float64)
    forward = d > 0
    period = float(np.median(d[forward])) if forward.any() else 1.0
    # A clock set back by more than max_gap periods starts a stretch of its own, as a gap does (steps back by
    # fewer periods are put in order before, by _in_stamp_order).
    back = np.flatnonzero(~forward)
    if back.size == d.size:
        i = int(back[0]) + 1
        raise DatasetError(f"{name}: the stamps go backwards at t = {stamps_ns[i] * 1e-9:.9f} s "
                           f"(sample {i}, after {stamps_ns[i - 1] * 1e-9:.9f} s), and never forward")
    q = np.where(forward, d, 0.0) / period
    k = np.rint(q).astype(np.int64)
    k[back] = int(math.floor(options.max_gap)) + 1
    off = np.flatnonzero(_off_grid(d, period, options) & forward)
    if off.size > MAX_OFF_GRID_SHARE * d.size:
        i = int(off[0]) + 1
        # Half the messages lost or more makes the median interval two periods or more, and the intervals of one
        # lie half a period off its grid; on the grid of half the median, they would not.
        halved = np.count_nonzero(_off_grid(d, period / 2, options) & forward) <= MAX_OFF_GRID_SHARE * d.size
        lossy = (f"; they lie on the grid of {2e9 / period:.6g} Hz: a recorder that lost half of the messages or "
                 "more, or most of the recording at half the rate of the rest (a controller restarted at another "
                 "update_rate), so that the median interval is two periods" if halved else "")
        raise DatasetError(f"{name}: {off.size} of {d.size} intervals lie more than {options.grid_tolerance:.0%} of a "
                           f"period off the uniform grid of {1e9 / period:.6g} Hz, the first at t = "
                           f"{stamps_ns[i] * 1e-9:.9f} s ({abs(q[i - 1] - k[i - 1]):.0%}); the stamps are not a "
                           f"sampled signal (more than {MAX_OFF_GRID_SHARE:.0%} of them; a loop that jitters more "
                           "needs a larger --grid-tolerance, parameter dataset_grid_tolerance, below 0.5; a clock set "
                           f"back while recording interleaves two stretches in the bag's order{lossy})")
    return period, np.maximum(k, 1), off, back


def recorded_rate(stamps_ns: np.ndarray, steps: np.ndarray, *, max_gap: float, off_grid=()) -> float:
    r"""The sample rate [Hz] of stamps on a grid: a least-squares fit, a whole number of Hz where it is one.

    With :math:`k_i` the grid index of sample :math:`i` (the cumulative
    ``steps``) and :math:`s_i` its stamp, within each stretch between gaps of
    more than ``max_gap`` periods (whose length is not known to a period) and
    the intervals ``off_grid`` (indices; a clock step there would tilt the fit),

    .. math:: \hat T = \frac{\sum_i (k_i - \bar k)(s_i - \bar s)}{\sum_i (k_i - \bar k)^2}

    with the means taken per stretch.  :math:`f_s = 10^9 / \hat T`, and the
    nearest integer instead when it lies within three standard errors of the
    fit (or 1e-9 of it, for stamps exactly on the grid).
    """
    num = den = 0.0
    breaks = steps > max_gap
    breaks[np.asarray(off_grid, dtype=np.int64)] = True
    pieces = np.split(np.arange(stamps_ns.size), np.flatnonzero(breaks) + 1)
    residual_sq, dof = 0.0, 0
    fits = []
    for piece in pieces:
        if piece.size < 2:
            continue
        k = np.concatenate([[0], np.cumsum(steps[piece[:-1]])]).astype(np.float64)
        s = (stamps_ns[piece] - stamps_ns[piece[0]]).astype(np.float64)
        k -= k.mean()
        s -= s.mean()
        num, den = num + float(k @ s), den + float(k @ k)
        fits.append((k, s))
    if den == 0:  # no stretch of two samples: nothing to fit, and nothing that will be kept
        return 1e9 / float(np.median(np.diff(stamps_ns)))
    period = num / den
    for k, s in fits:
        residual_sq += float(np.sum((s - period * k) ** 2))
        dof += k.size - 1
    dof -= 1
    se_period = math.sqrt(residual_sq / max(dof, 1) / den)
    fs = 1e9 / period
    nearest = float(round(fs))
    tolerance = max(3.0 * fs * se_period / period, 1e-9 * fs)
    return nearest if nearest > 0 and abs(fs - nearest) <= tolerance else fs


def _in_stamp_order(stamps: np.ndarray, columns: list, options: DatasetOptions,
                    name: str) -> tuple[np.ndarray, list, np.ndarray | None, int]:
    """Put samples that were logged after later-stamped ones back in their stamps' order.

    Returns the stamps and columns, the order taken (each sample's index in
    the recording; None where none moved) and the number of steps back put
    right (one per message delivered late).

    A recorder logs messages as they arrive, and the stamps say when each
    sample was taken: a message delivered late (another publisher thread, a
    relay) steps the stamps back by a few periods.  Each stretch between steps
    back of more than ``max_gap`` periods (a clock set back: breaks, for
    :func:`_grid_steps`) is sorted by stamp.  So ordered, a delivery's
    reordering leaves the samples on their grid.  A clock set back by less
    than ``max_gap`` periods instead leaves a sample of one side less than
    ``1 − grid_tolerance`` periods from one of the other, and is refused:
    which sample came when is not known there.  Two samples with one stamp are
    :func:`_without_repeats`'.
    """
    d = np.diff(stamps)
    back = d < 0
    if not back.any():
        return stamps, columns, None, 0
    forward = d > 0
    period = float(np.median(d[forward])) if forward.any() else 1.0
    small = back & (-d <= options.max_gap * period)
    if not small.any():
        return stamps, columns, None, 0  # only breaks
    edges = np.concatenate([[0], np.flatnonzero(back & ~small) + 1, [stamps.size]])
    order = np.concatenate([a + np.argsort(stamps[a:b], kind="stable") for a, b in zip(edges[:-1], edges[1:])])
    moved = order != np.arange(stamps.size)
    ordered = stamps[order]
    gaps = np.diff(ordered).astype(np.float64)
    near = np.flatnonzero((gaps > 0) & (gaps < (1.0 - options.grid_tolerance) * period)
                          & (moved[:-1] | moved[1:]))
    near = near[~np.isin(near + 1, edges)]  # across a break, stamps of the two sides need not be a period apart
    if near.size:
        i = int(np.flatnonzero(small)[0]) + 1
        raise DatasetError(f"{name}: the stamps go backwards at t = {stamps[i] * 1e-9:.9f} s (sample {i}, after "
                           f"{stamps[i - 1] * 1e-9:.9f} s), and in stamp order two samples lie "
                           f"{gaps[near[0]] / period:.2f} periods apart (at t = {ordered[near[0]] * 1e-9:.9f} s): "
                           "not messages logged out of order, but a clock set back by less than max_gap periods "
                           "while recording?")
    return ordered, [None if c is None else c[order] for c in columns], order, int(np.count_nonzero(small))


def _without_repeats(stamps: np.ndarray, columns: list, name: str,
                     index: np.ndarray | None = None) -> tuple[np.ndarray, list, int]:
    """Drop a sample that repeats the one before it, stamp and values (a message logged twice), counted.

    Two samples with one stamp and different values are refused: which one the
    axis did is unknown (two publishers of the joint, or a clock that stood
    still).  ``index``: each sample's number in the recording, to name it by
    (:func:`_in_stamp_order`'s order; default its place here).
    """
    repeat = np.flatnonzero(np.diff(stamps) == 0) + 1
    if not repeat.size:
        return stamps, columns, 0
    same = np.ones(repeat.size, dtype=bool)
    for c in columns:
        if c is not None:
            a, b = c[repeat], c[repeat - 1]
            same &= (a == b) | (np.isnan(a) & np.isnan(b))
    if not same.all():
        i = int(repeat[~same][0])
        first, second = sorted((i - 1, i) if index is None else (int(index[i - 1]), int(index[i])))
        raise DatasetError(f"{name}: samples {first} and {second} share the stamp t = {stamps[i] * 1e-9:.9f} s but not "
                           "their values (two publishers of the joint, or a clock that stood still or was set back "
                           "while recording?)")
    keep = np.ones(stamps.size, dtype=bool)
    keep[repeat] = False
    return stamps[keep], [None if c is None else c[keep] for c in columns], int(repeat.size)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _fill(values: np.ndarray, h0: int, h1: int, *, cubic: bool) -> None:
    """Interpolate the non-finite ``values`` in ``[h0, h1)`` through the finite ones around them.

    Those are the finite values in the hole (a NaN effort leaves its sample's
    position measured) and up to :data:`FILL_NEIGHBOURS` samples on either side.
    """
    from scipy.interpolate import CubicSpline

    window = np.arange(max(0, h0 - FILL_NEIGHBOURS), min(values.size, h1 + FILL_NEIGHBOURS))
    known = window[np.isfinite(values[window])]
    missing = np.arange(h0, h1)[~np.isfinite(values[h0:h1])]
    if missing.size == 0 or known.size == 0:  # nothing to fill, or nothing measured (velocity not published)
        return
    if cubic and known.size >= 4:
        values[missing] = CubicSpline(known, values[known])(missing)
    else:
        values[missing] = np.interp(missing, known, values[known])


def _rests(still: np.ndarray, effort: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of at least ``min_len`` samples where the axis is still and effort constant.

    ``still`` is :func:`still_samples`, sample by sample.  Effort is judged on the middle
    half of the run, where a feedback loop has settled: the medians of its two
    halves must agree within twice the effort's noise level (a constant load,
    such as gravity, is a rest; a force that drifts while the axis stands still,
    such as a push against a stop, is not).  Medians, because a loop holding a
    quantised axis answers each encoder count with a one-sample spike of
    ``k_d · q · f_s``, larger than the noise level when it is rare.
    """
    f_noise = 2.0 * noise_level(effort)
    out = []
    for a, b in _runs(still):
        if b - a < min_len:
            continue
        quarter = (b - a) // 4
        middle = effort[a + quarter:b - quarter]
        half = middle.size // 2
        if abs(float(np.median(middle[:half])) - float(np.median(middle[half:]))) <= f_noise:
            out.append((a, b))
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
        Measured velocity, used to find rests; else (or when it is one value throughout) the backward
        difference of position.
    """
    options = options or DatasetOptions()
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    position, effort = np.asarray(position, dtype=np.float64), np.asarray(effort, dtype=np.float64)
    velocity = None if velocity is None else np.asarray(velocity, dtype=np.float64)
    for what, c in (("position", position), ("effort", effort), ("velocity", velocity)):
        if c is not None and c.shape != stamps.shape:
            raise DatasetError(f"{name}: {c.size} {what} sample(s) for {stamps.size} stamps")
    notes: list[str] = []
    stamps, (position, effort, velocity), order, late = _in_stamp_order(stamps, [position, effort, velocity],
                                                                        options, name)
    if late:
        notes.append(f"put {late} sample(s) logged after later-stamped ones (a message delivered late) in stamp "
                     "order")
    stamps, (position, effort, velocity), repeats = _without_repeats(stamps, [position, effort, velocity], name,
                                                                     order)
    if repeats:
        notes.append(f"left out {repeats} sample(s) that repeat the one before, stamp and values (a message "
                     "logged twice)")
    if stamps.size < 2:
        raise DatasetError(f"{name}: {stamps.size} distinct sample(s); a recording needs at least 2")
    position, wraps = unwrap_turns(position)
    if wraps:
        notes.append(f"unwrapped {wraps} jump(s) of a whole turn: the position is a continuous joint's angle, "
                     "wrapped to one turn by its driver")
    stamps, (position, effort, velocity), late = _late_samples(stamps, [position, effort, velocity], options)
    ran_late = late  # of the missing samples below, these were logged, but off the grid
    if late:
        notes.append(f"took {late} sample(s) stamped more than {options.grid_tolerance:.0%} of a period off the grid, "
                     "between neighbours on it (a control loop that ran late), as missing")
    _, steps, off_grid, back = _grid_steps(stamps, options, name)
    if back.size:
        i = int(back[0]) + 1
        notes.append(f"split at {back.size} step(s) back of the stamps, by more than max_gap periods (a clock set "
                     f"back, or a simulation restarted): the first by {(stamps[i - 1] - stamps[i]) * 1e-9:.6g} s, at "
                     f"sample {i}; each side is a stretch of its own")
    if off_grid.size:
        notes.append(f"rounded {off_grid.size} interval(s) more than {options.grid_tolerance:.0%} of a period off the "
                     "grid to whole periods")
    fs = recorded_rate(stamps, steps, max_gap=options.max_gap, off_grid=off_grid)
    period = 1e9 / fs
    max_fill = int(math.floor(options.max_gap)) - 1  # missing samples in a jump of up to max_gap periods
    if velocity is not None:
        known, moved = velocity[np.isfinite(velocity)], position[np.isfinite(position)]
        if known.size and known.min() == known.max() and moved.size and moved.min() < moved.max():
            # A driver without a velocity interface may publish one value throughout: every sample would be
            # "still", and the whole recording one rest.
            notes.append(f"the recorded velocity is {float(known[0])!r} at every sample while the position moves: "
                         "rests are found from f_s · Δposition instead")
            velocity = None
    holes = {"filled": [0, 0, None], "split": [0, 0, None], "edge": [0, 0, None]}  # holes, samples, first [s]

    def count(kind: str, t_ns: int, n: int) -> None:
        c = holes[kind]
        c[0], c[1], c[2] = c[0] + 1, c[1] + n, c[2] if c[2] is not None else (t_ns - stamps[0]) * 1e-9

    segments: list[Segment] = []
    left_out = _LeftOut()
    slots = 0  # the grid's samples within the stretches
    gaps = np.flatnonzero(steps > options.max_gap)  # between moves, or the recorder paused: not filled
    for a, b in zip(np.concatenate([[0], gaps + 1]), np.concatenate([gaps + 1, [stamps.size]])):
        # The piece on its grid: a missing stamp, or a sensor's NaN or inf, is a hole in it.
        at = np.concatenate([[0], np.cumsum(steps[a:b - 1])])
        pos, eff, vel = (np.full(int(at[-1]) + 1, np.nan) for _ in range(3))
        slots += pos.size
        pos[at], eff[at] = position[a:b], effort[a:b]
        if velocity is not None:
            vel[at] = velocity[a:b]
        valid = np.isfinite(pos) & np.isfinite(eff)
        usable = valid.copy()
        t0 = int(stamps[a])
        for h0, h1 in _runs(~valid):
            if 0 < h0 and h1 < pos.size and h1 - h0 <= max_fill:
                # Split there instead, and the trajectory after it would start moving, against eq. (3): its
                # first accelerations would be a velocity times f_s, which wrecks θ's mass.
                _fill(pos, h0, h1, cubic=True)
                _fill(eff, h0, h1, cubic=False)
                _fill(vel, h0, h1, cubic=False)
                usable[h0:h1] = True
                count("filled", t0 + int(h0 * period), h1 - h0)
            else:
                count("split" if 0 < h0 and h1 < pos.size else "edge", t0 + int(h0 * period), h1 - h0)
        for s0, s1 in _runs(usable):
            segments += _moves(t0 + int(round(s0 * period)), pos[s0:s1], eff[s0:s1], vel[s0:s1], fs, options,
                               stamps[0], left_out)
    notes += left_out.notes(options)
    n, k, first = holes["filled"]
    if n:
        notes.insert(0, f"filled {k} missing or non-finite sample(s) in {n} hole(s) of up to {max_fill} samples "
                        f"(the first at t = {first:.3f} s): cubic in position, linear in effort")
    n, k, first = holes["split"]
    if n:
        notes.insert(0, f"split at {n} hole(s) of more than {max_fill} missing or non-finite samples ({k} in all; "
                        f"the first at t = {first:.3f} s)")
    n, k, first = holes["edge"]
    if n:
        notes.insert(0, f"left out {k} non-finite sample(s) at the start or end of a stretch (the first at "
                        f"t = {first:.3f} s)")
    kept = [seg for seg in segments if seg.position.size >= options.min_samples]
    short = [seg for seg in segments if seg.position.size < options.min_samples]
    if len(short) == 1:
        notes.append(f"dropped the segment at t = {(short[0].start_ns - stamps[0]) * 1e-9:.3f} s: "
                     f"{short[0].position.size} samples, fewer than min_samples = {options.min_samples}")
    elif short:
        notes.append(f"dropped {len(short)} segments of fewer than min_samples = {options.min_samples} samples "
                     f"({sum(seg.position.size for seg in short)} in all, the first at "
                     f"t = {(short[0].start_ns - stamps[0]) * 1e-9:.3f} s)")
    missing = sum(k for _, k, _ in holes.values())
    warnings = []
    moving, kept_seconds = left_out.moving_seconds(), sum(seg.position.size for seg in kept) / fs
    if missing > MISSING_WARNING * slots:
        lost = missing - ran_late
        causes = ([f"{lost} never logged or not finite: a recorder that loses messages (a best-effort "
                   "subscription, a queue too short), a sensor's dropouts, or a part recorded at a lower rate"]
                  if lost else [])
        causes += [f"{ran_late} logged off the grid: a control loop that ran late"] if ran_late else []
        warnings.append(
            f"{missing / slots:.0%} of the samples on the grid are missing ({missing} of {slots} within the "
            f"stretches; {holes['filled'][1]} filled): " + "; ".join(causes) + ". Filled samples are "
            "interpolated, and a move cut by a longer hole is left out after it"
            + (f" ({moving:.3f} s of motion left out)" if moving else "") + ", which can bias θ"
            + ("; record with a reliable subscription and a deeper queue" if lost else ""))
    elif kept and moving > MOTION_LEFT_OUT_WARNING * (moving + kept_seconds):
        warnings.append(
            f"{moving:.3f} s in which the axis was moving were left out, against {kept_seconds:.3f} s kept: a "
            "trajectory starts at rest (eq. 3), so "
            f"what moves after a hole of max_gap = {options.max_gap:g} periods or more, or before the first rest, "
            "is left out, which can bias θ; record without such holes (a recorder that stalls), or raise max_gap "
            "to fill them")
    if not kept:
        longest = max((seg.position.size for seg in segments), default=0)
        raise DatasetError(f"{name}: no segment long enough: {len(segments)} segment(s), the longest has {longest} "
                           f"samples, min_samples is {options.min_samples}" + "".join(f"; {n}" for n in notes[:3]))
    return Segmentation(fs, kept, notes, warnings)


@dataclass
class _LeftOut:
    """What :func:`_moves` leaves out of the stretches, each piece a ``(t, seconds)``.

    Each kind is summed in one note: a lossy recording has hundreds of stretches.
    """

    no_start: list = field(default_factory=list)  # neither rests nor reverses: no trajectory can start
    moving_start: list = field(default_factory=list)  # moving before its first rest
    at_reversal: list = field(default_factory=list)  # never rests: starts at its first reversal, ``(t, s, t_rev)``
    at_rest: list = field(default_factory=list)  # never moves
    rests_split: int = 0

    def moving_seconds(self) -> float:
        return _seconds(self.no_start) + _seconds(self.moving_start)

    def notes(self, options: DatasetOptions) -> list[str]:
        out = _summed(self.no_start, lambda t, d: f"dropped {d:.3f} s at t = {t:.3f} s: the axis never rests or "
                      "reverses there, and a trajectory must start at rest (eq. 3)",
                      lambda n, d, t: f"dropped {n} pieces ({d:.3f} s in all, the first at t = {t:.3f} s) in which "
                      "the axis never rests or reverses: a trajectory must start at rest (eq. 3)")
        out += _summed(self.at_reversal, lambda t, d, t_rev: f"the axis never rests in the {d:.3f} s at t = {t:.3f} "
                       f"s: its trajectory starts at the first reversal, t = {t_rev:.3f} s, where the velocity passes "
                       "through zero",
                       lambda n, d, t: f"the axis never rests in {n} stretches ({d:.3f} s in all, the first at "
                       f"t = {t:.3f} s): each trajectory starts at its first reversal, where the velocity passes "
                       "through zero")
        out += _summed(self.moving_start, lambda t, d: f"left out {d:.3f} s at t = {t:.3f} s, where the axis was "
                       "moving: a trajectory starts at rest (eq. 3)",
                       lambda n, d, t: f"left out {n} pieces, {d:.3f} s in all (the first at t = {t:.3f} s), where "
                       "the axis was moving: a trajectory starts at rest (eq. 3)")
        if self.rests_split:
            out.append(f"split at {self.rests_split} rest(s) longer than {options.split_at_rest:g} s")
        if self.at_rest:
            out.append(f"left out {len(self.at_rest)} piece(s) in which the axis never moves "
                       f"({_seconds(self.at_rest):.3f} s in all, the first at t = {self.at_rest[0][0]:.3f} s): a "
                       "rest alone does not excite the basis (Assumption 3)")
        return out


def _summed(pieces: list, one, many) -> list[str]:
    """The note on one piece left out, ``one(*piece)``, or on many, ``many(count, seconds, first t)``."""
    if len(pieces) == 1:
        return [one(*pieces[0])]
    return [many(len(pieces), _seconds(pieces), pieces[0][0])] if pieces else []


def _seconds(pieces: list) -> float:
    return sum(piece[1] for piece in pieces)


def _moves(start_ns: int, pos: np.ndarray, eff: np.ndarray, vel: np.ndarray, fs: float, options: DatasetOptions,
           t_zero: int, left_out: _LeftOut) -> list[Segment]:
    """A stretch of contiguous samples cut into moves: it starts at rest, and splits at long rests.

    A stretch that never rests (a continuous excitation, such as the EMPS record's) starts at its first
    reversal instead, where the velocity passes through zero: eq. (3)'s rest then holds for the velocity,
    and the first acceleration sample is about half the true one rather than a velocity times ``f_s``.
    A piece in which the axis is still at every sample, or whose position never changes (a recorded velocity
    can carry noise at rest), is left out, its start and length [s] added to ``left_out``: a rest alone
    excites no derivative of the basis (Assumption 3), and a rest cut off by holes, where the effort is not
    constant enough to split at, would refuse the whole dataset.  So is what else is left out.
    """
    v = vel if np.all(np.isfinite(vel)) else fs * np.diff(pos, prepend=pos[0])
    still = still_samples(v, fs)
    period_ns = 1e9 / fs
    t = (start_ns - t_zero) * 1e-9
    begin = next((a for a, b in _runs(still) if b - a >= REST_AT_START), None)
    if begin is None:
        flips = np.flatnonzero(np.signbit(v[1:]) != np.signbit(v[:-1]))
        if not flips.size:
            left_out.no_start.append((t, pos.size / fs))
            return []
        k = int(flips[0])
        begin = k if abs(v[k]) <= abs(v[k + 1]) else k + 1
        left_out.at_reversal.append((t, pos.size / fs, t + begin / fs))
    elif begin:
        left_out.moving_start.append((t, begin / fs))
    pieces = [(begin, pos.size)]
    if options.split_at_rest is not None:
        min_len = max(2, int(round(options.split_at_rest * fs)))
        keep = min_len // 2
        rests = _rests(still[begin:], eff[begin:], min_len)
        pieces, start = [], begin
        for ra, rb in rests:
            if ra > 0:  # a move before this rest: it ends half a rest into it
                pieces.append((start, begin + ra + keep))
            start = begin + rb - keep
        if not rests or rests[-1][1] < pos.size - begin:  # a move after the last rest
            pieces.append((start, pos.size))
        left_out.rests_split += len(rests)
    moving = []
    for a, b in pieces:
        if still[a:b].all() or np.ptp(pos[a:b]) == 0.0:  # still by its velocity, or by its position alone
            left_out.at_rest.append((t + a / fs, (b - a) / fs))
        else:
            moving.append(Segment(start_ns + int(round(a * period_ns)), pos[a:b].copy(), eff[a:b].copy()))
    return moving
