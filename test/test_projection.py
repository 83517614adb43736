# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Π₁ and Π₂ (Lemma 1) against dense closed forms, and the linear-memory form."""

import numpy as np
import torch

from pgnn_ffw_ros.core.projection import ModelSpaceProjector, orthonormal_model_basis


def _random_regressors(rng, lengths, p=3):
    return [rng.standard_normal((n, p)) for n in lengths]


def test_projections_match_dense_formulas():
    rng = np.random.default_rng(1)
    Ms = _random_regressors(rng, [30, 17, 45])
    proj = ModelSpaceProjector(Ms)
    x = rng.standard_normal(sum(m.shape[0] for m in Ms))
    got1 = proj.onto_model_space(torch.from_numpy(x)).numpy()
    got2 = proj.project_out_model_space(torch.from_numpy(x)).numpy()
    start = 0
    for M in Ms:
        n = M.shape[0]
        P1 = M @ np.linalg.solve(M.T @ M, M.T)  # the hat matrix, Π₁ = M (MᵀM)⁻¹ Mᵀ
        np.testing.assert_allclose(got1[start:start + n], P1 @ x[start:start + n], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got2[start:start + n], x[start:start + n] - P1 @ x[start:start + n], atol=1e-12)
        start += n


def test_projection_properties():
    rng = np.random.default_rng(2)
    Ms = _random_regressors(rng, [25, 40])
    proj = ModelSpaceProjector(Ms)
    x = torch.from_numpy(rng.standard_normal(65))
    p2 = proj.project_out_model_space(x)
    # idempotent, orthogonal to the model space, and Π₁ + Π₂ = I
    torch.testing.assert_close(proj.project_out_model_space(p2), p2, rtol=0, atol=1e-12)
    assert proj.coefficients(p2).abs().max() < 1e-12
    torch.testing.assert_close(proj.onto_model_space(x) + p2, x, rtol=0, atol=1e-12)
    # ‖Π₁x‖² computed through the coefficients
    torch.testing.assert_close(proj.model_space_energy(x), proj.onto_model_space(x).pow(2).sum(), rtol=1e-12, atol=0)


def test_model_output_is_untouched_by_pi1_and_removed_by_pi2():
    rng = np.random.default_rng(3)
    M = rng.standard_normal((50, 3))
    theta = np.array([0.3, -2.0, 5.0])
    proj = ModelSpaceProjector([M])
    y = torch.from_numpy(M @ theta)
    torch.testing.assert_close(proj.onto_model_space(y), y, rtol=0, atol=1e-12)
    assert proj.project_out_model_space(y).abs().max() < 1e-12


def test_orthonormal_basis():
    rng = np.random.default_rng(4)
    U = orthonormal_model_basis(rng.standard_normal((40, 4)))
    np.testing.assert_allclose(U.T @ U, np.eye(4), atol=1e-12)
