# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
r"""How well a cost determines ``θ``: its profile along each coefficient.

Section III of the paper argues that ``J_LS`` leaves ``θ`` non-unique,
because ``C_φ`` can absorb part of the model's output ``M(r)θ``, and that
``J_P`` makes it unique.  Training over a few seeds shows this only as far
as the seeds happen to wander.  The profile measures it directly: hold ``θ``
at ``θ_c + δ‖θ_c‖e_i`` (``θ_c`` the model-only least squares, ``e_i`` a
coordinate axis), train only the network, and compare the cost reached with
the cost at ``θ_c``.  A flat profile means the data and the cost do not pin
that coefficient; a steep one means they do.

For ``J_P`` the profile has a closed-form floor.  Per trajectory, with
``e = f̂ − Mθ`` and ``x = Π₁C_φ``,

.. math:: \lVert e - C_\phi\rVert^2 + \lambda\lVert \Pi_1 C_\phi\rVert^2
          \ge \lVert \Pi_1 e - x\rVert^2 + \lambda \lVert x\rVert^2
          \ge \tfrac{\lambda}{1+\lambda}\lVert \Pi_1 e\rVert^2,

so ``J_P(θ, φ) ≥ λ/(1+λ) · Σ_j ‖Π₁(r_j)(f̂_j − M(r_j)θ)‖² / N`` for every
network: a quadratic bowl in ``θ`` that no ``φ`` can flatten.  ``J_LS`` has
no such floor (λ = 0).

The trained profile is the best cost the training procedure reaches with
``θ`` held, so it bounds the true profile from above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import torch

from .costs import StackedData
from .data import Dataset, preprocess
from .errors import TrainingConfigError
from .signals import DEFAULT_BASIS, Basis
from .training import TrainingOptions, least_squares_theta, stack_dataset, train_once

__all__ = ["ThetaProfile", "theta_profile", "jp_cost_floor"]


def jp_cost_floor(dataset: Dataset, theta, *, lam: float,
                  basis: "Basis | str | Sequence[str]" = DEFAULT_BASIS) -> float:
    r"""The least ``J_P`` any network can reach with ``θ`` held (module docstring).

    .. math:: \underline{J}_P(\theta) = \frac{\lambda}{1+\lambda}\,\frac{1}{N}
              \sum_j \lVert \Pi_1(r_j)\,(\hat f_j - M(r_j)\theta) \rVert^2
    """
    basis = Basis.parse(basis)
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != (basis.size,):
        raise TrainingConfigError(f"theta has shape {theta.shape}; the basis {list(basis.names)} needs ({basis.size},)",
                                  option="theta")
    return _floor(stack_dataset(dataset, basis), theta, lam)


def _floor(data: StackedData, theta: np.ndarray, lam: float) -> float:
    residual = data.target.numpy() - data.M.numpy() @ theta
    in_model_space = data.projector.coefficients(torch.from_numpy(residual)).numpy()  # U₁ᵀe per trajectory
    return float(lam / (1.0 + lam) * np.sum(in_model_space ** 2) / data.n_samples)


@dataclass(frozen=True)
class ThetaProfile:
    """The cost reached with ``θ`` held at ``center + offset · ‖center‖ · e_axis``.

    Attributes
    ----------
    basis_names : tuple of str
    cost, lam : str, float
    center : ndarray, (N_θ,)
        ``θ_c``, the model-only least squares.
    offsets : ndarray, (K,)
        ``δ``, as fractions of ``‖θ_c‖`` (the measure ``‖Δθ‖/‖θ‖``).
    center_loss : float
        The cost reached with ``θ`` held at ``θ_c``.
    losses : ndarray, (N_θ, K)
        The cost reached at each axis and offset.
    floors : ndarray, (N_θ, K)
        :func:`jp_cost_floor` there (0 for ``J_LS``).
    center_floor : float
        :func:`jp_cost_floor` at ``θ_c`` (0 for ``J_LS``).
    """

    basis_names: tuple[str, ...]
    cost: str
    lam: float
    center: np.ndarray
    offsets: np.ndarray
    center_loss: float
    losses: np.ndarray
    floors: np.ndarray
    center_floor: float

    @property
    def rise(self) -> np.ndarray:
        """``losses / center_loss``: what a ``δ`` error in one coefficient costs (inf if the centre fits exactly)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.losses / self.center_loss

    def as_dict(self) -> dict:
        return {"basis": list(self.basis_names), "cost": self.cost, "lam": self.lam, "center": self.center.tolist(),
                "offsets": self.offsets.tolist(), "center_loss": self.center_loss, "losses": self.losses.tolist(),
                "floors": self.floors.tolist(), "center_floor": self.center_floor, "rise": self.rise.tolist()}


def _held_loss(args) -> float:
    dataset, options = args
    return float(train_once(dataset, options=options).metadata["training"]["final_loss"])


def theta_profile(dataset: Dataset, *, basis: "Basis | str | Sequence[str] | None" = None,
                  options: TrainingOptions | None = None, offsets: Iterable[float] = (-0.1, 0.1),
                  map: Callable = map) -> ThetaProfile:
    """Profile the cost of ``options`` (``ls`` or ``p``) along each coefficient of ``θ``.

    Parameters
    ----------
    dataset : Dataset
        The data the cost is measured on.
    basis : Basis or names, keyword-only
        Replaces ``options.basis`` for the profile.
    options : TrainingOptions, keyword-only
        The cost and the training; ``fixed_theta`` is set here.
    offsets : iterable of float, keyword-only
        ``δ`` as fractions of ``‖θ_c‖``; nonzero.
    map : callable, keyword-only
        ``map(function, iterable)`` to run the ``1 + N_θ·K`` trainings, e.g. a
        process pool's ``map`` (the function and its arguments pickle).

    Returns
    -------
    ThetaProfile
    """
    options = options or TrainingOptions()
    if basis is not None:
        options = options.replace(basis=Basis.parse(basis).names)
    if options.cost not in ("ls", "p"):
        raise TrainingConfigError(f"a θ profile needs cost 'ls' or 'p', not {options.cost!r}", option="cost")
    basis = options.basis_spec
    offsets = np.asarray(list(offsets), dtype=np.float64)
    if offsets.size == 0 or not np.all(np.isfinite(offsets)) or np.any(offsets == 0):
        raise TrainingConfigError(f"offsets must be finite and nonzero, got {offsets.tolist()}", option="offsets")
    # Preprocess once, so that the trainings, θ_c and the floors all see the same data.
    dataset = preprocess(dataset, lowpass_hz=options.lowpass_hz, decimate=options.decimate,
                         derivative_order=options.derivative_order)
    options = options.replace(lowpass_hz=None, decimate=1)
    data = stack_dataset(dataset, basis)  # once: each stacking validates and factorises every trajectory
    center = least_squares_theta(data)
    step = float(np.linalg.norm(center))
    if step == 0:
        raise TrainingConfigError("the model-only θ is zero: there is no scale to profile along")
    points = [center]
    for axis in range(basis.size):
        for d in offsets:
            theta = center.copy()
            theta[axis] += d * step
            points.append(theta)
    jobs = [(dataset, options.replace(fixed_theta=tuple(p))) for p in points]
    losses = np.array(list(map(_held_loss, jobs)))
    lam = options.lam if options.cost == "p" else 0.0
    floors = np.array([_floor(data, p, lam) if lam > 0 else 0.0 for p in points])
    shape = (basis.size, offsets.size)
    return ThetaProfile(basis_names=tuple(basis.names), cost=options.cost, lam=float(lam), center=center,
                        offsets=offsets, center_loss=float(losses[0]), losses=losses[1:].reshape(shape),
                        floors=floors[1:].reshape(shape), center_floor=float(floors[0]))
