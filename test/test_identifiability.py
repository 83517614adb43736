# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Training with θ held, the closed-form floor of J_P, and the θ profile (fast, small dataset).

That the closed-form step solves W_L alone with θ held is in test_training.py, for every cost.
"""

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.costs import cost_p
from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.identifiability import jp_cost_floor, theta_profile
from pgnn_ffw_ros.core.signals import Basis
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train

BASIS = Basis.parse("r,dr,d2r")
SHORT = dict(lbfgs_iterations=5)


def _projector_by_svd(M):
    """Π₁ = U₁U₁ᵀ formed explicitly: fine for the test's few hundred samples."""
    u, _, _ = np.linalg.svd(M, full_matrices=False)
    return u @ u.T


@pytest.mark.parametrize("cost", ["ls", "p"])
def test_a_held_theta_does_not_move(small_dataset, cost):
    held = (0.5, 2.0, 4.0)
    model = train(small_dataset, options=TrainingOptions(cost=cost, fixed_theta=held, **SHORT))
    assert model.theta.tolist() == list(held)
    assert model.metadata["options"]["fixed_theta"] == list(held)


@pytest.mark.parametrize("kwargs, match", [
    (dict(cost="model", fixed_theta=(1.0, 1.0, 1.0)), "fixed_theta combines"),
    (dict(cost="pinf", fixed_theta=(1.0, 1.0, 1.0)), "fixed_theta combines"),
    (dict(fixed_theta=(1.0, float("nan"), 1.0)), "finite"),
    (dict(fixed_theta=()), "at least one value"),
    (dict(fixed_theta=("a", 1.0)), "must be a number"),
    (dict(fixed_theta="105"), "fixed_theta has 1 entries"),  # text is a comma-separated list
])
def test_bad_fixed_theta_is_refused(kwargs, match):
    with pytest.raises(TrainingConfigError, match=match):
        TrainingOptions(**kwargs)


def test_fixed_theta_of_the_wrong_length_is_refused(small_dataset):
    with pytest.raises(TrainingConfigError, match="fixed_theta has 2 entries"):
        train(small_dataset, options=TrainingOptions(fixed_theta=(1.0, 2.0), **SHORT))


def test_jp_floor_matches_its_closed_form_and_is_reached(small_dataset):
    """Against Π₁ formed by SVD; and the network output that attains it gives exactly the floor."""
    lam = 0.05
    theta = np.array([0.3, 1.5, 4.5])
    data = stack_dataset(small_dataset, BASIS)
    M, y = data.M.numpy(), data.target.numpy()
    bounds = np.cumsum([0] + [len(tr.r) for tr in small_dataset.trajectories])
    total, best_c = 0.0, []
    for a, b in zip(bounds[:-1], bounds[1:]):
        P1 = _projector_by_svd(M[a:b])
        e = y[a:b] - M[a:b] @ theta
        total += np.sum((P1 @ e) ** 2)
        best_c.append(P1 @ e / (1 + lam) + (e - P1 @ e))  # argmin_C ‖e − C‖² + λ‖Π₁C‖²
    floor = jp_cost_floor(small_dataset, theta, lam=lam, basis=BASIS)
    np.testing.assert_allclose(floor, lam / (1 + lam) * total / len(y), rtol=1e-12)
    reached = float(cost_p(torch.from_numpy(theta), torch.from_numpy(np.concatenate(best_c)), data, lam))
    np.testing.assert_allclose(reached, floor, rtol=1e-10)
    # ... and no other output does better: a few random ones.
    rng = np.random.default_rng(0)
    for _ in range(5):
        c = torch.from_numpy(rng.normal(size=len(y)))
        assert float(cost_p(torch.from_numpy(theta), c, data, lam)) >= floor


def test_jp_floor_refuses_a_theta_of_the_wrong_shape(small_dataset):
    with pytest.raises(TrainingConfigError, match="shape"):
        jp_cost_floor(small_dataset, [1.0, 2.0], lam=0.01)


def test_theta_profile_holds_theta_on_each_axis(small_dataset):
    profile = theta_profile(small_dataset, options=TrainingOptions(cost="p", lam=0.01, **SHORT), offsets=(-0.1, 0.2))
    assert profile.losses.shape == profile.floors.shape == (3, 2)
    center = train(small_dataset, options=TrainingOptions(cost="model")).theta
    np.testing.assert_allclose(profile.center, center, rtol=1e-12)
    # Axis 1 at δ = +0.2: θ_c + 0.2‖θ_c‖e_1, trained with θ held there, gives the same cost and floor.
    point = center.copy()
    point[1] += 0.2 * np.linalg.norm(center)
    held = train(small_dataset, options=TrainingOptions(cost="p", lam=0.01, fixed_theta=tuple(point), **SHORT))
    assert profile.losses[1, 1] == pytest.approx(held.metadata["training"]["final_loss"], rel=1e-12)
    assert profile.floors[1, 1] == pytest.approx(jp_cost_floor(small_dataset, point, lam=0.01), rel=1e-12)
    assert profile.center_floor == pytest.approx(jp_cost_floor(small_dataset, center, lam=0.01), rel=1e-12)
    # The trained cost can never go below the closed-form floor.
    assert np.all(profile.losses >= profile.floors)
    assert np.all(profile.floors > 0)
    d = profile.as_dict()
    assert d["rise"] == (profile.losses / profile.center_loss).tolist() and d["offsets"] == [-0.1, 0.2]


@pytest.mark.parametrize("kwargs, match", [
    (dict(options=TrainingOptions(cost="pinf")), "cost 'ls' or 'p'"),
    (dict(offsets=(0.0, 0.1)), "nonzero"),
    (dict(offsets=()), "nonzero"),
])
def test_theta_profile_refuses_bad_arguments(small_dataset, kwargs, match):
    with pytest.raises(TrainingConfigError, match=match):
        theta_profile(small_dataset, **kwargs)
