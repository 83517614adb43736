# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The claims of Section V on the paper's dataset, over conftest.CLAIMS_SEEDS seeds, on runs made once (`claims`)."""

import numpy as np
import pytest

from conftest import CLAIMS_SEEDS, PROFILE_OFFSETS
from pgnn_ffw_ros.core.plant import StribeckPlant

pytestmark = pytest.mark.slow
SEEDS = range(CLAIMS_SEEDS)
LINEAR = StribeckPlant(stribeck_damping=1.0)


def _theta(claims, key, seed=0, linear=False):
    return np.array(claims[(key, "paper", 0.0, linear, seed)]["theta"])


def _eval(claims, key, ref, seed=0, linear=False):
    return claims[(key, "paper", 0.0, linear, seed)]["eval"][ref]


def _dev(theta, ref):
    return float(np.linalg.norm(theta - ref) / np.linalg.norm(ref))


def test_theorem_3_pinf_gives_the_model_only_theta(claims):
    assert _dev(_theta(claims, "pinf"), _theta(claims, "model")) < 1e-8


def test_jp_theta_is_unique_across_seeds(claims):
    """Every seed's J_P θ is the model-only θ to 2%.

    J_LS's θ is not trained here across seeds: its minimisers are a continuum, but which of them the
    optimiser reaches from different seeds is the optimiser's bias, not the cost's. On an AMD EPYC the
    5 seeds' J_LS θ spread by 0.018 on one coefficient, as J_P's by 0.017, where another machine's
    spread far more. The claim's robust form is the flat J_LS profile of the next test.
    """
    theta_model = _theta(claims, "model")
    dev = [_dev(_theta(claims, "p", s), theta_model) for s in SEEDS]
    spread = float(np.max(np.ptp([_theta(claims, "p", s) for s in SEEDS], axis=0)))
    print(f"\nJ_P ‖Δθ‖/‖θ_model‖ over seeds: {dev}\nlargest spread of a coefficient over seeds: {spread}")
    assert max(dev) < 0.02


def test_jp_pins_each_coefficient_far_more_sharply_than_jls(claims):
    """Held 10% of ‖θ‖ above θ_model along any coefficient, J_P's cost rises more than twice as much as J_LS's.

    And J_P never goes below its closed-form floor λ/(1+λ)·mean‖Π₁(f̂ − Mθ)‖².
    """
    ls, p = claims["profiles"]["ls"], claims["profiles"]["p"]
    print(f"\nθ profile at δ = {PROFILE_OFFSETS}, cost / cost at θ_model:\n  J_LS {np.round(ls.rise, 2).tolist()}"
          f"\n  J_P  {np.round(p.rise, 2).tolist()}\n  J_P floor {np.round(p.floors / p.center_loss, 2).tolist()}")
    assert np.all(p.losses >= p.floors)
    assert np.all(p.rise > 2 * ls.rise)


def test_corollary_1_linear_plant(claims):
    theta, ev = _theta(claims, "p", linear=True), claims[("p", "paper", 0.0, True, 0)]["eval"]
    assert _dev(theta, LINEAR.linear_coefficients) < 1e-6
    assert ev["similar"]["fc_ratio"] < 1e-3 and ev["dissimilar"]["fc_ratio"] < 1e-3


def test_jp_fits_the_similar_reference_ten_times_better_than_the_model(claims):
    e_model = _eval(claims, "model", "similar")["relative"]
    for s in SEEDS:
        assert _eval(claims, "p", "similar", s)["relative"] <= 0.1 * e_model


def test_jp_extrapolates_better_than_the_model(claims):
    """The dissimilar reference (5 m/s, 100 m/s²) lies far outside the data: the model must carry it."""
    e_model = _eval(claims, "model", "dissimilar")["relative"]
    e_p = [_eval(claims, "p", "dissimilar", s)["relative"] for s in SEEDS]
    print(f"\ndissimilar reference, relative error: model {e_model:.2e}, J_P {np.round(e_p, 6).tolist()}")
    assert np.mean(e_p) < e_model
