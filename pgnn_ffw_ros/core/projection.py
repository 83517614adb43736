"""Orthogonal projections onto the model's output space (Definition 4, Lemma 1).

For each finite reference ``r_j`` the thin factorisation
``M(r_j) = U₁(r_j) R`` gives an orthonormal basis ``U₁`` of ``im M(r_j)``, the
output space of the physics model.  Then

* ``Π₁(r_j) x = U₁ (U₁ᵀ x)``, the part of ``x`` the model could produce, and
* ``Π₂(r_j) x = x − U₁ (U₁ᵀ x)``, the part orthogonal to it (eq. 19).

The projections are never formed as ``N×N`` matrices: every operation here
costs ``O(N N_θ)`` time and memory.  Several trajectories are handled at once
by stacking their samples; a segment index says which trajectory each sample
belongs to, so one call projects them all without a Python loop.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

__all__ = ["ModelSpaceProjector", "orthonormal_model_basis"]


def orthonormal_model_basis(M: np.ndarray) -> np.ndarray:
    """``U₁`` of Definition 4: an orthonormal basis (N×N_θ) of ``im M``.

    A reduced QR factorisation spans the same column space as the thin SVD's
    ``U₁`` for a full-rank ``M`` and is cheaper; both give the same ``Π₁``.
    """
    q, _ = np.linalg.qr(np.asarray(M, dtype=np.float64), mode="reduced")
    return q


class ModelSpaceProjector:
    """Applies ``Π₁`` and ``Π₂`` of several trajectories to stacked signals.

    Parameters
    ----------
    regressors : sequence of ndarray
        ``M(r_j)`` for each trajectory, each ``N_j × N_θ`` with full column rank.

    Notes
    -----
    Signals passed to the methods are 1-D tensors of length ``Σ N_j``: the
    trajectories' samples one after the other, in the order given here.
    """

    def __init__(self, regressors: Sequence[np.ndarray]):
        if len(regressors) == 0:
            raise ValueError("at least one trajectory is needed")
        bases = [orthonormal_model_basis(M) for M in regressors]
        self.n_trajectories = len(bases)
        self.lengths = tuple(int(b.shape[0]) for b in bases)
        self.U = torch.from_numpy(np.concatenate(bases, axis=0))
        self.segment = torch.repeat_interleave(
            torch.arange(self.n_trajectories), torch.tensor(self.lengths)
        )

    def coefficients(self, x: torch.Tensor) -> torch.Tensor:
        """``U₁(r_j)ᵀ x_j`` for every trajectory, shape ``(N_D, N_θ)``."""
        out = torch.zeros(self.n_trajectories, self.U.shape[1], dtype=x.dtype, device=x.device)
        return out.index_add(0, self.segment, self.U * x.unsqueeze(1))

    def onto_model_space(self, x: torch.Tensor) -> torch.Tensor:
        """``Π₁(r_j) x_j = U₁ (U₁ᵀ x_j)`` for every trajectory (eq. 18)."""
        c = self.coefficients(x)
        return (self.U * c[self.segment]).sum(dim=1)

    def project_out_model_space(self, x: torch.Tensor) -> torch.Tensor:
        """``Π₂(r_j) x_j = x_j − U₁ (U₁ᵀ x_j)`` for every trajectory (eq. 19)."""
        return x - self.onto_model_space(x)

    def model_space_energy(self, x: torch.Tensor) -> torch.Tensor:
        """``Σ_j ‖Π₁(r_j) x_j‖²``, computed as ``Σ_j ‖U₁ᵀ x_j‖²`` since ``U₁ᵀU₁ = I``."""
        return self.coefficients(x).pow(2).sum()
