# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Summaries over seeds: θ, its deviations, and the reference errors of each method."""

from __future__ import annotations

import numpy as np

from ..core.plant import StribeckPlant
from .definitions import METHODS

__all__ = ["with_model_for_every_seed", "summary"]


def with_model_for_every_seed(runs: list[dict], seeds: int) -> tuple[list[dict], np.ndarray]:
    """The model-only fit has no seed: its one run stands for every seed.  Also returns its θ."""
    model = next(r for r in runs if r["key"] == "model")
    return runs + [dict(model, seed=s) for s in range(1, seeds)], np.array(model["theta"])


def _relative(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


def summary(results: list[dict], theta_model: np.ndarray, methods=METHODS, stiffness: float = 0.0) -> dict:
    out = {}
    true_a = StribeckPlant(stiffness=stiffness).linear_coefficients
    for method in methods:
        key, lam, label = method.key, method.lam, method.label
        rs = [r for r in results if r["key"] == key]
        thetas = np.array([r["theta"] for r in rs])
        entry = {"label": label, "lam": lam, "seeds": [r["seed"] for r in rs],
                 "theta_seed0": rs[0]["theta"], "theta_mean": thetas.mean(0).tolist(),
                 "theta_std": thetas.std(0).tolist(),
                 "theta_rel_dev_from_model": [_relative(t, theta_model) for t in thetas],
                 "theta_rel_dev_from_true": [_relative(t, true_a) for t in thetas],
                 # per coefficient: |θ_i − a_i| / |a_i| (absolute where a_i = 0)
                 "theta_coef_error": [(np.abs(t - true_a) / np.where(true_a == 0, 1.0, np.abs(true_a))).tolist()
                                      for t in thetas],
                 "seconds_mean": float(np.mean([r["seconds"] for r in rs])),
                 "iterations": [r["iterations"] for r in rs]}
        for ref in ("similar", "dissimilar"):
            errs = np.array([r["eval"][ref]["relative"] for r in rs])
            fcs = np.array([r["eval"][ref]["fc_ratio"] for r in rs])
            entry[ref] = {"relative_error_mean": float(errs.mean()), "relative_error_std": float(errs.std()),
                          "relative_error_min": float(errs.min()), "relative_error_max": float(errs.max()),
                          "fc_ratio_mean": float(fcs.mean()), "fc_ratio_std": float(fcs.std())}
        out[key] = entry
    return out
