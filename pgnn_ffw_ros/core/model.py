# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The feedforward filter ``F_θ,φ = M_θ + C_φ`` (eqs. 8–11).

* :class:`Approximator` is ``C_φ`` of Definition 2: a feedforward network on
  chosen signals of ``r̃`` whose last layer has no bias, with the input
  normalisation fitted on the dataset kept inside it as buffers.
* :class:`FeedforwardFilter` combines it with ``θ`` of the physics model
  ``M_θ(r) = θᵀ r̃`` (eq. 9) and evaluates the whole filter on a finite
  reference, optionally projecting the network output with ``Π₂(r)``
  (eq. 21, needed for a ``J_P,∞`` model).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch
from torch import nn

from .costs import cost_spec
from .errors import SignalError, TrainingConfigError
from .filter_options import (DEFAULT_PROJECTION, MAX_THREADS, MIN_SAMPLES_PER_THREAD,
                             PROJECTION_CHOICES, check_threads)
from .network_options import MAX_HIDDEN_LAYERS, MAX_LAYER_WIDTH
from .projection import ModelSpaceProjector
from .region import beyond_data_range, check_data_range, check_output_range, data_range, hold_within_output_range
from .signals import (DERIVATIVE_NAMES, Basis, check_sample_rate, check_signal, moving_start,
                      derivative_order, discrete_derivatives, model_output_of_derivatives, regressor_of_derivatives)
from .timebase import check_rate

__all__ = [
    "ACTIVATIONS",
    "MAX_HIDDEN_LAYERS",
    "MAX_LAYER_WIDTH",
    "PROJECTION_CHOICES",
    "DEFAULT_PROJECTION",
    "Approximator",
    "FeedforwardFilter",
    "FeedforwardOutput",
    "network_inputs",
    "inputs_of_derivatives",
    "evaluate_network",
    "MAX_THREADS",
    "TANH_KERNEL",
]


#: What the model records of its ``tanh`` kernel (``metadata["training"]["tanh_kernel"]``): the logistic
#: form of :func:`_tanh_`, whose last bits differ from torch's and numpy's ``tanh``.
TANH_KERNEL = "logistic"

_MINUS_ONE = torch.tensor(-1.0, dtype=torch.float64)


def _logistic_from_doubled_(y: torch.Tensor) -> torch.Tensor:
    """``2 sigmoid(y) − 1`` in place: ``tanh x`` for ``y = 2x``."""
    y.sigmoid_()
    return torch.add(_MINUS_ONE, y, alpha=2, out=y)  # 2σ − 1 in one pass (2σ is exact)


def _tanh_(h: torch.Tensor) -> torch.Tensor:
    r"""The network's ``tanh`` in place, by its logistic form.

    .. math:: \tanh x = 2\,\mathrm{sigmoid}(2x) - 1,\qquad \mathrm{sigmoid}(v) = \frac{1}{1 + e^{-v}},

    by torch's sigmoid.  torch's own ``tanh`` is MKL's: on a Zen 3 EPYC
    (AVX2) MKL ran ``mkl_vml_kernel_dTanh_EXHAynn``, not the AVX2 or AVX-512
    kernels it also holds, while torch's sigmoid is its own vectorised exp.
    There this form took 1.43 ms against torch's 3.16 ms (and numpy's AVX2
    kernel's 6.7 ms) for 5 × 1e5 float64 values, one thread, best of 30; on
    an Intel CPU without AVX-512: not measured.  The form is exact in real
    arithmetic (the doublings are exact in floating point too) and within
    1.5 ε (3.3e-16) of torch's ``tanh`` in absolute terms, against its
    0.5 ε, over 5e5 values in [−20, 20] and near 0.  It keeps that absolute
    accuracy, not the relative one, where ``|tanh x| ≪ 1``; each hidden
    activation only feeds a linear layer, whose own round-off is as large.
    ``±∞ ↦ ±1``, ``0 ↦ 0`` and NaN stays NaN.  Training and the filter use
    this one kernel, so the filter gives the training's forward to the bit.
    J_P on the paper's dataset took 4.53 s in this form against 5.01 s with
    torch's tanh there (means of 10 trainings each, seeds 0–4 twice,
    interleaved in one process, one thread; 12.1 against 12.75 ms per
    iteration).  On a Zen 5 EPYC with AVX-512 numpy's float64 ``tanh``
    (its ``X86_V4`` kernel) was no faster than this form: the network at
    1e5 samples 2.47 ms against 2.29 ms, its forward and backward on 51,287
    samples 2.76 against 2.71 ms (10th percentiles of 400 calls each,
    interleaved, one thread).
    """
    return _logistic_from_doubled_(h.mul_(2))


class _Tanh(torch.autograd.Function):
    r"""``σ(x) = tanh x`` by the network's kernel (:func:`_tanh_`), with torch's ``σ'(x) = 1 − σ(x)²``."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        x = x.detach()
        # A new tensor in one pass, then in place: the values of _tanh_, to the bit.
        y = _logistic_from_doubled_(x.mul(2))
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)  # nn.Tanh's own backward kernel


class Tanh(nn.Module):
    """``nn.Tanh``'s function by its logistic form (:func:`_tanh_`), faster than torch's on these CPUs."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _Tanh.apply(x)


#: Activation functions ``σ`` of Definition 2, keyed by :data:`~pgnn_ffw_ros.core.network_options.ACTIVATION_NAMES`.
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": Tanh, "relu": nn.ReLU, "sigmoid": nn.Sigmoid}
#: The same activations applied in place, without autograd: no width × N tensor allocated per layer
#: (the same kernels as with autograd: the same values, to the bit).  torch's relu and sigmoid were faster
#: than numpy's and scipy's here.
_IN_PLACE = {Tanh: _tanh_, nn.ReLU: torch.Tensor.relu_, nn.Sigmoid: torch.Tensor.sigmoid_}
#: From how many samples the logistic tanh's doubling goes into the layer's weights: the pass it saves over
#: 5 × 8192 values costs what doubling a 5 × 5 layer does (4 µs each on a Zen 3 EPYC).
_FOLD_MIN_SAMPLES = 8192
_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def network_inputs(reference, sample_rate: float, names: Sequence[str]) -> np.ndarray:
    """The network's input signals (``names`` from :data:`DERIVATIVE_NAMES`) for every sample: ``(N, len(names))``.

    The array is a transposed (Fortran-ordered) view: the network normalises it
    and transposes it back, so its feature-major products read contiguous rows.
    """
    return inputs_of_derivatives(discrete_derivatives(reference, sample_rate, max(derivative_order(n) for n in names)),
                                 names)


def inputs_of_derivatives(derivatives: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """:func:`network_inputs` from the rows of :func:`~pgnn_ffw_ros.core.signals.discrete_derivatives`."""
    orders = [derivative_order(n) for n in names]
    if orders and orders == list(range(orders[0], orders[0] + len(orders))):  # the usual r, dr, d2r: a view, no copy
        return derivatives[orders[0]:orders[0] + len(orders)].T
    return derivatives[orders].T


def _linear(n_in: int, n_out: int, *, bias: bool, generator: torch.Generator | None) -> nn.Linear:
    """``nn.Linear``'s own initialisation, drawn from ``generator`` instead of the global random state."""
    if generator is None:
        return nn.Linear(n_in, n_out, bias=bias, dtype=torch.float64)
    with torch.random.fork_rng(devices=[]):  # the constructor's own draw must not touch the caller's state
        layer = nn.Linear(n_in, n_out, bias=bias, dtype=torch.float64)
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    if bias:
        bound = 1.0 / math.sqrt(n_in)
        nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return layer


def evaluate_network(network: "Approximator", inputs: torch.Tensor, *, threads: int = 1) -> torch.Tensor:
    """``C_φ`` for inference on each row of ``inputs`` (N × n_inputs), in up to ``threads`` blocks at once.

    :meth:`Approximator.infer` on each contiguous block, without autograd.  Each output
    depends on its own row alone, so the blocks give the numbers one call
    gives, to round-off: vectorised kernels take a call's last few rows
    through a scalar tail, which may differ in the last bit (1–2 ulps in 4–7
    rows of 40,000 on an AMD EPYC; tested within 8).  numpy and torch release
    the GIL inside their kernels, so the blocks run in parallel: on 2 cores the
    network at 1e5 samples took 2.5–3.0 ms in two blocks against 4.8–5.6 ms in
    one (median, one process, with torch's tanh then).  A block has at least
    :data:`MIN_SAMPLES_PER_THREAD` samples.
    """
    n = int(inputs.shape[0])
    blocks = min(check_threads(threads), max(1, n // MIN_SAMPLES_PER_THREAD))
    if blocks == 1:
        return network.infer(inputs)
    with _POOLS_LOCK:
        pool = _POOLS.get(blocks)
        if pool is None:
            pool = _POOLS[blocks] = ThreadPoolExecutor(blocks - 1, thread_name_prefix="network")
    edges = [n * k // blocks for k in range(blocks + 1)]
    # This thread evaluates the first block while the pool does the others.
    rest = [pool.submit(network.infer, inputs[a:b]) for a, b in zip(edges[1:-1], edges[2:])]
    return torch.cat([network.infer(inputs[:edges[1]]), *(f.result() for f in rest)])


class Approximator(nn.Module):
    """``C_φ(x) = W_L σ(W_{L-1} ⋯ σ(W_0 z + b_0) ⋯ + b_{L-1})`` with ``z = (x − μ)/s``.

    Parameters
    ----------
    n_inputs : int
        Number of input signals.
    hidden : sequence of int
        Widths of the hidden layers (the paper: ``(5, 5)``).
    activation : {"tanh", "relu", "sigmoid"}
    input_mean, input_scale : array_like, optional
        The normalisation ``μ, s``, fitted on the dataset (default 0 and 1).
    input_names : sequence of str, optional
        Which signals of ``r̃`` the inputs are (default ``r, dr, …`` in order).
    input_range : array_like, shape (n_inputs, 2), optional
        The training data's ``[min, max]`` of each input (:func:`~pgnn_ffw_ros.core.region.data_range`),
        fitted with the normalisation; the filter warns of references beyond it.
    output_range : array_like, shape (2,), optional
        The ``[min, max]`` of the network's output on its training data (:meth:`fit_output_range`); the
        filter holds the output within it, widened (:func:`~pgnn_ffw_ros.core.region.hold_within_output_range`).
    generator : torch.Generator, optional
        Draws the initial weights (``nn.Linear``'s scheme) without touching the
        global random state.

    Notes
    -----
    The output layer has no bias (Definition 2): under Assumption 1 the
    network must be able to output exactly zero where the system is linear.
    """

    def __init__(self, n_inputs: int, hidden: Sequence[int] = (5, 5), activation: str = "tanh",
                 input_mean=None, input_scale=None, *, input_names: Sequence[str] | None = None,
                 input_range=None, output_range=None, generator: torch.Generator | None = None):
        super().__init__()
        hidden = tuple(int(h) for h in hidden)
        if not hidden or len(hidden) > MAX_HIDDEN_LAYERS or any(not 1 <= h <= MAX_LAYER_WIDTH for h in hidden):
            raise TrainingConfigError(f"hidden needs 1 to {MAX_HIDDEN_LAYERS} widths, each 1 to {MAX_LAYER_WIDTH}, "
                                      f"got {hidden}", option="hidden")
        if activation not in ACTIVATIONS:
            raise TrainingConfigError(f"unknown activation {activation!r}; choose from {list(ACTIVATIONS)}",
                                      option="activation")
        names = tuple(input_names) if input_names is not None else DERIVATIVE_NAMES[:int(n_inputs)]
        if len(names) != int(n_inputs) or any(n not in DERIVATIVE_NAMES for n in names):
            raise TrainingConfigError(f"network inputs {list(names)} do not match n_inputs {n_inputs}",
                                      option="network_inputs")
        self.n_inputs = int(n_inputs)
        self.input_names = names
        self.hidden = hidden
        self.activation = activation
        layers: list[nn.Module] = []
        width = self.n_inputs
        for h in hidden:
            layers += [_linear(width, h, bias=True, generator=generator), ACTIVATIONS[activation]()]
            width = h
        layers.append(_linear(width, 1, bias=False, generator=generator))
        self.layers = nn.Sequential(*layers)
        mean = torch.zeros(self.n_inputs, dtype=torch.float64) if input_mean is None \
            else torch.as_tensor(input_mean, dtype=torch.float64)
        scale = torch.ones(self.n_inputs, dtype=torch.float64) if input_scale is None \
            else torch.as_tensor(input_scale, dtype=torch.float64)
        self.register_buffer("input_mean", mean.clone())
        self.register_buffer("input_scale", scale.clone())
        # Not a buffer: the state dict, and so the model file's tensors, stay as they were; the header holds it.
        self.input_range = None if input_range is None else check_data_range(input_range, self.n_inputs)
        self.output_range = None if output_range is None else check_output_range(output_range)

    def fit_normalisation(self, inputs: np.ndarray) -> None:
        """``μ, s``: the mean and standard deviation of ``inputs`` (N×n_inputs); the input range: their box."""
        x = np.asarray(inputs, dtype=np.float64)
        self.input_range = data_range(x)
        std = x.std(axis=0)
        # A constant input (e.g. r on a zero-length move) must not divide by 0.
        std = np.where(std > 1e-12 * np.maximum(1.0, np.abs(x).max(axis=0)), std, 1.0)
        self.input_mean.copy_(torch.from_numpy(x.mean(axis=0)))
        self.input_scale.copy_(torch.from_numpy(std))

    def fit_output_range(self, inputs: torch.Tensor) -> None:
        """The output's ``[min, max]`` over ``inputs`` (N×n_inputs, the training data), as inference computes it."""
        c = evaluate_network(self, inputs)
        self.output_range = check_output_range([float(c.min()), float(c.max())])

    @property
    def output_layer(self) -> nn.Linear:
        """``W_L``, the last layer: linear and without bias."""
        return self.layers[-1]

    def hidden_of_normalised(self, z: torch.Tensor) -> torch.Tensor:
        """The last hidden layer on normalised, feature-major inputs ``z`` (n_inputs × N): ``(width, N)``."""
        first = self.layers[0]
        return self._hidden(z, first.weight, first.bias)

    def _hidden(self, h: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """The hidden layers on feature-major ``h``; the first layer's ``weight`` and ``bias`` are given (folded)."""
        # Feature-major (width × N) products: with widths of 3-5 and N ~ 5e4,
        # one float64 GEMM is ~17x faster this way round than on (N × width).
        # Without autograd, each activation overwrites the product it acts on (same values, to the bit), and
        # on long inputs the logistic tanh's doubling, tanh x = 2σ(2x) − 1, is folded into its layer: (2W) h + 2b
        # is 2(W h + b) exactly, so a pass over the width × N product is saved per layer, with the same values.
        in_place = not torch.is_grad_enabled()
        doubled = in_place and self.activation == "tanh" and h.shape[1] >= _FOLD_MIN_SAMPLES
        for k in range(0, len(self.layers) - 1, 2):  # (linear, activation) pairs; the output layer is the last
            if k:
                weight, bias = self.layers[k].weight, self.layers[k].bias
            if doubled:
                h = _logistic_from_doubled_(torch.addmm((bias * 2).unsqueeze(1), weight * 2, h))
            elif in_place:
                h = _IN_PLACE[type(self.layers[k + 1])](torch.addmm(bias.unsqueeze(1), weight, h))
            else:
                h = self.layers[k + 1](torch.addmm(bias.unsqueeze(1), weight, h))
        return h

    def normalise(self, inputs: torch.Tensor) -> torch.Tensor:
        """``z = (x − μ)/s`` of sample-major inputs (N × n_inputs), feature-major and contiguous: ``(n_inputs, N)``."""
        return ((inputs - self.input_mean) / self.input_scale).T.contiguous()

    def last_hidden(self, inputs: torch.Tensor) -> torch.Tensor:
        r"""The last hidden layer's activations, feature-major: shape ``(width, N)``.

        ``C_φ(x) = W_L h(x)``, so for fixed hidden layers the network output is
        linear in ``W_L`` (used by the closed-form output-layer step of training).
        The normalisation is folded into the first layer,

        .. math:: W_0 \frac{x - \mu}{s} + b_0 = (W_0 D)\,x + (b_0 - W_0 D \mu),\qquad D = \mathrm{diag}(1/s),

        so the raw inputs are read once, with no normalised copy of them.
        """
        first = self.layers[0]
        w = first.weight / self.input_scale
        return self._hidden(inputs.T, w, first.bias - w @ self.input_mean)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """Network output for each row of ``inputs`` (N×n_inputs), shape ``(N,)``."""
        return (self.output_layer.weight @ self.last_hidden(inputs)).squeeze(0)

    def infer(self, inputs: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` without autograd, whatever the caller's mode: the activations work in place."""
        with torch.no_grad():
            return self(inputs)

    def forward_normalised(self, z: torch.Tensor) -> torch.Tensor:
        """The output for inputs already normalised by :meth:`normalise` (training normalises its data once)."""
        return (self.output_layer.weight @ self.hidden_of_normalised(z)).squeeze(0)


@dataclass(frozen=True)
class FeedforwardOutput:
    """The filter's output for one reference: ``f = f_M + f_C``, and what is wrong with the reference, if anything.

    ``warnings``: :func:`~pgnn_ffw_ros.core.signals.moving_start`'s, for a
    reference that does not start at rest, and
    :func:`~pgnn_ffw_ros.core.region.beyond_data_range`'s, for one whose network
    inputs leave the training data's range (the output is still eq. (11)'s).
    ``derivatives``: the reference's ``r, r⁽¹⁾, …`` by eq. (3) at the model's
    ``f_s``, rows ``0 … K``, to the highest order the basis or the network
    uses: the pass the filter computed, for a caller that also needs them.
    """

    f: np.ndarray
    f_M: np.ndarray
    f_C: np.ndarray
    warnings: tuple[str, ...] = ()
    derivatives: np.ndarray | None = None


@dataclass
class FeedforwardFilter:
    """A trained feedforward filter ``f = M(r) θ + C_φ(r)`` (eq. 11).

    Parameters
    ----------
    basis : Basis
    sample_rate : float
        ``f_s`` the filter was trained at; references must use the same rate.
    theta : ndarray, shape (N_θ,)
    network : Approximator or None
        ``None`` for the model-only parametrisation.
    cost : str
        One of :data:`~pgnn_ffw_ros.core.costs.COSTS`.
    lam : float
        ``λ`` of ``J_P`` (ignored by the other costs).
    metadata : dict
        Training statistics, dataset fingerprint, training options, and the
        recommendation on projection (``metadata["projection"]["project"]``).
    """

    basis: Basis
    sample_rate: float
    theta: np.ndarray
    network: Approximator | None = None
    cost: str = "model"
    lam: float = 0.0
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.basis = Basis.parse(self.basis)
        self.sample_rate = check_sample_rate(self.sample_rate)
        self.theta = np.asarray(self.theta, dtype=np.float64).reshape(-1)
        if self.theta.size != self.basis.size:
            raise TrainingConfigError(
                f"theta has {self.theta.size} entries but the basis {list(self.basis.names)} has {self.basis.size}"
            )
        spec = cost_spec(self.cost)
        if (self.network is not None) != spec.uses_network:
            raise TrainingConfigError(f"cost {self.cost!r} {'needs' if spec.uses_network else 'has no'} network")

    @property
    def theta_by_name(self) -> dict[str, float]:
        """``θ`` as a map from basis name to value."""
        return {n: float(v) for n, v in zip(self.basis.names, self.theta)}

    @property
    def network_input_names(self) -> tuple[str, ...]:
        """The signals the network sees (empty for the model-only filter)."""
        return self.network.input_names if self.network is not None else ()

    def projects(self, project_network_output: "bool | str | None" = None) -> bool:
        """Whether a call projects the network output with ``Π₂(r)``.

        ``True``/``"true"`` and ``False``/``"false"`` decide, except that a
        ``J_P,∞`` model is always projected; ``None``/``"auto"`` follows the
        model: ``J_P,∞``, else the recommendation recorded at training.
        """
        if self.network is None:
            return False
        if cost_spec(self.cost).projects_network:
            return True
        choice = {"true": True, "false": False, "auto": None}.get(project_network_output, project_network_output)
        if choice is None:
            return bool((self.metadata.get("projection") or {}).get("project", False))
        return bool(choice)

    def __call__(self, reference, *, sample_rate: float | None = None,
                 project_network_output: "bool | str | None" = None, threads: int = 1) -> FeedforwardOutput:
        r"""Feedforward for one whole finite reference.

        .. math:: f = M(\underline r)\theta + \Pi_2(\underline r)^{p}\,C_\phi(\underline r)

        where the projection ``Π₂`` is applied (``p = 1``) as :meth:`projects` says, and ``C_φ`` is held
        within the range it took on the training data, widened, where the model file records that range.

        Parameters
        ----------
        reference : array_like, shape (N,)
        sample_rate : float, optional
            The reference's rate; it must equal the model's ``f_s``.
        project_network_output : bool or {"auto", "true", "false"}, optional
        threads : int, optional
            Threads for the network on long references (:func:`evaluate_network`); the same numbers.

        Returns
        -------
        FeedforwardOutput
            With a warning when the reference does not start at rest
            (:func:`~pgnn_ffw_ros.core.signals.moving_start`), one when its
            network inputs leave the training data's range
            (:func:`~pgnn_ffw_ros.core.region.beyond_data_range`), and one
            where the network's output was held within its training range,
            widened (:func:`~pgnn_ffw_ros.core.region.hold_within_output_range`).

        Raises
        ------
        OptionError
            For ``threads`` outside ``1 … MAX_THREADS``.
        SignalError
            For another sample rate, NaN/inf samples, ``N ≤ N_θ`` samples, or
            a non-finite output (a reference or a model so large that the
            filter overflows).  A reference that does not excite every basis
            function (one that holds still) is projected onto the complement
            of the ``im M(r)`` it spans (:meth:`ModelSpaceProjector.of_reference`).
        """
        check_threads(threads)
        if sample_rate is not None:
            check_rate(check_sample_rate(sample_rate), self.sample_rate, what="the reference",
                       expected_what="the model was trained", error=SignalError)
        # N > N_θ as in Assumption 3: a shorter "trajectory" is not a reference.
        r = check_signal(reference, name="reference", min_length=self.basis.size + 1)
        names = self.network_input_names
        # One pass of eq. (3) serves both M(r) and the network's inputs.
        d = discrete_derivatives(r, self.sample_rate, max([self.basis.max_order, *map(derivative_order, names)]))
        warnings: tuple[str, ...] = ()
        moving = moving_start(d)
        if moving:
            warnings += (moving + "; the feedforward spikes there, as eq. (3) defines it: start the reference at rest, "
                         "with zero velocity and acceleration at its first sample",)
        with np.errstate(over="ignore", invalid="ignore"):
            f_M = model_output_of_derivatives(d, self.basis, self.theta)
        if self.network is None:
            f_C = np.zeros_like(f_M)
        else:
            x = inputs_of_derivatives(d, names)
            if self.network.input_range is not None:
                outside = beyond_data_range(x, names, self.network.input_range)
                warnings += (outside,) if outside else ()
            with torch.no_grad():
                c = evaluate_network(self.network, torch.from_numpy(x), threads=threads)
                if self.network.output_range is not None:
                    held = hold_within_output_range(c, self.network.output_range)
                    warnings += (held,) if held else ()
                if self.projects(project_network_output):
                    M = regressor_of_derivatives(d, self.basis)  # only Π₂ needs the matrix itself
                    c = ModelSpaceProjector.of_reference(M, self.basis).project_out_model_space(c)
            f_C = c.numpy()
        with np.errstate(over="ignore", invalid="ignore"):
            f = f_M + f_C
        bad = np.flatnonzero(~np.isfinite(f))
        if bad.size:
            k = int(bad[0])
            raise SignalError(f"the filter's output is not finite at sample {k} (f_M = {float(f_M[k])!r}, "
                              f"f_C = {float(f_C[k])!r}): the model or the reference overflows")
        return FeedforwardOutput(f=f, f_M=f_M, f_C=f_C, warnings=warnings, derivatives=d)
