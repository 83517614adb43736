# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Π₁ and Π₂ (Lemma 1) against dense closed forms, and the linear-memory form."""

import numpy as np
import pytest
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


def test_thin_qr_factorises_and_its_triangle_has_the_column_scaled_singular_values():
    from pgnn_ffw_ros.core.projection import thin_qr
    from pgnn_ffw_ros.core.signals import Basis, regressor

    # r, dr, d2r at f_s = 1 kHz: columns of norms ~1, ~1e1, ~1e4, as the rank check sees them.
    t = np.arange(5000) / 1000.0
    M = regressor(0.1 * np.sin(2 * np.pi * 0.7 * t) + 0.02 * t, 1000.0, Basis())
    U, R = thin_qr(M)
    np.testing.assert_allclose(U @ R, M, rtol=0, atol=1e-12 * np.abs(M).max())
    np.testing.assert_allclose(U.T @ U, np.eye(3), atol=1e-13)
    scale = np.linalg.norm(M, axis=0)
    np.testing.assert_allclose(np.linalg.svd(R / scale, compute_uv=False),
                               np.linalg.svd(M / scale, compute_uv=False), rtol=1e-10)


def test_the_rank_check_gives_the_same_verdict_from_the_projections_triangle():
    from pgnn_ffw_ros.core.errors import SignalError
    from pgnn_ffw_ros.core.signals import Basis, check_full_rank, regressor

    basis = Basis.parse("r,1")
    for signal, deficient in ((np.full(10, 2.0), True), (np.linspace(0.0, 1.0, 10), False)):
        M = regressor(signal, 10.0, basis)
        triangle = ModelSpaceProjector([M]).triangles[0]
        for given in (None, triangle):
            if deficient:
                with pytest.raises(SignalError, match="rank deficient"):
                    check_full_rank(M, basis, triangle=given)
            else:
                check_full_rank(M, basis, triangle=given)


def test_a_projected_filter_answers_a_reference_that_holds_still(trained_models):
    """A hold spans only im M = span{1} (dr = d2r = 0) and zero spans nothing: Π₂ removes C's mean, or nothing."""
    from pgnn_ffw_ros.core.model_file import load_model

    model = load_model(trained_models["p"])
    for hold, onto in ((np.full(500, 0.3), lambda c: np.full_like(c, c.mean())), (np.zeros(500), np.zeros_like)):
        plain = model(hold, project_network_output=False)
        projected = model(hold, project_network_output=True)
        np.testing.assert_array_equal(projected.f_M, plain.f_M)
        np.testing.assert_allclose(projected.f_C, plain.f_C - onto(plain.f_C), rtol=0, atol=1e-12)
    assert np.all(plain.f_C != 0)  # the zero reference's network output is kept, so the check above can fail


def _range_projector(M: np.ndarray) -> np.ndarray:
    """``U U ᵀ`` from numpy's SVD of the column-scaled ``M``: the closed form of ``Π₁`` at any rank."""
    scale = np.linalg.norm(M, axis=0)
    keep = scale > 0
    if not keep.any():
        return np.zeros((M.shape[0], M.shape[0]))
    u, s, _ = np.linalg.svd(M[:, keep] / scale[keep], full_matrices=False)
    u = u[:, s > s[0] * 1e-9]
    return u @ u.T


@pytest.mark.parametrize("rank", [0, 1, 2, 3])
def test_the_projector_of_a_reference_spans_im_m_at_any_rank(rank):
    from pgnn_ffw_ros.core.signals import Basis

    rng = np.random.default_rng(rank)
    n = 40
    # Columns of norms 1, 1e2, 1e5, as r, dr, d2r: rank-deficient combinations, and a zero column.
    M = rng.normal(size=(n, rank)) @ rng.normal(size=(rank, 4)) * np.array([1.0, 1e2, 1e5, 0.0])
    if rank == 3:  # full rank once the zero column is gone
        M = rng.normal(size=(n, 3)) * np.array([1.0, 1e2, 1e5])
    projector = ModelSpaceProjector.of_reference(M, Basis.parse("r,dr,d2r,1" if rank < 3 else "r,dr,d2r"))
    x = torch.from_numpy(rng.normal(size=n))
    expected = x.numpy() - _range_projector(M) @ x.numpy()
    np.testing.assert_allclose(projector.project_out_model_space(x).numpy(), expected, rtol=0, atol=1e-12)
    assert projector.coefficients(x).shape == (1, min(rank, 3))


def test_the_projector_of_a_full_rank_reference_is_the_projector_of_training():
    from pgnn_ffw_ros.core.signals import Basis, regressor

    t = np.arange(2000) / 1000.0
    M = regressor(0.1 * np.sin(2 * np.pi * 0.7 * t), 1000.0, Basis())
    a, b = ModelSpaceProjector.of_reference(M, Basis()), ModelSpaceProjector([M])
    assert torch.equal(a.U, b.U)


def test_collinear_columns_span_one_direction():
    """``r`` and ``1`` on a hold are the same direction: Π₂ removes the mean once."""
    from pgnn_ffw_ros.core.signals import Basis, regressor

    basis = Basis.parse("r,1")
    M = regressor(np.full(10, 2.0), 10.0, basis)
    x = torch.arange(10.0, dtype=torch.float64)
    np.testing.assert_allclose(ModelSpaceProjector.of_reference(M, basis).project_out_model_space(x).numpy(),
                               np.arange(10.0) - 4.5, rtol=0, atol=1e-12)


def test_an_overflowing_column_is_named_even_given_the_triangle():
    from pgnn_ffw_ros.core.errors import SignalError
    from pgnn_ffw_ros.core.signals import Basis, check_full_rank

    M = np.column_stack([np.linspace(1.0, 2.0, 50), np.full(50, 1e300), np.arange(50.0) ** 2])
    triangle = ModelSpaceProjector([M]).triangles[0]
    with pytest.raises(SignalError, match="basis function 'dr' overflows"):
        check_full_rank(M, Basis(), triangle=triangle)


@pytest.mark.parametrize("shape", [(7, 1), (50, 3), (5000, 4), (100_003, 3)])
def test_thin_qr_gives_numpys_reduced_qr_on_any_layout(shape):
    """scipy's LAPACK call and numpy's agree (same algorithm), for C- and Fortran-ordered and strided inputs."""
    from pgnn_ffw_ros.core.projection import thin_qr

    rng = np.random.default_rng(shape[0])
    M = rng.standard_normal(shape) * np.logspace(0, 4, shape[1])
    U_np, R_np = np.linalg.qr(M, mode="reduced")
    for layout in (M, np.asfortranarray(M), np.repeat(M, 2, axis=1)[:, ::2]):
        before = layout.copy()
        U, R = thin_qr(layout)
        np.testing.assert_allclose(U, U_np, rtol=0, atol=1e-13)
        np.testing.assert_allclose(R, R_np, rtol=1e-13, atol=1e-13 * np.abs(R_np).max())
        np.testing.assert_array_equal(layout, before)  # the factorisation overwrites its own copy only


def test_column_norms_are_numpys_and_name_an_overflowing_column():
    from pgnn_ffw_ros.core.errors import SignalError
    from pgnn_ffw_ros.core.signals import Basis, column_norms

    rng = np.random.default_rng(3)
    M = rng.standard_normal((20_001, 3)) * [1.0, 1e3, 1e-6]
    np.testing.assert_allclose(column_norms(M, Basis()), np.linalg.norm(M, axis=0), rtol=1e-13)
    np.testing.assert_array_equal(column_norms(np.zeros((4, 3)), Basis()), np.zeros(3))
    M[:, 2] = 1e200  # finite, but its square is not
    with pytest.raises(SignalError, match="basis function 'd2r' overflows"):
        column_norms(M, Basis())
