# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The network evaluated in blocks on several threads gives the numbers one call gives, to round-off.

torch's vectorised CPU kernels take the last few rows of a call through a scalar tail, and that can differ
from the vector path in the last bit: on an AMD EPYC with torch 2.13, 4–7 rows of 40,000 by 1–2 ulps.  So
the blocks are held to 8 ulps of the largest output, not to the bit.
"""

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.errors import OptionError
from pgnn_ffw_ros.core.model import (MAX_THREADS, MIN_SAMPLES_PER_THREAD, Approximator, FeedforwardFilter,
                                     evaluate_network)

ULPS = 8


def assert_round_off(actual, expected) -> None:
    """Equal within ``ULPS`` units in the last place of the largest |expected|."""
    expected, actual = np.asarray(expected), np.asarray(actual)
    assert actual.shape == expected.shape
    tolerance = ULPS * np.spacing(max(float(np.abs(expected).max(initial=0.0)), np.finfo(float).tiny))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=tolerance)


def _network(seed: int = 0) -> Approximator:
    return Approximator(3, (5, 5), "tanh", input_mean=[0.1, 0.2, 0.3], input_scale=[1.0, 2.0, 3.0],
                        generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("n", [1, MIN_SAMPLES_PER_THREAD - 1, 2 * MIN_SAMPLES_PER_THREAD - 1,
                               2 * MIN_SAMPLES_PER_THREAD, 3 * MIN_SAMPLES_PER_THREAD + 7, 100_003])
@pytest.mark.parametrize("threads", [1, 2, 3, 4])
def test_blocks_on_threads_give_the_single_call_to_round_off(n, threads):
    net = _network()
    x = torch.from_numpy(np.random.default_rng(n).standard_normal((n, 3)) * [0.5, 3.0, 40.0])
    whole, blocks = net.infer(x), evaluate_network(net, x, threads=threads)
    assert blocks.shape == (n,)
    assert_round_off(blocks.numpy(), whole.numpy())


def test_every_block_runs_without_autograd_whatever_the_callers_mode():
    net = _network(2)
    x = torch.from_numpy(np.random.default_rng(5).standard_normal((4 * MIN_SAMPLES_PER_THREAD, 3)))
    for threads in (1, 4):
        out = evaluate_network(net, x, threads=threads)  # autograd is on here
        assert not out.requires_grad and out.grad_fn is None  # no graph built, in this thread or the pool's


@pytest.mark.parametrize("activation", ["tanh", "relu", "sigmoid"])
def test_inference_gives_the_training_forward_to_the_bit(activation):
    """``infer`` (in place, no autograd) and ``forward`` with autograd use the same kernels."""
    net = Approximator(3, (7, 5), activation, input_mean=[0.1, 0.2, 0.3], input_scale=[1.0, 2.0, 3.0],
                       generator=torch.Generator().manual_seed(4))
    x = torch.from_numpy(np.random.default_rng(6).standard_normal((50_001, 3)) * [0.5, 3.0, 40.0])
    inputs = x.clone()
    expected = net(x)
    assert expected.requires_grad
    inferred = net.infer(x)
    assert torch.equal(x, inputs)  # the caller's inputs untouched
    assert not inferred.requires_grad
    assert torch.equal(inferred, expected.detach())


def test_the_filter_with_threads_gives_the_same_setpoints_projected_or_not():
    model = FeedforwardFilter(basis="r,dr,d2r", sample_rate=1000.0, theta=[0.0, 1.1, 5.0], network=_network(1),
                              cost="p", lam=0.01)
    t = np.arange(80_001) / 1000.0
    r = 0.2 * np.sin(2 * np.pi * 0.3 * t) + 0.05 * np.sin(2 * np.pi * 2.1 * t)
    for project in (False, True):
        one, two = (model(r, project_network_output=project, threads=k) for k in (1, 2))
        np.testing.assert_array_equal(one.f_M, two.f_M)  # the model's part does not use the threads
        for a, b in ((one.f, two.f), (one.f_C, two.f_C)):
            assert_round_off(b, a)
        assert np.abs(one.f_C).max() > 0


@pytest.mark.parametrize("threads", [0, -1, MAX_THREADS + 1, 1.5, True, "two", None])
def test_a_bad_thread_count_is_an_option_error(threads):
    model = FeedforwardFilter(basis="r,dr,d2r", sample_rate=1000.0, theta=[0.0, 1.1, 5.0], network=_network(),
                              cost="p", lam=0.01)
    with pytest.raises(OptionError, match="threads must be"):
        model(np.linspace(0, 1, 100), threads=threads)
