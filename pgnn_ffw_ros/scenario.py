"""The scenario of the paper's Section V: the dataset and the two test references.

The paper does not list its references, so they are stated here once and
used by the CLI, the study, the demo and the tests alike.  Nothing here is
tuned to the results: the bounds were fixed before training anything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .core.datasets import Dataset, Trajectory
from .core.plant import StribeckPlant
from .core.references import back_and_forth

__all__ = ["ReferenceBounds", "PAPER_SAMPLE_RATE", "SIMILAR", "DISSIMILAR", "INSIDE_X_RANGES", "paper_dataset",
           "reference"]

#: The paper's figures run 5.366 s and 0.461 s with 1 ms resolution.
PAPER_SAMPLE_RATE = 1000.0


@dataclass(frozen=True)
class ReferenceBounds:
    """A back-and-forth fourth-order move: distance [m] and bounds on v, a, j, snap."""

    distance: float
    velocity: float
    acceleration: float
    jerk: float
    snap: float

    def sample(self, sample_rate: float = PAPER_SAMPLE_RATE) -> np.ndarray:
        return back_and_forth(self.distance, self.velocity, self.acceleration, self.jerk, self.snap, sample_rate)


#: A test reference like the data: inside the dataset's ranges.
SIMILAR = ReferenceBounds(distance=1.0, velocity=0.6, acceleration=1.5, jerk=15.0, snap=200.0)
#: A test reference unlike the data: longer, much faster and harder (extrapolation).
DISSIMILAR = ReferenceBounds(distance=2.5, velocity=5.0, acceleration=100.0, jerk=5000.0, snap=5e5)

# The dataset's bounds are drawn uniformly from these ranges.
_DATA_RANGES = {
    "distance": (0.5, 1.5),
    "velocity": (0.3, 1.0),
    "acceleration": (0.5, 3.0),
    "jerk": (5.0, 30.0),
    "snap": (50.0, 500.0),
}


#: Issue 4's second dataset: short, slow moves whose velocities stay mostly
#: inside the friction region X = {|dr| < 0.6}, where the BLA is visibly biased.
INSIDE_X_RANGES = {
    "distance": (0.2, 0.6),
    "velocity": (0.1, 0.5),
    "acceleration": (0.5, 3.0),
    "jerk": (5.0, 30.0),
    "snap": (50.0, 500.0),
}


def dataset_bounds(n: int = 9, *, seed: int = 0, ranges: dict | None = None) -> list[ReferenceBounds]:
    """``n`` reference bounds drawn from the dataset ranges with ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    ranges = ranges or _DATA_RANGES
    return [ReferenceBounds(**{k: float(rng.uniform(*ranges[k])) for k in _DATA_RANGES}) for _ in range(n)]


def reference(bounds: ReferenceBounds, sample_rate: float = PAPER_SAMPLE_RATE) -> tuple[np.ndarray, np.ndarray]:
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
