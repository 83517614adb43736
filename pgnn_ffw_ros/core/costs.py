"""The training costs of the paper, on stacked trajectories.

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

:func:`outside_region_penalty` adds issue 4's term, ``μ · mean_v C_φ(x_v)²`` at
virtual samples outside the region where the nonlinearity may live.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .projection import ModelSpaceProjector

__all__ = [
    "StackedData",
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
        ``r̃`` of every sample, the network input.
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
    """``J_P / N`` of eqs. (16)–(17).

    .. math:: J_P = \\sum_j \\lVert \\hat f_j - M(r_j)\\theta - C_\\phi(r_j)\\rVert^2
              + \\lambda \\lVert \\Pi_1(r_j) C_\\phi(r_j) \\rVert^2
    """
    fit = (data.target - data.M @ theta - network_output).pow(2).sum()
    reg = data.projector.model_space_energy(network_output)
    return (fit + lam * reg) / data.n_samples


def cost_pinf(theta: torch.Tensor, network_output: torch.Tensor, data: StackedData) -> torch.Tensor:
    """``J_P,∞ / N`` of eq. (21), where ``network_output`` is ``Q_φ``.

    .. math:: J_{P,\\infty} = \\sum_j \\lVert \\hat f_j - M(r_j)\\theta - \\Pi_2(r_j) Q_\\phi(r_j)\\rVert^2
    """
    projected = data.projector.project_out_model_space(network_output)
    return (data.target - data.M @ theta - projected).pow(2).mean()


def outside_region_penalty(virtual_output: torch.Tensor, weight: float) -> torch.Tensor:
    """``μ · mean_v C_φ(x_v)²`` over virtual samples ``x_v`` outside the region ``X`` (issue 4).

    The mean (not the sum) makes ``μ`` independent of how many data and
    virtual samples there are: with the data term also a mean over samples,
    ``μ = 1`` weighs a unit of network output outside ``X`` like a unit of fit
    error inside.
    """
    return weight * virtual_output.pow(2).mean()
