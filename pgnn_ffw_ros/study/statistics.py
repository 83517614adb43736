# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Summaries over seeds: θ, its deviations, and the reference errors of each method."""

from __future__ import annotations

import math

import numpy as np

from ..core.plant import StribeckPlant
from .definitions import DEFAULT_CANDIDATES, DEFAULT_DATASETS, FAMILIES, METHODS, PROJECTION_METHODS

__all__ = ["with_model_for_every_seed", "summary", "projection_summary", "defaults_summary", "DEFAULT_SETTINGS",
           "TOLERANCE"]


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


def projection_summary(runs: list[dict]) -> dict:
    """Per family and cost: the mean relative error on the family's test reference, projected, not, and auto."""
    out = {}
    for family in FAMILIES:
        out[family] = {}
        for method in PROJECTION_METHODS:
            evs = [r["eval"]["similar"] for r in runs if r["dataset"] == family and r["key"] == method.key]
            if not evs:
                continue
            out[family][method.key] = {
                "label": method.label, "seeds": len(evs),
                "unprojected": float(np.mean([e["relative"] for e in evs])),
                "projected": float(np.mean([e["relative_projected"] for e in evs])),
                "auto": float(np.mean([e["relative_auto"] for e in evs])),
                "auto_projects": float(np.mean([e["projects_auto"] for e in evs]))}
    return out


#: The candidate defaults as (training candidate, projection at inference, label).
DEFAULT_SETTINGS = (("current", "true", "before: inputs all, no region, λ 0.01, always projected"),
                    ("current", "auto", "projection auto (the rest as before)"),
                    ("no_r", "auto", "projection auto, network inputs without r"),
                    ("region_auto", "auto", "projection auto, region auto"),
                    ("lam_auto", "auto", "projection auto, λ auto"))
#: A candidate may be at most this much worse than the old defaults on any measure.
TOLERANCE = 0.10


def _measures(run: dict, projection: str, stiffness: float) -> dict:
    pick = "relative_projected" if projection == "true" else "relative_auto"
    if run["dataset"] == "emps":
        return {"held-out error": run["eval"]["held_out"][pick]}
    out = {f"{ref} error": run["eval"][ref][pick] for ref in ("similar", "dissimilar")}
    if run["dataset"] == "inside":
        a = StribeckPlant(stiffness=stiffness).linear_coefficients
        out["‖θ − a‖/‖a‖"] = _relative(np.array(run["theta"]), a)
    return out


def _cell(rs: list[dict], projection: str, stiffness: float) -> dict:
    """A setting's mean measures over seeds on one dataset, or why it did not train."""
    if not rs:
        return {}
    failed = [r["error"] for r in rs if "error" in r]
    if failed:
        return {"failed": failed[0]}
    names = _measures(rs[0], projection, stiffness)
    cell = {m: float(np.mean([_measures(r, projection, stiffness)[m] for r in rs])) for m in names}
    if rs[0]["lam"] == "auto":
        cell["λ chosen"] = sorted({r["lam_chosen"] for r in rs})
    return cell


def _verdict(cells: dict, old: dict) -> dict:
    ratios, worst, better = {}, 0.0, False
    for name, cell in cells.items():
        if "failed" in cell:
            worst = math.inf
            continue
        for m, v in cell.items():
            if isinstance(v, float) and old.get(name, {}).get(m, 0.0) > 0:
                ratios[f"{name}: {m}"] = ratio = v / old[name][m]
                worst, better = max(worst, ratio), better or ratio < 1.0
    return {"ratios": ratios, "worst_ratio": worst, "some_better": better,
            "qualifies": bool(worst <= 1 + TOLERANCE and better)}


def defaults_summary(runs: list[dict]) -> dict:
    """Every setting's mean measures on every dataset, their ratio to the old defaults, and the verdict.

    A setting qualifies when no measure is worse than the old defaults' by
    more than :data:`TOLERANCE` and some measure is better; a setting that
    cannot train on some dataset (a choice its data cannot support) does not.
    """
    table: dict = {}
    for dataset, ks in DEFAULT_DATASETS:
        name = dataset if ks == 0.0 else f"{dataset}, k_s = {ks:g}"
        for key, projection, label in DEFAULT_SETTINGS:
            rs = [r for r in runs if r["key"] == key and r["dataset"] == dataset and r["stiffness"] == ks]
            table.setdefault(label, {})[name] = _cell(rs, projection, ks)
    old = table[DEFAULT_SETTINGS[0][2]]
    verdicts = {label: _verdict(table[label], old) for _, _, label in DEFAULT_SETTINGS[1:]}
    return {"table": table, "verdicts": verdicts, "candidates": [m.key for m in DEFAULT_CANDIDATES]}
