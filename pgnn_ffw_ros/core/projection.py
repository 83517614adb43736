# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Orthogonal projections onto the model's output space (Definition 4, Lemma 1).

For each finite reference ``r_j`` the thin factorisation
``M(r_j) = U₁(r_j) R`` gives an orthonormal basis ``U₁`` of ``im M(r_j)``, the
output space of the physics model.  Then

* ``Π₁(r_j) x = U₁ (U₁ᵀ x)``, the part of ``x`` the model could produce, and
* ``Π₂(r_j) x = x − U₁ (U₁ᵀ x)``, the part orthogonal to it (eq. 19).

The projections are never formed as ``N×N`` matrices: every operation here
costs ``O(N N_θ)`` time and memory.  Several trajectories are handled at once
by stacking their samples: each trajectory's part is a view of the stacked
signal, and its ``U₁ᵀ`` a contiguous ``N_θ × N_j`` block, so a projection is one
small matrix-vector product per trajectory (4x faster than a scatter over a
segment index on the paper's data, forward and backward).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from .errors import SignalError

__all__ = ["ModelSpaceProjector", "orthonormal_model_basis", "thin_qr"]


def thin_qr(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M = U₁ R``: ``U₁`` (N×N_θ) with orthonormal columns spanning ``im M``, and ``R`` (N_θ×N_θ).

    A reduced QR factorisation spans the same column space as the thin SVD's
    ``U₁`` for a full-rank ``M`` and is cheaper; both give the same ``Π₁``.
    ``R`` has ``M``'s singular values, so the rank check can use it
    (:func:`~pgnn_ffw_ros.core.signals.check_full_rank`).

    numpy's LAPACK on purpose: torch's is faster on 1e5×3 (1 ms against
    5.7 ms), but its other round-off sends J_P trainings to other local
    minima (one seed of the paper study 2.5% away in θ).
    """
    return np.linalg.qr(np.asarray(M, dtype=np.float64), mode="reduced")


def orthonormal_model_basis(M: np.ndarray) -> np.ndarray:
    """``U₁`` of Definition 4: an orthonormal basis (N×N_θ) of ``im M`` (:func:`thin_qr`)."""
    return thin_qr(M)[0]


class ModelSpaceProjector:
    """Applies ``Π₁`` and ``Π₂`` of several trajectories to stacked signals.

    Parameters
    ----------
    regressors : sequence of ndarray
        ``M(r_j)`` for each trajectory, each ``N_j × N_θ`` with full column rank.

    Attributes
    ----------
    triangles : list of ndarray
        ``R`` of each ``M(r_j) = U₁ R``, for the rank check.

    Notes
    -----
    Signals passed to the methods are 1-D tensors of length ``Σ N_j``: the
    trajectories' samples one after the other, in the order given here.
    """

    def __init__(self, regressors: Sequence[np.ndarray]):
        if len(regressors) == 0:
            raise SignalError("at least one trajectory is needed")
        factors = [thin_qr(M) for M in regressors]
        self.n_trajectories = len(factors)
        self.lengths = tuple(int(u.shape[0]) for u, _ in factors)
        self._Ut = [torch.from_numpy(np.ascontiguousarray(u.T)) for u, _ in factors]
        self.triangles = [r for _, r in factors]

    @property
    def U(self) -> torch.Tensor:
        """``U₁(r_j)`` of every trajectory, stacked: ``(Σ N_j, N_θ)``."""
        return torch.cat([u.T for u in self._Ut])

    def coefficients(self, x: torch.Tensor) -> torch.Tensor:
        """``U₁(r_j)ᵀ x_j`` for every trajectory, shape ``(N_D, N_θ)``."""
        return torch.stack([u @ xj for u, xj in zip(self._Ut, torch.split(x, self.lengths))])

    def onto_model_space(self, x: torch.Tensor) -> torch.Tensor:
        """``Π₁(r_j) x_j = U₁ (U₁ᵀ x_j)`` for every trajectory (eq. 18)."""
        c = self.coefficients(x)
        return torch.cat([cj @ u for cj, u in zip(c, self._Ut)])

    def project_out_model_space(self, x: torch.Tensor) -> torch.Tensor:
        """``Π₂(r_j) x_j = x_j − U₁ (U₁ᵀ x_j)`` for every trajectory (eq. 19)."""
        return x - self.onto_model_space(x)

    def model_space_energy(self, x: torch.Tensor) -> torch.Tensor:
        """``Σ_j ‖Π₁(r_j) x_j‖²``, computed as ``Σ_j ‖U₁ᵀ x_j‖²`` since ``U₁ᵀU₁ = I``."""
        return self.coefficients(x).pow(2).sum()
