# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The outside-region penalty: region specs, virtual samples outside the region, and the penalty in training;
the training data's range, and the warning for references that leave it."""

import warnings

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.model import Approximator, FeedforwardFilter, evaluate_network, inputs_of_derivatives
from pgnn_ffw_ros.core.references import MoveBounds
from pgnn_ffw_ros.core.region import (EXTRAPOLATION_MARGIN, OUTPUT_MARGIN, RegionSpec, beyond_data_range,
                                      check_output_range, data_range, hold_within_output_range, sample_outside)
from pgnn_ffw_ros.core.signals import discrete_derivatives
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train
from pgnn_ffw_ros.scenario import DISSIMILAR, SIMILAR, reference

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
    opts = dict(cost="p", seed=0, validation_folds=0)  # the filters alone: no projection recommendation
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


# ------------------------------------------------- the data's range at inference

def test_beyond_data_range_against_its_closed_form():
    """Input i is outside past [lo − m w, hi + m w]; the count is of samples with any input outside."""
    box = np.array([[0.0, 1.0], [-2.0, 2.0]])  # w = 1 and 4: slack 0.1 and 0.4 at the default margin
    edge = np.array([[-0.1, -2.4], [1.1, 2.4], [0.5, 0.0]])
    assert EXTRAPOLATION_MARGIN == 0.1 and beyond_data_range(edge, ("dr", "d2r"), box) is None  # the bound itself
    past = np.array([[-0.1000001, 0.0], [0.5, 2.41], [0.5, 0.0], [2.0, -3.0]])
    message = beyond_data_range(past, ("dr", "d2r"), box)
    assert "dr spans -0.1 … 2 (the data: 0 … 1)" in message and "d2r spans -3 … 2.41 (the data: -2 … 2)" in message
    assert "at 3 of 4 samples" in message
    only_d2r = beyond_data_range(np.array([[0.5, 2.5], [0.5, 0.0]]), ("dr", "d2r"), box)
    assert "d2r spans" in only_d2r and "dr spans" not in only_d2r.replace("d2r spans", "") and "1 of 2" in only_d2r
    assert beyond_data_range(np.array([[0.5, 2.5]]), ("dr", "d2r"), box, margin=0.2) is None  # 2.5 < 2 + 0.8
    assert "the other way" not in only_d2r and "the other way" not in beyond_data_range(past, ("d2r", "dr"), box)


def test_a_reference_that_moves_the_other_way_than_the_data_is_named_so():
    """The data's velocity stays within m w of zero on one side (lo ≥ −m w, or hi ≤ m w): past it is the other way."""
    forward, backward, both = np.array([[-0.1, 1.0]]), np.array([[-1.0, 0.1]]), np.array([[-0.2, 1.0]])
    back, ahead = np.array([[-0.5], [0.0]]), np.array([[0.5], [0.0]])
    assert "the other way" in beyond_data_range(back, ("dr",), forward)  # noise of −0.1 at rest: −0.1 ≥ −0.11
    assert "the other way" in beyond_data_range(ahead, ("dr",), backward)
    assert "the other way" not in beyond_data_range(back, ("dr",), both)  # −0.2 < −0.12: it moved back a little
    assert "the other way" not in beyond_data_range(np.array([[1.5]]), ("dr",), forward)  # faster, the same way
    assert "the other way" not in beyond_data_range(back, ("r",), forward)  # a position, not a velocity
    # A signal the data never moved (w = 0) is outside at any other value.
    assert beyond_data_range(np.array([[0.0], [1e-9]]), ("r",), np.array([[0.0, 0.0]])) is not None
    # A box near the float limits (a model file's) widens to ±inf: everything inside, and no overflow warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert beyond_data_range(np.array([[1e308], [-1e308]]), ("r",), np.array([[-1.5e308, 1.5e308]])) is None


def test_the_data_range_is_the_box_of_the_samples():
    x = np.random.default_rng(3).normal(size=(1000, 3))
    np.testing.assert_array_equal(data_range(x), np.stack([x.min(0), x.max(0)], axis=1))


def _filter(box):
    net = Approximator(2, (5,), "tanh", input_names=("dr", "d2r"), input_range=box,
                       generator=torch.Generator().manual_seed(4))
    return FeedforwardFilter(basis="dr,d2r", sample_rate=1000.0, theta=[1.0, 5.0], network=net, cost="p", lam=0.01)


def _forward_only(r):
    """A back-and-forth reference cut after its first move and 200 samples of rest: forward only."""
    return r[: int(np.argmax(r >= r.max() - 1e-12)) + 200]


def test_a_reversal_on_one_directional_data_and_a_faster_move_are_warned_of_and_answered_unchanged():
    """The network never saw a negative velocity on data that only move forward: its friction there is a guess."""
    forward = _filter([[0.0, 0.6], [-1.5, 1.5]])  # moves forward only, up to 0.6 m/s and 1.5 m/s²
    blind = _filter(None)  # the same weights, no range: a model file from before the range was recorded
    there_and_back = reference(SIMILAR)[1]  # the scenario's test move: 0.6 m/s, 1.5 m/s², and back
    faster = _forward_only(reference(MoveBounds(distance=1.0, velocity=1.2, acceleration=1.5, jerk=15.0,
                                                snap=200.0))[1])
    assert forward(_forward_only(there_and_back)).warnings == ()
    for r, signal in ((there_and_back, "dr spans -0.6 … 0.6 (the data: 0 … 0.6)"),
                      (faster, f"dr spans 0 … {np.diff(faster).max() * 1000:.3g} (the data: 0 … 0.6)")):
        out, plain = forward(r), blind(r)
        (warning,) = out.warnings
        assert signal in warning and "d2r" not in warning and "extrapolated" in warning, warning
        assert "never visited" not in warning  # the hint is for positions only
        assert ("the other way" in warning) == (r is there_and_back), warning  # faster, but the same way
        np.testing.assert_array_equal(out.f, plain.f)  # a warning, not another answer
        assert plain.warnings == ()


def test_the_output_carries_the_derivatives_the_filter_computed():
    """Rows 0 … 2 of eq. (3) at the model's rate: the basis and the network go to d2r."""
    r = reference(SIMILAR)[1]
    out = _filter(None)(r)
    np.testing.assert_array_equal(out.derivatives, discrete_derivatives(r, 1000.0, 2))


def test_training_records_the_box_of_its_network_inputs_and_the_paper_s_references_fall_either_side(paper_data):
    """The similar reference lies in the paper dataset's box; the dissimilar one (5 m/s, 100 m/s²) leaves it."""
    options = TrainingOptions(cost="p", validation_folds=0, lbfgs_iterations=5)
    model = train(paper_data, options=options)
    data = stack_dataset(paper_data, options.basis_spec, options.input_names)
    np.testing.assert_array_equal(model.network.input_range, data_range(data.inputs.numpy()))
    c = evaluate_network(model.network, data.inputs)
    assert model.network.output_range == (float(c.min()), float(c.max()))
    for trajectory in paper_data.trajectories:  # its own data: within its output range, nothing held
        assert model(trajectory.r).warnings == ()
    assert model(reference(SIMILAR)[1]).warnings == ()
    (warning,) = model(reference(DISSIMILAR)[1]).warnings
    assert "dr spans -5 … 5" in warning and "d2r spans -100 … 100" in warning


@pytest.mark.parametrize("box", [[[0.0, 1.0]], [[0.0, 1.0], [1.0, -1.0]], [[0.0, np.nan], [0.0, 1.0]]])
def test_an_input_range_that_is_not_a_box_of_the_inputs_is_refused(box):
    with pytest.raises(TrainingConfigError, match="input_range needs a finite"):
        _filter(box)


def test_the_network_s_output_is_held_within_its_training_range_widened_by_the_margin():
    """``C ← min(max(C, c₋ − m w), c₊ + m w)``: with the range [0, 1] and m = 1, the bounds are −1 and 2."""
    c = torch.tensor([-0.5, 0.0, 0.25, 1.0, 3.0, -2.0, 2.0], dtype=torch.float64)
    message = hold_within_output_range(c, (0.0, 1.0))
    assert torch.equal(c, torch.tensor([-0.5, 0.0, 0.25, 1.0, 2.0, -1.0, 2.0], dtype=torch.float64))
    assert "spans -2 … 3" in message and "(0 … 1)" in message and "at 2 of 7 samples" in message
    assert "held at -1 … 2" in message
    tight = torch.tensor([-2.0, 0.5, 3.0], dtype=torch.float64)
    assert "held at 0 … 1" in hold_within_output_range(tight, (0.0, 1.0), margin=0.0)
    assert torch.equal(tight, torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64))
    inside = torch.tensor([-1.0, 0.3, 2.0], dtype=torch.float64)  # on the bounds themselves: nothing held
    assert hold_within_output_range(inside, (0.0, 1.0)) is None
    assert torch.equal(inside, torch.tensor([-1.0, 0.3, 2.0], dtype=torch.float64))


@pytest.mark.parametrize("bad", [[1.0, 0.0], [0.0, float("nan")], [0.0, float("inf")], [0.0], [0.0, 1.0, 2.0]])
def test_an_output_range_that_is_not_an_interval_is_refused(bad):
    with pytest.raises(TrainingConfigError, match="output_range needs a finite"):
        check_output_range(bad)


def _runaway_filter() -> FeedforwardFilter:
    """Two hidden units whose output weights cancel: ``C = 10⁴ (tanh(a/10) − 2 tanh(a/20)) ≈ −2.5 a³`` for small
    ``a = d2r``, and −10⁴ once both saturate, as one seed's training on a noisy closed-loop recording put them."""
    net = Approximator(2, (2,), "tanh", input_names=("dr", "d2r"))
    with torch.no_grad():
        net.layers[0].weight.copy_(torch.tensor([[0.0, 0.1], [0.0, 0.05]], dtype=torch.float64))
        net.layers[0].bias.zero_()
        net.output_layer.weight.copy_(torch.tensor([[1e4, -2e4]], dtype=torch.float64))
    return FeedforwardFilter(basis="dr,d2r", sample_rate=1000.0, theta=[1.0, 5.0], network=net, cost="p", lam=0.01)


def test_the_filter_holds_a_network_that_runs_away_beyond_its_data_and_answers_as_before_within_it():
    """A network fitted on slow moves, asked for a fast one: its output there is held, nothing else changes."""
    slow = reference(SIMILAR)[1]  # |d2r| ≤ 1.5: |C| ≤ 8.4
    fast = reference(MoveBounds(distance=1.0, velocity=3.0, acceleration=60.0, jerk=3000.0, snap=2e5))[1]
    held, free = _runaway_filter(), _runaway_filter()  # free: no output range, a file from before it was recorded
    slow_inputs = torch.from_numpy(inputs_of_derivatives(discrete_derivatives(slow, 1000.0, 2), ("dr", "d2r")))
    held.network.fit_output_range(slow_inputs)
    lo, hi = held.network.output_range
    assert (lo, hi) == (float(free.network.infer(slow_inputs).min()), float(free.network.infer(slow_inputs).max()))
    np.testing.assert_array_equal(held(slow).f, free(slow).f)  # within its range: to the bit
    assert held(slow).warnings == ()
    out, plain = held(fast), free(fast)
    low, high = lo - OUTPUT_MARGIN * (hi - lo), hi + OUTPUT_MARGIN * (hi - lo)
    beyond = (plain.f_C < low) | (plain.f_C > high)
    assert beyond.sum() > 100 and np.abs(plain.f_C).max() > 5000  # the premise: it runs away on the fast move
    np.testing.assert_array_equal(out.f_C, np.clip(plain.f_C, low, high))
    np.testing.assert_array_equal(out.f, out.f_M + out.f_C)
    assert any(f"at {int(beyond.sum()):,} of {fast.size:,} samples" in w for w in out.warnings), out.warnings
