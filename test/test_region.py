# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The outside-region penalty: region specs, virtual samples outside the region, and the penalty in training."""

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.region import RegionSpec, sample_outside
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train

BASIS = ("r", "dr", "d2r")  # the network inputs of the paper's basis


def test_parse_specs():
    assert RegionSpec.parse("auto", BASIS).auto
    spec = RegionSpec.parse("dr=-0.6:0.6, d2r=-5:5", BASIS)
    assert spec.bounds == (("dr", -0.6, 0.6), ("d2r", -5.0, 5.0))
    assert str(spec) == "dr=-0.6:0.6,d2r=-5:5"


@pytest.mark.parametrize("text,match", [("dr=1:0", "LO < HI"), ("v=0:1", "not a network input"), ("dr", "SIGNAL=LO:HI"),
                                        ("dr=a:b", "not numbers"), ("dr=0:1,dr=2:3", "twice"), ("", "empty")])
def test_bad_specs(text, match):
    with pytest.raises(TrainingConfigError, match=match):
        RegionSpec.parse(text, BASIS)


def test_virtual_samples_lie_outside_the_region_and_are_reproducible():
    rng = np.random.default_rng(0)
    data = rng.uniform([-1, -0.8, -3], [1, 0.8, 3], size=(500, 3))
    spec = RegionSpec.parse("dr=-0.6:0.6", BASIS)
    v = sample_outside(spec, data, BASIS, n_samples=2000, range_multiple=3.0, seed=1)
    assert v.shape == (2000, 3)
    assert np.all(np.abs(v[:, 1]) > 0.6)
    assert np.all(np.abs(v[:, 0]) <= 3.0 + 1e-12) and np.all(np.abs(v[:, 2]) <= 9.0 + 1e-12)
    np.testing.assert_array_equal(v, sample_outside(spec, data, BASIS, n_samples=2000, seed=1))
    auto = sample_outside(RegionSpec.parse("auto", BASIS), data, BASIS, n_samples=2000, seed=2)
    lo, hi = data.min(0), data.max(0)
    assert not np.any(np.all((auto >= lo) & (auto <= hi), axis=1))


def test_region_penalty_drives_the_network_to_zero_outside(small_dataset):
    opts = dict(cost="p", seed=0)
    plain = train(small_dataset, options=TrainingOptions(**opts))
    pen = train(small_dataset, options=TrainingOptions(**opts, region="dr=-0.6:0.6", outside_weight=10.0))
    data = stack_dataset(small_dataset, "r,dr,d2r")
    v = torch.from_numpy(sample_outside(RegionSpec.parse("dr=-0.6:0.6", BASIS), data.inputs.numpy(), BASIS,
                                        n_samples=1000, seed=99))
    with torch.no_grad():
        out_plain = plain.network(v).pow(2).mean().sqrt()
        out_pen = pen.network(v).pow(2).mean().sqrt()
    assert out_pen < 0.3 * out_plain  # measured 0.21x with the default training
    assert pen.metadata["training"]["region"] == "dr=-0.6:0.6"
    assert pen.metadata["options"]["outside_weight"] == 10.0


def test_region_needs_ls_or_p():
    with pytest.raises(TrainingConfigError, match="combines with cost"):
        TrainingOptions(cost="pinf", region="auto")
