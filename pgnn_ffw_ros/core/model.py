"""The feedforward filter ``F_θ,φ = M_θ + C_φ`` (eqs. 8–11).

* :class:`Approximator` is ``C_φ`` of Definition 2: a feedforward network on
  ``r̃`` whose last layer has no bias, with the input normalisation fitted on
  the dataset kept inside it as buffers.
* :class:`FeedforwardFilter` combines it with ``θ`` of the physics model
  ``M_θ(r) = θᵀ r̃`` (eq. 9) and evaluates the whole filter on a finite
  reference, optionally projecting the network output with ``Π₂(r)``
  (eq. 21, needed for a ``J_P,∞`` model).
"""

from __future__ import annotations

import itertools

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch
from torch import nn

from .errors import TrainingConfigError
from .projection import ModelSpaceProjector
from .signals import Basis, check_full_rank, check_sample_rate, check_signal, discrete_derivatives, regressor

__all__ = [
    "ACTIVATIONS",
    "COSTS",
    "Approximator",
    "FeedforwardFilter",
    "FeedforwardOutput",
    "network_inputs",
]

#: Activation functions ``σ`` of Definition 2.
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU, "sigmoid": nn.Sigmoid}

#: The parametrisations and their costs: ``model`` (M_θ alone with J_LS),
#: ``ls`` (J_LS, eq. 7), ``p`` (J_P, eq. 16), ``pinf`` (J_P,∞, eq. 21).
COSTS = ("model", "ls", "p", "pinf")


def network_inputs(reference, sample_rate: float, basis: Basis) -> np.ndarray:
    """``r̃(k)`` for every sample, the input of ``C_φ``: shape ``(N, len(basis.network_inputs))``."""
    return discrete_derivatives(reference, sample_rate, basis.max_order).T


class Approximator(nn.Module):
    """``C_φ(r̃) = W_L σ(W_{L-1} ⋯ σ(W_0 z + b_0) ⋯ + b_{L-1})`` with ``z = (r̃ − μ)/s``.

    Parameters
    ----------
    n_inputs : int
        Length of ``r̃``.
    hidden : sequence of int
        Widths of the hidden layers (the paper: ``(5, 5)``).
    activation : {"tanh", "relu", "sigmoid"}
    input_mean, input_scale : array_like, optional
        The normalisation ``μ, s``, fitted on the dataset (default 0 and 1).

    Notes
    -----
    The output layer has no bias (Definition 2): under Assumption 1 the
    network must be able to output exactly zero where the system is linear.
    """

    def __init__(self, n_inputs: int, hidden: Sequence[int] = (5, 5), activation: str = "tanh",
                 input_mean=None, input_scale=None):
        super().__init__()
        hidden = tuple(int(h) for h in hidden)
        if not hidden or any(h < 1 for h in hidden):
            raise TrainingConfigError(f"hidden layer widths must be positive integers, got {hidden}")
        if activation not in ACTIVATIONS:
            raise TrainingConfigError(f"unknown activation {activation!r}; choose from {list(ACTIVATIONS)}")
        self.n_inputs = int(n_inputs)
        self.hidden = hidden
        self.activation = activation
        layers: list[nn.Module] = []
        width = self.n_inputs
        for h in hidden:
            layers += [nn.Linear(width, h, dtype=torch.float64), ACTIVATIONS[activation]()]
            width = h
        layers.append(nn.Linear(width, 1, bias=False, dtype=torch.float64))
        self.layers = nn.Sequential(*layers)
        mean = torch.zeros(self.n_inputs, dtype=torch.float64) if input_mean is None else torch.as_tensor(input_mean, dtype=torch.float64)
        scale = torch.ones(self.n_inputs, dtype=torch.float64) if input_scale is None else torch.as_tensor(input_scale, dtype=torch.float64)
        self.register_buffer("input_mean", mean.clone())
        self.register_buffer("input_scale", scale.clone())

    def fit_normalisation(self, inputs: np.ndarray) -> None:
        """Set ``μ, s`` to the mean and standard deviation of ``inputs`` (N×n_inputs)."""
        x = np.asarray(inputs, dtype=np.float64)
        std = x.std(axis=0)
        # A constant input (e.g. r on a zero-length move) must not divide by 0.
        std = np.where(std > 1e-12 * np.maximum(1.0, np.abs(x).max(axis=0)), std, 1.0)
        self.input_mean.copy_(torch.from_numpy(x.mean(axis=0)))
        self.input_scale.copy_(torch.from_numpy(std))

    @property
    def output_layer(self) -> nn.Linear:
        """``W_L``, the last layer: linear and without bias."""
        return self.layers[-1]

    def last_hidden(self, inputs: torch.Tensor) -> torch.Tensor:
        """The last hidden layer's activations, feature-major: shape ``(width, N)``.

        ``C_φ(r̃) = W_L h(r̃)``, so for fixed hidden layers the network output is
        linear in ``W_L`` (used by the closed-form output-layer step of training).
        """
        # Feature-major (width × N) products: with widths of 3-5 and N ~ 5e4,
        # one float64 GEMM is ~17x faster this way round than on (N × width)
        # activations; the whole J_P step gains ~15% (benchmarks/bench_core.py).
        h = ((inputs - self.input_mean) / self.input_scale).T
        for layer in itertools.islice(self.layers, len(self.layers) - 1):  # no list per call: this is the hot path
            h = torch.addmm(layer.bias.unsqueeze(1), layer.weight, h) if isinstance(layer, nn.Linear) else layer(h)
        return h

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """Network output for each row of ``inputs`` (N×n_inputs), shape ``(N,)``."""
        return (self.output_layer.weight @ self.last_hidden(inputs)).squeeze(0)


@dataclass(frozen=True)
class FeedforwardOutput:
    """The filter's output for one reference: ``f = f_M + f_C``."""

    f: np.ndarray
    f_M: np.ndarray
    f_C: np.ndarray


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
        One of :data:`COSTS`.
    lam : float
        ``λ`` of ``J_P`` (ignored by the other costs).
    metadata : dict
        Training statistics, dataset fingerprint, training options.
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
        if self.cost not in COSTS:
            raise TrainingConfigError(f"unknown cost {self.cost!r}; choose from {list(COSTS)}")
        if (self.network is None) != (self.cost == "model"):
            raise TrainingConfigError("a network is needed for every cost except 'model', and only then")

    @property
    def theta_by_name(self) -> dict[str, float]:
        """``θ`` as a map from basis name to value."""
        return {n: float(v) for n, v in zip(self.basis.names, self.theta)}

    def projects_by_default(self) -> bool:
        """A ``J_P,∞`` network was trained as ``Q_φ`` and is only meaningful projected."""
        return self.cost == "pinf"

    def __call__(self, reference, *, project_network_output: bool | None = None) -> FeedforwardOutput:
        """Feedforward for one whole finite reference.

        .. math:: f = M(\\underline r)\\theta + \\Pi_2(\\underline r)^{p}\\,C_\\phi(\\underline r)

        where the projection ``Π₂`` is applied (``p = 1``) if
        ``project_network_output`` is true, or, when it is ``None``, if the
        model was trained with ``J_P,∞`` (eq. 21).  A ``J_P,∞`` model is
        always projected.

        Raises
        ------
        SignalError
            For NaN/inf samples, ``N ≤ N_θ`` samples, or a rank-deficient
            ``M(r)`` when projecting.
        """
        # N > N_θ as in Assumption 3: a shorter "trajectory" is not a reference.
        r = check_signal(reference, name="reference", min_length=self.basis.size + 1)
        M = regressor(r, self.sample_rate, self.basis)
        f_M = M @ self.theta
        if self.network is None:
            f_C = np.zeros_like(f_M)
        else:
            project = self.projects_by_default() or bool(project_network_output)
            x = torch.from_numpy(network_inputs(r, self.sample_rate, self.basis))
            with torch.no_grad():
                c = self.network(x)
                if project:
                    check_full_rank(M, self.basis)
                    c = ModelSpaceProjector([M]).project_out_model_space(c)
            f_C = c.numpy()
        return FeedforwardOutput(f=f_M + f_C, f_M=f_M, f_C=f_C)
