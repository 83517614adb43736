# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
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
from dataclasses import dataclass, replace

import numpy as np

from .checks import DEFAULT_MAX_SAMPLES, as_float
from .errors import ReferenceProfileError
from .options import option, validate_fields
from .signals import check_sample_rate

__all__ = ["FourthOrderProfile", "make4", "sample_profile", "point_to_point", "back_and_forth", "ExcitationOptions",
           "excitation", "excitation_bounds", "MoveBounds"]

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
    return as_float(value, name, low=0.0, low_open=True, error=ReferenceProfileError)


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
    from scipy.optimize import brentq  # here: scipy.optimize is 0.7 s of the start of a node that imports this module

    x_acc = a / jp
    x_vel = (-t1 + math.sqrt(t1 * t1 + 4 * v / jp)) / 2
    x_pos = brentq(lambda x: 2 * jp * x * (x + t1) ** 2 - p, 0.0,
                   max(x_acc, x_vel, t1) * 10 + (p / jp) ** (1 / 3) + 1.0,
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


def sample_profile(profile: FourthOrderProfile, *, start_position: float = 0.0,
                   max_samples: int = DEFAULT_MAX_SAMPLES) -> np.ndarray:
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
    n_samples = profile.total_time * fs + 1
    if not n_samples <= max_samples:
        raise ReferenceProfileError(f"the move lasts {profile.total_time:.6g} s, {n_samples:.6g} samples at {fs:g} Hz, "
                                    f"more than max_samples = {max_samples}; raise the bounds or max_samples")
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
        # Jerk and acceleration end each phase at 0 or at their peak: a residue of round-off
        # where they should be 0 would grow over a long constant-velocity phase.
        for i, peak in ((2, profile.peak_acceleration), (3, profile.peak_jerk)):
            if abs(state[i]) < 1e-9 * peak:
                state[i] = 0.0
        t0 = t[k1]
        k0 = k1
    # The profile ends exactly at rest on the target; pin it against round-off.
    out[0, -1] = start_position + profile.distance
    out[1:, -1] = 0.0
    return out


def _rest(seconds: float, fs: float, name: str, max_samples: int) -> int:
    n = as_float(seconds, name, low=0.0, error=ReferenceProfileError) * fs
    if n > max_samples:
        raise ReferenceProfileError(f"{name} of {seconds:g} s is {n:.6g} samples, more than "
                                    f"max_samples = {max_samples}")
    return int(round(n))


def point_to_point(distance: float, max_velocity: float, max_acceleration: float, max_jerk: float,
                   max_snap: float, sample_rate: float, *, start_position: float = 0.0,
                   rest_before: float = 0.0, rest_after: float = 0.0,
                   max_samples: int = DEFAULT_MAX_SAMPLES) -> np.ndarray:
    """Sampled position of one snap-limited move, with optional rest before and after [s]."""
    prof = make4(distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate)
    fs = prof.sample_rate
    before = _rest(rest_before, fs, "rest_before", max_samples)
    after = _rest(rest_after, fs, "rest_after", max_samples)
    pos = sample_profile(prof, start_position=start_position, max_samples=max_samples)[0]
    if before + pos.size + after > max_samples:
        raise ReferenceProfileError(f"the move with its rests is {before + pos.size + after} samples, more than "
                                    f"max_samples = {max_samples}")
    return np.concatenate([np.full(before, float(start_position)), pos, np.full(after, pos[-1])])


def back_and_forth(distance: float, max_velocity: float, max_acceleration: float, max_jerk: float,
                   max_snap: float, sample_rate: float, *, dwell: float = 0.25,
                   max_samples: int = DEFAULT_MAX_SAMPLES) -> np.ndarray:
    """A move of ``distance`` and back, with ``dwell`` seconds of rest before, between and after.

    Moving both ways excites positive and negative velocities, so the
    dataset covers both branches of the friction curve.
    """
    out = point_to_point(distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate,
                         rest_before=dwell, rest_after=dwell, max_samples=max_samples)
    back = point_to_point(-distance, max_velocity, max_acceleration, max_jerk, max_snap, sample_rate,
                          start_position=out[-1], rest_after=dwell, max_samples=max_samples)
    if out.size + back.size - 1 > max_samples:
        raise ReferenceProfileError(f"the back-and-forth move is {out.size + back.size - 1} samples, more than "
                                    f"max_samples = {max_samples}")
    return np.concatenate([out, back[1:]])


@dataclass(frozen=True)
class MoveBounds:
    """A back-and-forth fourth-order move: distance [m] and bounds on velocity, acceleration, jerk and snap."""

    distance: float
    velocity: float
    acceleration: float
    jerk: float
    snap: float

    def sample(self, sample_rate: float, *, dwell: float = 0.25, max_samples: int = DEFAULT_MAX_SAMPLES) -> np.ndarray:
        return back_and_forth(self.distance, self.velocity, self.acceleration, self.jerk, self.snap, sample_rate,
                              dwell=dwell, max_samples=max_samples)


_BOUND_NAMES = ("distance", "velocity", "acceleration", "jerk", "snap")


@dataclass(frozen=True)
class ExcitationOptions:
    """An excitation: K back-and-forth moves with bounds drawn from ranges, a rest between moves.

    With the defaults it is the paper's design: 9 fourth-order references, the
    dataset of :func:`~pgnn_ffw_ros.scenario.paper_dataset`, played one after
    another to a machine.
    """

    moves: int = option(9, "number of back-and-forth moves", "int", low=1, high=10_000, ros_name="excitation_moves")
    distance: tuple[float, float] = option((0.5, 1.5), "range of the move distances [m] (LO,HI)", "floats", low=0.0,
                                           low_open=True, max_items=2, ros_name="excitation_distance")
    velocity: tuple[float, float] = option((0.3, 1.0), "range of the velocity bounds [m/s]", "floats", low=0.0,
                                           low_open=True, max_items=2, ros_name="excitation_velocity")
    acceleration: tuple[float, float] = option((0.5, 3.0), "range of the acceleration bounds [m/s²]", "floats",
                                               low=0.0, low_open=True, max_items=2, ros_name="excitation_acceleration")
    jerk: tuple[float, float] = option((5.0, 30.0), "range of the jerk bounds [m/s³]", "floats", low=0.0,
                                       low_open=True, max_items=2, ros_name="excitation_jerk")
    snap: tuple[float, float] = option((50.0, 500.0), "range of the snap bounds [m/s⁴]", "floats", low=0.0,
                                       low_open=True, max_items=2, ros_name="excitation_snap")
    dwell: float = option(0.25, "rest before, between and after the two halves of a move [s]", "float", low=0.0,
                          ros_name="excitation_dwell")
    rest: float = option(1.0, "rest between two moves [s]", "float", low=0.0, ros_name="excitation_rest")
    seed: int = option(0, "seed of the drawn bounds", "int", low=0, high=2**63 - 1, ros_name="excitation_seed")

    def __post_init__(self) -> None:
        validate_fields(self, ReferenceProfileError)
        for name in _BOUND_NAMES:
            lo_hi = getattr(self, name)
            if len(lo_hi) != 2 or lo_hi[0] > lo_hi[1]:
                raise ReferenceProfileError(f"{name} must be a range LO,HI with LO <= HI, got {list(lo_hi)}",
                                            option=name)

    def replace(self, **changes) -> "ExcitationOptions":
        return replace(self, **changes)


def excitation_bounds(options: ExcitationOptions) -> list[MoveBounds]:
    """The moves' bounds, drawn uniformly from the ranges with ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(options.seed)
    return [MoveBounds(**{k: float(rng.uniform(*getattr(options, k))) for k in _BOUND_NAMES})
            for _ in range(options.moves)]


def excitation(options: ExcitationOptions, sample_rate: float, *, max_samples: int = DEFAULT_MAX_SAMPLES
               ) -> np.ndarray:
    """The excitation's positions: every move of :func:`excitation_bounds`, with ``rest`` between them."""
    fs = check_sample_rate(sample_rate)
    gap = _rest(options.rest, fs, "rest", max_samples)
    pieces, total = [], 0
    for bounds in excitation_bounds(options):
        move = bounds.sample(fs, dwell=options.dwell, max_samples=max_samples)
        pieces += [move, np.full(gap, move[-1])]
        total += move.size + gap
        if total > max_samples:
            raise ReferenceProfileError(f"the excitation is longer than max_samples = {max_samples} samples")
    return np.concatenate(pieces[:-1] if gap else pieces)
