# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The training options, declared once: the command line, ``trainer_node`` and the model file use these fields."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from .costs import COST_NAMES, cost_spec
from .errors import TrainingConfigError
from .network_options import ACTIVATION_NAMES, MAX_HIDDEN_LAYERS, MAX_LAYER_WIDTH
from .options import AUTO, option, validate_fields
from .region import RegionSpec
from .signals import BASIS_NAMES, DEFAULT_BASIS, DERIVATIVE_NAMES, Basis, derivative_order

__all__ = ["TrainingOptions", "THETA_INITS", "MAX_SEED", "START_SCREEN_ITERATIONS", "MAX_STARTS"]

#: Starts of θ for the costs ``ls`` and ``p``, see :class:`TrainingOptions`.
THETA_INITS = ("least_squares", "zero")
#: Seeds are non-negative 63-bit integers (numpy's and torch's generators both take them).
MAX_SEED = 2**63 - 1
#: L-BFGS iterations each of ``starts`` initial networks runs before the one of lowest loss goes on.  On the
#: data mostly inside X with the outside-region penalty, the one seed of 8 that ended in a local minimum (at
#: 59 times the others' loss, however long it ran) was at 7 times their largest loss after 50 iterations.
START_SCREEN_ITERATIONS = 50
#: At most this many ``starts``.
MAX_STARTS = 16


@dataclass(frozen=True)
class TrainingOptions:
    """Options of :func:`~pgnn_ffw_ros.core.training.train`; every field is keyword-only.

    Each field is an option of ``pgnn-ffw train`` (``--field-name``) and a
    parameter of ``trainer_node`` (``field_name``); :mod:`~pgnn_ffw_ros.core.options`
    says how.  Notes on the less obvious ones:

    * ``max_iterations`` bounds Adam: on the paper's dataset the tolerance rule
      alone runs to ~4000 iterations for ~1% more loss reduction.
    * ``theta_init``: ``least_squares`` (default) starts θ at the model-only fit,
      the BLA, near which ``J_P``'s optimum lies.  From ``zero``, Adam moves θ
      by about ``adam_lr`` per step, so a large coefficient (a stiff spring, a
      force in mN) is not reached within the budget and the network absorbs the
      rest.
    * ``output_layer_solve``: after the iterations, set θ and the output layer
      to the exact minimiser of the cost for the trained hidden layers (a
      linear least squares; not in the paper).
    * ``starts``: the cost of a network has local minima, and which one a
      seed reaches can turn on the last bit of a vectorised kernel (another
      CPU).  With the outside-region penalty, 1 seed in 8 of the study's data
      mostly inside X ended at 59 times the others' loss; ``auto`` tries 2
      initial networks there, for 12% more iterations.  The first start is
      the seed's own network, and the one that goes on continues its own
      L-BFGS run: when the first wins, the result is that of one start, to
      the bit.  A warm start is one start.
    * ``fixed_theta`` holds θ and trains only the network: for a coefficient
      known from a datasheet, or to profile the cost along θ
      (:func:`~pgnn_ffw_ros.core.identifiability.theta_profile`).
    """

    basis: tuple[str, ...] = option(DEFAULT_BASIS, "the basis functions of the physics model M_θ, in the order of θ",
                                    "names", choices=lambda: tuple(BASIS_NAMES))
    cost: str = option("p", "the parametrisation and its cost: model (M_θ alone), ls (J_LS), p (J_P), pinf (J_P,∞)",
                       "choice", choices=lambda: COST_NAMES)
    lam: float | str = option(0.01, "λ of J_P (the paper: 0.01); auto: K-fold validation over trajectories "
                              "(one trajectory: a split in time)", "float", low=0.0, auto=True)
    hidden: tuple[int, ...] = option((5, 5), "hidden layer widths of C_φ (the paper: 5,5)", "ints", low=1,
                                     high=MAX_LAYER_WIDTH, max_items=MAX_HIDDEN_LAYERS)
    activation: str = option("tanh", "the activation σ of C_φ", "choice", choices=ACTIVATION_NAMES)
    network_inputs: tuple[str, ...] | None = option(
        None, "the signals C_φ sees, among r, dr, d2r, d3r, d4r (default: every derivative the basis uses; dr "
              "alone where the nonlinearity is friction, above all on a noisy recording: see the README)",
        "names", choices=DERIVATIVE_NAMES, off="")
    seed: int = option(0, "seeds the network's initial weights and the virtual samples", "int", low=0, high=MAX_SEED)
    lbfgs_iterations: int = option(400, "L-BFGS iterations before Adam (the paper: 50)", "int", low=0, high=10**7)
    lbfgs_tolerance: float = option(0.0, "L-BFGS stops early when the loss improves by less than this fraction "
                                         "over lbfgs_window iterations; 0: never (see the README)", "float",
                                    low=0.0)
    lbfgs_window: int = option(25, "iterations over which lbfgs_tolerance is measured", "int", low=1, high=10**7)
    starts: int | str = option(AUTO, "initial networks tried: each runs the first "
                                     f"{START_SCREEN_ITERATIONS} L-BFGS iterations and the lowest loss goes on; "
                                     "auto: 2 with a region, 1 without", "int", low=1, high=MAX_STARTS, auto=True)
    variable_projection: bool = option(True, "L-BFGS moves only the hidden layers, with θ and the output layer "
                                             "solved exactly at every evaluation (the paper: false)", "bool")
    polish_iterations: int = option(0, "L-BFGS iterations after Adam (not in the paper)", "int", low=0, high=10**7)
    adam_lr: float = option(1e-2, "Adam's learning rate", "float", low=0.0, low_open=True)
    max_iterations: int = option(0, "upper bound on Adam iterations, 0: no Adam phase (the paper runs Adam until "
                                    "convergence: 2000 with the tolerance rule)", "int", low=0, high=10**7)
    tolerance: float = option(1e-2, "Adam stops when the best loss improves by less than this fraction over "
                                    "window iterations", "float", low=0.0, low_open=True)
    window: int = option(500, "iterations over which tolerance is measured", "int", low=1, high=10**7)
    lowpass_hz: float | str | None = option(AUTO, "cut-off [Hz] of a zero-phase Butterworth low-pass on r and f "
                                                  "before differentiation; auto: only where the highest derivative "
                                                  "of r that the model or network uses is more than 5% noise (a "
                                                  "quantised encoder), at the cut-off where the noise left is 0.1% "
                                                  "of its signal",
                                            "float", low=0.0, low_open=True, off=0.0, auto=True)
    decimate: int = option(1, "keep every K-th sample, after a zero-phase anti-aliasing filter", "int", low=1,
                           high=10**6)
    region: str | None = option(None, "where the nonlinearity may live: auto or SIGNAL=LO:HI[,...]; the network is "
                                      "penalised outside it (cost ls or p)", "text", off="")
    outside_weight: float = option(1.0, "μ of the outside-region penalty", "float", low=0.0)
    outside_samples: int = option(4096, "virtual samples outside the region, drawn once from seed", "int", low=1,
                                  high=10**7)
    outside_range: float = option(3.0, "virtual samples lie within this multiple of the data's range", "float",
                                  low=0.0, low_open=True)
    theta_init: str = option("least_squares", "where θ starts for ls and p", "choice", choices=THETA_INITS)
    output_layer_solve: bool = option(True, "solve θ and the output layer in closed form after the iterations",
                                      "bool")
    fixed_theta: tuple[float, ...] | None = option(
        None, "hold θ at these values, one per basis function, and train only the network (cost ls or p)", "floats",
        off="")
    validation_folds: int = option(2, "folds of held-out trajectories that decide whether inference projects the "
                                      "network output (project_network_output auto) and check that the network "
                                      "helps; one trajectory is split in time instead; 0: neither", "int",
                                   low=0, high=100)
    drop_unhelpful_network: bool = option(True, "where the validation folds show the network at "
                                                "selection.NETWORK_DROP_RATIO times the held-out error of the "
                                                "physics model alone or more, the filter is the model alone, with "
                                                "a warning; false: keep the network and only warn", "bool")
    log_every: int = option(1000, "log progress every this many iterations", "int", low=1, high=10**9)

    def __post_init__(self) -> None:
        validate_fields(self, TrainingConfigError)
        basis = Basis.parse(self.basis)
        object.__setattr__(self, "basis", basis.names)
        spec = cost_spec(self.cost)
        for name in ("region", "fixed_theta"):
            if getattr(self, name) is not None and name not in spec.allows:
                raise TrainingConfigError(f"{name} combines with cost {_costs_allowing(name)}, not {self.cost!r}",
                                          option=name)
        if self.lam == AUTO and "lam" not in spec.allows:
            raise TrainingConfigError(f"lam auto needs cost 'p', not {self.cost!r}", option="lam")
        if self.fixed_theta is not None and len(self.fixed_theta) != basis.size:
            raise TrainingConfigError(f"fixed_theta has {len(self.fixed_theta)} entries but the basis "
                                      f"{list(basis.names)} has {basis.size}", option="fixed_theta")
        inputs = self.input_names
        if len(set(inputs)) != len(inputs):
            raise TrainingConfigError(f"network_inputs repeat a signal: {list(inputs)}", option="network_inputs")
        lacking = [n for n in inputs if n not in basis.network_inputs]
        if lacking:
            raise TrainingConfigError(f"network_inputs {lacking} are not signals of the basis {list(basis.names)}, "
                                      f"which has {list(basis.network_inputs)}", option="network_inputs")
        if self.region is not None:
            RegionSpec.parse(self.region, inputs)

    @property
    def basis_spec(self) -> Basis:
        """The basis as a :class:`~pgnn_ffw_ros.core.signals.Basis`."""
        return Basis(self.basis)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The network's input signals: ``network_inputs``, or every derivative the basis uses."""
        return self.network_inputs or self.basis_spec.network_inputs

    @property
    def resolved_starts(self) -> int:
        """``starts``, with ``auto`` resolved: 2 where the outside-region penalty is on, 1 elsewhere."""
        if self.starts != AUTO:
            return int(self.starts)
        return 2 if self.region is not None and self.region != AUTO else 1

    @property
    def derivative_order(self) -> int:
        """The highest derivative of ``r`` that the model or the network uses (what noise hurts most)."""
        uses_network = cost_spec(self.cost).uses_network
        return max([self.basis_spec.max_order, *(derivative_order(n) for n in self.input_names if uses_network)])

    def replace(self, **changes) -> "TrainingOptions":
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The options as JSON-ready values (tuples as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _costs_allowing(name: str) -> str:
    from .costs import COSTS

    return " or ".join(repr(c) for c, s in COSTS.items() if name in s.allows)
