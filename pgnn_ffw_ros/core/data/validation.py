# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The checks every dataset passes, whatever its format.

:func:`assemble` checks each trajectory (equal lengths, finite values,
increasing uniform time) and one sample rate for the dataset;
:func:`validate_for_basis` adds ``N_j > N_θ`` and full column rank of
``M(r_j)`` (Assumption 3).  Messages name the trajectory and the row (CSV
line) or point.
"""

from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from ..checks import finite_array
from ..errors import DatasetError, SignalError
from ..signals import Basis, check_full_rank, regressor
from ..timebase import rates_match, uniform_sample_rate
from .dataset import Dataset, Trajectory

__all__ = ["assemble", "validate_for_basis"]


def assemble(trajectories: list[Trajectory], *, source: str, row_of: dict[str, Callable[[int], str]] | None,
             need_input: bool, resolution: float | None = None, hint: str = "") -> Dataset:
    """Validate ``trajectories`` and return them as one :class:`Dataset`.

    ``row_of[id](i)`` names sample ``i`` of trajectory ``id`` in messages
    (default ``point i``); ``resolution`` is that of the time stamps and
    ``hint`` follows the refusal of times that are not uniform (see
    :func:`~pgnn_ffw_ros.core.timebase.uniform_sample_rate`).
    """
    if not trajectories:
        raise DatasetError(f"{source}: the dataset holds no trajectories")
    rates = []
    for tr in trajectories:
        name = f"{source}: trajectory {tr.trajectory_id!r}"
        where = (row_of or {}).get(tr.trajectory_id) or (lambda i: f"point {i}")
        if need_input and tr.f is None:
            raise DatasetError(f"{name}: no input samples f")
        if tr.f is not None and tr.f.size != tr.r.size:
            raise DatasetError(f"{name}: {tr.r.size} reference samples but {tr.f.size} input samples")
        for column in ("t", "r", "f"):
            values = getattr(tr, column)
            if values is not None:
                finite_array(values, f"{name}: {column}", where=where, error=DatasetError)
        rates.append(uniform_sample_rate(tr.t, name=name, where=where, resolution=resolution, error=DatasetError,
                                         hint=hint))
    fs = rates[0]
    for tr, rate in zip(trajectories, rates):
        if not rates_match(rate, fs):
            raise DatasetError(
                f"{source}: trajectory {tr.trajectory_id!r} is sampled at {rate:.9g} Hz but "
                f"trajectory {trajectories[0].trajectory_id!r} at {fs:.9g} Hz; one dataset needs one rate"
            )
    return Dataset(trajectories, float(fs), source=source)


def validate_for_basis(dataset: Dataset, basis: "Basis | str | Iterable[str]") -> list[np.ndarray]:
    """Check Assumption 3 for every trajectory and return the regressors ``M(r_j)``.

    Raises :class:`DatasetError` naming the trajectory when ``N_j ≤ N_θ`` or
    ``M(r_j)`` is rank deficient (or overflows).
    """
    basis = Basis.parse(basis)
    out = []
    for tr in dataset.trajectories:
        M = regressor(tr.r, dataset.sample_rate, basis)
        try:
            check_full_rank(M, basis, name=f"trajectory {tr.trajectory_id!r}")
        except SignalError as exc:
            raise DatasetError(f"{dataset.source}: {exc}") from None
        out.append(M)
    return out
