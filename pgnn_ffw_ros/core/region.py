# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The region ``X`` where the nonlinearity may live, and virtual samples outside it.

Assumption 1 of the paper says ``g_y(r̃) = 0`` for ``r̃ ∉ X``; the paper only
uses the model part of it (and names the rest future work).  The outside-region
penalty turns the rest into data:
virtual inputs ``x_v ∉ X`` at which the training penalises the network output,
``μ · mean_v C_φ(x_v)²``, so that ``C_φ`` is zero where the system is linear.

A region is stated as

* ``"auto"``: the box spanned by the data; ``C_φ`` must vanish beyond it (the
  paper's "outside the training dataset");
* ``"dr=-0.6:0.6,d2r=-5:5"``: bounds on chosen network-input signals.  A virtual sample lies outside ``X`` when
  at least one bounded coordinate is outside its interval.

Every coordinate is drawn within ``range_multiple`` times the data's range
about the data's centre; bounded coordinates are then pushed outside their
interval as needed.  The draw is a ``numpy.random.default_rng(seed)``, so
training stays reproducible.

The data's box is also what inference checks a reference against: where a
reference's network inputs leave it (:func:`beyond_data_range`), the network
was never fitted, and its part of the feedforward is extrapolated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import TrainingConfigError
from typing import Sequence

__all__ = ["RegionSpec", "sample_outside", "data_range", "check_data_range", "beyond_data_range",
           "EXTRAPOLATION_MARGIN", "check_output_range", "hold_within_output_range", "OUTPUT_MARGIN"]

#: How far a reference's network input may pass the training data's range, as a share of that range's width,
#: before the filter warns that the network extrapolates: far enough that a reference like the data (the paper's
#: similar reference, a test move of the excitation's bounds) is quiet, near enough that a reversal on
#: one-directional data or a faster move is not.
EXTRAPOLATION_MARGIN = 0.1
#: How far the network's output may pass the range it took on its training data, as a share of that range's
#: width, before the filter holds it there (:func:`hold_within_output_range`).  A bound against a network
#: that extrapolates without limit, not a fit: trained on a noisy closed-loop recording (a 0.8 kg axis), one
#: seed of six gave two hidden units output weights of 2.4e4 that cancel on the data, and a reference 1.3×
#: faster and 2.3× harder than the data got 48 kN of feedforward.  At this margin no test reference of the
#: study's families and of three simulated machines (6 seeds each) lost more than 1.1% of accuracy; at 0 one
#: lost 29%, at 0.5 11%.
OUTPUT_MARGIN = 1.0


@dataclass(frozen=True)
class RegionSpec:
    """``auto``, or ``{signal: (lo, hi)}`` bounds on network-input signals."""

    auto: bool
    bounds: tuple[tuple[str, float, float], ...] = ()

    @classmethod
    def parse(cls, text: "str | RegionSpec", inputs: Sequence[str]) -> "RegionSpec":
        """Parse ``auto`` or ``SIGNAL=LO:HI[,...]`` with signals among the network ``inputs``."""
        if isinstance(text, RegionSpec):
            return text
        spec = str(text).strip()
        if spec == "auto":
            return cls(auto=True)
        inputs = tuple(inputs)
        bounds = []
        for item in filter(None, (s.strip() for s in spec.split(","))):
            name, sep, rng = item.partition("=")
            lo_s, sep2, hi_s = rng.partition(":")
            if not sep or not sep2:
                raise TrainingConfigError(f"region item {item!r} is not SIGNAL=LO:HI (or use 'auto')", option="region")
            name = name.strip()
            if name not in inputs:
                raise TrainingConfigError(f"region signal {name!r} is not a network input; choose from {list(inputs)}",
                                          option="region")
            try:
                lo, hi = float(lo_s), float(hi_s)
            except ValueError:
                raise TrainingConfigError(f"region bounds in {item!r} are not numbers", option="region") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise TrainingConfigError(f"region bounds in {item!r} need finite LO < HI", option="region")
            if any(b[0] == name for b in bounds):
                raise TrainingConfigError(f"region bounds {name!r} twice", option="region")
            bounds.append((name, lo, hi))
        if not bounds:
            raise TrainingConfigError("the region is empty: give 'auto' or SIGNAL=LO:HI[,...]", option="region")
        return cls(auto=False, bounds=tuple(bounds))

    def __str__(self) -> str:
        return "auto" if self.auto else ",".join(f"{n}={lo:g}:{hi:g}" for n, lo, hi in self.bounds)


def sample_outside(spec: RegionSpec, data_inputs: np.ndarray, inputs: Sequence[str], *, n_samples: int,
                   range_multiple: float = 3.0, seed: int = 0) -> np.ndarray:
    """``n_samples`` virtual network inputs (n × n_in) outside the region.

    Each coordinate is uniform in ``centre ± range_multiple · half-range`` of
    the data.  For ``auto`` the region is the data's box; otherwise the
    bounded coordinates.  A sample inside the region gets one bounded
    coordinate (chosen at random) redrawn outside its interval, within the
    sampling range, so that exactly ``n_samples`` samples are kept.
    """
    x = np.asarray(data_inputs, dtype=np.float64)
    lo_d, hi_d = x.min(axis=0), x.max(axis=0)
    centre, half = (lo_d + hi_d) / 2, np.maximum((hi_d - lo_d) / 2, 1e-9)
    s_lo, s_hi = centre - range_multiple * half, centre + range_multiple * half
    names = tuple(inputs)
    if spec.auto:
        bounded = [(i, lo_d[i], hi_d[i]) for i in range(len(names))]
    else:
        bounded = [(names.index(n), lo, hi) for n, lo, hi in spec.bounds]
    for i, lo, hi in bounded:
        s_lo[i], s_hi[i] = min(s_lo[i], lo - (hi - lo)), max(s_hi[i], hi + (hi - lo))
    rng = np.random.default_rng(seed)
    v = rng.uniform(s_lo, s_hi, size=(int(n_samples), len(names)))
    idx = np.array([b[0] for b in bounded])
    lo_b = np.array([b[1] for b in bounded])
    hi_b = np.array([b[2] for b in bounded])
    inside = np.all((v[:, idx] >= lo_b) & (v[:, idx] <= hi_b), axis=1)
    for k in np.flatnonzero(inside):
        j = rng.integers(len(bounded))
        i = idx[j]
        below, above = lo_b[j] - s_lo[i], s_hi[i] - hi_b[j]
        u = rng.uniform(0.0, below + above)
        v[k, i] = s_lo[i] + u if u < below else hi_b[j] + (u - below)
    return v


def check_data_range(box, n_inputs: int) -> np.ndarray:
    """``box`` as a ``(n_inputs, 2)`` float array of finite ``[lo, hi]`` with ``lo <= hi``, else TrainingConfigError."""
    arr = np.asarray(box, dtype=np.float64)
    if arr.shape != (n_inputs, 2) or not np.all(np.isfinite(arr)) or np.any(arr[:, 0] > arr[:, 1]):
        raise TrainingConfigError(f"input_range needs a finite [lo, hi] with lo <= hi for each of the {n_inputs} "
                                  f"inputs, got {arr.tolist()}"[:300], option="input_range")
    return arr


def data_range(inputs: np.ndarray) -> np.ndarray:
    """The box of the data: each input signal's ``[min, max]`` over the samples (N × n_in), shape ``(n_in, 2)``."""
    x = np.asarray(inputs, dtype=np.float64)
    return np.stack([x.min(axis=0), x.max(axis=0)], axis=1)


def check_output_range(output_range) -> tuple[float, float]:
    """``output_range`` as a finite ``(lo, hi)`` with ``lo <= hi``, else TrainingConfigError."""
    arr = np.asarray(output_range, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or arr[0] > arr[1]:
        raise TrainingConfigError(f"output_range needs a finite [lo, hi] with lo <= hi, got {arr.tolist()}"[:300],
                                  option="output_range")
    return float(arr[0]), float(arr[1])


def hold_within_output_range(output, output_range: tuple[float, float], *,
                             margin: float = OUTPUT_MARGIN) -> str | None:
    r"""Hold the network's output (a float64 tensor, in place) within its training range widened by ``margin``.

    .. math:: C \leftarrow \min\bigl(\max(C,\ c_- - m w),\ c_+ + m w\bigr),\qquad w = c_+ - c_-

    with ``[c₋, c₊]`` the range of ``C_φ`` on its training data and ``m`` =
    ``margin``.  Where the network stays within it, the output is unchanged to
    the bit.  Returns one sentence where it held any sample, else ``None``.
    """
    lo, hi = output_range
    with np.errstate(over="ignore"):
        slack = margin * (hi - lo)
        low, high = lo - slack, hi + slack
    c_min, c_max = float(output.min()), float(output.max())
    if c_min >= low and c_max <= high:
        return None
    samples = int(((output < low) | (output > high)).sum())
    output.clamp_(low, high)
    return (f"the network's part of the feedforward spans {c_min:.3g} … {c_max:.3g}, beyond the range it took on "
            f"its training data ({lo:.3g} … {hi:.3g}) by more than {margin:g}× that width, at {samples:,} of "
            f"{output.numel():,} samples: it was held at {low:.3g} … {high:.3g} there (the reference is unlike the "
            f"training data: retrain on data that cover it)")


def beyond_data_range(inputs: np.ndarray, names: Sequence[str], box: np.ndarray, *,
                      margin: float = EXTRAPOLATION_MARGIN) -> str | None:
    r"""Where a reference's network inputs leave the training data's box, in one sentence, else ``None``.

    Input ``i`` is outside when it passes ``[lo_i − m w_i, hi_i + m w_i]``, with
    ``w_i = hi_i − lo_i`` and ``m`` = ``margin``.  The sentence says so where the
    velocity ``dr`` passes a bound on the side of zero that the data did not
    pass by more than ``m w`` (``lo ≥ −m w`` or ``hi ≤ m w``): the reference
    moves the other way than the data ever did.

    Parameters
    ----------
    inputs : ndarray, shape (N, n_in)
        The reference's network inputs.
    names : sequence of str
        Their signals' names, for the message.
    box : ndarray, shape (n_in, 2)
        The training data's :func:`data_range`.
    margin : float, optional
    """
    x = np.asarray(inputs)
    lo, hi = box[:, 0], box[:, 1]
    with np.errstate(over="ignore"):  # a box near the float limits widens to ±inf, which holds everything
        slack = margin * (hi - lo)
        low, high = lo - slack, hi + slack
    x_min, x_max = x.min(axis=0), x.max(axis=0)  # the common case, inside, costs two reductions
    outside = (x_min < low) | (x_max > high)
    if not outside.any():
        return None
    samples = int(np.count_nonzero(np.any((x < low) | (x > high), axis=1)))
    parts = [f"{name} spans {x_min[i]:.3g} … {x_max[i]:.3g} (the data: {lo[i]:.3g} … {hi[i]:.3g})"
             for i, name in enumerate(names) if outside[i]]
    message = (f"the reference leaves the range of the training data the network was fitted on: {', '.join(parts)}, "
               f"at {samples:,} of {x.shape[0]:,} samples; the network's part of the feedforward is extrapolated there")
    if any(name == "r" and out for name, out in zip(names, outside)):
        message += (" (positions the training data never visited: record over the whole stroke, or train with "
                    "network_inputs dr,d2r where no force depends on position)")
    # Velocities of a sign the data never had beyond its noise: the friction the network learned changes sign
    # there, and no rule at inference can tell it from a force that does not (README, the output hold).
    other_way = [i for i, name in enumerate(names) if name == "dr" and (
        (x_min[i] < low[i] and lo[i] >= -slack[i]) or (x_max[i] > high[i] and hi[i] <= slack[i]))]
    if other_way:
        message += (" (the reference moves the other way than the training data ever did: the network's friction "
                    "there is a guess, on such data often many times the model alone's error; record moves in both "
                    "directions, or train with cost model for such references)")
    return message
