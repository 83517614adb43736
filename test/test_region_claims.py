"""Issue 4 on its second dataset (velocities mostly inside X), over 5 seeds.

J_P with the region dr=-0.6:0.6 against the model-only, J_LS and J_P filters,
and the hard case: the same data from a plant with a spring k_s = 100 N/m.
"""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.training import TrainingOptions, train
from pgnn_ffw_ros.scenario import INSIDE_X_RANGES, paper_dataset
from pgnn_ffw_ros.study import evaluate_on_references, reference_signals

pytestmark = pytest.mark.slow
SEEDS = range(5)
REGION = "dr=-0.6:0.6"
A = StribeckPlant().linear_coefficients
SPRING = 100.0
A_SPRING = StribeckPlant(stiffness=SPRING).linear_coefficients


def _job(args):
    import time

    import torch

    torch.set_num_threads(1)
    key, seed, linear, *spring = args
    plant = StribeckPlant(stribeck_damping=1.0) if linear else StribeckPlant(stiffness=spring[0] if spring else 0.0)
    cost = {"region": "p", "p0": "p"}.get(key, key)
    opts = TrainingOptions(cost=cost, seed=seed, lam=0.01 if cost == "p" else 0.0,
                           region=REGION if key == "region" else None,
                           # p0: the plain iterative pipeline, from θ = 0 and without the closed-form step
                           theta_init="zero" if key == "p0" else "least_squares", output_layer_solve=key != "p0")
    t = time.perf_counter()
    model = train(paper_dataset(plant=plant, ranges=INSIDE_X_RANGES), options=opts)
    return args, model.theta, evaluate_on_references(model, reference_signals(plant)), time.perf_counter() - t


@pytest.fixture(scope="module")
def runs():
    jobs = [("model", 0, False), ("region", 0, True)]
    jobs += [(k, s, False) for k in ("region", "p", "ls") for s in SEEDS]
    jobs += [("model", 0, False, SPRING)] + [(k, s, False, SPRING) for k in ("region", "p", "p0") for s in SEEDS]
    with ProcessPoolExecutor(max_workers=2) as pool:
        return {args: rest for args, *rest in pool.map(_job, jobs)}


def _err(runs, key, ref):
    seeds = [0] if key == "model" else SEEDS
    return np.array([runs[(key, s, False)][1][ref]["relative_error"] for s in seeds])


def test_region_recovers_the_true_physics(runs):
    dev = {k: [float(np.linalg.norm(runs[(k, s, False)][0] - A) / np.linalg.norm(A)) for s in ([0] if k == "model" else SEEDS)]
           for k in ("model", "p", "region")}
    print("\n‖θ − a‖/‖a‖: " + "; ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in dev.items()))
    assert max(dev["region"]) < 0.05
    assert min(dev["p"]) > 0.05 and dev["model"][0] > 0.05  # the biased BLA


def test_on_these_data_jls_theta_is_not_unique_and_jp_theta_is(runs):
    """Issue 2's pair of claims, on data that sit mostly where the friction is nonlinear.

    On the paper-scenario data (test_paper_claims.py) J_LS's θ stays within 8.2%;
    here, where the network's output overlaps the model's much more, it moves further.
    """
    theta_model = runs[("model", 0, False)][0]
    dev = {k: [float(np.linalg.norm(runs[(k, s, False)][0] - theta_model) / np.linalg.norm(theta_model)) for s in SEEDS]
           for k in ("ls", "p")}
    print("\ninside-X data, ‖Δθ‖/‖θ_model‖: " + "; ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in dev.items()))
    assert max(dev["p"]) < 0.02
    assert max(dev["ls"]) > 0.10


def test_region_extrapolates_better_than_every_other_method(runs):
    means = {k: float(_err(runs, k, "dissimilar").mean()) for k in ("model", "ls", "p", "region")}
    print("\ndissimilar, mean relative error: " + ", ".join(f"{k} {v:.2e}" for k, v in means.items()))
    for k in ("model", "ls", "p"):
        assert means["region"] < means[k]


def test_region_still_fits_the_similar_reference(runs):
    assert _err(runs, "region", "similar").max() <= 0.1 * _err(runs, "model", "similar")[0]


def test_region_changes_nothing_on_a_linear_plant(runs):
    ev = runs[("region", 0, True)][1]
    assert ev["similar"]["fc_ratio"] < 1e-3 and ev["dissimilar"]["fc_ratio"] < 1e-3


def test_training_time_is_reported(runs):
    t = {k: float(np.mean([runs[(k, s, False)][2] for s in SEEDS])) for k in ("p", "region")}
    print(f"\nmean training time: J_P {t['p']:.1f} s, J_P + region {t['region']:.1f} s (ratio {t['region'] / t['p']:.2f})")
    assert t["region"] > 0


def _coef_errors(runs, key):
    seeds = [0] if key == "model" else SEEDS
    return np.array([np.abs(runs[(key, s, False, SPRING)][0] - A_SPRING) / A_SPRING for s in seeds])


def test_hard_case_the_region_recovers_the_spring_and_the_damping(runs):
    err = {k: _coef_errors(runs, k) for k in ("model", "p", "region")}
    print(f"\nk_s = {SPRING:g}: |θ_i − a_i|/|a_i| (max over seeds) " + "; ".join(
        f"{k}: {np.round(e.max(0), 4).tolist()}" for k, e in err.items()))
    assert err["region"][:, 0].max() < 0.01  # the stiffness
    assert err["region"][:, 1].max() < 0.10  # the viscous damping
    dev = [float(np.linalg.norm(runs[("region", s, False, SPRING)][0] - A_SPRING) / np.linalg.norm(A_SPRING))
           for s in SEEDS]
    assert max(dev) < 0.05
    # the stiffness is well excited, so even the BLA finds it; the damping stays biased without the region
    assert err["model"][0, 0] < 0.01 and err["model"][0, 1] > 0.3 and err["p"][:, 1].min() > 0.3


def test_hard_case_starting_theta_at_zero_loses_the_spring(runs):
    """Why training starts θ at the least squares: from zero, the iterations miss a stiff spring.

    Adam moves θ by about its learning rate per step, and the network takes up
    the spring force meanwhile.  (The closed-form output-layer step alone also
    repairs most of it; the README gives both figures.)
    """
    k_zero = _coef_errors(runs, "p0")[:, 0]
    k_ls = _coef_errors(runs, "p")[:, 0]
    print(f"\nk_s = {SPRING:g}, J_P stiffness error per seed: θ from zero, no closed-form step "
          f"{np.round(k_zero, 4).tolist()}; defaults {np.round(k_ls, 4).tolist()}")
    assert k_zero.max() > 5 * k_ls.max()
