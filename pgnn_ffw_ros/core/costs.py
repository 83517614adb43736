# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The training costs of the paper, on stacked trajectories, and the registry of costs.

Every cost is divided by the total number of samples ``N = Σ_j N_j``.  That
does not move any minimiser, keeps the optimiser's step sizes independent of
the dataset size and leaves ``λ`` with the meaning it has in eq. (16).

============  ==========================================================  ========
name          cost                                                        paper
============  ==========================================================  ========
``model``     ``Σ_j ‖f̂_j − M(r_j)θ‖²``                                     eq. (7), C_φ = 0
``ls``        ``Σ_j ‖f̂_j − M(r_j)θ − C_φ(r_j)‖²``                          eq. (7)
``p``         ``J_LS + λ Σ_j ‖Π₁(r_j) C_φ(r_j)‖²``                          eqs. (16)–(17)
``pinf``      ``Σ_j ‖f̂_j − M(r_j)θ − Π₂(r_j) Q_φ(r_j)‖²``                  eq. (21)
============  ==========================================================  ========

:data:`COSTS` holds one :class:`CostSpec` per cost: what it trains, whether it
projects at inference, which options combine with it, and the properties from
which the training derives its closed-form least-squares step.  Adding a cost
means adding a spec (and its equation here).

:func:`outside_region_penalty` is the outside-region penalty,
``μ · mean_v C_φ(x_v)²`` at virtual samples outside the region where the
nonlinearity may live (:mod:`~pgnn_ffw_ros.core.region`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from .errors import TrainingConfigError

if TYPE_CHECKING:  # the costs use only tensor methods: the registry imports without torch (trainer_node's checks)
    import torch

    from .projection import ModelSpaceProjector

__all__ = [
    "StackedData",
    "CostSpec",
    "COSTS",
    "COST_NAMES",
    "cost_spec",
    "cost_model",
    "cost_ls",
    "cost_p",
    "cost_pinf",
    "outside_region_penalty",
]


@dataclass(frozen=True)
class StackedData:
    """All trajectories of a dataset, stacked sample after sample.

    Attributes
    ----------
    M : Tensor, (N, N_θ)
        The regressors ``M(r_j)`` stacked.
    inputs : Tensor, (N, n_in)
        The network inputs of every sample.
    target : Tensor, (N,)
        The optimal inputs ``f̂_j`` stacked.
    projector : ModelSpaceProjector
        ``Π₁, Π₂`` of every trajectory.
    """

    M: torch.Tensor
    inputs: torch.Tensor
    target: torch.Tensor
    projector: ModelSpaceProjector

    @property
    def n_samples(self) -> int:
        return int(self.target.shape[0])


def cost_model(theta: torch.Tensor, data: StackedData) -> torch.Tensor:
    """Model-only least squares, ``(1/N) Σ_j ‖f̂_j − M(r_j) θ‖²``."""
    return (data.target - data.M @ theta).pow(2).mean()


def cost_ls(theta: torch.Tensor, network_output: torch.Tensor, data: StackedData) -> torch.Tensor:
    """``J_LS / N`` of eq. (7): ``(1/N) Σ_j Σ_k (f̂_j(k) − θᵀr̃(k) − C_φ(r̃(k)))²``."""
    return (data.target - data.M @ theta - network_output).pow(2).mean()


def cost_p(theta: torch.Tensor, network_output: torch.Tensor, data: StackedData, lam: float) -> torch.Tensor:
    r"""``J_P / N`` of eqs. (16)–(17).

    .. math:: J_P = \sum_j \lVert \hat f_j - M(r_j)\theta - C_\phi(r_j)\rVert^2
              + \lambda \lVert \Pi_1(r_j) C_\phi(r_j) \rVert^2
    """
    fit = (data.target - data.M @ theta - network_output).pow(2).sum()
    reg = data.projector.model_space_energy(network_output)
    return (fit + lam * reg) / data.n_samples


def cost_pinf(theta: torch.Tensor, network_output: torch.Tensor, data: StackedData) -> torch.Tensor:
    r"""``J_P,∞ / N`` of eq. (21), where ``network_output`` is ``Q_φ``.

    .. math:: J_{P,\infty} = \sum_j \lVert \hat f_j - M(r_j)\theta - \Pi_2(r_j) Q_\phi(r_j)\rVert^2
    """
    projected = data.projector.project_out_model_space(network_output)
    return (data.target - data.M @ theta - projected).pow(2).mean()


def outside_region_penalty(virtual_output: torch.Tensor, weight: float) -> torch.Tensor:
    """``μ · mean_v C_φ(x_v)²`` over virtual samples ``x_v`` outside the region ``X``.

    The mean (not the sum) makes ``μ`` independent of how many data and
    virtual samples there are: with the data term also a mean over samples,
    ``μ = 1`` weighs a unit of network output outside ``X`` like a unit of fit
    error inside.
    """
    return weight * virtual_output.pow(2).mean()


@dataclass(frozen=True)
class CostSpec:
    """One parametrisation and its cost.

    Attributes
    ----------
    name, label, paper : str
        The option value, a display label and the equation.
    uses_network : bool
        Whether the filter has ``C_φ`` (every cost but ``model``).
    trains_theta : bool
        ``θ`` is trained with the network (``ls``, ``p``); otherwise it is the
        model-only least squares, the BLA (``model``; ``pinf`` by Theorem 3).
    projects_network : bool
        The network output enters the cost, and the filter, as ``Π₂(r) Q_φ(r)``
        (``pinf``), so inference must project it too.
    penalises_model_space : bool
        The cost adds ``λ Σ_j ‖Π₁(r_j) C_φ(r_j)‖²`` (``p``).
    allows : frozenset of str
        Training options that combine with this cost beyond the common ones.
    network_loss : callable
        ``network_loss(θ, network_output, data, lam)``, the cost divided by N.
    """

    name: str
    label: str
    paper: str
    uses_network: bool
    trains_theta: bool
    projects_network: bool
    penalises_model_space: bool
    allows: frozenset
    network_loss: Callable | None

    def model_space_weight(self, lam: float) -> float:
        """The weight of ``Σ_j ‖Π₁(r_j) C_φ(r_j)‖²`` in the cost (``λ`` for ``p``, else 0)."""
        return float(lam) if self.penalises_model_space else 0.0

    def loss(self, theta: torch.Tensor, network_output: torch.Tensor | None, data: StackedData,
             lam: float) -> torch.Tensor:
        """The cost divided by ``N`` (``network_output`` is ignored by ``model``)."""
        if not self.uses_network:
            return cost_model(theta, data)
        return self.network_loss(theta, network_output, data, lam)


COSTS: dict[str, CostSpec] = {
    spec.name: spec for spec in (
        CostSpec("model", "M_θ, J_LS", "eq. (7) with C_φ = 0", uses_network=False, trains_theta=False,
                 projects_network=False, penalises_model_space=False, allows=frozenset(), network_loss=None),
        CostSpec("ls", "F, J_LS", "eq. (7)", uses_network=True, trains_theta=True, projects_network=False,
                 penalises_model_space=False, allows=frozenset({"region", "fixed_theta"}),
                 network_loss=lambda theta, out, data, lam: cost_ls(theta, out, data)),
        CostSpec("p", "F, J_P", "eqs. (16)-(17)", uses_network=True, trains_theta=True, projects_network=False,
                 penalises_model_space=True, allows=frozenset({"region", "fixed_theta", "lam"}),
                 network_loss=cost_p),
        CostSpec("pinf", "F, J_P,∞", "eq. (21)", uses_network=True, trains_theta=False, projects_network=True,
                 penalises_model_space=False, allows=frozenset(),
                 network_loss=lambda theta, out, data, lam: cost_pinf(theta, out, data)),
    )
}
#: The cost names, in the order of the paper.
COST_NAMES: tuple[str, ...] = tuple(COSTS)


def cost_spec(name: str) -> CostSpec:
    """The spec of cost ``name``; an unknown name lists the choices."""
    try:
        return COSTS[name]
    except (KeyError, TypeError):
        raise TrainingConfigError(f"unknown cost {name!r}; choose from {list(COSTS)}", option="cost") from None
