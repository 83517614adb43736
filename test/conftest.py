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
os.environ.setdefault("ROS_LOCALHOST_ONLY", "1")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def paper_data():
    from pgnn_ffw_ros.scenario import paper_dataset

    return paper_dataset()


@pytest.fixture(scope="session")
def small_dataset():
    """Three short references of the paper's plant: quick to train on."""
    from pgnn_ffw_ros.core.datasets import Dataset, Trajectory
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.core.references import back_and_forth

    fs = 200.0
    plant = StribeckPlant()
    trajs = []
    for j, (p, v) in enumerate([(0.3, 0.4), (0.5, 0.8), (0.4, 0.6)]):
        r = back_and_forth(p, v, 2.0, 20.0, 300.0, fs, dwell=0.05)
        trajs.append(Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs)))
    return Dataset(trajs, fs, source="small")
