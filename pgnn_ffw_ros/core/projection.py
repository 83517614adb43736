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
import scipy.linalg
import torch

from .errors import SignalError
from .signals import column_norms, scaled_singular_values, significant

__all__ = ["ModelSpaceProjector", "orthonormal_model_basis", "thin_qr"]


def thin_qr(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M = U₁ R``: ``U₁`` (N×N_θ) with orthonormal columns spanning ``im M``, and ``R`` (N_θ×N_θ).

    A reduced QR factorisation spans the same column space as the thin SVD's
    ``U₁`` for a full-rank ``M`` and is cheaper; both give the same ``Π₁``.
    ``R`` has ``M``'s singular values, so the rank check can use it
    (:func:`~pgnn_ffw_ros.core.signals.check_full_rank`).

    LAPACK's Householder QR (``geqrf``, ``orgqr``) through scipy, on a
    column-major copy it may overwrite: the same factors as
    ``numpy.linalg.qr(mode="reduced")``, to the bit on the shapes tested, in
    0.7 ms against 6.8 ms on 1e5×3 (numpy's reduced mode is slow there).
    Not torch's: its other round-off sends J_P trainings to other local
    minima (one seed of the paper study 2.5% away in θ).
    """
    column_major = np.array(M, dtype=np.float64, order="F")
    return scipy.linalg.qr(column_major, mode="economic", overwrite_a=True, check_finite=False)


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

    @classmethod
    def of_reference(cls, M: np.ndarray, basis, *, name: str = "reference") -> "ModelSpaceProjector":
        r"""The projections of one reference's ``im M(r)``, whatever its rank.

        With full column rank this is ``ModelSpaceProjector([M])``, to the bit.
        Otherwise ``im M`` has fewer dimensions than ``N_θ`` (a reference that
        holds still leaves ``dr`` and ``d2r`` zero), and ``U₁`` must span just
        those: a column that is zero over the whole reference adds none, and of
        the others' column-scaled triangle ``R D = U_R S Vᵀ`` the left singular
        vectors whose singular values are not zero
        (:func:`~pgnn_ffw_ros.core.signals.significant`, the rank check's
        threshold) give ``U₁ = Q U_R[:, :k]``.  So ``Π₂ = I − U₁U₁ᵀ`` is still the
        projection onto the orthogonal complement of ``im M(r)`` (Lemma 1), and
        ``Π₂ = I`` when ``M(r) = 0``.  Training still needs full rank
        (Assumption 3): it is what makes θ unique, not what defines ``Π₂``.

        Raises :class:`SignalError` for a column too large to square and sum.
        """
        scale = column_norms(M, basis, name=name)
        projector = cls([M])
        triangle = projector.triangles[0]
        excited = scale > 0
        if excited.all() and significant(scaled_singular_values(triangle, scale, name=name), M.shape)[-1]:
            return projector
        u_r = np.empty((triangle.shape[0], 0))
        if excited.any():
            u_r, s, _ = scaled_singular_values(triangle[:, excited], scale[excited], name=name, compute_uv=True)
            u_r = u_r[:, significant(s, M.shape)]
        projector._Ut = [torch.from_numpy(np.ascontiguousarray(u_r.T @ projector._Ut[0].numpy()))]
        return projector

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
