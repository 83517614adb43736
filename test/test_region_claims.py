# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The outside-region penalty on data mostly inside X, over conftest.CLAIMS_SEEDS seeds, with the hard case
(a spring), on runs made once (the `claims` fixture); and region auto choosing its coordinates."""

import numpy as np
import pytest

from conftest import CLAIMS_SEEDS, HARD_CASE_SEEDS
from pgnn_ffw_ros.core.plant import StribeckPlant

pytestmark = pytest.mark.slow
SEEDS = range(CLAIMS_SEEDS)
HARD_SEEDS = range(HARD_CASE_SEEDS)
A = StribeckPlant().linear_coefficients


def _run(claims, key, seed=0, stiffness=0.0, linear=False):
    return claims[(key, "inside", stiffness, linear, seed)]


def _dev(theta, ref):
    return float(np.linalg.norm(np.array(theta) - ref) / np.linalg.norm(ref))


def _err(claims, key, ref):
    seeds = [0] if key == "model" else SEEDS
    return np.array([_run(claims, key, s)["eval"][ref]["relative"] for s in seeds])


def test_the_region_recovers_the_true_physics(claims):
    dev = {k: [_dev(_run(claims, k, s)["theta"], A) for s in ([0] if k == "model" else SEEDS)]
           for k in ("model", "p", "region")}
    print("\n‖θ − a‖/‖a‖: " + "; ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in dev.items()))
    assert max(dev["region"]) < 0.05
    assert min(dev["p"]) > 0.05 and dev["model"][0] > 0.05  # the biased BLA


def test_on_these_data_jls_theta_is_not_unique_and_jp_theta_is(claims):
    theta_model = np.array(_run(claims, "model")["theta"])
    dev = {k: [_dev(_run(claims, k, s)["theta"], theta_model) for s in SEEDS] for k in ("ls", "p")}
    print("\ninside-X data, ‖Δθ‖/‖θ_model‖: " + "; ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in dev.items()))
    assert max(dev["p"]) < 0.02
    assert max(dev["ls"]) > 0.10


def test_the_region_extrapolates_far_better_than_the_bla_and_jp_and_about_as_well_as_jls(claims):
    """On this dissimilar reference J_LS extrapolates about as well as the region: which of the two is lower
    depends on a seed or two that end in another local minimum.  Over 5 seeds, with 300 and 400 L-BFGS
    iterations, the means were 0.69e-3 and 0.83e-3 for the region against 1.32e-3 for J_LS with torch's
    tanh, and 1.29e-3 and 1.34e-3 against 0.97e-3 and 0.98e-3 with numpy's, whose values differ by 2 ulps.
    The medians over the seeds, not the means: on a Zen 3 EPYC (torch's tanh, 2 starts) one seed in 8
    extrapolated at 7.6e-3 against 0.26–2.0e-3 for the others, at as low a training loss (6.51e-4 against
    6.50–6.68e-4), so no rule of training could avoid it, and with 3 seeds it alone decides a mean.
    Against J_LS the bound is 3×: there the medians of seeds 0–2 were 2.04e-3 for the region against
    0.89e-3 for J_LS (2.3×), the region's seeds at 0.77e-3, 2.04e-3 and 7.64e-3.
    What the region adds over J_LS is a unique θ near the truth (above)."""
    medians = {k: float(np.median(_err(claims, k, "dissimilar"))) for k in ("model", "ls", "p", "region")}
    print("\ndissimilar, median relative error: " + ", ".join(f"{k} {v:.2e}" for k, v in medians.items()))
    assert medians["region"] < medians["model"] / 5 and medians["region"] < medians["p"] / 2
    assert medians["region"] < 3 * medians["ls"]


def test_the_region_still_fits_the_similar_reference(claims):
    assert _err(claims, "region", "similar").max() <= 0.1 * _err(claims, "model", "similar")[0]


def test_the_region_changes_nothing_on_a_linear_plant(claims):
    ev = _run(claims, "region", linear=True)["eval"]
    assert ev["similar"]["fc_ratio"] < 1e-3 and ev["dissimilar"]["fc_ratio"] < 1e-3


def test_the_region_costs_at_most_twice_the_training_time(claims):
    # CPU time, not wall time: the claims train in the background beside the other tests, at a low priority
    t = {k: float(np.mean([_run(claims, k, s)["cpu_seconds"] for s in SEEDS])) for k in ("p", "region")}
    print(f"\nmean training CPU time: J_P {t['p']:.2f} s, J_P + region {t['region']:.2f} s")
    assert t["region"] <= 2 * t["p"]


def _coef_errors(claims, key, stiffness=100.0, seeds=HARD_SEEDS):
    a = StribeckPlant(stiffness=stiffness).linear_coefficients
    seeds = [0] if key == "model" else seeds
    return np.array([np.abs(np.array(_run(claims, key, s, stiffness)["theta"]) - a) / a for s in seeds])


def test_hard_case_the_region_recovers_the_spring_and_the_damping(claims):
    err = {k: _coef_errors(claims, k) for k in ("model", "p", "region")}
    print("\nk_s = 100: |θ_i − a_i|/|a_i| (max over seeds) " + "; ".join(
        f"{k}: {np.round(e.max(0), 4).tolist()}" for k, e in err.items()))
    assert err["region"][:, 0].max() < 0.01 and err["region"][:, 1].max() < 0.10
    a = StribeckPlant(stiffness=100.0).linear_coefficients
    assert max(_dev(_run(claims, "region", s, 100.0)["theta"], a) for s in HARD_SEEDS) < 0.05
    # the stiffness is well excited, so even the BLA finds it; the damping stays biased without the region
    assert err["model"][0, 0] < 0.01 and err["model"][0, 1] > 0.3 and err["p"][:, 1].min() > 0.3


def test_hard_case_plain_iterations_from_zero_lose_the_spring(claims):
    """Why training solves θ in closed form: from θ = 0, Adam moves θ by about its learning rate per step."""
    k_zero, k_default = _coef_errors(claims, "p0")[:, 0], _coef_errors(claims, "p")[:, 0]
    print(f"\nk_s = 100, J_P stiffness error per seed: paper schedule from 0 {np.round(k_zero, 4).tolist()}; "
          f"defaults {np.round(k_default, 4).tolist()}")
    assert k_zero.max() > 5 * k_default.max()


def test_region_auto_bounds_velocity_alone_and_recovers_a_for_every_spring(claims):
    """Region auto finds the nonlinearity's coordinate itself: θ within 5% of a, every spring and seed."""
    for ks in (0.0, 10.0, 100.0, 1000.0):
        a = StribeckPlant(stiffness=ks).linear_coefficients
        for s in HARD_SEEDS:
            run = _run(claims, "auto", s, ks)
            assert run["region_chosen"] == ["dr"], (ks, s, run["region_chosen"])
            assert _dev(run["theta"], a) < 0.05, (ks, s, run["theta"])
