# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Conditioning of measured data before differentiation: zero-phase low-pass and decimation.

Twice-differentiated encoder steps are noise: a recording with quantised
position needs a low-pass (the EMPS benchmark uses a 4th-order Butterworth at
100 Hz, forward and backward) before ``M(r)`` is built from it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DatasetError
from ..signals import DERIVATIVE_NAMES
from .dataset import Dataset, Trajectory

__all__ = ["preprocess", "zero_phase_lowpass", "GUST_MIN_SHARE", "FILTER_ORDER", "MIN_LOWPASS_SHARE",
           "derivative_noise", "kept_noise", "share_after_lowpass", "NOISE_SHARE_WARNING", "EDGE_PERIODS",
           "edge_samples", "DECIMATE_ORDER", "SHORTEST_FILTERABLE", "decimation_filter"]

#: Order of the Butterworth low-pass (applied forward and backward: twice the attenuation, no phase).
FILTER_ORDER = 4
#: Order of the anti-aliasing filter before decimation, a Chebyshev type I as ``scipy.signal.decimate``'s.
DECIMATE_ORDER = 8
#: Its passband ripple [dB] and cut-off (a share of the decimated Nyquist rate), as ``scipy.signal.decimate``'s.
DECIMATE_RIPPLE_DB, DECIMATE_CUTOFF_SHARE = 0.05, 0.8


def fewest_samples(order: int) -> int:
    """The fewest samples a zero-phase filter of ``order`` takes: scipy pads ``3 (order + 1)`` at each end."""
    return 3 * (order + 1) + 1


#: The fewest samples both zero-phase filters take (16 for the low-pass, 28 for the anti-aliasing filter).
SHORTEST_FILTERABLE = fewest_samples(max(FILTER_ORDER, DECIMATE_ORDER))
#: The lowest cut-off of the low-pass, as a share of ``f_s``.  Below it the filter's second-order sections
#: lose their unit gain at DC: ``sosfiltfilt`` of a constant (order 4) came out 1.3e-9 off at this cut-off,
#: 4.9e-5 off at 5e-7 ``f_s``, and scipy failed at 5e-11 ``f_s`` and below (a singular matrix), or refused a
#: cut-off so small that its share of the Nyquist rate underflowed to 0.
MIN_LOWPASS_SHARE = 5e-5
#: How far from a trajectory's end, in periods of the cut-off, a zero-phase filter's output is off where the
#: trajectory ends moving: no continuation past the end (scipy's odd reflection) and no initial condition
#: (Gustafsson's, :func:`zero_phase_lowpass`) matches a motion cut off there; at a rest nothing is off.
#: Those samples are left out (:func:`preprocess`).  Recordings split inside moves by bursts of lost messages
#: (1–4 kHz, auto lowpass at 38–200 Hz; a script outside the repository; scipy's odd reflection) gave a
#: model-only mass of 0.01–0.61 of the plant's with them, 0.94–1.00 without the last 2 periods, 0.75–1.00
#: without the last 1.  A linear axis cut mid-move: 0.16 for 2 with them (0.14 with Gustafsson's), 1.999 and
#: 2.00001 without.
EDGE_PERIODS = 2.0
#: A trajectory ends moving where its measured position spans more than this share of its range over its last
#: :func:`edge_samples`.
END_MOTION_SHARE = 1e-3
#: Share of the highest derivative's energy that is noise above which ``auto`` filters and training warns:
#: least squares then shrinks that derivative's coefficient (errors in variables).  The estimate overstates
#: the shrinkage: 79% for a 1 µm encoder at 1 kHz, whose model-only mass came out 47% low.
NOISE_SHARE_WARNING = 0.05
#: The low-pass suggested by the warning leaves this share of noise, by the white-noise estimate.
_NOISE_SHARE_SUGGESTED = 0.001
#: Rounds of the suggested cut-off's fixed point (:func:`derivative_noise`); two or three suffice.
_CUTOFF_ROUNDS = 6
#: Frequencies on which :func:`kept_noise` integrates the spectra.
_SPECTRUM_POINTS = 4096
#: Trajectories shorter than this are left out of the noise estimate (the fourth difference needs 5 samples).
_MIN_SAMPLES = 8


#: The lowest cut-off, as a share of ``f_s``, at which the low-pass runs in transfer-function form with
#: Gustafsson's initial conditions (:func:`zero_phase_lowpass`); below it, as second-order sections with
#: scipy's odd reflection at the ends.  The transfer function of order 4 matched the sections to 2e-9 of the
#: signal at 3e-3 ``f_s``, to 4e-7 at 1e-3 and to 9e-5 at 3e-4 (a scratch measurement, 2026-12-25).
GUST_MIN_SHARE = 3e-3


def zero_phase_lowpass(x: np.ndarray, cutoff_hz: float, fs: float, *, order: int = FILTER_ORDER) -> np.ndarray:
    """The Butterworth low-pass of ``order`` at ``cutoff_hz``, forward and backward (no phase).

    scipy's ``sosfiltfilt`` continues ``x`` past each end by its odd reflection
    about the end sample.  Where that sample is noise (an effort chattering at a
    rest) the whole continuation is shifted by it, and the output's first and
    last periods hold a force that was never applied: an 8 kHz axis whose effort
    chattered by ±12 N at its rests got −15 N there, and its training fitted
    it.  Gustafsson's initial conditions (``filtfilt(method="gust")``) match the
    forward-backward and backward-forward passes instead, with no continuation:
    the same chatter came out within 0.06 N.  They need the transfer-function
    form, which is exact enough from :data:`GUST_MIN_SHARE` ``f_s`` up, to order
    :data:`FILTER_ORDER`; otherwise the filter runs as ``sosfiltfilt``.

    Raises
    ------
    ValueError
        For fewer than :func:`fewest_samples`, as few as scipy's own padding refuses.
    """
    from scipy import signal

    if x.size < fewest_samples(order):
        raise ValueError(f"the filter of order {order} needs at least {fewest_samples(order)} samples, got {x.size}")
    if order <= FILTER_ORDER and cutoff_hz >= GUST_MIN_SHARE * fs:  # measured for order 4; higher lose more
        b, a = signal.butter(order, cutoff_hz, fs=fs)
        level = float(np.mean(x))  # passed exactly: the transfer function's gain at DC is off in its last digits
        # The initial conditions from the impulse response until it falls below 1e-16, not over all of x: 8×
        # faster on 1e6 samples and the same to 1e-10 of the signal away from the ends.
        decay = int(math.ceil(math.log(1e-16) / math.log(float(np.max(np.abs(np.roots(a)))))))
        return signal.filtfilt(b, a, x - level, method="gust", irlen=decay if decay < x.size else None) + level
    return signal.sosfiltfilt(signal.butter(order, cutoff_hz, fs=fs, output="sos"), x)


def edge_samples(cutoff_hz: float, fs: float) -> int:
    """Samples at ``fs`` within :data:`EDGE_PERIODS` periods of ``cutoff_hz``: a zero-phase filter's edge."""
    return int(math.ceil(EDGE_PERIODS * fs / cutoff_hz))


def _kept_samples(measured: np.ndarray, filtered_size: int, edge: int, step: int = 1) -> int:
    """How many filtered samples of a trajectory to keep: all, or all but the last ``edge`` where it ends moving.

    0 where no more than ``edge`` would be left: the trajectory is left out.
    ``measured`` is the trajectory's ``r`` before filtering (``step``: the decimation).  It ends moving where it
    spans more than :data:`END_MOTION_SHARE` of its range over its last ``edge · step`` samples: a rest's
    encoder flicker or noise is far less, where the filter's output would move in its last bits.
    """
    tail = measured[-edge * step:]
    if measured.size == 0 or float(np.ptp(tail)) <= END_MOTION_SHARE * float(np.ptp(measured)):
        return filtered_size
    return filtered_size - edge if filtered_size > 2 * edge else 0


def preprocess(dataset: Dataset, *, lowpass_hz: "float | str | None" = None, decimate: int = 1,
               filter_order: int = FILTER_ORDER, derivative_order: int = 2) -> Dataset:
    """Optional conditioning of measured data before differentiation.

    ``lowpass_hz`` applies a zero-phase Butterworth low-pass (:func:`zero_phase_lowpass`)
    of ``filter_order`` to ``r`` and ``f``; ``decimate`` keeps every K-th sample
    after a zero-phase anti-aliasing filter (:func:`decimation_filter`).
    ``lowpass_hz="auto"`` low-passes only when the ``derivative_order``-th
    derivative of ``r`` is more than :data:`NOISE_SHARE_WARNING` noise, at the
    cut-off :func:`derivative_noise` suggests; ``preprocessing["lowpass_auto"]``
    records why.  Without a filter or decimation, the dataset is returned as it is.

    A filtered trajectory that ends moving loses its last :func:`edge_samples` (of the lower of the
    low-pass's cut-off and the anti-aliasing filter's, ``0.4 f_s / K``), where the filter's output is off
    (:data:`EDGE_PERIODS`); one no longer than twice that is left out.  A trajectory starts at rest (eq. 3),
    where the filter is exact and a rest's noise does not shift it (:func:`zero_phase_lowpass`).
    ``preprocessing["edge_trimmed"]`` counts both.

    Raises
    ------
    DatasetError
        For a bad cut-off or ``decimate``, a trajectory too short to filter, or when every trajectory is
        left out.
    """
    from ..checks import finite_array
    from ..options import AUTO

    if decimate is None:
        decimate = 1
    if isinstance(decimate, bool) or int(decimate) != decimate or decimate < 1:
        raise DatasetError(f"decimate must be a positive integer, got {decimate!r}")
    decimate = int(decimate)
    fs = dataset.sample_rate
    if lowpass_hz is not None or decimate > 1:  # a filter spreads a NaN, or scipy refuses it with a riddle
        for tr in dataset.trajectories:
            for column in ("r", "f"):
                if getattr(tr, column) is not None:
                    finite_array(getattr(tr, column), f"{dataset.source}: trajectory {tr.trajectory_id!r}: {column}",
                                 error=DatasetError)
    auto = None
    if lowpass_hz == AUTO:
        auto = derivative_noise(dataset, derivative_order)
        lowpass_hz = auto["suggested_lowpass_hz"]
    lowest = MIN_LOWPASS_SHARE * fs
    if lowpass_hz is not None and not (math.isfinite(lowpass_hz) and lowest <= lowpass_hz < fs / 2):
        why = ": a lower cut-off loses the filter's unit gain at DC" if 0 < lowpass_hz < lowest else ""
        raise DatasetError(f"lowpass cut-off must be in [{MIN_LOWPASS_SHARE:g} f_s, f_s/2) = [{lowest:g}, {fs / 2:g}) "
                           f"Hz, got {lowpass_hz!r}{why}")
    if lowpass_hz is None and decimate == 1:
        if auto is None:
            return dataset
        return Dataset(dataset.trajectories, fs, source=dataset.source,
                       preprocessing={**dataset.preprocessing, "lowpass_hz": None, "lowpass_auto": auto})
    from scipy import signal  # 0.7 s to import: only when there is something to filter

    anti_aliasing = decimation_filter(decimate) if decimate > 1 else None
    aliasing_cutoff = DECIMATE_CUTOFF_SHARE * fs / (2 * decimate) if decimate > 1 else math.inf
    cutoff = min(lowpass_hz if lowpass_hz is not None else math.inf, aliasing_cutoff)
    edge = edge_samples(cutoff, fs / decimate)
    # A refusal names auto's choice: on a few short noisy trajectories it can go as low as MIN_LOWPASS_SHARE.
    why_auto = (f"; lowpass_hz auto chose {lowpass_hz:g} Hz, as {DERIVATIVE_NAMES[derivative_order]} of r is "
                f"{auto['share']:.0%} noise: set lowpass_hz 0 to train unfiltered" if auto and lowpass_hz else "")
    out, trimmed, left_out = [], 0, []
    for tr in dataset.trajectories:
        r, f, t = tr.r, tr.f, tr.t
        try:
            if lowpass_hz is not None:
                r = zero_phase_lowpass(r, lowpass_hz, fs, order=filter_order)
                f = zero_phase_lowpass(f, lowpass_hz, fs, order=filter_order) if f is not None else None
            if decimate > 1:
                r = signal.sosfiltfilt(anti_aliasing, r)[::decimate]
                f = signal.sosfiltfilt(anti_aliasing, f)[::decimate] if f is not None else None
                t = t[::decimate]
        except ValueError as exc:
            raise DatasetError(f"trajectory {tr.trajectory_id!r}: too short to filter ({exc}){why_auto}") from None
        kept = _kept_samples(tr.r, r.size, edge, decimate)
        if kept == 0:
            left_out.append(str(tr.trajectory_id))  # into the model file's JSON, whatever the id's type
            continue
        trimmed += kept < r.size
        out.append(Trajectory(tr.trajectory_id, t[:kept], r[:kept], f[:kept] if f is not None else None))
    if not out:
        raise DatasetError(f"every trajectory ends moving and is no longer than twice the zero-phase filter's edge "
                           f"({edge} samples, {EDGE_PERIODS:g} periods of its {cutoff:g} Hz cut-off), where its "
                           f"output is off: {left_out[:3]}; record longer moves, or set a higher lowpass_hz{why_auto}")
    record = {"lowpass_hz": lowpass_hz, "decimate": decimate, "filter_order": filter_order}
    if trimmed or left_out:
        record["edge_trimmed"] = {"samples": edge, "trajectories": int(trimmed), "left_out": left_out}
    if auto is not None:
        record["lowpass_auto"] = auto
    return Dataset(out, fs / decimate, source=dataset.source, preprocessing={**dataset.preprocessing, **record})


def decimation_filter(factor: int) -> np.ndarray:
    """The anti-aliasing low-pass before keeping every ``factor``-th sample: second-order sections, unit gain at DC.

    ``scipy.signal.decimate``'s Chebyshev type I (order :data:`DECIMATE_ORDER`,
    :data:`DECIMATE_RIPPLE_DB` of ripple, cut-off at :data:`DECIMATE_CUTOFF_SHARE`
    of the new Nyquist rate), with its gain set so that ``H(1) = 1``.  An
    even-order Chebyshev type I has the bottom of its ripple at DC: forward and
    backward, scipy's scales a constant by 0.9886, so that a joint held at
    1.5 rad read 1.483 rad and a static force 1.1% less.  As sections it keeps
    its precision at any factor (a constant within 4e-12 at 100); in scipy's
    transfer-function form, scaled to unit gain, it was 1.1e-8 off at 10, 0.3% at
    50, and overflowed at 100.
    """
    from scipy import signal

    z, p, k = signal.cheby1(DECIMATE_ORDER, DECIMATE_RIPPLE_DB, DECIMATE_CUTOFF_SHARE / factor, output="zpk")
    sos = signal.zpk2sos(z, p, k)
    sos[0, :3] /= np.prod(np.sum(sos[:, :3], axis=1) / np.sum(sos[:, 3:], axis=1))
    return sos


def _noise_std(r: np.ndarray) -> tuple[float, float]:
    """``(σ, q)``: the noise of ``r`` and its quantum (0 unless ``r`` lies on a lattice of steps ``q``).

    σ comes from the fourth difference, which a smooth signal all but cancels and
    which multiplies white noise's variance by 70; its median absolute value over
    the samples where it is not zero (rests of quantised data are exactly zero)
    is robust to the few large values at the profile's corners.  Quantised data
    also have ``σ ≥ q/√12``, the quantisation error's.
    """
    d4 = np.abs(np.diff(r, 4))
    d4 = d4[d4 > 1e-12 * max(float(np.max(np.abs(r))), 1e-300)]
    sigma = 1.4826 * float(np.median(d4)) / math.sqrt(70.0) if d4.size else 0.0
    steps = np.abs(np.diff(r))
    steps = steps[steps > 1e-12 * max(float(np.max(np.abs(r))), 1e-300)]
    q = 0.0
    if steps.size:
        q0 = float(steps.min())
        if np.max(np.abs(steps / q0 - np.rint(steps / q0))) < 1e-3:
            q = q0
    return max(sigma, q / math.sqrt(12.0)), q


def kept_noise(cutoff_hz: float, fs: float, order: int, *, filter_order: int = FILTER_ORDER) -> float:
    r"""The fraction of the ``order``-th difference's white-noise power that the zero-phase low-pass keeps.

    .. math:: \frac{\int_0^{1/2} S(\nu)\,|H(\nu)|^4\,d\nu}{\int_0^{1/2} S(\nu)\,d\nu},\qquad
              S(\nu) = \sin^{2n}(\pi\nu),\quad
              |H(\nu)|^2 = \Big(1 + \big(\tan(\pi\nu)/\tan(\pi f_c/f_s)\big)^{2N}\Big)^{-1}

    ``S`` is the spectrum of the ``n``-th backward difference of white noise and
    ``|H|²`` the digital Butterworth of order ``N`` (``sosfiltfilt`` applies it
    twice: ``|H|⁴``); ``ν = f/f_s``.  Far below Nyquist it is 2.4–2.6 times the
    brick wall's :math:`(2f_c/f_s)^{2n+1}` for ``d2r`` (the filter's skirt).
    """
    nu = (np.arange(_SPECTRUM_POINTS) + 0.5) / (2 * _SPECTRUM_POINTS)
    spectrum = np.sin(np.pi * nu) ** (2 * int(order))
    h2 = 1.0 / (1.0 + (np.tan(np.pi * nu) / math.tan(math.pi * cutoff_hz / fs)) ** (2 * filter_order))
    return float(np.sum(spectrum * h2 * h2) / np.sum(spectrum))


def _cutoff_keeping(fraction: float, fs: float, order: int) -> float | None:
    """The cut-off at which :func:`kept_noise` is ``fraction`` (geometric bisection), ``None`` above 0.45 f_s."""
    lo, hi = MIN_LOWPASS_SHARE * fs, 0.45 * fs
    if kept_noise(hi, fs, order) <= fraction:
        return None
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if kept_noise(mid, fs, order) <= fraction else (lo, mid)
    return lo


def _derivative_mean_square(dataset: Dataset, order: int, lowpass_hz: float | None) -> float:
    """Mean square of the ``order``-th discrete derivative of ``r`` over the dataset, after the low-pass if any."""
    from ..signals import discrete_derivatives

    energy, count = 0.0, 0
    for tr in dataset.trajectories:
        if tr.r.size < _MIN_SAMPLES:
            continue
        r = tr.r
        if lowpass_hz is not None:
            try:
                r = zero_phase_lowpass(r, lowpass_hz, dataset.sample_rate)
            except ValueError:  # too short for the filter: preprocess says so, naming it
                continue
            edge = edge_samples(lowpass_hz, dataset.sample_rate)
            r = r[:_kept_samples(tr.r, r.size, edge)]  # as preprocess keeps it: the edge is not the data's power
            if r.size == 0:
                continue
        d = discrete_derivatives(r, dataset.sample_rate, order)[order]
        energy += float(np.sum(d * d))
        count += d.size
    return energy / count if count else 0.0


def _difference_noise_power(sigma: float, fs: float, order: int) -> float:
    """``C(2n, n) σ² f_s^(2n)``: the power of the ``n``-th backward difference times ``f_s^n`` of white noise σ."""
    return math.comb(2 * order, order) * sigma ** 2 * fs ** (2 * order)


def share_after_lowpass(dataset: Dataset, order: int, lowpass_hz: float, sigma: float) -> float:
    r"""The share of noise in the ``order``-th derivative of ``r`` after the low-pass, for white noise σ on ``r``.

    :math:`\binom{2n}{n} σ^2 f_s^{2n}` times :func:`kept_noise`, over the
    filtered derivative's mean square.
    """
    fs = dataset.sample_rate
    noise = _difference_noise_power(sigma, fs, order) * kept_noise(lowpass_hz, fs, order)
    filtered = _derivative_mean_square(dataset, order, lowpass_hz)
    return min(1.0, noise / filtered) if filtered > 0 else 0.0


def derivative_noise(dataset: Dataset, order: int, *, lowpass_hz: float | None = None) -> dict:
    r"""How much of the ``order``-th discrete derivative of ``r`` (eq. 3) is noise, and what low-pass would help.

    With white noise of standard deviation σ on ``r``, the ``n``-th backward
    difference times :math:`f_s^n` carries noise of variance
    :math:`P = \binom{2n}{n}\,σ^2 f_s^{2n}` (6 for ``d2r``), whose spectrum
    rises as :math:`f^{2n}`; a low-pass at :math:`f_c` keeps :func:`kept_noise`
    of it.  Returns σ, the quantum, ``share`` (the noise over the derivative's
    mean square, after ``lowpass_hz`` if given), and ``suggested_lowpass_hz``,
    the cut-off that would leave :data:`_NOISE_SHARE_SUGGESTED` of the signal's
    power as noise (``None`` if none is needed).

    The signal's power is the derivative's mean square less the noise it
    keeps.  Where noise dominates, that difference is lost in the estimate, so
    it is measured again on the data low-passed at the cut-off it gave, until
    the cut-off moves by less than 5%.  With 1 µm of white noise on ``r`` at
    4 kHz, 1000 times ``d2r``'s power, the first step gives 229 Hz and the
    fixed point 84 Hz (a model-only mass of 3.04 at 300 Hz, 4.99 at 84 Hz, for 5).
    """
    order = int(order)
    fs = dataset.sample_rate
    sigmas, quanta = [], []
    for tr in dataset.trajectories:
        if tr.r.size >= _MIN_SAMPLES:
            sigma, q = _noise_std(tr.r)
            sigmas.append(sigma)
            quanta.append(q)
    if not sigmas:
        return {"order": order, "sigma": 0.0, "quantum": 0.0, "share": 0.0, "suggested_lowpass_hz": None}
    sigma = float(np.median(sigmas))
    noise = _difference_noise_power(sigma, fs, order)
    mean_square = _derivative_mean_square(dataset, order, None)
    raw_share = min(1.0, noise / mean_square) if mean_square > 0 else 0.0
    share = raw_share if lowpass_hz is None else share_after_lowpass(dataset, order, lowpass_hz, sigma)
    suggested = None
    if raw_share > NOISE_SHARE_WARNING:
        signal_power, cutoff = max(mean_square - noise, 0.05 * mean_square), None
        for _ in range(_CUTOFF_ROUNDS):
            new = _cutoff_keeping(_NOISE_SHARE_SUGGESTED * signal_power / noise, fs, order)
            if new is None or (cutoff is not None and abs(new - cutoff) <= 0.05 * cutoff):
                cutoff = new
                break
            cutoff = new
            filtered = _derivative_mean_square(dataset, order, cutoff)
            signal_power = max(filtered - noise * kept_noise(cutoff, fs, order), 1e-3 * filtered)
        if cutoff is not None:  # two significant digits, rounded down: never more noise than it says
            scale = 10.0 ** (math.floor(math.log10(cutoff)) - 1)
            suggested = float(math.floor(cutoff / scale) * scale)
    return {"order": order, "sigma": sigma, "quantum": float(np.median(quanta)), "share": share,
            "suggested_lowpass_hz": suggested}
