"""Training a feedforward filter on a dataset (Section V's procedure).

The paper's recipe: 50 L-BFGS iterations, then Adam until convergence, in
float64; then (an addition, ``polish_iterations``) a short L-BFGS polish.  Convergence here is a stated rule: Adam stops when the relative
improvement of the best loss over the last ``window`` iterations falls below
``tolerance``, or after ``max_iterations``.

* ``model``: ``θ`` is the closed-form least-squares solution (no network).
* ``pinf``: Theorem 3 splits ``J_P,∞`` into a problem in ``θ`` alone, whose
  solution is the model-only least squares, and one in ``φ`` alone; so ``θ``
  is solved in closed form and only ``Q_φ`` is trained.
* ``ls`` and ``p``: ``θ`` (from the model-only fit, or from zero) and ``φ``
  (from the seed) are trained jointly on ``J_LS`` or ``J_P``; or, with
  ``fixed_theta``, ``θ`` is held and only ``φ`` is trained (the profile of
  :mod:`~pgnn_ffw_ros.core.identifiability`).

All trajectories are stacked into one batch, so every step is a handful of
vectorised tensor operations whatever the number of trajectories.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Callable, Sequence

import numpy as np
import torch

from .costs import StackedData, cost_ls, cost_model, cost_p, cost_pinf, outside_region_penalty
from .datasets import Dataset, preprocess, validate_for_basis
from .errors import TrainingConfigError
from .model import ACTIVATIONS, COSTS, Approximator, FeedforwardFilter, network_inputs
from .projection import ModelSpaceProjector
from .region import RegionSpec, sample_outside
from .signals import DEFAULT_BASIS, Basis

__all__ = ["TrainingOptions", "train", "stack_dataset", "solve_theta_and_output_layer", "THETA_INITS",
           "parse_fixed_theta", "check_options_for_basis"]

#: Starts of θ for the costs ``ls`` and ``p``, see :class:`TrainingOptions`.
THETA_INITS = ("least_squares", "zero")

log = logging.getLogger("pgnn_ffw_ros.training")

ProgressCallback = Callable[[str, int, float], None]


@dataclass(frozen=True)
class TrainingOptions:
    """Options of :func:`train`; every field is keyword-only.

    Parameters
    ----------
    cost : {"model", "ls", "p", "pinf"}
    lam : float
        ``λ ≥ 0`` of ``J_P`` (the paper: 0.01).
    hidden : tuple of int
        Hidden layer widths of ``C_φ`` (the paper: ``(5, 5)``).
    activation : {"tanh", "relu", "sigmoid"}
    seed : int
        Seeds the network initialisation.
    lbfgs_iterations : int
        L-BFGS iterations before Adam (the paper: 50).
    polish_iterations : int
        L-BFGS iterations after Adam (not in the paper; 0 turns it off).
    adam_lr : float
    max_iterations : int
        Upper bound on Adam iterations (2000: on the paper's dataset the
        tolerance rule alone runs to ~4000 for ~1% more loss reduction).
    tolerance, window : float, int
        Adam stops once ``(best[i−window] − best[i]) / best[i−window] < tolerance``.
    lowpass_hz, decimate : float or None, int
        Preprocessing of measured data, see :func:`~pgnn_ffw_ros.core.datasets.preprocess`.
    region : str or None
        Issue 4: where the nonlinearity may live, ``"auto"`` or
        ``"dr=-0.6:0.6,..."`` (see :mod:`~pgnn_ffw_ros.core.region`); the
        network is penalised outside it.  ``None`` (default) turns it off.
    outside_weight : float
        ``μ`` of the outside-region penalty.
    outside_samples : int
        Number of virtual samples, drawn once from ``seed``.
    outside_range : float
        Coordinates are sampled within this multiple of the data range.
    output_layer_solve : bool
        After the polish, set ``θ`` and the output layer to the exact
        minimiser of the cost for the trained hidden layers (a linear least
        squares, see :func:`solve_theta_and_output_layer`; not in the paper).
    theta_init : {"least_squares", "zero"}
        Where ``θ`` starts for ``ls`` and ``p``.  ``"least_squares"`` (default)
        starts at the model-only fit, the BLA, near which ``J_P``'s optimum
        lies.  ``"zero"`` starts at 0: Adam moves θ by about ``adam_lr`` per
        step, so a large coefficient (a stiff spring, or f in mN) is not
        reached within the budget and the network absorbs the rest (issue 4's
        hard case: at k_s = 100 N/m and without the output-layer step, θ₀
        ended 0.5–17% off over 5 seeds).
    fixed_theta : tuple of float or None
        For ``ls`` and ``p``: hold ``θ`` at this value and train only ``φ``
        (for a coefficient known from a datasheet, or to profile the cost
        along ``θ``, see :func:`~pgnn_ffw_ros.core.identifiability.theta_profile`).
        ``None`` (default) trains ``θ``.
    log_every : int
        Log progress every this many iterations.
    """

    cost: str = "p"
    lam: float = 0.01
    hidden: tuple[int, ...] = (5, 5)
    activation: str = "tanh"
    seed: int = 0
    lbfgs_iterations: int = 50
    polish_iterations: int = 50
    adam_lr: float = 1e-2
    max_iterations: int = 2000
    tolerance: float = 1e-2
    window: int = 500
    lowpass_hz: float | None = None
    decimate: int = 1
    region: str | None = None
    outside_weight: float = 1.0
    outside_samples: int = 4096
    outside_range: float = 3.0
    theta_init: str = "least_squares"
    output_layer_solve: bool = True
    fixed_theta: tuple[float, ...] | None = None
    log_every: int = 1000

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise TrainingConfigError(f"unknown cost {self.cost!r}; choose from {list(COSTS)}")
        if not (isinstance(self.lam, (int, float)) and math.isfinite(self.lam) and self.lam >= 0):
            raise TrainingConfigError(f"lam must be a finite number >= 0, got {self.lam!r}")
        hidden = tuple(int(h) for h in self.hidden)
        if not hidden or any(h < 1 for h in hidden):
            raise TrainingConfigError(f"hidden widths must be positive integers, got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)
        if self.activation not in ACTIVATIONS:
            raise TrainingConfigError(f"unknown activation {self.activation!r}; choose from {list(ACTIVATIONS)}")
        for name in ("lbfgs_iterations", "polish_iterations", "max_iterations", "window", "log_every", "decimate", "outside_samples"):
            v = getattr(self, name)
            if int(v) != v or v < (0 if name in ("lbfgs_iterations", "polish_iterations", "max_iterations") else 1):
                raise TrainingConfigError(f"{name} must be a {'non-negative' if name in ('lbfgs_iterations', 'polish_iterations', 'max_iterations') else 'positive'} integer, got {v!r}")
        for name in ("adam_lr", "tolerance", "outside_range"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise TrainingConfigError(f"{name} must be finite and > 0, got {v!r}")
        if not (isinstance(self.outside_weight, (int, float)) and math.isfinite(self.outside_weight)
                and self.outside_weight >= 0):
            raise TrainingConfigError(f"outside_weight must be finite and >= 0, got {self.outside_weight!r}")
        if not isinstance(self.output_layer_solve, bool):
            raise TrainingConfigError(f"output_layer_solve must be true or false, got {self.output_layer_solve!r}")
        if self.theta_init not in THETA_INITS:
            raise TrainingConfigError(f"unknown theta_init {self.theta_init!r}; choose from {list(THETA_INITS)}")
        if self.region is not None and self.cost not in ("ls", "p"):
            raise TrainingConfigError(f"a region combines with cost 'ls' or 'p', not {self.cost!r}")
        if self.fixed_theta is not None:
            if self.cost not in ("ls", "p"):
                raise TrainingConfigError(f"fixed_theta combines with cost 'ls' or 'p', not {self.cost!r}")
            try:
                if isinstance(self.fixed_theta, (str, bytes)):  # "105" would iterate into (1, 0, 5)
                    raise TypeError
                fixed = tuple(float(v) for v in self.fixed_theta)
            except (TypeError, ValueError):
                raise TrainingConfigError(f"fixed_theta must be a list of numbers, got {self.fixed_theta!r}") from None
            if not fixed or not all(math.isfinite(v) for v in fixed):
                raise TrainingConfigError(f"fixed_theta must be a non-empty list of finite numbers, got {self.fixed_theta!r}")
            object.__setattr__(self, "fixed_theta", fixed)
        if self.lowpass_hz is not None and not (math.isfinite(self.lowpass_hz) and self.lowpass_hz > 0):
            raise TrainingConfigError(f"lowpass_hz must be > 0, got {self.lowpass_hz!r}")

    def replace(self, **changes) -> "TrainingOptions":
        return replace(self, **changes)


def parse_fixed_theta(text: str) -> tuple[float, ...] | None:
    """``"0,1.03,5"`` → ``(0.0, 1.03, 5.0)``; ``""`` → ``None`` (θ is trained), as the CLI and the trainer node take it."""
    if not text.strip():
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise TrainingConfigError(f"fixed_theta {text!r} is not a comma-separated list of numbers") from None


def check_options_for_basis(options: TrainingOptions, basis: Basis) -> None:
    """The checks of ``options`` that need the basis.

    ``fixed_theta`` has one value per basis function, and ``region`` names only
    network inputs of the basis (:class:`~pgnn_ffw_ros.core.region.RegionSpec`).
    """
    if options.fixed_theta is not None and len(options.fixed_theta) != basis.size:
        raise TrainingConfigError(f"fixed_theta has {len(options.fixed_theta)} entries but the basis "
                                  f"{list(basis.names)} has {basis.size}")
    if options.region is not None:
        RegionSpec.parse(options.region, basis)


def stack_dataset(dataset: Dataset, basis: Basis) -> StackedData:
    """Validate the dataset for ``basis`` and stack it into one training batch."""
    Ms = validate_for_basis(dataset, basis)
    X = [network_inputs(tr.r, dataset.sample_rate, basis) for tr in dataset.trajectories]
    return StackedData(
        M=torch.from_numpy(np.concatenate(Ms)),
        inputs=torch.from_numpy(np.concatenate(X)),
        target=torch.from_numpy(np.concatenate([tr.f for tr in dataset.trajectories])),
        projector=ModelSpaceProjector(Ms),
    )


def _least_squares_theta(data: StackedData) -> np.ndarray:
    theta, *_ = np.linalg.lstsq(data.M.numpy(), data.target.numpy(), rcond=None)
    return theta


def solve_theta_and_output_layer(network: Approximator, theta: np.ndarray, data: StackedData, options: "TrainingOptions",
                                 virtual: torch.Tensor | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""The exact minimiser of the training cost over ``(θ, W_L)`` for fixed hidden layers.

    With ``C_φ = H w`` (``H``: the last hidden layer on the data, ``w = W_Lᵀ``;
    no output bias), every cost is a linear least-squares problem in
    ``(θ, w)``.  For ``J_LS`` and ``J_P`` (with the outside-region term of
    issue 4)

    .. math:: \min_{\theta, w}\; \lVert \hat f - M\theta - Hw \rVert^2
              + \lambda \textstyle\sum_j \lVert U_1(r_j)^\top H_j w \rVert^2
              + \mu \tfrac{N}{N_v} \lVert H_v w \rVert^2

    (``‖Π₁x‖ = ‖U₁ᵀx‖``; λ = 0 for ``J_LS``).  For ``J_P,∞``, θ stays at its
    closed form (Theorem 3) and ``w = argmin ‖f̂ − Mθ − Π₂ H w‖²``.  With
    ``options.fixed_theta`` θ is held too, and only ``w`` is solved.  Gradient
    methods reach this optimum only slowly where it is flat: on a linear plant
    the network output must go to exactly 0 (Corollary 1).
    """
    with torch.no_grad():
        H = network.last_hidden(data.inputs).T  # N × width
        width = H.shape[1]
        M, y = data.M.numpy(), data.target.numpy()
        if options.cost == "pinf":
            p2h = np.stack([data.projector.project_out_model_space(H[:, i]).numpy() for i in range(width)], axis=1)
            w = np.linalg.lstsq(p2h, y - M @ theta, rcond=None)[0]
            return theta, w
        # Columns: [M, H] when θ is solved, [H] alone when it is held (rhs f̂ − Mθ).
        solve_theta = options.fixed_theta is None
        n_theta = M.shape[1] if solve_theta else 0
        rows = [np.hstack([M, H.numpy()]) if solve_theta else H.numpy()]
        rhs = [y if solve_theta else y - M @ theta]
        if options.cost == "p" and options.lam > 0:
            coef = np.stack([data.projector.coefficients(H[:, i]).numpy().ravel() for i in range(width)], axis=1)
            rows.append(np.hstack([np.zeros((coef.shape[0], n_theta)), math.sqrt(options.lam) * coef]))
            rhs.append(np.zeros(coef.shape[0]))
        if virtual is not None:
            hv = network.last_hidden(virtual).T.numpy()
            scale = math.sqrt(options.outside_weight * data.n_samples / hv.shape[0])
            rows.append(np.hstack([np.zeros((hv.shape[0], n_theta)), scale * hv]))
            rhs.append(np.zeros(hv.shape[0]))
        sol = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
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


def train(dataset: Dataset, *, basis: "Basis | str | Sequence[str]" = DEFAULT_BASIS,
          options: TrainingOptions | None = None, progress: ProgressCallback | None = None) -> FeedforwardFilter:
    """Train a feedforward filter on ``dataset``.

    Parameters
    ----------
    dataset : Dataset
    basis : Basis or names, keyword-only
    options : TrainingOptions, keyword-only
    progress : callable, keyword-only
        Called as ``progress(phase, iteration, loss)`` every ``log_every``
        iterations and at the end of each phase.

    Returns
    -------
    FeedforwardFilter
        With ``metadata["training"]`` holding the statistics and
        ``metadata["dataset"]`` the fingerprint.
    """
    options = options or TrainingOptions()
    basis = Basis.parse(basis)
    check_options_for_basis(options, basis)
    started = time.perf_counter()
    raw_fingerprint = dataset.fingerprint()
    data_set = preprocess(dataset, lowpass_hz=options.lowpass_hz, decimate=options.decimate)
    data = stack_dataset(data_set, basis)
    fs = data_set.sample_rate

    def report(phase: str, it: int, loss: float) -> None:
        log.info("%s iteration %d: loss %.6e", phase, it, loss)
        if progress is not None:
            progress(phase, it, loss)

    stats: dict = {"n_trajectories": len(data_set), "n_samples": data.n_samples}
    theta_ls = _least_squares_theta(data)
    network = None
    if options.cost == "model":
        theta = theta_ls
        final = float(cost_model(torch.from_numpy(theta), data))
        stats.update(iterations=0, lbfgs_iterations=0, adam_iterations=0, stop_reason="closed form")
    else:
        torch.manual_seed(options.seed)
        network = Approximator(len(basis.network_inputs), options.hidden, options.activation)
        network.fit_normalisation(data.inputs.numpy())
        if options.cost == "pinf":
            # Theorem 3: θ* of J_P,∞ is the model-only least squares; φ is fit alone.
            theta_t = torch.from_numpy(theta_ls.copy())
            trainable = list(network.parameters())
        elif options.fixed_theta is not None:
            theta_t = torch.tensor(options.fixed_theta, dtype=torch.float64)
            trainable = list(network.parameters())
        else:
            theta_t = (torch.from_numpy(theta_ls.copy()) if options.theta_init == "least_squares"
                       else torch.zeros(basis.size, dtype=torch.float64)).requires_grad_(True)
            trainable = [theta_t, *network.parameters()]
        virtual = None
        if options.region is not None:
            spec = RegionSpec.parse(options.region, basis)
            virtual = torch.from_numpy(sample_outside(
                spec, data.inputs.numpy(), basis, n_samples=options.outside_samples,
                range_multiple=options.outside_range, seed=options.seed))
            stats["region"] = str(spec)

        def objective() -> torch.Tensor:
            out = network(data.inputs)
            if options.cost == "ls":
                loss = cost_ls(theta_t, out, data)
            elif options.cost == "p":
                loss = cost_p(theta_t, out, data, options.lam)
            else:
                loss = cost_pinf(theta_t, out, data)
            if virtual is not None:
                loss = loss + outside_region_penalty(network(virtual), options.outside_weight)
            return loss

        def run_lbfgs(iterations: int, phase: str) -> int:
            if iterations <= 0:
                return 0
            opt = torch.optim.LBFGS(trainable, max_iter=iterations, history_size=50,
                                    line_search_fn="strong_wolfe", tolerance_grad=0.0, tolerance_change=0.0)

            def closure():
                opt.zero_grad()
                loss = objective()
                loss.backward()
                return loss

            opt.step(closure)
            done = int(opt.state[trainable[0]].get("n_iter", iterations))
            report(phase, done, float(objective().detach()))
            return done

        lbfgs_done = run_lbfgs(options.lbfgs_iterations, "lbfgs")

        adam = torch.optim.Adam(trainable, lr=options.adam_lr)
        stopper = _Stopper(options.tolerance, options.window)
        best_loss = math.inf
        best_state = [p.detach().clone() for p in trainable]
        stop_reason = "max_iterations"
        it = 0
        for it in range(1, options.max_iterations + 1):
            adam.zero_grad()
            loss = objective()
            value = float(loss.detach())
            if not math.isfinite(value):
                stop_reason = "non-finite loss"
                break
            if value < best_loss:
                best_loss = value
                best_state = [p.detach().clone() for p in trainable]
            if stopper.update(value):
                stop_reason = "converged"
                break
            loss.backward()
            adam.step()
            if it % options.log_every == 0:
                report("adam", it, value)
        with torch.no_grad():
            for p, b in zip(trainable, best_state):
                p.copy_(b)
        report("adam", it, best_loss)
        # Adam settles to within its step size of the optimum; a short
        # quasi-Newton polish removes most of that noise floor.
        polish_done = run_lbfgs(options.polish_iterations, "polish")
        final = float(objective().detach())
        if not math.isfinite(final) or final > best_loss:
            with torch.no_grad():
                for p, b in zip(trainable, best_state):
                    p.copy_(b)
            final = float(objective().detach())
        if options.output_layer_solve:
            # The flat directions the iterations leave (on a linear plant, the
            # last 1e-5 of θ) are solved exactly for the trained hidden layers.
            saved = [p.detach().clone() for p in trainable]
            theta_new, w = solve_theta_and_output_layer(network, theta_t.detach().numpy(), data, options, virtual)
            with torch.no_grad():
                theta_t.copy_(torch.from_numpy(theta_new))
                network.output_layer.weight.copy_(torch.from_numpy(w).unsqueeze(0))
            solved = float(objective().detach())
            if solved <= final:
                final = solved
            else:  # round-off only: keep the better point
                with torch.no_grad():
                    for p, b in zip(trainable, saved):
                        p.copy_(b)
            report("output-layer solve", 1, final)
        theta = theta_t.detach().numpy().copy()
        stats.update(iterations=lbfgs_done + it + polish_done, lbfgs_iterations=lbfgs_done, adam_iterations=it,
                     polish_iterations=polish_done, stop_reason=stop_reason)
        network.requires_grad_(False)

    stats["final_loss"] = final
    stats["seconds"] = time.perf_counter() - started
    meta = {
        "training": stats,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(options).items()},
        "dataset": {"fingerprint": raw_fingerprint, "source": dataset.source,
                    "n_trajectories": len(dataset), "sample_rate": dataset.sample_rate},
    }
    return FeedforwardFilter(basis=basis, sample_rate=fs, theta=theta, network=network,
                             cost=options.cost, lam=float(options.lam), metadata=meta)
