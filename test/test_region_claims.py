"""Issue 4 on its second dataset (velocities mostly inside X), over 5 seeds: what is measured so far.

J_P with the region dr=-0.6:0.6 against the model-only, J_LS and J_P filters.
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


def _job(args):
    import time

    import torch

    torch.set_num_threads(1)
    key, seed, linear = args
    plant = StribeckPlant(stribeck_damping=1.0) if linear else StribeckPlant()
    cost = {"region": "p"}.get(key, key)
    opts = TrainingOptions(cost=cost, seed=seed, lam=0.01 if cost == "p" else 0.0,
                           region=REGION if key == "region" else None)
    t = time.perf_counter()
    model = train(paper_dataset(plant=plant, ranges=INSIDE_X_RANGES), options=opts)
    return args, model.theta, evaluate_on_references(model, reference_signals(plant)), time.perf_counter() - t


@pytest.fixture(scope="module")
def runs():
    jobs = [("model", 0, False), ("region", 0, True)]
    jobs += [(k, s, False) for k in ("region", "p", "ls") for s in SEEDS]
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
