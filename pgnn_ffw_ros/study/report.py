# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The study's Markdown tables."""

from __future__ import annotations

import numpy as np

from .definitions import PROFILE_COSTS

__all__ = ["main_markdown", "profile_markdown", "inside_markdown", "hard_markdown", "projection_markdown",
           "defaults_markdown"]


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


def projection_markdown(summary: dict, n_seeds: int) -> str:
    """Relative feedforward error on each family's test reference, with and without Π₂(r)."""
    lines = [f"### Projection at inference across reference families ({n_seeds} seeds; mean)", "",
             "Each family's filters are trained with the defaults on 9 references of that family and tested on "
             "a held-out reference of the same family. *auto* is `project_network_output: auto`, which follows "
             "the recommendation the training made from held-out trajectories (the share of seeds in which it "
             "projects is in brackets).", "",
             "| family | filter | not projected | projected | auto (projects) |", "|---|---|---|---|---|"]
    for family, methods in summary.items():
        for e in methods.values():
            lines.append(f"| {family} | {e['label']} | {e['unprojected']:.2e} | {e['projected']:.2e} | "
                         f"{e['auto']:.2e} ({e['auto_projects']:.0%}) |")
    return "\n".join(lines) + "\n"


def _cell_text(cell: dict) -> str:
    if "failed" in cell:
        return "refused: " + cell["failed"].split(";")[0][:80]
    parts = [f"{m} {v:.2e}" if isinstance(v, float) else f"{m} {', '.join(f'{x:g}' for x in v)}"
             for m, v in cell.items()]
    return "<br>".join(parts)


def defaults_markdown(summary: dict, n_seeds: int) -> str:
    """The candidate defaults on every dataset, their ratios to the old defaults, and which qualify."""
    table, verdicts = summary["table"], summary["verdicts"]
    datasets = list(next(iter(table.values())))
    lines = [f"### Candidate defaults ({n_seeds} seeds; mean)", "",
             "Errors are relative feedforward errors ‖f − f̂‖/‖f̂‖ (on EMPS: the last 20% of the record, "
             "after training on the first 80%). A candidate qualifies when no measure is more than 10% worse "
             "than the old defaults' and some measure is better.", "",
             "| setting | " + " | ".join(datasets) + " | worst ratio | qualifies |",
             "|---|" + "---|" * (len(datasets) + 2)]
    for label, cells in table.items():
        v = verdicts.get(label)
        tail = (f"{v['worst_ratio']:.2f}" if v and v["worst_ratio"] != float("inf") else "—" if not v else "∞",
                ("yes" if v["qualifies"] else "no") if v else "(the baseline)")
        lines.append(f"| {label} | " + " | ".join(_cell_text(cells[d]) for d in datasets) + f" | {tail[0]} | "
                     f"{tail[1]} |")
    return "\n".join(lines) + "\n"
