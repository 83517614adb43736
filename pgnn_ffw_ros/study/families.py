# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Families of references, for studying what a filter does on references unlike the paper's.

Each family draws its move bounds like the paper's dataset
(:func:`~pgnn_ffw_ros.scenario.dataset_bounds`, seeded) and shapes them differently:

* ``back_and_forth``: the paper's move out and back, with rests (:class:`MoveBounds`);
* ``one_directional``: one point-to-point move that starts and ends at rest, in a
  direction drawn per reference;
* ``with_rests``: three point-to-point moves of drawn directions and lengths, with
  half a second at rest between them;
* ``sinusoidal``: ``A (1 − cos 2π t/T)`` over two periods, starting and ending at
  rest, with the amplitude from the distance and the period from the velocity bound.

Every family has a held-out test reference built from the scenario's similar
bounds (:data:`~pgnn_ffw_ros.scenario.SIMILAR`).
"""

from __future__ import annotations

import numpy as np

from ..core.data import Dataset, Trajectory
from ..core.errors import ReferenceProfileError
from ..core.plant import StribeckPlant
from ..core.references import MoveBounds, point_to_point
from ..scenario import SIMILAR, dataset_bounds

__all__ = ["FAMILIES", "family_reference", "family_dataset", "family_test_reference"]

FAMILIES = ("back_and_forth", "one_directional", "with_rests", "sinusoidal")
_DWELL = 0.25
_REST = 0.5
_SEGMENT_SHARES = (1.0, -0.6, 0.8)  # the test reference's three moves, as shares of the distance


def _move(b: MoveBounds, distance: float, fs: float, start: float = 0.0, rest_before: float = 0.0,
          rest_after: float = 0.0) -> np.ndarray:
    return point_to_point(distance, b.velocity, b.acceleration, b.jerk, b.snap, fs, start_position=start,
                          rest_before=rest_before, rest_after=rest_after)


def _sinusoid(b: MoveBounds, fs: float, periods: int = 2) -> np.ndarray:
    amplitude = 0.5 * b.distance
    period = 2 * np.pi * amplitude / b.velocity  # peak velocity A·2π/T equals the bound
    t = np.arange(int(round(periods * period * fs)) + 1) / fs
    rest = np.zeros(int(round(_DWELL * fs)))
    return np.concatenate([rest, amplitude * (1 - np.cos(2 * np.pi * t / period)), rest])


def family_reference(family: str, b: MoveBounds, fs: float, *, signs=(1.0, -1.0, 1.0),
                     shares=_SEGMENT_SHARES) -> np.ndarray:
    """One reference of ``family`` with bounds ``b``; ``signs`` and ``shares`` shape the directional ones."""
    if family == "back_and_forth":
        return b.sample(fs, dwell=_DWELL)
    if family == "one_directional":
        return _move(b, signs[0] * b.distance, fs, rest_before=_DWELL, rest_after=_DWELL)
    if family == "with_rests":
        pieces, position = [np.zeros(int(round(_DWELL * fs)))], 0.0
        for sign, share in zip(signs, shares):
            move = _move(b, sign * share * b.distance, fs, start=position, rest_after=_REST)
            pieces.append(move[1:] if len(pieces) > 1 else move)
            position = float(move[-1])
        return np.concatenate(pieces)
    if family == "sinusoidal":
        return _sinusoid(b, fs)
    raise ReferenceProfileError(f"unknown family {family!r}; the families are {list(FAMILIES)}")


def family_dataset(family: str, plant: StribeckPlant, *, n: int = 9, seed: int = 0,
                   sample_rate: float = 1000.0) -> Dataset:
    """``n`` references of ``family`` with the paper's drawn bounds, and the plant's optimal inputs."""
    rng = np.random.default_rng(seed + 1)
    trajs = []
    for j, b in enumerate(dataset_bounds(n, seed=seed)):
        signs = tuple(rng.choice([-1.0, 1.0], size=3))
        shares = tuple(rng.uniform(0.3, 1.0, size=3))
        r = family_reference(family, b, sample_rate, signs=signs, shares=shares)
        trajs.append(Trajectory(str(j), np.arange(r.size) / sample_rate, r, plant.inverse(r, sample_rate)))
    return Dataset(trajs, sample_rate, source=f"{family} references (seed {seed})")


def family_test_reference(family: str, plant: StribeckPlant, *, sample_rate: float = 1000.0):
    """``(t, r, f̂)`` of the family's held-out test reference, from the similar bounds."""
    r = family_reference(family, SIMILAR, sample_rate)
    return np.arange(r.size) / sample_rate, r, plant.inverse(r, sample_rate)
