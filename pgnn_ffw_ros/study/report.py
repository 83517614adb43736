# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The study's Markdown tables."""

from __future__ import annotations

import numpy as np

from .definitions import PROFILE_COSTS

__all__ = ["main_markdown", "profile_markdown", "inside_markdown", "hard_markdown"]


def profile_markdown(profiles: list) -> str:
    offsets = profiles[0].offsets
    lines = ["### How sharply each cost determines θ: its profile (seed 0)", "",
             "θ is held at θ_model + δ‖θ_model‖e_i and only the network is trained. Each cell is the cost "
             "reached there divided by the cost reached at θ_model; in brackets for J_P, its closed-form "
             "floor λ/(1+λ)·mean‖Π₁(f̂ − Mθ)‖² on the same scale, which no network can go below.", "",
             "| cost | coefficient | " + " | ".join(f"δ = {d:+.0%}" for d in offsets) + " |",
             "|---|---|" + "---|" * len(offsets)]
    for prof, (_, _, label) in zip(profiles, PROFILE_COSTS):
        for i, name in enumerate(prof.basis_names):
            cells = []
            for k in range(len(offsets)):
                cell = f"{prof.rise[i, k]:.3g}×"
                if prof.lam > 0:
                    cell += f" ({prof.floors[i, k] / prof.center_loss:.3g}×)"
                cells.append(cell)
            lines.append(f"| {label} | {name} | " + " | ".join(cells) + " |")
    lines += ["", "Cost reached at θ_model: " + "; ".join(
        f"{label} {p.center_loss:.3e}" + (f" (floor {p.center_floor:.3e})" if p.lam > 0 else "")
        for p, (_, _, label) in zip(profiles, PROFILE_COSTS)) + "."]
    return "\n".join(lines) + "\n"


def inside_markdown(summary: dict, n_seeds: int) -> str:
    fmt = lambda v: "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # noqa: E731
    lines = [f"### The outside-region penalty: data mostly inside X = {{|dr| < 0.6}} ({n_seeds} seeds; mean ± std)", "",
             "| method | θ* (seed 0) | ‖θ−a‖/‖a‖ (mean, max) | rel. error, similar | rel. error, dissimilar "
             "| seconds |",
             "|---|---|---|---|---|---|"]
    for e in summary.values():
        dev = e["theta_rel_dev_from_true"]
        s, d = e["similar"], e["dissimilar"]
        lines.append(f"| {e['label']} | {fmt(e['theta_seed0'])} | {np.mean(dev):.2%}, {max(dev):.2%} | "
                     f"{s['relative_error_mean']:.2e} ± {s['relative_error_std']:.1e} | "
                     f"{d['relative_error_mean']:.2e} ± {d['relative_error_std']:.1e} | {e['seconds_mean']:.1f} |")
    lines += ["", "True linear coefficients a = [0, 1, 5]; the model-only θ is the (biased) BLA over these data."]
    return "\n".join(lines) + "\n"


def main_markdown(summary: dict, sweep: list[dict], n_seeds: int) -> str:
    fmt = lambda v: "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # noqa: E731
    lines = [f"### Section V reproduced ({n_seeds} seed{'s' if n_seeds > 1 else ''}; mean ± std over seeds)", "",
             "| method | θ* (seed 0) [r, dr, d2r] | ‖Δθ‖/‖θ_model‖ (max over seeds) | rel. error, similar "
             "| rel. error, dissimilar | ‖f_C‖/‖f‖ similar | ‖f_C‖/‖f‖ dissimilar |",
             "|---|---|---|---|---|---|---|"]
    for key, e in summary.items():
        s, d = e["similar"], e["dissimilar"]
        lines.append(
            f"| {e['label']} | {fmt(e['theta_seed0'])} | {max(e['theta_rel_dev_from_model']):.2%} | "
            f"{s['relative_error_mean']:.2e} ± {s['relative_error_std']:.1e} | "
            f"{d['relative_error_mean']:.2e} ± {d['relative_error_std']:.1e} | "
            f"{s['fc_ratio_mean']:.3f} | {d['fc_ratio_mean']:.3f} |")
    lines += ["", "True linear coefficients of the plant: a = [0, 1, 5].", "",
              "### λ sweep of J_P (seed 0)", "", "| λ | θ* | rel. error, similar | rel. error, dissimilar |",
              "|---|---|---|---|"]
    for r in sweep:
        lines.append(f"| {r['lam']:g} | {fmt(r['theta'])} | {r['eval']['similar']['relative']:.2e} | "
                     f"{r['eval']['dissimilar']['relative']:.2e} |")
    return "\n".join(lines) + "\n"


def hard_markdown(hard: dict, n_seeds: int) -> str:
    lines = [f"### The hard case: a spring k_s on the data mostly inside X ({n_seeds} seeds)", "",
             "a = [k_s, c₁, m] = [k_s, 1, 5]. Coefficient errors are |θ_i − a_i|/|a_i|, mean (max) over seeds.", "",
             "| k_s [N/m] | method | θ* (mean) | stiffness error | viscous error | mass error | "
             "rel. error, similar | rel. error, dissimilar |",
             "|---|---|---|---|---|---|---|---|"]
    for ks, summary in hard.items():
        for e in summary.values():
            err = np.array(e["theta_coef_error"])
            cell = lambda i: f"{err[:, i].mean():.2%} ({err[:, i].max():.2%})"  # noqa: E731
            th = ", ".join(f"{x:.4g}" for x in e["theta_mean"])
            s, d = e["similar"], e["dissimilar"]
            lines.append(f"| {ks:g} | {e['label']} | [{th}] | {cell(0)} | {cell(1)} | {cell(2)} | "
                         f"{s['relative_error_mean']:.2e} ± {s['relative_error_std']:.1e} | "
                         f"{d['relative_error_mean']:.2e} ± {d['relative_error_std']:.1e} |")
    return "\n".join(lines) + "\n"
