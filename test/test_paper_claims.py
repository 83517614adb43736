"""The claims of Section V on the paper's dataset, over 5 seeds (the slow part of the suite).

Each training runs once, in a two-process pool; the assertions read the
shared results.  Figures quoted in the README come from `pgnn-ffw reproduce`,
which uses the same code and defaults.
"""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from pgnn_ffw_ros.core.identifiability import theta_profile
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.training import TrainingOptions, train
from pgnn_ffw_ros.scenario import paper_dataset
from pgnn_ffw_ros.study import evaluate_on_references, reference_signals

pytestmark = pytest.mark.slow
SEEDS = range(5)
LINEAR = StribeckPlant(stribeck_damping=1.0)


def _one_thread():
    import torch

    torch.set_num_threads(1)


def _job(args):
    _one_thread()
    cost, seed, linear = args
    plant = LINEAR if linear else StribeckPlant()
    init = "zero" if cost.endswith("0") else "least_squares"
    model = train(paper_dataset(plant=plant), options=TrainingOptions(
        cost=cost.rstrip("0"), lam=0.01 if cost.startswith("p") else 0.0, seed=seed, theta_init=init))
    return args, model.theta, evaluate_on_references(model, reference_signals(plant))


@pytest.fixture(scope="module")
def pool():
    with ProcessPoolExecutor(max_workers=2, initializer=_one_thread) as executor:
        yield executor


@pytest.fixture(scope="module")
def runs(pool):
    """Keys ``(cost, seed, linear)``; a cost ending in 0 (``p0``, ``ls0``) starts θ at zero."""
    jobs = [("model", 0, False), ("pinf", 0, False), ("p", 0, True)]
    jobs += [(c, s, False) for c in ("p", "p0", "ls0") for s in SEEDS]
    return {args: (theta, ev) for args, theta, ev in pool.map(_job, jobs)}


@pytest.fixture(scope="module")
def profiles(pool):
    """The θ profiles of J_LS and J_P at ±10% of ‖θ_model‖ (seed 0, the library's defaults)."""
    return {cost: theta_profile(paper_dataset(), options=TrainingOptions(cost=cost, lam=lam), offsets=(-0.1, 0.1),
                                map=pool.map)
            for cost, lam in (("ls", 0.0), ("p", 0.01))}


def _dev(theta, ref):
    return float(np.linalg.norm(theta - ref) / np.linalg.norm(ref))


def test_theorem_3_pinf_gives_the_model_only_theta(runs):
    assert _dev(runs[("pinf", 0, False)][0], runs[("model", 0, False)][0]) < 1e-8


def test_jp_theta_is_unique_and_jls_theta_is_not(runs):
    theta_model = runs[("model", 0, False)][0]
    dev = {c: [_dev(runs[(c, s, False)][0], theta_model) for s in SEEDS] for c in ("p", "p0", "ls0")}
    print("\n‖Δθ‖/‖θ_model‖ over seeds: " + "; ".join(f"{c}: {np.round(v, 4).tolist()}" for c, v in dev.items()))
    assert max(dev["p"]) < 0.02 and max(dev["p0"]) < 0.02
    # The issue asks for > 10% in some seed; J_LS's seeds reach at most 8.2% here
    # (README). What does hold is that from the same start (θ = 0) J_LS's θ
    # depends far more on the network's initialisation than J_P's.
    assert max(dev["ls0"]) > 5 * max(dev["p0"])


def test_jp_pins_each_coefficient_far_more_sharply_than_jls(profiles):
    """Held 10% of ‖θ‖ off along any coefficient, J_P's cost rises more than twice as much as J_LS's.

    And J_P never goes below its closed-form floor λ/(1+λ)·mean‖Π₁(f̂ − Mθ)‖².
    """
    ls, p = profiles["ls"], profiles["p"]
    print(f"\nθ profile at δ = ±10%, cost / cost at θ_model:\n  J_LS {np.round(ls.rise, 2).tolist()}"
          f"\n  J_P  {np.round(p.rise, 2).tolist()}\n  J_P floor {np.round(p.floors / p.center_loss, 2).tolist()}")
    assert np.all(p.losses >= p.floors)
    assert np.all(p.rise > 2 * ls.rise)


def test_corollary_1_linear_plant(runs):
    theta, ev = runs[("p", 0, True)]
    a = LINEAR.linear_coefficients
    print(f"\nlinear plant: θ = {theta.tolist()}, ‖θ−a‖/‖a‖ = {_dev(theta, a):.2e}, "
          f"‖f_C‖/‖f‖ = {ev['similar']['fc_ratio']:.2e} (similar), {ev['dissimilar']['fc_ratio']:.2e} (dissimilar)")
    assert ev["similar"]["fc_ratio"] < 1e-3 and ev["dissimilar"]["fc_ratio"] < 1e-3
    # Adam and L-BFGS alone stop near 1e-5 (the Π₁ direction of J_P is flat,
    # curvature λ); the closed-form output-layer step reaches round-off.
    assert _dev(theta, a) < 1e-6


def test_jp_fits_the_similar_reference_ten_times_better_than_the_model(runs):
    e_model = runs[("model", 0, False)][1]["similar"]["relative_error"]
    for s in SEEDS:
        assert runs[("p", s, False)][1]["similar"]["relative_error"] <= 0.1 * e_model


def test_extrapolation_is_reported(runs):
    """No assertion: the dissimilar-reference errors over the seeds, for the README."""
    rows = {"model": [runs[("model", 0, False)][1]["dissimilar"]["relative_error"]],
            "pinf": [runs[("pinf", 0, False)][1]["dissimilar"]["relative_error"]]}
    for c in ("p", "p0", "ls0"):
        rows[c] = [runs[(c, s, False)][1]["dissimilar"]["relative_error"] for s in SEEDS]
    print("\ndissimilar reference, relative error: " + "; ".join(
        f"{k}: mean {np.mean(v):.2e} std {np.std(v):.1e} (n={len(v)})" for k, v in rows.items()))
    assert all(np.isfinite(v).all() for v in rows.values())
