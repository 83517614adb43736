"""Where training starts θ, the closed-form output-layer step, and their options (fast, small dataset)."""

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.costs import cost_ls, cost_p, cost_pinf, outside_region_penalty
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.region import RegionSpec, sample_outside
from pgnn_ffw_ros.core.signals import Basis
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train

BASIS = Basis.parse("r,dr,d2r")

# One Adam step is taken, but the best state seen is the start: θ comes back as it began.
NO_STEPS = dict(lbfgs_iterations=0, polish_iterations=0, max_iterations=1, output_layer_solve=False)


def _least_squares(dataset):
    data = stack_dataset(dataset, BASIS)
    return np.linalg.lstsq(data.M.numpy(), data.target.numpy(), rcond=None)[0]


@pytest.mark.parametrize("cost", ["ls", "p"])
def test_theta_starts_at_the_model_only_least_squares(small_dataset, cost):
    model = train(small_dataset, options=TrainingOptions(cost=cost, **NO_STEPS))
    np.testing.assert_allclose(model.theta, _least_squares(small_dataset), rtol=1e-10, atol=1e-12)


def test_theta_can_start_at_zero(small_dataset):
    model = train(small_dataset, options=TrainingOptions(cost="p", theta_init="zero", **NO_STEPS))
    np.testing.assert_array_equal(model.theta, np.zeros(3))
    assert model.metadata["options"]["theta_init"] == "zero"


def test_unknown_theta_init_is_refused():
    with pytest.raises(TrainingConfigError, match="theta_init"):
        TrainingOptions(theta_init="random")


@pytest.mark.parametrize("cost,region", [("ls", None), ("p", None), ("p", "dr=-0.6:0.6"), ("pinf", None)])
def test_output_layer_solve_is_the_exact_optimum(small_dataset, cost, region):
    """After the solve, the cost's gradient in θ and W_L vanishes (in θ only where θ is free)."""
    opts = TrainingOptions(cost=cost, lam=0.01 if cost == "p" else 0.0, region=region, seed=3,
                           lbfgs_iterations=5, max_iterations=20, polish_iterations=0)
    model = train(small_dataset, options=opts)
    data = stack_dataset(small_dataset, BASIS)
    net = model.network.requires_grad_(True)
    theta = torch.tensor(model.theta, requires_grad=True)
    out = net(data.inputs)
    loss = {"ls": lambda: cost_ls(theta, out, data), "p": lambda: cost_p(theta, out, data, 0.01),
            "pinf": lambda: cost_pinf(theta, out, data)}[cost]()
    if region:
        virtual = torch.from_numpy(sample_outside(RegionSpec.parse(region, BASIS), data.inputs.numpy(), BASIS,
                                                  n_samples=opts.outside_samples, seed=opts.seed))
        loss = loss + outside_region_penalty(net(virtual), opts.outside_weight)
    g_theta, g_w = torch.autograd.grad(loss, [theta, net.output_layer.weight])
    scale = float(data.target.pow(2).mean())
    assert float(g_w.abs().max()) < 1e-10 * scale
    if cost != "pinf":
        assert float(g_theta.abs().max()) < 1e-10 * scale
    # and a non-trivial step: the gradient before the solve was not already zero
    before = train(small_dataset, options=opts.replace(output_layer_solve=False))
    assert before.metadata["training"]["final_loss"] > model.metadata["training"]["final_loss"]


def test_corollary_1_exactly_on_a_linear_plant(small_dataset):
    """Linear plant: J_P gives θ = a and C_φ = 0 on the data, to round-off, after a short training."""
    from pgnn_ffw_ros.core.datasets import Dataset, Trajectory

    plant = StribeckPlant(stribeck_damping=1.0)
    fs = small_dataset.sample_rate
    linear = Dataset([Trajectory(t.trajectory_id, t.t, t.r, plant.inverse(t.r, fs)) for t in small_dataset.trajectories], fs)
    model = train(linear, options=TrainingOptions(cost="p", max_iterations=50))
    a = plant.linear_coefficients
    assert np.linalg.norm(model.theta - a) / np.linalg.norm(a) < 1e-9
    out = model(small_dataset.trajectories[0].r)
    assert np.linalg.norm(out.f_C) / np.linalg.norm(out.f) < 1e-9
