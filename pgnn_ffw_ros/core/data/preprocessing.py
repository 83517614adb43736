# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Conditioning of measured data before differentiation: zero-phase low-pass and decimation.

Twice-differentiated encoder steps are noise: a recording with quantised
position needs a low-pass (the EMPS benchmark uses a 4th-order Butterworth at
100 Hz, forward and backward) before ``M(r)`` is built from it.
"""

from __future__ import annotations

import math

from ..errors import DatasetError
from .dataset import Dataset, Trajectory

__all__ = ["preprocess", "FILTER_ORDER"]

#: Order of the Butterworth low-pass (applied forward and backward: twice the attenuation, no phase).
FILTER_ORDER = 4


def preprocess(dataset: Dataset, *, lowpass_hz: float | None = None, decimate: int = 1,
               filter_order: int = FILTER_ORDER) -> Dataset:
    """Optional conditioning of measured data before differentiation.

    ``lowpass_hz`` applies a zero-phase Butterworth low-pass (``sosfiltfilt``)
    of ``filter_order`` to ``r`` and ``f``; ``decimate`` keeps every K-th sample
    after a zero-phase anti-aliasing filter (``scipy.signal.decimate``).
    Without either, the dataset is returned as it is.
    """
    if decimate is None:
        decimate = 1
    if isinstance(decimate, bool) or int(decimate) != decimate or decimate < 1:
        raise DatasetError(f"decimate must be a positive integer, got {decimate!r}")
    decimate = int(decimate)
    fs = dataset.sample_rate
    if lowpass_hz is not None and not (math.isfinite(lowpass_hz) and 0 < lowpass_hz < fs / 2):
        raise DatasetError(f"lowpass cut-off must be in (0, f_s/2) = (0, {fs / 2:g}) Hz, got {lowpass_hz!r}")
    if lowpass_hz is None and decimate == 1:
        return dataset
    from scipy import signal  # 0.7 s to import: only when there is something to filter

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
    return Dataset(out, fs / decimate, source=dataset.source,
                   preprocessing={**dataset.preprocessing, "lowpass_hz": lowpass_hz, "decimate": decimate,
                                  "filter_order": filter_order})
