"""Where training starts θ, and how the option is checked (fast, on the small dataset)."""

import numpy as np
import pytest

from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train
from pgnn_ffw_ros.core.signals import Basis

# One Adam step is taken, but the best state seen is the start: θ comes back as it began.
NO_STEPS = dict(lbfgs_iterations=0, polish_iterations=0, max_iterations=1)


def _least_squares(dataset):
    data = stack_dataset(dataset, Basis.parse("r,dr,d2r"))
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
