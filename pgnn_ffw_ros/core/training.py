# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Training a feedforward filter on a dataset (Section V's procedure, in named phases).

The paper's recipe is 50 L-BFGS iterations, then Adam until convergence, in
float64.  :func:`train` runs it as phases:

1. **initial parameters**: θ from the model-only least squares (or zero), the
   network from the seed (a local ``torch.Generator``: the caller's random
   state is not touched);
2. **objective**: the cost of :data:`~pgnn_ffw_ros.core.costs.COSTS`, plus the
   outside-region penalty when a region is given;
3. **L-BFGS**, ``lbfgs_iterations``, from the best of ``starts`` initial
   networks after their first iterations (an addition);
4. **Adam**, until the relative improvement of the best loss over the last
   ``window`` iterations falls below ``tolerance``, or ``max_iterations``;
5. **polish**: ``polish_iterations`` more of L-BFGS (an addition);
6. **closed form**: θ and the output layer solved exactly for the trained hidden
   layers (:func:`solve_theta_and_output_layer`; an addition);
7. **metadata**: statistics, options and the dataset's fingerprint.

Per cost: ``model`` is the closed-form least squares (no network); ``pinf``
(Theorem 3) has θ at the model-only least squares and trains only ``Q_φ``;
``ls`` and ``p`` train θ and φ jointly, or only φ with ``fixed_theta``.

All trajectories are stacked into one batch, so every step is a handful of
vectorised tensor operations whatever the number of trajectories.  The network
is trained on ``f̂`` in units where its model-only residual is near 0.2
(:func:`target_scale`), so that the result does not depend on the units of f.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import torch

from .costs import CostSpec, StackedData, cost_spec, outside_region_penalty
from .data import Dataset, preprocess, validate_for_basis
from .data.preprocessing import NOISE_SHARE_WARNING, derivative_noise, share_after_lowpass
from .checks import finite_array
from .errors import DatasetError, TrainingConfigError, TrainingError
from .options import AUTO
from . import model as model_module
from .model import Approximator, FeedforwardFilter, network_inputs
from .projection import ModelSpaceProjector
from .region import RegionSpec, sample_outside
from .signals import DERIVATIVE_NAMES, ROUNDOFF_SHARE, START_SHARE_WARNING, Basis, discrete_derivatives, moving_start
from .training_options import MAX_SEED, START_SCREEN_ITERATIONS, THETA_INITS, TrainingOptions

__all__ = ["TrainingOptions", "THETA_INITS", "train", "train_once", "stack_dataset", "least_squares_theta",
           "solve_theta_and_output_layer", "target_scale"]

log = logging.getLogger("pgnn_ffw_ros.training")

ProgressCallback = Callable[[str, int, float], None]


def stack_dataset(dataset: Dataset, basis: Basis, input_names: Sequence[str] | None = None) -> StackedData:
    """Validate the dataset for ``basis`` and stack it into one training batch."""
    basis = Basis.parse(basis)
    names = tuple(input_names) if input_names else basis.network_inputs
    for tr in dataset.trajectories:  # datasets built in memory have not been through a reader's checks
        for column in ("r", "f"):
            finite_array(getattr(tr, column), f"{dataset.source}: trajectory {tr.trajectory_id!r}: {column}",
                         error=DatasetError)
    values = {float(v) for tr in dataset.trajectories if tr.f.size for v in (tr.f.min(), tr.f.max())}
    if len(values) == 1:  # not one sample that differs: the recorder saw no input at all
        raise DatasetError(f"{dataset.source}: f is {values.pop()!r} at every sample of every trajectory, so there is "
                           "nothing to learn; a JointState recording holds that when the hardware reports no effort "
                           "(record the effort command instead, or a machine that measures it)")
    Ms = validate_for_basis(dataset, basis)
    X = [network_inputs(tr.r, dataset.sample_rate, names) for tr in dataset.trajectories]
    return StackedData(
        M=torch.from_numpy(np.concatenate(Ms)),
        inputs=torch.from_numpy(np.concatenate(X)),
        target=torch.from_numpy(np.concatenate([tr.f for tr in dataset.trajectories])),
        projector=ModelSpaceProjector(Ms),
    )


#: A constant that the basis lacks is reported when it would cut the model-only loss below this fraction.
CONSTANT_LOAD_WARNING = 0.5


def least_squares_theta(data: StackedData) -> np.ndarray:
    """The model-only least squares ``argmin_θ Σ_j ‖f̂_j − M(r_j)θ‖²``, the BLA over the data."""
    theta, *_ = np.linalg.lstsq(data.M.numpy(), data.target.numpy(), rcond=None)
    return theta


def constant_load(data: StackedData, basis: Basis, *, theta_ls: np.ndarray | None = None) -> dict | None:
    r"""What a constant term would explain that ``basis`` cannot: a load such as gravity, or an offset.

    .. math:: L = \min_\theta \lVert \hat f - M\theta \rVert^2 / N, \qquad
              L_1 = \min_{\theta, c} \lVert \hat f - M\theta - c\mathbf 1 \rVert^2 / N

    Returns ``loss`` (L), ``loss_with_constant`` (L₁) and ``constant`` (c), or
    ``None`` when the basis has ``"1"``.  On the study's families without a load
    L₁/L is 0.999 or more; a load of 0.5 N takes it to 0.08–0.4.  ``theta_ls``
    is :func:`least_squares_theta`'s, if the caller has it already.
    """
    if "1" in basis.names:
        return None
    M, f = data.M.numpy(), data.target.numpy()
    with_constant = np.hstack([M, np.ones((f.size, 1))])
    solution = np.linalg.lstsq(with_constant, f, rcond=None)[0]
    theta_ls = least_squares_theta(data) if theta_ls is None else theta_ls
    return {"loss": float(np.mean((f - M @ theta_ls) ** 2)),
            "loss_with_constant": float(np.mean((f - with_constant @ solution) ** 2)),
            "constant": float(solution[-1])}


def rotary_gravity_loss(data: StackedData, reference: np.ndarray) -> float:
    r"""The model-only loss with a rotary joint's gravity added to the basis, ``r`` the stacked reference.

    .. math:: L_g = \min_{\theta, a, b} \lVert \hat f - M\theta - a \sin r - b \cos r \rVert^2 / N

    ``m g l sin(r + φ)`` is ``a sin r + b cos r`` for any φ (``core.signals``' ``sin(r)``, ``cos(r)``).
    """
    M, f = data.M.numpy(), data.target.numpy()
    with_gravity = np.hstack([M, np.sin(reference)[:, None], np.cos(reference)[:, None]])
    fit = np.linalg.lstsq(with_gravity, f, rcond=None)[0]
    return float(np.mean((f - with_gravity @ fit) ** 2))


def solve_theta_and_output_layer(network: Approximator, theta: np.ndarray, data: StackedData,
                                 options: TrainingOptions, virtual: torch.Tensor | None = None
                                 ) -> tuple[np.ndarray, np.ndarray]:
    r"""The exact minimiser of the training cost over ``(θ, W_L)`` for fixed hidden layers.

    With ``C_φ = H w`` (``H``: the last hidden layer on the data, ``w = W_Lᵀ``;
    no output bias), every cost of the registry is a linear least-squares
    problem in ``(θ, w)``, built from the cost's spec:

    .. math:: \min_{\theta, w}\; \lVert \hat f - M\theta - P H w \rVert^2
              + \lambda_M \textstyle\sum_j \lVert U_1(r_j)^\top H_j w \rVert^2
              + \mu \tfrac{N}{N_v} \lVert H_v w \rVert^2

    with ``P = Π₂`` where the cost projects the network (``pinf``) and ``I``
    otherwise, ``λ_M`` the cost's model-space weight (``λ`` for ``p``), and the
    last term the outside-region penalty.  θ is solved where the cost trains it
    and ``fixed_theta`` is not set; otherwise it stays (``pinf``: at its closed
    form, Theorem 3).  Gradient methods reach this optimum only slowly where it
    is flat: on a linear plant the network output must go to exactly 0
    (Corollary 1).
    """
    spec = cost_spec(options.cost)
    with torch.no_grad():
        H_t = network.last_hidden(data.inputs).T  # N × width
        width = H_t.shape[1]
        if spec.projects_network:
            H = np.stack([data.projector.project_out_model_space(H_t[:, i]).numpy() for i in range(width)], axis=1)
        else:
            H = H_t.numpy()
        M, y = data.M.numpy(), data.target.numpy()
        solve_theta = spec.trains_theta and options.fixed_theta is None
        n_theta = M.shape[1] if solve_theta else 0
        rows = [np.hstack([M, H]) if solve_theta else H]
        rhs = [y if solve_theta else y - M @ theta]
        weight = spec.model_space_weight(options.lam)
        if weight > 0:
            coef = np.stack([data.projector.coefficients(H_t[:, i]).numpy().ravel() for i in range(width)], axis=1)
            rows.append(np.hstack([np.zeros((coef.shape[0], n_theta)), math.sqrt(weight) * coef]))
            rhs.append(np.zeros(coef.shape[0]))
        if virtual is not None:
            hv = network.last_hidden(virtual).T.numpy()
            scale = math.sqrt(options.outside_weight * data.n_samples / hv.shape[0])
            rows.append(np.hstack([np.zeros((hv.shape[0], n_theta)), scale * hv]))
            rhs.append(np.zeros(hv.shape[0]))
        A, b = np.vstack(rows), np.concatenate(rhs)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise TrainingError("the closed-form step met non-finite values; the data or the options overflow")
        sol = np.linalg.lstsq(A, b, rcond=None)[0]
        return (sol[:n_theta] if solve_theta else theta), sol[n_theta:]


class _Stopper:
    """The stated convergence rule on the best loss so far."""

    def __init__(self, tolerance: float, window: int):
        self.tolerance = tolerance
        self.window = window
        self.best: list[float] = []

    def update(self, loss: float) -> bool:
        self.best.append(min(loss, self.best[-1]) if self.best else loss)
        if len(self.best) <= self.window:
            return False
        old = self.best[-1 - self.window]
        return (old - self.best[-1]) <= self.tolerance * abs(old)


class _NormalEquations:
    r"""The least squares of :func:`solve_theta_and_output_layer` as normal equations, for every evaluation.

    With ``H`` the last hidden layer (``N × w``), ``C_j = U₁(r_j)ᵀ H_j``,
    ``S = Σ_j C_jᵀ C_j``, and ``P = Π₂`` where the cost projects the network
    (then ``Mᵀ P H = 0`` and ``(PH)ᵀ PH = HᵀH − S``), the unknowns ``(θ, w)``
    solve

    .. math:: \begin{bmatrix} M^\top M & M^\top P H \\ H^\top P M & (PH)^\top PH + \omega S + \mu' H_v^\top H_v
              \end{bmatrix} \begin{bmatrix}\theta \\ w\end{bmatrix}
              = \begin{bmatrix} M^\top \hat f \\ (PH)^\top \hat f \end{bmatrix}

    (``ω`` the model-space weight, ``μ' = μ N / N_v``; θ's rows drop where it is
    held).  Everything but ``H`` is formed once, so a solve costs a few small
    products.  The system is scaled to unit diagonal before its Cholesky
    factorisation; the last step of training still solves the rows exactly.
    """

    def __init__(self, spec: CostSpec, options: TrainingOptions, data: StackedData):
        self.data = data
        self.projects = spec.projects_network
        self.solve_theta = spec.trains_theta and options.fixed_theta is None
        self.weight = spec.model_space_weight(options.lam)
        self.virtual_scale = options.outside_weight * data.n_samples
        M, y = data.M, data.target
        self.MtM, self.Mty = M.T @ M, M.T @ y
        self.Ut = data.projector._Ut
        self.lengths = data.projector.lengths
        self.Uty = data.projector.coefficients(y)  # U_jᵀ y_j

    def solve(self, h: torch.Tensor, hv: torch.Tensor | None, theta: torch.Tensor):
        """``(θ, w)`` for the hidden activations ``h`` (``w × N``) and ``hv`` (at the virtual samples)."""
        data = self.data
        C = [u @ hj.T for u, hj in zip(self.Ut, torch.split(h, self.lengths, dim=1))]  # K × w each
        S = sum(c.T @ c for c in C)
        HtH, Hty = h @ h.T, h @ data.target
        if self.projects:
            HtH = HtH - S
            Hty = Hty - sum(c.T @ uy for c, uy in zip(C, self.Uty))
        G = HtH + self.weight * S
        if hv is not None:
            G = G + (self.virtual_scale / hv.shape[1]) * (hv @ hv.T)
        if self.solve_theta:
            MtH = (h @ data.M).T if not self.projects else torch.zeros(data.M.shape[1], h.shape[0], dtype=h.dtype)
            A = torch.cat([torch.cat([self.MtM, MtH], 1), torch.cat([MtH.T, G], 1)], 0)
            b = torch.cat([self.Mty, Hty])
        else:
            A, b = G, Hty - (h @ (data.M @ theta) if not self.projects else 0.0)
        if not (bool(torch.isfinite(A).all()) and bool(torch.isfinite(b).all())):
            raise TrainingError("the least squares in θ and the output layer is not finite: the data, λ or the "
                                "outside weight overflow the cost. Nothing was written")
        scale = torch.sqrt(torch.clamp(torch.diagonal(A), min=1e-300))
        As = A / scale[:, None] / scale[None, :]
        L, info = torch.linalg.cholesky_ex(As)
        # Not torch's default driver for the singular case, gelsy: its result moved with the addresses of
        # its inputs (60 of 60 random singular systems), so a training depended on the heap it ran on.
        x = torch.cholesky_solve((b / scale).unsqueeze(1), L).squeeze(1) if int(info) == 0 else \
            torch.linalg.lstsq(As, (b / scale).unsqueeze(1), driver="gelsd").solution.squeeze(1)
        x = x / scale
        n_theta = data.M.shape[1] if self.solve_theta else 0
        return (x[:n_theta] if self.solve_theta else theta), x[n_theta:]


@dataclass
class _Problem:
    """The parameters being trained and the objective over them (phases 1 and 2)."""

    spec: CostSpec
    options: TrainingOptions
    data: StackedData
    network: Approximator
    theta: torch.Tensor
    trainable: list
    virtual: torch.Tensor | None = None
    stats: dict = field(default_factory=dict)
    # The inputs normalised once: the normalisation is fixed while training.
    z: torch.Tensor | None = None
    z_virtual: torch.Tensor | None = None
    normal_equations: "_NormalEquations | None" = None

    def objective(self) -> torch.Tensor:
        if self.z is None:
            self.z = self.network.normalise(self.data.inputs)
            self.z_virtual = self.network.normalise(self.virtual) if self.virtual is not None else None
        out = self.network.forward_normalised(self.z)
        loss = self.spec.loss(self.theta, out, self.data, self.options.lam)
        if self.z_virtual is not None:
            loss = loss + outside_region_penalty(self.network.forward_normalised(self.z_virtual),
                                                 self.options.outside_weight)
        return loss

    def projected_objective(self) -> torch.Tensor:
        """The cost with θ and the output layer at their exact optimum for the current hidden layers.

        Variable projection: for fixed hidden layers the cost is a linear least
        squares in ``(θ, W_L)`` (see :func:`solve_theta_and_output_layer`), so
        ``J(φ_h) = min_{θ, W_L} J``.  By the envelope theorem its gradient in
        the hidden parameters is the cost's partial gradient at that optimum,
        which is what ``backward`` computes here with ``(θ, W_L)`` held.
        """
        if self.z is None:
            self.objective()
        h = self.network.hidden_of_normalised(self.z)
        hv = self.network.hidden_of_normalised(self.z_virtual) if self.z_virtual is not None else None
        with torch.no_grad():
            theta, w = self.normal_equations.solve(h, hv, self.theta)
            self.theta.copy_(theta)
            self.network.output_layer.weight.copy_(w.unsqueeze(0))
        w_row = self.network.output_layer.weight.detach()
        loss = self.spec.loss(self.theta.detach(), (w_row @ h).squeeze(0), self.data, self.options.lam)
        if hv is not None:
            loss = loss + outside_region_penalty((w_row @ hv).squeeze(0), self.options.outside_weight)
        return loss

    @property
    def hidden_parameters(self) -> list:
        """Every network parameter but the output layer (what variable projection trains)."""
        out_weight = self.network.output_layer.weight
        return [p for p in self.network.parameters() if p is not out_weight]

    def value(self) -> float:
        with torch.no_grad():
            return float(self.objective())

    def snapshot(self) -> list[torch.Tensor]:
        return [p.detach().clone() for p in self.trainable]

    def restore(self, state: list[torch.Tensor]) -> None:
        with torch.no_grad():
            for p, saved in zip(self.trainable, state):
                p.copy_(saved)


#: The RMS, in training units, of the model-only residual ``f̂ − Mθ_LS`` (what the network must fit): training
#: scales ``f̂`` by the power of two that brings it nearest this, within a factor √2.  The problems on which the
#: optimiser's defaults were chosen (the paper's dataset and the study's, 0.14–0.27 N) train in their own units.
RESIDUAL_RMS = 0.2


def roundoff_rms(target) -> float:
    """The RMS below which a residual of ``target`` (``f̂``) is round-off, not something the model missed.

    A round-off residual (a linear plant) is not scaled up further, and nothing is read into it.
    """
    f = np.asarray(target, dtype=np.float64)
    return ROUNDOFF_SHARE * float(np.sqrt(np.mean(np.square(f))))


def target_scale(target, residual) -> float:
    r"""``σ``, the power of two by which training divides ``f̂``; ``θ`` and ``W_L`` are scaled back by it.

    .. math:: \sigma = 2^{\operatorname{round}(\log_2(\mathrm{rms}(\hat f - M\theta_{LS}) / R))},\qquad
              R = \text{RESIDUAL\_RMS}

    The optimisers have absolute constants: torch's L-BFGS takes its first step
    as ``min(1, 1/‖g‖₁)·g``, which depends on the units of ``f̂`` while
    ``‖g‖₁ < 1`` (4e-3 on the paper's data), keeps a curvature pair only when
    ``yᵀs > 1e-10``, and Adam adds ``ε = 1e-8``.  Without the scaling, the
    paper's data in units 2⁸ times smaller ended at 2–26 times the loss (4
    seeds), and 2¹⁶ times smaller after about 30 iterations at 120–3,300 times
    (the forces of a 5 g stage, about 1e-5 N, stopped after one).  With it,
    training gives the same filter, to the bit, in any units: a power of two
    makes the scaling exact in floating point.
    """
    e = np.asarray(residual, dtype=np.float64)
    rms = max(float(np.sqrt(np.mean(np.square(e)))), roundoff_rms(target))
    return math.ldexp(1.0, round(math.log2(rms / RESIDUAL_RMS))) if rms > 0 and math.isfinite(rms) else 1.0


def start_seed(seed: int, start: int) -> int:
    """The seed of start ``start`` of ``starts``: the seed itself for the first, one derived from both after."""
    if start == 0:
        return seed
    return int(np.random.SeedSequence([seed, start]).generate_state(1, np.uint64)[0]) & MAX_SEED


def _initial_parameters(spec: CostSpec, options: TrainingOptions, data: StackedData, theta_ls: np.ndarray,
                        warm_start: FeedforwardFilter | None = None, *, scale: float = 1.0, start: int = 0) -> _Problem:
    """Phase 1: θ as the cost and options say, the network from the seed (or ``warm_start``), the virtual samples.

    ``data``, ``theta_ls`` and ``options.fixed_theta`` are in units of ``scale`` (:func:`target_scale`);
    ``warm_start``, a trained filter, is in the data's own units.  Start ``start`` draws the network from
    :func:`start_seed`; the virtual samples are the seed's own for every start (one cost for all).
    """
    generator = torch.Generator().manual_seed(start_seed(options.seed, start))
    names = options.input_names
    network = Approximator(len(names), options.hidden, options.activation, input_names=names, generator=generator)
    network.fit_normalisation(data.inputs.numpy())
    if warm_start is not None:
        weights = {k: v for k, v in warm_start.network.state_dict().items() if not k.startswith("input_")}
        network.load_state_dict(weights, strict=False)
        with torch.no_grad():
            network.output_layer.weight.div_(scale)
        network.requires_grad_(True)
    if not spec.trains_theta:  # Theorem 3: θ* of J_P,∞ is the model-only least squares; φ is fit alone
        theta, trainable = torch.from_numpy(theta_ls.copy()), list(network.parameters())
    elif options.fixed_theta is not None:
        theta, trainable = torch.tensor(options.fixed_theta, dtype=torch.float64), list(network.parameters())
    else:
        start = theta_ls.copy() if options.theta_init == "least_squares" else np.zeros(theta_ls.size)
        if warm_start is not None:
            start = warm_start.theta / scale
        theta = torch.from_numpy(start).requires_grad_(True)
        trainable = [theta, *network.parameters()]
    problem = _Problem(spec, options, data, network, theta, trainable)
    if options.region is not None:
        region = RegionSpec.parse(options.region, names)
        problem.virtual = torch.from_numpy(sample_outside(
            region, data.inputs.numpy(), names, n_samples=options.outside_samples,
            range_multiple=options.outside_range, seed=options.seed))
        problem.stats["region"] = str(region)
    return problem


class _LBFGSRun:
    """L-BFGS with a strong-Wolfe line search over ``iterations``, run in one or more legs (phases 3 and 5).

    With ``variable_projection`` it moves only the hidden layers, θ and the
    output layer being solved exactly at every evaluation
    (:meth:`_Problem.projected_objective`); otherwise every parameter.  The
    legs give the iterates of one uninterrupted run: torch's L-BFGS keeps its
    curvature pairs between calls, and each leg gets what is left of the
    whole run's evaluation budget (torch's default, 5/4 of ``iterations``).
    """

    def __init__(self, problem: _Problem, iterations: int):
        self.problem, self.iterations = problem, iterations
        self.projected = problem.options.variable_projection
        self.params = problem.hidden_parameters if self.projected else problem.trainable
        self.objective = problem.projected_objective if self.projected else problem.objective
        self.budget = iterations * 5 // 4
        self.repeated = 0  # evaluations that repeated the last one of the leg before
        self.loss = math.nan  # the objective where the last leg ended
        self.optimizer = torch.optim.LBFGS(self.params, max_iter=iterations, history_size=50,
                                           line_search_fn="strong_wolfe", tolerance_grad=0.0, tolerance_change=0.0)

    @property
    def done(self) -> int:
        """Iterations done so far."""
        return int(self.optimizer.state[self.params[0]].get("n_iter", 0))

    @property
    def evaluations(self) -> int:
        """Evaluations of the objective so far."""
        return int(self.optimizer.state[self.params[0]].get("func_evals", 0))

    def advance(self, iterations: int) -> int:
        """Up to ``iterations`` more iterations; returns the iterations done so far."""
        iterations = min(iterations, self.iterations - self.done)
        spent = self.evaluations - self.repeated  # what one uninterrupted run would have spent
        if iterations <= 0 or spent >= self.budget:
            return self.done
        group = self.optimizer.param_groups[0]
        # A leg's own first evaluation repeats the last one of the leg before it, so it is not charged.
        again = 1 if self.evaluations else 0
        group["max_iter"], group["max_eval"] = iterations, self.budget - spent + again
        optimizer, objective = self.optimizer, self.objective

        def closure():
            optimizer.zero_grad()
            loss = objective()
            loss.backward()
            return loss

        optimizer.step(closure)
        self.repeated += again
        with torch.no_grad():
            # With variable projection, θ and W_L at the optimum of the final hidden layers, not of the last
            # line-search trial.
            self.loss = float(objective())
        return self.done


def _converge(run: _LBFGSRun, iterations: int) -> tuple[int, bool]:
    r"""Phase 3: ``run`` to ``iterations``, or until the loss stops falling; returns (iterations done, converged).

    In legs of ``lbfgs_window`` iterations (the iterates of one uninterrupted
    run, :class:`_LBFGSRun`), stopping after the first leg that lowers the loss
    by less than ``lbfgs_tolerance`` of it,

    .. math:: J_{k-w} - J_k \le \tau\,|J_{k-w}|,\qquad w = \text{lbfgs\_window},\ \tau = \text{lbfgs\_tolerance}.

    Each leg costs two evaluations more: its first repeats the last one of the
    leg before (torch's L-BFGS starts every call so), and its loss is taken
    without the gradient.  Off by default (``lbfgs_tolerance`` 0): on data
    mostly inside the nonlinearity the loss flattened while the references'
    errors still improved (README, *How training runs*).
    """
    options = run.problem.options
    if options.lbfgs_tolerance <= 0:
        return run.advance(iterations), False
    # The start's loss (with variable projection, θ and W_L not solved yet: higher than the run's own start).
    before = run.problem.value() if run.done == 0 else run.loss
    while run.done < iterations:
        done = run.done
        if run.advance(options.lbfgs_window) == done:  # the evaluation budget is spent
            break
        if not before - run.loss > options.lbfgs_tolerance * abs(before):  # a NaN stops it too
            return run.done, run.done < iterations
        before = run.loss
    return run.done, False


def _lbfgs(problem: _Problem, iterations: int, phase: str, report) -> int:
    """``iterations`` of L-BFGS in one leg (:class:`_LBFGSRun`); returns the iterations done."""
    if iterations <= 0:
        return 0
    _prepare_projection(problem)
    done = _LBFGSRun(problem, iterations).advance(iterations)
    report(phase, done, problem.value())
    return done


def _prepare_projection(problem: _Problem, normal_equations: "_NormalEquations | None" = None) -> None:
    if problem.options.variable_projection and problem.normal_equations is None:
        problem.normal_equations = normal_equations or _NormalEquations(problem.spec, problem.options, problem.data)


def _lbfgs_from_best_start(spec: CostSpec, options: TrainingOptions, data: StackedData, theta_ls: np.ndarray,
                           warm_start: FeedforwardFilter | None, scale: float, report) -> tuple[_Problem, int]:
    """Phases 1 and 3 from the best of ``starts`` initial networks; returns the problem and its L-BFGS iterations.

    Each start runs :data:`~pgnn_ffw_ros.core.training_options.START_SCREEN_ITERATIONS`
    iterations; the start of lowest loss (the first among equals) then goes on
    in its own L-BFGS run to ``lbfgs_iterations``.
    """
    starts = 1 if warm_start is not None else options.resolved_starts
    iterations = options.lbfgs_iterations
    if starts == 1 or iterations <= START_SCREEN_ITERATIONS:
        problem = _initial_parameters(spec, options, data, theta_ls, warm_start, scale=scale)
        if iterations <= 0:
            problem.stats["lbfgs_converged"] = False
            return problem, 0
        _prepare_projection(problem)
        done, problem.stats["lbfgs_converged"] = _converge(_LBFGSRun(problem, iterations), iterations)
        report("lbfgs", done, problem.value())
        return problem, done
    runs, losses, normal_equations = [], [], None
    for start in range(starts):
        problem = _initial_parameters(spec, options, data, theta_ls, scale=scale, start=start)
        _prepare_projection(problem, normal_equations)
        normal_equations = problem.normal_equations  # the same data and cost for every start
        run = _LBFGSRun(problem, iterations)
        done = run.advance(START_SCREEN_ITERATIONS)
        value = problem.value()
        report("start", done, value)
        runs.append(run)
        losses.append(value if math.isfinite(value) else math.inf)
    best = int(np.argmin(losses))
    run = runs[best]
    del runs  # the other starts' networks and curvature pairs
    problem = run.problem
    problem.stats.update(starts=starts, start_losses=[loss * scale ** 2 for loss in losses], start_chosen=best)
    done, problem.stats["lbfgs_converged"] = _converge(run, iterations)
    report("lbfgs", done, problem.value())
    return problem, done


def _adam(problem: _Problem, report) -> tuple[int, float, str]:
    """Phase 4: Adam under the stated stopping rule; leaves the best state seen. Returns (iterations, loss, reason)."""
    options = problem.options
    adam = torch.optim.Adam(problem.trainable, lr=options.adam_lr)
    stopper = _Stopper(options.tolerance, options.window)
    best_loss, best_state = math.inf, problem.snapshot()
    stop_reason, it = "max_iterations", 0
    for it in range(1, options.max_iterations + 1):
        adam.zero_grad()
        loss = problem.objective()
        value = float(loss.detach())
        if not math.isfinite(value):
            stop_reason = "non-finite loss"
            break
        if value < best_loss:
            best_loss, best_state = value, problem.snapshot()
        if stopper.update(value):
            stop_reason = "converged"
            break
        loss.backward()
        adam.step()
        if it % options.log_every == 0:
            report("adam", it, value)
    problem.restore(best_state)
    report("adam", it, best_loss)
    return it, best_loss, stop_reason


def _closed_form(problem: _Problem, final: float, report) -> float:
    """Phase 6: θ and the output layer solved exactly, kept only if the loss does not rise (round-off)."""
    saved = problem.snapshot()
    theta, w = solve_theta_and_output_layer(problem.network, problem.theta.detach().numpy(), problem.data,
                                            problem.options, problem.virtual)
    with torch.no_grad():
        problem.theta.copy_(torch.from_numpy(theta))
        problem.network.output_layer.weight.copy_(torch.from_numpy(w).unsqueeze(0))
    solved = problem.value()
    if solved <= final:
        final = solved
    else:
        problem.restore(saved)
    report("output-layer solve", 1, final)
    return final


def _train_network(spec: CostSpec, options: TrainingOptions, data: StackedData, theta_ls: np.ndarray,
                   report, warm_start: FeedforwardFilter | None = None) -> tuple[np.ndarray, Approximator, float, dict]:
    """Phases 1–6 on ``f̂/σ`` (:func:`target_scale`); θ, ``W_L`` and the losses are returned in the data's units."""
    target = data.target.numpy()
    sigma = target_scale(target, target - data.M.numpy() @ theta_ls)
    if options.fixed_theta is not None:
        options = options.replace(fixed_theta=tuple(v / sigma for v in options.fixed_theta))
    unscaled_report = report

    def report(phase: str, it: int, loss: float) -> None:
        unscaled_report(phase, it, loss * sigma ** 2)

    data = replace(data, target=data.target / sigma)
    problem, lbfgs_done = _lbfgs_from_best_start(spec, options, data, theta_ls / sigma, warm_start, sigma, report)
    adam_done, best_loss, stop_reason = _adam(problem, report)
    if options.max_iterations == 0:  # no Adam phase: the reason is L-BFGS's
        stop_reason = "lbfgs_converged" if problem.stats.get("lbfgs_converged") else \
            "lbfgs_iterations" if lbfgs_done >= options.lbfgs_iterations else "lbfgs_ended_early"
    best_state = problem.snapshot()
    # Adam settles to within its step size of the optimum; a short
    # quasi-Newton polish removes most of that noise floor.
    polish_done = _lbfgs(problem, options.polish_iterations, "polish", report)
    final = problem.value()
    if not math.isfinite(final) or final > best_loss:
        problem.restore(best_state)
        final = problem.value()
    if options.output_layer_solve and math.isfinite(final):
        # The flat directions the iterations leave (on a linear plant, the
        # last 1e-5 of θ) are solved exactly for the trained hidden layers.
        final = _closed_form(problem, final, report)
    problem.stats.update(iterations=lbfgs_done + adam_done + polish_done, lbfgs_iterations=lbfgs_done,
                         adam_iterations=adam_done, polish_iterations=polish_done, stop_reason=stop_reason)
    problem.network.requires_grad_(False)
    with torch.no_grad():
        problem.network.output_layer.weight.mul_(sigma)
    problem.stats["target_scale"] = sigma
    return problem.theta.detach().numpy() * sigma, problem.network, final * sigma ** 2, problem.stats


def _check_finite(theta: np.ndarray, network: Approximator | None, final: float) -> None:
    if not math.isfinite(final):
        raise TrainingError(f"the training ended on a non-finite loss ({final!r}); the data or λ overflow the cost. "
                            "Nothing was written")
    params = [theta] + ([p.detach().numpy() for p in network.parameters()] if network is not None else [])
    if not all(np.all(np.isfinite(p)) for p in params):
        raise TrainingError("the training produced non-finite parameters; nothing was written")


def _metadata(dataset: Dataset, prepared: Dataset, options: TrainingOptions, stats: dict) -> dict:
    """Phase 7: what the model file records about its training."""
    return {
        "training": stats,
        "options": options.as_dict(),
        "dataset": {"fingerprint": dataset.fingerprint(), "source": dataset.source, "n_trajectories": len(dataset),
                    "sample_rate": dataset.sample_rate,
                    # the reader's warnings are the model's own (train_once)
                    "preprocessing": {k: v for k, v in prepared.preprocessing.items()
                                      if k not in ("notes", "warnings")}},
    }


def train(dataset: Dataset, *, basis: "Basis | str | Sequence[str] | None" = None,
          options: TrainingOptions | None = None, progress: ProgressCallback | None = None,
          map: Callable = map) -> FeedforwardFilter:
    """Train a feedforward filter on ``dataset``, making the choices the options leave to the data.

    ``region auto`` and ``lam auto`` are resolved first, and a filter with a
    network gets a recommendation on projection and a check that its network
    helps (``validation_folds``; J_P,∞ always projects, so only the check), all by
    holding out whole trajectories (:mod:`~pgnn_ffw_ros.core.selection`); then
    :func:`train_once` trains on all the data.  ``map`` runs the K-fold
    trainings of ``lam auto`` (a process pool's ``map`` uses every core).  The
    choices and their evidence are in ``metadata["selection"]`` and
    ``metadata["projection"]``.
    """
    from . import selection

    options = options or TrainingOptions()
    if basis is not None:
        options = options.replace(basis=Basis.parse(basis).names)
    spec = cost_spec(options.cost)
    prepared = preprocess(dataset, lowpass_hz=options.lowpass_hz, decimate=options.decimate,
                          derivative_order=options.derivative_order)
    plain = options.replace(lowpass_hz=None, decimate=1)  # the choices see the data as the filter does
    chosen: dict = {}
    if options.region == AUTO:
        region, chosen["region"] = selection.choose_region(prepared, plain)
        options, plain = options.replace(region=region), plain.replace(region=region)
    if options.lam == AUTO:
        lam, chosen["lam"] = selection.choose_lambda(prepared, plain, map=map)
        options, plain = options.replace(lam=lam), plain.replace(lam=lam)
    model = train_once(dataset, options=options, progress=progress)
    if chosen:
        model.metadata["selection"] = chosen
    if spec.uses_network and options.validation_folds > 0:
        sweep = chosen.get("lam")
        if sweep is not None:  # the K-fold models of the sweep already hold the answer
            i = sweep["grid"].index(sweep["chosen"])
            model.metadata["projection"] = selection.projection_from_fold_errors(
                [fold[i] for fold in sweep["fold_errors"]], [fold[i] for fold in sweep["fold_errors_projected"]],
                source="the lam auto folds at the chosen λ" if sweep["folds"] > 1 else
                f"the lam auto split in time at the chosen λ (trained on the first {selection.TIME_SPLIT:.0%})",
                model_only=sweep["fold_errors_model_only"])
        else:
            model.metadata["projection"] = selection.recommend_projection(prepared, plain)
        projection, projected = model.metadata["projection"], model.projects()
        if warning := selection.network_gain_warning(projection, projected=projected):
            if (options.drop_unhelpful_network and options.fixed_theta is None
                    and selection.network_drop_due(projection, projected=projected)):
                return _model_alone_instead(dataset, model, options, selection.network_gain_warning(
                    projection, projected=projected, dropped=True))
            model.metadata.setdefault("warnings", []).append(warning)
    return model


def _model_alone_instead(dataset: Dataset, model: FeedforwardFilter, options: TrainingOptions,
                         warning: str) -> FeedforwardFilter:
    """The physics model alone, fitted on ``dataset``, in place of ``model`` whose network does not help.

    The model file keeps what was dropped and why (``metadata["network_dropped"]``).
    """
    from . import selection

    alone = train_once(dataset, options=selection.model_alone_options(options))
    alone.metadata["network_dropped"] = {"cost": options.cost, "lam": model.lam,
                                         "ratio_rule": selection.NETWORK_DROP_RATIO,
                                         "evidence": model.metadata["projection"],
                                         "training": model.metadata["training"]}
    if "selection" in model.metadata:
        alone.metadata["selection"] = model.metadata["selection"]
    alone.metadata.setdefault("warnings", []).append(warning)
    return alone


def _noise_fitted_on(dataset: Dataset, prepared: Dataset, order: int) -> dict:
    """:func:`derivative_noise` of the data the model was fitted on.

    Low-passed data no longer carry white noise, so their own fourth difference
    would not see what the filter left: that is the raw data's noise through
    the filter.  ``lowpass auto`` already estimated the raw noise; only the
    share after its filter is new.  Decimated data are white again at their
    new rate.
    """
    lowpass = prepared.preprocessing.get("lowpass_hz")
    if lowpass is None or prepared.preprocessing.get("decimate", 1) != 1:
        return derivative_noise(prepared, order)
    auto = prepared.preprocessing.get("lowpass_auto")
    if auto is not None and auto["order"] == order:
        return {**auto, "share": share_after_lowpass(dataset, order, lowpass, auto["sigma"])}
    return derivative_noise(dataset, order, lowpass_hz=lowpass)


def _training_warnings(prepared: Dataset, data: StackedData, options: TrainingOptions, noise: dict,
                       theta_ls: np.ndarray) -> list[str]:
    """What about the training data can make θ wrong, one line each: noise, a moving start, a missing constant."""
    warnings = []
    if noise["share"] > NOISE_SHARE_WARNING:
        name = DERIVATIVE_NAMES[noise["order"]]
        fix = (f"low-pass it first, e.g. lowpass_hz {noise['suggested_lowpass_hz']:g}"
               if noise["suggested_lowpass_hz"] else "low-pass or decimate it first")
        warnings.append(
            f"{name} of the training data is about {noise['share']:.0%} noise (r's noise σ ≈ {noise['sigma']:.2g}"
            + (f", a quantised signal of step {noise['quantum']:.2g}" if noise["quantum"] else "")
            + f"): least squares underestimates {name}'s coefficient from so noisy a regressor; {fix}")
    moving = [message for tr in prepared.trajectories
              if (message := moving_start(discrete_derivatives(tr.r, prepared.sample_rate, options.derivative_order),
                                          name=f"trajectory {tr.trajectory_id!r}", min_share=START_SHARE_WARNING))]
    if moving:
        warnings.append(f"{len(moving)} of {len(prepared)} training trajectories do not start at rest, which can "
                        f"bias θ: {moving[0]}; cut each where the axis is still (recordings are cut so)")
    load = constant_load(data, options.basis_spec, theta_ls=theta_ls)
    names = ",".join(options.basis_spec.names)
    M, f = data.M.numpy(), data.target.numpy()
    loss = load["loss"] if load is not None else float(np.mean((f - M @ theta_ls) ** 2))
    # A model-only residual at round-off (a linear plant) is no load, whatever share a constant takes of it.
    loaded = math.sqrt(loss) > roundoff_rms(f)
    reference = np.concatenate([tr.r for tr in prepared.trajectories])  # stacked as data is
    gravity = (rotary_gravity_loss(data, reference)
               if loaded and reference.size == data.n_samples
               and not {"sin(r)", "cos(r)"} & set(options.basis_spec.names) else math.inf)
    gravity_basis = f"basis {names},sin(r),cos(r)"
    if load is not None and loaded and load["loss_with_constant"] < CONSTANT_LOAD_WARNING * loss:
        warning = (f"f has a constant part that the basis {names} cannot express, about {load['constant']:.3g} (a "
                   f"load such as gravity, or an offset of the effort): the model-only loss falls from "
                   f"{loss:.3g} to {load['loss_with_constant']:.3g} with it, and without it θ and the network "
                   f"take it up; add '1' to the basis (basis 1,{names})")
        # Only where it explains much more than the constant: on a linear axis sin(r) and cos(r) of a position
        # in metres would just be two more smooth functions to fit with.
        if gravity < CONSTANT_LOAD_WARNING * load["loss_with_constant"]:
            warning += (f". If r is the angle of a rotary joint, its gravity explains more: with sin(r) and cos(r) "
                        f"the loss falls to {gravity:.3g} ({gravity_basis})")
        warnings.append(warning)
    elif gravity < CONSTANT_LOAD_WARNING * loss:
        # A joint that swings about the angle it hangs at has no constant part of its gravity: r takes up most
        # of m g l sin(r + φ), biasing θ (the mass by 12-23% on simulated joints), and the rest is left.
        warnings.append(f"f has a part that varies with r which the basis {names} cannot express: with sin(r) and "
                        f"cos(r), a rotary joint's gravity m g l sin(r + φ) if r is its angle, the model-only loss "
                        f"falls from {loss:.3g} to {gravity:.3g}, and without them θ and the network take it up; "
                        f"for a rotary joint, add them ({gravity_basis})")
    return warnings


def train_once(dataset: Dataset, *, basis: "Basis | str | Sequence[str] | None" = None,
               options: TrainingOptions | None = None, progress: ProgressCallback | None = None,
               warm_start: FeedforwardFilter | None = None) -> FeedforwardFilter:
    """Train a feedforward filter on ``dataset`` with the options as they are (phases 1–7).

    ``region`` ``auto`` here is the data's box on every coordinate, and ``lam``
    must be a number; :func:`train` makes those choices from the data.

    Parameters
    ----------
    dataset : Dataset
    basis : Basis or names, keyword-only
        Overrides ``options.basis``.
    options : TrainingOptions, keyword-only
    progress : callable, keyword-only
        Called as ``progress(phase, iteration, loss)`` every ``log_every``
        iterations and at the end of each phase.
    warm_start : FeedforwardFilter, keyword-only
        Start θ and the network's weights from this filter (same architecture).

    Returns
    -------
    FeedforwardFilter
        With ``metadata["training"]`` holding the statistics and
        ``metadata["dataset"]`` the fingerprint.

    Raises
    ------
    DatasetError
        For data that fail Assumption 3 for the basis (or overflow).
    TrainingError
        When the training ends on a non-finite loss or parameters.
    """
    options = options or TrainingOptions()
    if basis is not None:
        options = options.replace(basis=Basis.parse(basis).names)
    if options.lam == AUTO:
        raise TrainingConfigError("train_once needs a number for lam; train() chooses it from the data", option="lam")
    started, cpu_started = time.perf_counter(), time.process_time()
    spec = cost_spec(options.cost)
    prepared = preprocess(dataset, lowpass_hz=options.lowpass_hz, decimate=options.decimate,
                          derivative_order=options.derivative_order)
    data = stack_dataset(prepared, options.basis_spec, options.input_names)

    def report(phase: str, it: int, loss: float) -> None:
        log.info("%s iteration %d: loss %.6e", phase, it, loss)
        if progress is not None:
            progress(phase, it, loss)

    theta_ls = least_squares_theta(data)
    network = None
    if not spec.uses_network:
        theta = theta_ls
        final = float(spec.loss(torch.from_numpy(theta), None, data, options.lam))
        stats = dict(iterations=0, lbfgs_iterations=0, adam_iterations=0, stop_reason="closed form")
    else:
        theta, network, final, stats = _train_network(spec, options, data, theta_ls, report, warm_start)
        if options.activation == "tanh":  # which kernel: their last bits differ (model.TANH_KERNEL)
            stats["tanh_kernel"] = model_module.TANH_KERNEL
    _check_finite(theta, network, final)
    if network is not None:  # after the check: a diverged training is a TrainingError, not a bad range
        network.fit_output_range(data.inputs)  # what the filter holds the network's output to, widened
    noise = _noise_fitted_on(dataset, prepared, options.derivative_order)
    stats = {"n_trajectories": len(prepared), "n_samples": data.n_samples, **stats, "final_loss": final,
             "seconds": time.perf_counter() - started,
             # the process's CPU time (all its threads): the cost of the training whatever else runs beside it
             "cpu_seconds": time.process_time() - cpu_started, "derivative_noise": noise}
    metadata = _metadata(dataset, prepared, options, stats)
    # What the reader saw in the data (a recording's lost messages), then what the fit shows.
    warnings = list(prepared.preprocessing.get("warnings", []))
    warnings += _training_warnings(prepared, data, options, noise, theta_ls)
    if warnings:
        metadata["warnings"] = warnings
    return FeedforwardFilter(basis=options.basis_spec, sample_rate=prepared.sample_rate, theta=theta, network=network,
                             cost=options.cost, lam=float(options.lam), metadata=metadata)
