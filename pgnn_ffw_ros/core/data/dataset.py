# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The data model: trajectories ``r_j`` with their inputs ``f̂_j``, and datasets of them at one rate."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..errors import DatasetError

__all__ = ["Trajectory", "Dataset"]


@dataclass
class Trajectory:
    """One reference ``r_j`` with its optimal (or measured) input ``f̂_j``, sampled at times ``t``."""

    trajectory_id: str
    t: np.ndarray
    r: np.ndarray
    f: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.r.size)


@dataclass
class Dataset:
    """Trajectories that share one sample rate ``f_s``.

    Attributes
    ----------
    trajectories : list of Trajectory
    sample_rate : float
    source : str
        Where the data came from (a path), for messages.
    preprocessing : dict
        What was done to the data (filtering, decimation, segmentation).
    """

    trajectories: list[Trajectory]
    sample_rate: float
    source: str = ""
    preprocessing: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        ids = [tr.trajectory_id for tr in self.trajectories]
        if len(set(ids)) != len(ids):  # every report, fold and figure names a trajectory by its id
            twice = next(i for i in ids if ids.count(i) > 1)
            raise DatasetError(f"{self.source or 'dataset'}: {ids.count(twice)} trajectories share the id "
                               f"{twice!r}; each needs its own")

    def __len__(self) -> int:
        return len(self.trajectories)

    @property
    def n_samples(self) -> int:
        return sum(len(tr) for tr in self.trajectories)

    def subset(self, indices, *, source_suffix: str = "") -> "Dataset":
        """The dataset of the trajectories at ``indices`` (for held-out validation)."""
        return Dataset([self.trajectories[i] for i in indices], self.sample_rate,
                       source=self.source + source_suffix, preprocessing=dict(self.preprocessing))

    def first_part(self, fraction: float, *, source_suffix: str | None = None) -> "Dataset":
        """The first ``fraction`` of every trajectory (``round(fraction · N_j)`` samples): a split in time."""
        trajs = []
        for tr in self.trajectories:
            k = int(round(fraction * len(tr)))
            trajs.append(Trajectory(tr.trajectory_id, tr.t[:k], tr.r[:k], None if tr.f is None else tr.f[:k]))
        suffix = f" [first {fraction:.0%}]" if source_suffix is None else source_suffix
        return Dataset(trajs, self.sample_rate, source=self.source + suffix, preprocessing=dict(self.preprocessing))

    def fingerprint(self) -> str:
        """SHA-256 of the sample rate, ids and samples: names the data a model was trained on."""
        h = hashlib.sha256()
        h.update(repr(float(self.sample_rate)).encode())
        for tr in self.trajectories:
            h.update(tr.trajectory_id.encode() + b"\0")
            h.update(np.ascontiguousarray(tr.r, dtype="<f8").tobytes())
            if tr.f is not None:
                h.update(np.ascontiguousarray(tr.f, dtype="<f8").tobytes())
        return h.hexdigest()
