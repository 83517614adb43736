# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The scenario of the paper's Section V: the dataset and the two test references.

The paper does not list its references, so they are stated here once and
used by the CLI, the study, the demo and the tests alike.  Nothing here is
tuned to the results: the bounds were fixed before training anything.  The
dataset's moves are the default excitation of
:class:`~pgnn_ffw_ros.core.references.ExcitationOptions`.
"""

from __future__ import annotations

import numpy as np

from .core.data import Dataset, Trajectory
from .core.plant import StribeckPlant
from .core.references import ExcitationOptions, MoveBounds, excitation_bounds

__all__ = ["MoveBounds", "PAPER_SAMPLE_RATE", "SIMILAR", "DISSIMILAR", "INSIDE_X_RANGES", "paper_dataset",
           "reference", "dataset_bounds"]

#: The paper's figures run 5.366 s and 0.461 s with 1 ms resolution.
PAPER_SAMPLE_RATE = 1000.0

#: A test reference like the data: inside the dataset's ranges.
SIMILAR = MoveBounds(distance=1.0, velocity=0.6, acceleration=1.5, jerk=15.0, snap=200.0)
#: A test reference unlike the data: longer, much faster and harder (extrapolation).
DISSIMILAR = MoveBounds(distance=2.5, velocity=5.0, acceleration=100.0, jerk=5000.0, snap=5e5)

#: The second dataset of the outside-region study: short, slow moves whose velocities stay
#: mostly inside the friction region X = {|dr| < 0.6}, where the BLA is visibly biased.
INSIDE_X_RANGES = {
    "distance": (0.2, 0.6),
    "velocity": (0.1, 0.5),
    "acceleration": (0.5, 3.0),
    "jerk": (5.0, 30.0),
    "snap": (50.0, 500.0),
}


def dataset_bounds(n: int = 9, *, seed: int = 0, ranges: dict | None = None) -> list[MoveBounds]:
    """``n`` move bounds drawn from the dataset ranges (default: the excitation's) with ``default_rng(seed)``."""
    return excitation_bounds(ExcitationOptions(moves=n, seed=seed, **(ranges or {})))


def reference(bounds: MoveBounds, sample_rate: float = PAPER_SAMPLE_RATE) -> tuple[np.ndarray, np.ndarray]:
    """``(t, r)`` of a reference."""
    r = bounds.sample(sample_rate)
    return np.arange(r.size) / sample_rate, r


def paper_dataset(*, seed: int = 0, n: int = 9, plant: StribeckPlant | None = None,
                  sample_rate: float = PAPER_SAMPLE_RATE, ranges: dict | None = None) -> Dataset:
    """The dataset of Section V: ``n`` fourth-order references and their optimal inputs ``f̂``."""
    plant = plant or StribeckPlant()
    trajs = []
    for j, b in enumerate(dataset_bounds(n, seed=seed, ranges=ranges)):
        t, r = reference(b, sample_rate)
        trajs.append(Trajectory(str(j), t, r, plant.inverse(r, sample_rate)))
    return Dataset(trajs, sample_rate, source=f"paper dataset (seed {seed})")
