# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What the study compares: its methods, its scenarios and its grids."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from ..core.plant import StribeckPlant
from ..core.training_options import TrainingOptions
from ..scenario import DISSIMILAR, INSIDE_X_RANGES, SIMILAR, MoveBounds, paper_dataset, reference
from .families import FAMILIES, family_dataset, family_test_reference

__all__ = ["Method", "PAPER_SCHEDULE", "METHODS", "INSIDE_METHODS", "HARD_METHODS", "SPRINGS", "LAMBDA_GRID",
           "FIGURE_METHODS",
           "PROFILE_OFFSETS", "PROFILE_COSTS", "REGION", "PAPER_MAX_ITERATIONS", "StudyScenario", "PAPER_SCENARIO",
           "PROJECTION_METHODS", "DEFAULT_CANDIDATES", "DEFAULT_DATASETS", "FAMILIES", "PAPER_INPUTS"]

#: The region of the outside-region method: the friction lives at low speed.
REGION = "dr=-0.6:0.6"
#: "Adam until convergence" (the paper's words) left to the tolerance rule: on
#: this dataset J_LS converges at 6000-15000 iterations.
PAPER_MAX_ITERATIONS = 20000


#: The training of Section V before this package's additions: 50 L-BFGS iterations of every parameter, then
#: Adam (2000, under the tolerance rule), a polish, and no variable projection.
PAPER_SCHEDULE = (("lbfgs_iterations", 50), ("variable_projection", False), ("max_iterations", 2000),
                  ("polish_iterations", 50))


#: The paper's network inputs, r̃ = [r, r⁽¹⁾, r⁽²⁾]: the reproduced study keeps them whatever the default.
PAPER_INPUTS = (("network_inputs", ("r", "dr", "d2r")),)


class Method(NamedTuple):
    """One column of the study: a label and the training options that differ from the defaults."""

    key: str
    cost: str
    lam: "float | str"
    label: str
    region: str | None = None
    overrides: tuple = ()

    def options(self, *, seed: int, quick: bool = False) -> TrainingOptions:
        """The training options of this method for one seed (``quick``: fewer iterations, a smoke run)."""
        options = TrainingOptions(cost=self.cost, lam=self.lam, seed=seed, region=self.region,
                                  validation_folds=0).replace(**dict(self.overrides))
        if quick:
            options = options.replace(lbfgs_iterations=min(options.lbfgs_iterations, 60),
                                      max_iterations=min(options.max_iterations, 200))
        return options


METHODS = [
    Method("model", "model", 0.0, "M_θ, J_LS"),
    Method("ls", "ls", 0.0, "F, J_LS", overrides=PAPER_INPUTS),
    # J_LS exactly as Section V states it: θ from 0, 50 L-BFGS iterations, then Adam until convergence
    # (no polish, no closed-form step): does the library's procedure hide the paper's non-uniqueness?
    Method("ls_paper", "ls", 0.0, "F, J_LS, the paper's procedure", overrides=PAPER_INPUTS + PAPER_SCHEDULE + (
        ("theta_init", "zero"), ("output_layer_solve", False), ("polish_iterations", 0),
        ("max_iterations", PAPER_MAX_ITERATIONS))),
    Method("p", "p", 0.01, "F, J_P (λ=0.01)", overrides=PAPER_INPUTS),
    Method("pinf", "pinf", 0.0, "F, J_P,∞", overrides=PAPER_INPUTS),
    Method("region", "p", 0.01, f"F, J_P + region {REGION}", REGION, overrides=PAPER_INPUTS),
]
#: The methods compared on the data mostly inside X.
INSIDE_METHODS = [m for m in METHODS if m.key in ("model", "ls", "p", "region")]
#: The hard case: springs to ground [N/m], and the methods compared: the ``auto``
#: region beside the ``dr`` region, and J_P trained the plain way (θ from 0, no
#: closed-form step), which loses stiff springs.
SPRINGS = (10.0, 100.0, 1000.0)
HARD_METHODS = [m for m in METHODS if m.key in ("model", "p", "region")] + [
    Method("auto", "p", 0.01, "F, J_P + region auto", "auto", overrides=PAPER_INPUTS),
    Method("p0", "p", 0.01, "F, J_P, θ from 0, iterations only", overrides=PAPER_INPUTS + PAPER_SCHEDULE + (
        ("theta_init", "zero"), ("output_layer_solve", False)))]
LAMBDA_GRID = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
#: The columns of Fig. 4 (the paper-procedure J_LS looks like J_LS from 0).
FIGURE_METHODS = [m for m in METHODS if m.key != "ls_paper"]
#: Offsets δ of the θ profile, as fractions of ‖θ_model‖, and the costs profiled.
PROFILE_OFFSETS = (-0.2, -0.1, 0.1, 0.2)
PROFILE_COSTS = (("ls", 0.0, "J_LS"), ("p", 0.01, "J_P (λ=0.01)"))

_RECOMMEND = (("validation_folds", 2),)  # the training's own held-out projection recommendation, as by default
#: Projection at inference across reference families: each cost trained with the defaults on each family.
PROJECTION_METHODS = [
    Method("model", "model", 0.0, "M_θ"),
    Method("p", "p", 0.01, "J_P (λ=0.01)", overrides=_RECOMMEND),
    Method("ls", "ls", 0.0, "J_LS", overrides=_RECOMMEND),
    Method("pinf", "pinf", 0.0, "J_P,∞ (always projected)"),
]
#: Candidate defaults of J_P, each trained with the projection recommendation.
DEFAULT_CANDIDATES = [
    Method("current", "p", 0.01, "inputs all, no region, λ = 0.01", overrides=_RECOMMEND + PAPER_INPUTS),
    Method("no_r", "p", 0.01, "network inputs without r", overrides=_RECOMMEND + (("network_inputs", ("dr", "d2r")),)),
    Method("region_auto", "p", 0.01, "region auto", "auto", overrides=_RECOMMEND + PAPER_INPUTS),
    Method("lam_auto", "p", "auto", "λ auto", overrides=_RECOMMEND + PAPER_INPUTS),
]
#: The data the defaults are judged on: (dataset, spring k_s).  ``cogging``: the paper's references on a plant
#: with a position-dependent force, which a network that does not see r cannot learn.
DEFAULT_DATASETS = (("paper", 0.0), ("inside", 0.0), ("inside", 10.0), ("inside", 100.0), ("inside", 1000.0),
                    ("cogging", 0.0), ("emps", 0.0))
#: The cogging force of the ``cogging`` dataset, A sin(2π y / P): comparable to the friction, over 0.2 m.
COGGING = (("cogging_amplitude", 0.5), ("cogging_period", 0.2))


@dataclass(frozen=True)
class StudyScenario:
    """The data of the study: how many references, at what rate, and the two test references."""

    n_references: int = 9
    sample_rate: float = 1000.0
    similar: MoveBounds = SIMILAR
    dissimilar: MoveBounds = DISSIMILAR
    inside_ranges: dict = field(default_factory=lambda: dict(INSIDE_X_RANGES))

    def dataset(self, dataset: str = "paper", *, stiffness: float = 0.0, linear: bool = False):
        """The training data of one study dataset.

        ``paper`` (the scenario's ranges), ``cogging`` (the same on a plant with
        :data:`COGGING`), ``inside`` (mostly inside X), a family of :data:`FAMILIES`
        (from the plant), or ``emps`` (the first 80% of the real record).
        """
        if dataset == "emps":
            from ..emps import emps_dataset, first_part

            return first_part(emps_dataset())
        plant = self.plant(dataset, stiffness=stiffness, linear=linear)
        if dataset in FAMILIES:
            return family_dataset(dataset, plant, n=self.n_references, sample_rate=self.sample_rate)
        ranges = self.inside_ranges if dataset == "inside" else None
        return paper_dataset(plant=plant, n=self.n_references, sample_rate=self.sample_rate, ranges=ranges)

    @staticmethod
    def options_for(dataset: str, options: TrainingOptions) -> TrainingOptions:
        """The options for ``dataset``: the EMPS record has its own basis and filter."""
        if dataset != "emps":
            return options
        from ..emps import EMPS_BASIS, EMPS_LOWPASS_HZ

        return options.replace(basis=EMPS_BASIS, lowpass_hz=EMPS_LOWPASS_HZ)

    @staticmethod
    def plant(dataset: str = "paper", *, stiffness: float = 0.0, linear: bool = False) -> StribeckPlant:
        """The plant behind ``dataset``: the paper's, with a spring, linear, or with a cogging force."""
        extra = dict(COGGING) if dataset == "cogging" else {}
        return StribeckPlant(stiffness=stiffness, stribeck_damping=1.0 if linear else 20.0, **extra)

    def references(self, plant: StribeckPlant, dataset: str = "paper") -> dict:
        """``{name: (t, r, f̂)}`` of the similar and dissimilar reference (a family's: its test reference)."""
        if dataset in FAMILIES:
            return {"similar": family_test_reference(dataset, plant, sample_rate=self.sample_rate)}
        out = {}
        for name, bounds in (("similar", self.similar), ("dissimilar", self.dissimilar)):
            t, r = reference(bounds, self.sample_rate)
            out[name] = (t, r, plant.inverse(r, self.sample_rate))
        return out


#: The paper's scenario (Section V as stated in scenario.py).
PAPER_SCENARIO = StudyScenario()
