# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The costs of eqs. (7), (16)–(17) and (21): closed forms, Theorem 2's split and gradcheck."""

import numpy as np
import torch

from pgnn_ffw_ros.core.costs import StackedData, cost_ls, cost_model, cost_p, cost_pinf
from pgnn_ffw_ros.core.projection import ModelSpaceProjector


def _data(seed=0, lengths=(20, 31)):
    rng = np.random.default_rng(seed)
    Ms = [rng.standard_normal((n, 3)) for n in lengths]
    target = rng.standard_normal(sum(lengths))
    return StackedData(M=torch.from_numpy(np.concatenate(Ms)), inputs=torch.zeros(sum(lengths), 3),
                       target=torch.from_numpy(target), projector=ModelSpaceProjector(Ms)), Ms, target


def test_costs_against_dense_formulas():
    data, Ms, target = _data()
    rng = np.random.default_rng(9)
    theta = rng.standard_normal(3)
    c = rng.standard_normal(target.size)
    lam = 0.37
    th, ct = torch.from_numpy(theta), torch.from_numpy(c)
    M = np.concatenate(Ms)
    res = target - M @ theta - c
    n = target.size
    np.testing.assert_allclose(float(cost_model(th, data)), np.sum((target - M @ theta) ** 2) / n, rtol=1e-12)
    np.testing.assert_allclose(float(cost_ls(th, ct, data)), np.sum(res**2) / n, rtol=1e-12)
    reg, pinf = 0.0, 0.0
    start = 0
    for Mj in Ms:
        k = Mj.shape[0]
        P1 = Mj @ np.linalg.solve(Mj.T @ Mj, Mj.T)
        cj = c[start:start + k]
        reg += np.sum((P1 @ cj) ** 2)
        pinf += np.sum((target[start:start + k] - Mj @ theta - (cj - P1 @ cj)) ** 2)
        start += k
    np.testing.assert_allclose(float(cost_p(th, ct, data, lam)), (np.sum(res**2) + lam * reg) / n, rtol=1e-12)
    np.testing.assert_allclose(float(cost_pinf(th, ct, data)), pinf / n, rtol=1e-12)


def test_theorem_2_split_of_jp():
    """J_P = J₁ + J₂ + J₃ with J₁ in im U₁, J₂ in im U₂ and J₃ = λ‖Π₁C‖²."""
    data, Ms, target = _data(1)
    rng = np.random.default_rng(2)
    theta, c, lam = rng.standard_normal(3), rng.standard_normal(target.size), 0.01
    tt, ct, ft = torch.from_numpy(theta), torch.from_numpy(c), torch.from_numpy(target)
    P = data.projector
    j1 = (P.onto_model_space(ft) - data.M @ tt - P.onto_model_space(ct)).pow(2).sum()
    j2 = P.project_out_model_space(ft - ct).pow(2).sum()
    j3 = lam * P.onto_model_space(ct).pow(2).sum()
    np.testing.assert_allclose(float(cost_p(tt, ct, data, lam)) * target.size, float(j1 + j2 + j3), rtol=1e-11)


def test_pinf_gradient_in_theta_does_not_depend_on_the_network():
    """Theorem 3: ∂J_P,∞/∂θ is the model-only gradient, whatever Q_φ outputs."""
    data, _, target = _data(3)
    theta = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    grads = []
    for seed in range(3):
        q = torch.from_numpy(np.random.default_rng(seed).standard_normal(target.size))
        theta.grad = None
        cost_pinf(theta, q, data).backward()
        grads.append(theta.grad.clone())
    theta.grad = None
    cost_model(theta, data).backward()
    for g in grads:
        torch.testing.assert_close(g, theta.grad, rtol=1e-10, atol=1e-12)


def test_gradcheck_of_every_cost():
    data, _, target = _data(4, lengths=(9, 12))
    theta = torch.randn(3, dtype=torch.float64, requires_grad=True)
    c = torch.randn(target.size, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t, x: cost_ls(t, x, data), (theta, c))
    assert torch.autograd.gradcheck(lambda t, x: cost_p(t, x, data, 0.3), (theta, c))
    assert torch.autograd.gradcheck(lambda t, x: cost_pinf(t, x, data), (theta, c))


def test_gradcheck_through_the_network():
    from pgnn_ffw_ros.core.model import Approximator

    torch.manual_seed(0)
    data, _, target = _data(5, lengths=(10, 8))
    net = Approximator(3, (4, 3), "tanh")
    inputs = torch.randn(target.size, 3, dtype=torch.float64)
    params = list(net.parameters())

    # gradcheck needs a pure function of the parameters
    from torch.func import functional_call

    names = [n for n, _ in net.named_parameters()]

    def g(*ps):
        out = functional_call(net, dict(zip(names, ps)), (inputs,))
        return cost_p(torch.zeros(3, dtype=torch.float64), out, data, 0.5)

    ps = tuple(p.detach().clone().requires_grad_(True) for p in params)
    assert torch.autograd.gradcheck(g, ps)


def test_the_networks_tanh_is_torchs_to_round_off_with_its_gradients():
    """``σ = tanh`` by its logistic form: torch's values to 2 ε, ``σ' = 1 − σ²`` (first and second order), and
    the in-place form of inference the same values to the bit."""
    from pgnn_ffw_ros.core import model
    from pgnn_ffw_ros.core.model import Tanh

    x = torch.from_numpy(np.random.default_rng(8).standard_normal((6, 40_000)) * 3.0)
    y = Tanh()(x)
    np.testing.assert_allclose(y.numpy(), torch.tanh(x).numpy(), rtol=0, atol=2 * np.finfo(float).eps)
    assert torch.equal(model._tanh_(x.clone()), y)
    small = torch.linspace(-4.0, 4.0, 33, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(Tanh(), (small,))
    assert torch.autograd.gradgradcheck(Tanh(), (small,))


def test_the_networks_tanh_is_within_two_epsilon_in_place():
    """The logistic form ``2 sigmoid(2x) − 1``: absolute error ≤ 2 ε (torch's own: 0.5 ε), exact at 0,
    ``±∞ ↦ ±1``, NaN stays NaN, and the tensor is overwritten in place."""
    from pgnn_ffw_ros.core import model

    tanh_ = model._tanh_
    rng = np.random.default_rng(3)
    x = torch.from_numpy(np.concatenate([rng.uniform(-25.0, 25.0, 200_000), rng.normal(0.0, 1e-3, 100_000),
                                         rng.normal(0.0, 1.0, 200_000), [1e-300, -5e-324, 710.0, -710.0]]))
    reference = np.tanh(x.numpy().astype(np.longdouble))
    h = x.clone()
    out = tanh_(h)
    assert out.data_ptr() == h.data_ptr()
    error = np.abs(out.numpy().astype(np.longdouble) - reference).max()
    assert error <= 2 * np.finfo(float).eps
    special = tanh_(torch.tensor([0.0, -0.0, np.inf, -np.inf, np.nan], dtype=torch.float64))
    assert special[:4].tolist() == [0.0, 0.0, 1.0, -1.0] and torch.isnan(special[4])


def test_network_is_definition_2_with_its_normalisation_inside():
    """``C_φ(x) = W_L σ(W_1 σ(W_0 (x − μ)/s + b_0) + b_1)``, written out, for each activation.

    Inference folds ``μ, s`` into the first layer and training normalises its
    data once (``forward_normalised``): both must be this one function.
    """
    from pgnn_ffw_ros.core.model import _FOLD_MIN_SAMPLES, ACTIVATIONS, Approximator
    from pgnn_ffw_ros.core.network_options import ACTIVATION_NAMES

    rng = np.random.default_rng(3)
    x = rng.standard_normal((257, 3)) * [0.2, 3.0, 40.0] + [0.5, -1.0, 7.0]
    mean, scale = x.mean(axis=0) + [0.1, -0.3, 2.0], x.std(axis=0) * [0.7, 1.9, 3.1]
    sigma = {"tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0), "sigmoid": lambda v: 1 / (1 + np.exp(-v))}
    assert set(sigma) == set(ACTIVATIONS) and tuple(ACTIVATIONS) == ACTIVATION_NAMES  # the options offer each
    for name, act in sigma.items():
        net = Approximator(3, (5, 4), name, input_mean=mean, input_scale=scale,
                           generator=torch.Generator().manual_seed(1))
        w0, b0, w1, b1, wl = (p.detach().numpy() for p in net.parameters())
        expected = (wl @ act(w1 @ act(w0 @ ((x - mean) / scale).T + b0[:, None]) + b1[:, None]))[0]
        with torch.no_grad():
            xt = torch.from_numpy(x)
            np.testing.assert_allclose(net(xt).numpy(), expected, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(net.forward_normalised(net.normalise(xt)).numpy(), expected,
                                       rtol=1e-12, atol=1e-13)
            hidden = act(w1 @ act(w0 @ ((x - mean) / scale).T + b0[:, None]) + b1[:, None])
            np.testing.assert_allclose(net.last_hidden(xt).numpy(), hidden, rtol=1e-12, atol=1e-13)
            z, inputs = net.normalise(xt), xt.clone()
            inference, inference_normalised = net(xt), net.forward_normalised(z)
        # Inference applies the activations in place: the same numbers as the autograd path, to the bit,
        # and the caller's inputs untouched.
        assert torch.equal(net(xt).detach(), inference) and torch.equal(xt, inputs)
        assert torch.equal(net.forward_normalised(z).detach(), inference_normalised)
        assert torch.equal(z, net.normalise(xt))
        # On long inputs the logistic tanh's doubling goes into the layers' weights: still to the bit.
        long = torch.from_numpy(rng.standard_normal((_FOLD_MIN_SAMPLES + 3, 3)) * [0.2, 3.0, 40.0])
        with torch.no_grad():
            inference, inference_normalised = net(long), net.forward_normalised(net.normalise(long))
        assert torch.equal(net(long).detach(), inference)
        assert torch.equal(net.forward_normalised(net.normalise(long)).detach(), inference_normalised)

    # and the gradient in the parameters passes through the folded normalisation
    from torch.func import functional_call

    names = [n for n, _ in net.named_parameters()]
    ps = tuple(p.detach().clone().requires_grad_(True) for p in net.parameters())
    assert torch.autograd.gradcheck(lambda *q: functional_call(net, dict(zip(names, q)), (xt[:20],)).sum(), ps)
