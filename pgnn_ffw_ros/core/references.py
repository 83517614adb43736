"""Fourth-order (snap-limited) point-to-point references.

After Lambrechts, Boerlage and Steinbuch (2005), "Trajectory planning and
feedforward design for electromechanical motion systems" (the ``make4``
algorithm).  The profile has 15 phases of constant snap ``±d`` or 0,

``t1 t2 t1 t3 t1 t2 t1 t4 t1 t2 t1 t3 t1 t2 t1``,

so the total time is ``T = 8 t1 + 4 t2 + 2 t3 + t4`` and the peak values are

* jerk         ``j_p = d t1``
* acceleration ``a_p = d t1 (t1 + t2)``
* velocity     ``v_p = d t1 (t1 + t2)(2 t1 + t2 + t3)``
* distance     ``p   = v_p (4 t1 + 2 t2 + t3 + t4)``.

The durations are first found with the continuous-time bounds (each ``t_i``
as long as the next bound allows, ``t1`` first), then rounded *up* to whole
samples, and finally the snap is lowered to ``d = p / [t1 (t1+t2)(2t1+t2+t3)
(4t1+2t2+t3+t4)]`` so that the final position is exact.  Every peak above is
``p`` divided by a product of durations that rounding only lengthens, so no
bound is exceeded after rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .errors import ReferenceProfileError
from .signals import check_sample_rate

__all__ = ["FourthOrderProfile", "make4", "sample_profile", "point_to_point", "back_and_forth"]

# Sign of the snap in each of the 15 phases, and which duration it lasts.
_SNAP_SIGNS = (1, 0, -1, 0, -1, 0, 1, 0, -1, 0, 1, 0, 1, 0, -1)
_PHASE_DURATIONS = (0, 1, 0, 2, 0, 1, 0, 3, 0, 1, 0, 2, 0, 1, 0)  # index into (t1, t2, t3, t4)


@dataclass(frozen=True)
class FourthOrderProfile:
    """A snap-limited move of ``distance`` with phase durations rounded to samples."""

    distance: float
    t1: float
    t2: float
    t3: float
    t4: float
    snap: float
    sample_rate: float

    @property
    def durations(self) -> tuple[float, float, float, float]:
        return (self.t1, self.t2, self.t3, self.t4)

    @property
    def total_time(self) -> float:
        """``T = 8 t1 + 4 t2 + 2 t3 + t4``."""
        return 8 * self.t1 + 4 * self.t2 + 2 * self.t3 + self.t4

    @property
    def peak_jerk(self) -> float:
        return self.snap * self.t1

    @property
    def peak_acceleration(self) -> float:
        return self.snap * self.t1 * (self.t1 + self.t2)

    @property
    def peak_velocity(self) -> float:
        return self.snap * self.t1 * (self.t1 + self.t2) * (2 * self.t1 + self.t2 + self.t3)

    @property
    def phase_table(self) -> list[tuple[float, float]]:
        """``(duration, snap)`` of each of the 15 phases, with the move's sign."""
        sign = 1.0 if self.distance >= 0 else -1.0
        t = self.durations
        return [(t[i], sign * s * self.snap) for i, s in zip(_PHASE_DURATIONS, _SNAP_SIGNS)]


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ReferenceProfileError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ReferenceProfileError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _round_up(t: float, fs: float) -> float:
    # The small slack keeps an exact multiple from being pushed one sample up
    # by floating-point noise.
    return math.ceil(t * fs - 1e-9) / fs if t > 0 else 0.0


def make4(distance: float, max_velocity: float, max_acceleration: float, max_jerk: float,
          max_snap: float, sample_rate: float) -> FourthOrderProfile:
    """Phase durations of the time-optimal snap-limited move within the bounds.

    Parameters
    ----------
    distance : float
        Signed move length ``p`` [m]; its sign gives the direction.
    max_velocity, max_acceleration, max_jerk, max_snap : float
        Bounds ``v, a, j, d`` (> 0).
    sample_rate : float
        ``f_s``; every phase lasts a whole number of samples.

    Returns
    -------
    FourthOrderProfile
    """
    p_signed = float(distance)
    if not math.isfinite(p_signed):
        raise ReferenceProfileError(f"distance must be finite, got {distance!r}")
    p = abs(p_signed)
    v = _positive("max_velocity", max_velocity)
    a = _positive("max_acceleration", max_acceleration)
    j = _positive("max_jerk", max_jerk)
    d = _positive("max_snap", max_snap)
    fs = check_sample_rate(sample_rate)
    if p == 0.0:
        return FourthOrderProfile(p_signed, 0.0, 0.0, 0.0, 0.0, 0.0, fs)

    # t1: snap phase, limited by jerk, acceleration, velocity or distance.
    t1 = min(j / d, math.sqrt(a / d), (v / (2 * d)) ** (1 / 3), (p / (8 * d)) ** 0.25)
    # t2: constant jerk jp = d t1; with x = t1 + t2, acc = jp x, vel = jp x (x + t1),
    # distance = 2 jp x (x + t1)^2.
    jp = d * t1
    x_acc = a / jp
    x_vel = (-t1 + math.sqrt(t1 * t1 + 4 * v / jp)) / 2
    x_pos = brentq(lambda x: 2 * jp * x * (x + t1) ** 2 - p, 0.0, max(x_acc, x_vel, t1) * 10 + (p / jp) ** (1 / 3) + 1.0,
                   xtol=1e-15, rtol=4 * np.finfo(float).eps)
    t2 = max(0.0, min(x_acc, x_vel, x_pos) - t1)
    # t3: constant acceleration ap; with y = 2t1 + t2 + t3, vel = ap y, distance = ap y (y + 2t1 + t2).
    ap = jp * (t1 + t2)
    b = 2 * t1 + t2
    y_vel = v / ap
    y_pos = (-b + math.sqrt(b * b + 4 * p / ap)) / 2
    t3 = max(0.0, min(y_vel, y_pos) - b)
    # t4: constant velocity vp covers the rest of the distance.
    vp = ap * (b + t3)
    t4 = max(0.0, p / vp - (4 * t1 + 2 * t2 + t3))

    t1, t2, t3, t4 = (_round_up(t, fs) for t in (t1, t2, t3, t4))
    if t1 == 0.0:
        t1 = 1.0 / fs
    snap = p / (t1 * (t1 + t2) * (2 * t1 + t2 + t3) * (4 * t1 + 2 * t2 + t3 + t4))
    return FourthOrderProfile(p_signed, t1, t2, t3, t4, snap, fs)


def sample_profile(profile: FourthOrderProfile, *, start_position: float = 0.0) -> np.ndarray:
    """Exact samples of position and its four derivatives of a profile.

    Sample ``k`` is taken at ``t = k / f_s`` for ``k = 0 … T f_s``; the first
    sample is the start at rest and the last the end at rest.  Within a phase
    the snap is constant, so each sample is a quartic in the time since the
    phase began.

    Returns
    -------
    numpy.ndarray, shape (5, N)
        Rows: position, velocity, acceleration, jerk, snap.
    """
    fs = profile.sample_rate
    n_total = int(round(profile.total_time * fs))
    t = np.arange(n_total + 1) / fs
    out = np.zeros((5, t.size))
    state = np.array([start_position, 0.0, 0.0, 0.0])  # x, v, a, j at phase start
    t0 = 0.0
    k0 = 0
    for duration, s in profile.phase_table:
        n = int(round(duration * fs))
        if n == 0:
            continue
        k1 = k0 + n
        tau = t[k0:k1 + 1] - t0
        x, v, a, jk = state
        out[0, k0:k1 + 1] = x + v * tau + a * tau**2 / 2 + jk * tau**3 / 6 + s * tau**4 / 24
        out[1, k0:k1 + 1] = v + a * tau + jk * tau**2 / 2 + s * tau**3 / 6
        out[2, k0:k1 + 1] = a + jk * tau + s * tau**2 / 2
        out[3, k0:k1 + 1] = jk + s * tau
        out[4, k0:k1] = s
        state = out[:4, k1].copy()
        t0 = t[k1]
        k0 = k1
    # The profile ends exactly at rest on the target; pin it against round-off.
    out[0, -1] = start_position + profile.distance
    out[1:, -1] = 0.0
    return out


def point_to_point(distance: float, max_velocity: float, max_acceleration: float, max_jerk: float,
                   max_snap: float, sample_rate: float, *, start_position: float = 0.0,
                   rest_before: float = 0.0, rest_after: float = 0.0) -> np.ndarray:
    """Sampled position of one snap-limited move, with optional rest before and after [s]."""
    prof = make4(distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate)
    pos = sample_profile(prof, start_position=start_position)[0]
    fs = prof.sample_rate
    before = np.full(int(round(rest_before * fs)), float(start_position))
    after = np.full(int(round(rest_after * fs)), pos[-1])
    return np.concatenate([before, pos, after])


def back_and_forth(distance: float, max_velocity: float, max_acceleration: float, max_jerk: float,
                   max_snap: float, sample_rate: float, *, dwell: float = 0.25) -> np.ndarray:
    """A move of ``distance`` and back, with ``dwell`` seconds of rest before, between and after.

    Moving both ways excites positive and negative velocities, so the
    dataset covers both branches of the friction curve.
    """
    out = point_to_point(distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate,
                         rest_before=dwell, rest_after=dwell)
    back = point_to_point(-distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate,
                          start_position=out[-1], rest_after=dwell)
    return np.concatenate([out, back[1:]])
