# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Time in one place: uniform sampling, sample-rate agreement, and ROS ``(sec, nanosec)`` times.

Every reference and every trajectory of a dataset is sampled uniformly (eq. 3
needs a fixed ``f_s``).  :func:`uniform_sample_rate` is the one check of that,
used for CSV files, bags and messages alike.  Its tolerance is relative to the
sample period, plus the resolution of the time stamps themselves: epoch times
near 1.7e9 s in float64 resolve only 0.24 µs, so a fixed tolerance relative to
``|t|`` would hide a dropped sample.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import DatasetError, PGNNError

__all__ = [
    "UNIFORM_RTOL",
    "RATE_RTOL",
    "NANOSECOND",
    "MAX_SAMPLE_RATE",
    "RATE_DIGITS",
    "uniform_sample_rate",
    "rates_match",
    "check_rate",
    "seconds_to_sec_nanosec",
    "sec_nanosec_to_seconds",
    "nanoseconds",
    "nanoseconds_to_sec_nanosec",
    "is_integer_multiple",
]

#: Allowed deviation of one step from the median step, as a fraction of the period.
UNIFORM_RTOL = 1e-6
#: Two sample rates are the same when they differ by less than this fraction.
RATE_RTOL = 1e-6
#: The resolution of ROS times (``builtin_interfaces`` Time and Duration).
NANOSECOND = 1e-9
#: Significant digits of a sample rate computed from the span of float times: the division's round-off (a few
#: ulps: 1000.0000000000001 Hz for 10,000 samples 1 ms apart, 4000.0000000000005 Hz for a recording's moves at
#: 4 kHz) goes, so that a model records the rate its data were sampled at; stamps resolve fewer digits.
RATE_DIGITS = 12
#: The highest sample rate [Hz]: one sample per nanosecond, the resolution of ROS times.  Below it, the fourth
#: derivative of a signal within ``checks.MAX_MAGNITUDE`` stays finite; far above it (a file's steps of
#: 1e-200 s) the derivatives and the noise estimate overflow.
MAX_SAMPLE_RATE = 1.0 / NANOSECOND


def uniform_sample_rate(t, *, name: str, where=lambda i: f"sample {i}", resolution: float | None = None,
                        error: type[PGNNError] = DatasetError, hint: str = "") -> float:
    """``f_s = (N − 1) / (t_{N−1} − t_0)`` of strictly increasing, uniform times.

    A step may deviate from the median step by ``UNIFORM_RTOL`` of it plus the
    stamps' ``resolution`` (default: 8 float64 ulps of the largest ``|t|``).

    Raises ``error`` naming ``where(i)``, the first sample that breaks the rule,
    followed by ``hint`` (what the caller accepts instead).
    """
    then = f"; {hint}" if hint else ""
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        raise error(f"{name}: needs at least 2 samples to know its sample rate, got {t.size}")
    with np.errstate(over="ignore", invalid="ignore"):  # refused below, naming the sample
        rel = t - t[0]
        dt = np.diff(rel)
    # One pass on the message path: a step is finite unless a time is NaN or inf, or the step overflows.
    if not np.isfinite(dt).all():
        finite = np.isfinite(t)
        if not finite.all():
            i = int(np.argmin(finite))
            raise error(f"{name}: the time at {where(i)} is {float(t[i])!r} (NaN and inf are not allowed){then}")
        i = int(np.argmin(np.isfinite(dt))) + 1
        raise error(f"{name}: the step to {where(i)} overflows (t = {float(t[i])!r} after {float(t[i - 1])!r})"
                    + then)
    if resolution is None:
        resolution = 8.0 * float(np.spacing(max(abs(float(t[0])), abs(float(t[-1])))))
    # Every step within [lo, hi] holds the median too, so hi − lo within the tolerance at lo passes each step
    # by the rule below, with two reductions instead of a median (NaN fails the test and takes the long way).
    lo, hi = float(dt.min()), float(dt.max())
    if lo > 0 and hi - lo <= UNIFORM_RTOL * lo + resolution:
        return _within_max_rate(_rate_of_span(t.size - 1, float(rel[-1])), name, error)
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        i = int(bad[0]) + 1
        raise error(f"{name}: time is not increasing at {where(i)} (t = {float(t[i])!r} after {float(t[i - 1])!r})"
                    + then)
    # The median step is robust to the one bad step the message should point at.
    step = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - step) > UNIFORM_RTOL * step + resolution)
    if off.size:
        i = int(off[0]) + 1
        raise error(f"{name}: sampling is not uniform at {where(i)} "
                    f"(step {float(dt[i - 1]):.9g} s, expected {step:.9g} s){then}")
    # f_s from the whole span: more accurate than one rounded step.
    return _within_max_rate(_rate_of_span(t.size - 1, float(rel[-1])), name, error)


def _rate_of_span(steps: int, span: float) -> float:
    """``steps / span`` to :data:`RATE_DIGITS` significant digits."""
    fs = steps / span
    return float(f"{fs:.{RATE_DIGITS}g}") if math.isfinite(fs) else fs


def _within_max_rate(fs: float, name: str, error: type[PGNNError]) -> float:
    # Without the caller's hint: the times are uniform, what they offer instead does not apply.
    if fs > MAX_SAMPLE_RATE:
        raise error(f"{name}: a sample rate of {fs:.6g} Hz, above {MAX_SAMPLE_RATE:g} Hz (one sample per "
                    "nanosecond, the resolution of ROS times)")
    return fs


def rates_match(a: float, b: float) -> bool:
    """Whether two sample rates are the same within :data:`RATE_RTOL`."""
    return abs(a - b) <= RATE_RTOL * max(abs(a), abs(b))


def check_rate(actual: float, expected: float, *, what: str, expected_what: str,
               error: type[PGNNError]) -> None:
    """Raise ``error`` unless ``actual`` matches ``expected`` (:func:`rates_match`), naming both."""
    if not rates_match(actual, expected):
        raise error(f"{what} is sampled at {actual:.9g} Hz but {expected_what} at {expected:.9g} Hz"
                    + _unit_hint(expected / actual))


#: Time units a logger may write instead of seconds, by how much they make a rate look lower.
_TIME_UNITS = {1e3: ("1000", "milliseconds"), 1e6: ("1e6", "microseconds"), 1e9: ("1e9", "nanoseconds")}


def _unit_hint(ratio: float) -> str:
    """Where a rate is off by a power of 1000 within 1%: the unit its times were likely written in."""
    for factor, (label, unit) in _TIME_UNITS.items():
        if abs(ratio / factor - 1.0) < 0.01:
            return f" (a factor of {label}: are its times in {unit}? They must be in seconds)"
    return ""


def seconds_to_sec_nanosec(t: float) -> tuple[int, int]:
    """``t`` [s] as ``(sec, nanosec)`` with ``0 ≤ nanosec < 1e9``, rounded to the nanosecond."""
    total = int(round(float(t) * 1e9))
    sec, nsec = divmod(total, 1_000_000_000)
    return int(sec), int(nsec)


def sec_nanosec_to_seconds(sec, nanosec):
    """``sec + 1e-9 · nanosec``, for scalars or arrays."""
    if isinstance(sec, np.ndarray) or isinstance(nanosec, np.ndarray):
        return np.asarray(sec, dtype=np.float64) + NANOSECOND * np.asarray(nanosec, dtype=np.float64)
    return float(sec) + NANOSECOND * float(nanosec)


def nanoseconds_to_sec_nanosec(total_ns):
    """Integer nanoseconds (scalar or array) as ``(sec, nanosec)`` with ``0 ≤ nanosec < 1e9``."""
    return divmod(total_ns, 1_000_000_000) if not isinstance(total_ns, np.ndarray) else \
        np.divmod(total_ns, np.int64(1_000_000_000))


def nanoseconds(sec: int, nanosec: int) -> int:
    """A ROS time as integer nanoseconds."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def is_integer_multiple(x: float, step: float, tolerance: float) -> bool:
    """Whether ``x`` is within ``tolerance`` (a fraction of ``step``) of a whole number of steps."""
    q = x / step
    return abs(q - round(q)) <= tolerance and round(q) >= 1 and math.isfinite(q)
