"""Shared fixtures, and one ROS_DOMAIN_ID per test session so DDS tests never cross-talk."""

import os
import random

import numpy as np
import pytest

# A private domain for this session (ROS allows 0-101 for the default port range);
# set before any rclpy import so every context and subprocess inherits it.
if "PGNN_TEST_DOMAIN_ID" not in os.environ:
    os.environ["PGNN_TEST_DOMAIN_ID"] = str(random.SystemRandom().randint(20, 100))
os.environ["ROS_DOMAIN_ID"] = os.environ["PGNN_TEST_DOMAIN_ID"]
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def paper_data():
    from pgnn_ffw_ros.scenario import paper_dataset

    return paper_dataset()


@pytest.fixture(scope="session")
def small_dataset():
    """Three short references of the paper's plant: quick to train on."""
    from pgnn_ffw_ros.core.data import Dataset, Trajectory
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.core.references import back_and_forth

    fs = 200.0
    plant = StribeckPlant()
    trajs = []
    for j, (p, v) in enumerate([(0.3, 0.4), (0.5, 0.8), (0.4, 0.6)]):
        r = back_and_forth(p, v, 2.0, 20.0, 300.0, fs, dwell=0.05)
        trajs.append(Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs)))
    return Dataset(trajs, fs, source="small")


@pytest.fixture(scope="session")
def trained_models(tmp_path_factory, paper_data):
    """A model-only and a J_P filter on the paper's dataset (seed 0), as model files."""
    from pgnn_ffw_ros.core.model_file import save_model
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    d = tmp_path_factory.mktemp("models")
    out = {}
    for cost in ("model", "p"):
        opts = TrainingOptions(cost=cost, seed=0)
        out[cost] = save_model(train(paper_data, options=opts), d / f"{cost}.safetensors")
    return out


@pytest.fixture(scope="session")
def small_csv(tmp_path_factory, small_dataset):
    from pgnn_ffw_ros.core.data import write_dataset

    p = tmp_path_factory.mktemp("data") / "small.csv"
    write_dataset(small_dataset, p)
    return p
