# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The study's figures (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.plant import StribeckPlant
from ..plotting import pyplot, save_figure
from .definitions import FIGURE_METHODS, PROFILE_COSTS

__all__ = ["paper_figures", "profile_figure", "inside_figure", "hard_figure", "projection_figure", "FIGURE_FILES"]

THETA_PROFILE_FIGURE = "theta_profile.png"
FIG3_FRICTION_FIGURE = "fig3_friction.png"
FIG4_FEEDFORWARD_FIGURE = "fig4_feedforward.png"
LAMBDA_SWEEP_FIGURE = "lambda_sweep.png"
INSIDE_X_FIGURE = "inside_x.png"
HARD_CASE_FIGURE = "hard_case.png"
PROJECTION_FAMILIES_FIGURE = "projection_families.png"
#: Every figure the study writes.
FIGURE_FILES = (THETA_PROFILE_FIGURE, FIG3_FRICTION_FIGURE, FIG4_FEEDFORWARD_FIGURE, LAMBDA_SWEEP_FIGURE,
                INSIDE_X_FIGURE, HARD_CASE_FIGURE, PROJECTION_FAMILIES_FIGURE)


def profile_figure(out: Path, profiles: list) -> str:
    plt = pyplot()

    names = profiles[0].basis_names
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.4), sharey=True)
    for i, (ax, name) in enumerate(zip(axes, names)):
        for k, (prof, (_, _, label)) in enumerate(zip(profiles, PROFILE_COSTS)):
            order = np.argsort(np.concatenate([prof.offsets, [0.0]]))
            x = 100 * np.concatenate([prof.offsets, [0.0]])[order]
            losses = np.concatenate([prof.losses[i], [prof.center_loss]])[order]
            ax.semilogy(x, losses, "o-", color=f"C{k}", label=label)
            if prof.lam > 0:
                ax.semilogy(x, np.concatenate([prof.floors[i], [prof.center_floor]])[order], "x:", color=f"C{k}",
                            label=f"{label}: closed-form floor")
        ax.set_title(f"θ held off along {name}", fontsize=9)
        ax.set_xlabel("δ = Δθ / ‖θ_model‖ [%]")
        ax.grid(True, which="both")
    axes[0].set_ylabel("cost reached with θ held")
    axes[0].legend(fontsize=7)
    return save_figure(fig, out / THETA_PROFILE_FIGURE)


def paper_figures(out: Path, seed0: dict, sweep: list[dict], theta_model) -> list[str]:
    plt = pyplot()

    files = []
    plant = StribeckPlant()
    v = np.linspace(-0.7, 0.7, 1001)
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(v, plant.friction(v), "b", lw=2, label="friction $c_1\\dot y + g(\\dot y)$")
    ax.plot(v, plant.viscous_damping * v, "g--", lw=2, label="viscous $c_1 \\dot y$")
    ax.plot(v, plant.nonlinearity(v), "r:", lw=2, label="nonlinearity $g(\\dot y)$")
    for x in (-0.6, 0.6):
        ax.axvline(x, color="k", ls="-.", lw=1)
    ax.set_xlabel("velocity $y^{(1)}$ [m/s]")
    ax.set_ylabel("friction force [N]")
    ax.grid(True)
    ax.legend(fontsize=7)
    save_figure(fig, out / FIG3_FRICTION_FIGURE, dpi=120)
    files.append(FIG3_FRICTION_FIGURE)

    fig, axes = plt.subplots(2, len(FIGURE_METHODS), figsize=(4 * len(FIGURE_METHODS), 6), sharey="row")
    for col, (key, label) in enumerate((m.key, m.label) for m in FIGURE_METHODS):
        for row, ref in enumerate(("similar", "dissimilar")):
            s = seed0[key]["eval"][ref]["signals"]
            ax = axes[row, col]
            ax.plot(s["t"], s["f_hat"], color=(0, 0.72, 0), lw=2, label="optimal $\\hat f$")
            ax.plot(s["t"], s["f"], "b", lw=0.9, label="generated $f$")
            ax.plot(s["t"], s["f_M"], color=(0.5, 0, 0.5), ls=":", lw=1.5, label="$f_M$")
            ax.plot(s["t"], s["f_C"], color=(0.85, 0.33, 0.1), ls="--", lw=1.5, label="$f_C$")
            ax.grid(True)
            if row == 0:
                ax.set_title(label)
            if row == 1:
                ax.set_xlabel("time [s]")
            if col == 0:
                ax.set_ylabel(f"feedforward [N]\n{ref} reference")
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, out / FIG4_FEEDFORWARD_FIGURE)
    files.append(FIG4_FEEDFORWARD_FIGURE)

    lams = np.array([r["lam"] for r in sweep])
    thetas = np.array([r["theta"] for r in sweep])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.5))
    for i, name in enumerate(("θ₀ (r)", "θ₁ (dr)", "θ₂ (d2r)")):
        a1.semilogx(lams, thetas[:, i], "o-", label=name)
        a1.axhline(theta_model[i], color=f"C{i}", ls=":", lw=1)
    a1.set_xlabel("λ")
    a1.set_ylabel("θ* (dotted: model-only)")
    a1.grid(True)
    a1.legend(fontsize=7)
    for ref, style in (("similar", "o-"), ("dissimilar", "s-")):
        a2.loglog(lams, [r["eval"][ref]["relative"] for r in sweep], style, label=ref)
    a2.set_xlabel("λ")
    a2.set_ylabel("‖f − f̂‖/‖f̂‖")
    a2.grid(True, which="both")
    a2.legend(fontsize=7)
    save_figure(fig, out / LAMBDA_SWEEP_FIGURE)
    files.append(LAMBDA_SWEEP_FIGURE)
    return files


def inside_figure(out: Path, summary: dict) -> str:
    plt = pyplot()

    labels = [e["label"] for e in summary.values()]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    x = np.arange(len(labels))
    dev = [e["theta_rel_dev_from_true"] for e in summary.values()]
    a1.bar(x, [np.mean(d) for d in dev], yerr=[np.std(d) for d in dev], color="C0")
    a1.set_ylabel("‖θ − a‖/‖a‖ (mean ± std)")
    for ax, ref in ((a2, "dissimilar"),):
        means = [e[ref]["relative_error_mean"] for e in summary.values()]
        stds = [e[ref]["relative_error_std"] for e in summary.values()]
        ax.bar(x, means, yerr=stds, color="C1")
        ax.set_yscale("log")
        ax.set_ylabel(f"rel. error, {ref} (mean ± std)")
    for ax in (a1, a2):
        ax.set_xticks(x, labels, rotation=15, fontsize=7)
        ax.grid(True, axis="y")
    return save_figure(fig, out / INSIDE_X_FIGURE,
                       title="The outside-region penalty: data mostly inside X (|dr| < 0.6)")


def hard_figure(out: Path, hard: dict) -> str:
    plt = pyplot()

    springs = list(hard)
    keys = list(next(iter(hard.values())))
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    width = 0.8 / len(keys)
    x = np.arange(len(springs))
    for k, key in enumerate(keys):
        label = hard[springs[0]][key]["label"]
        err = [np.array(hard[ks][key]["theta_coef_error"]) for ks in springs]
        dis = [hard[ks][key]["dissimilar"] for ks in springs]
        for ax, vals, sd in ((axes[0], [e[:, 0].mean() for e in err], [e[:, 0].std() for e in err]),
                             (axes[1], [e[:, 1].mean() for e in err], [e[:, 1].std() for e in err]),
                             (axes[2], [d["relative_error_mean"] for d in dis],
                              [d["relative_error_std"] for d in dis])):
            ax.bar(x + (k - (len(keys) - 1) / 2) * width, np.maximum(vals, 1e-7), width, yerr=sd, label=label)
    for ax, title in zip(axes, ("stiffness |θ₀ − k_s|/k_s", "viscous |θ₁ − c₁|/c₁", "rel. error, dissimilar")):
        ax.set_yscale("log")
        ax.set_xticks(x, [f"k_s = {ks:g}" for ks in springs])
        ax.set_title(title, fontsize=9)
        ax.grid(True, axis="y", which="both")
    axes[0].legend(fontsize=7)
    return save_figure(fig, out / HARD_CASE_FIGURE,
                       title="Hard case: Stribeck plant with a spring, data mostly inside X (mean ± std over seeds)")


def projection_figure(out: Path, summary: dict) -> str:
    """Per family: each filter's test error not projected, projected and with auto (log scale)."""
    plt = pyplot()

    families = list(summary)
    fig, axes = plt.subplots(1, len(families), figsize=(3.6 * len(families), 3.6), sharey=True)
    for ax, family in zip(np.atleast_1d(axes), families):
        methods = summary[family]
        x = np.arange(len(methods))
        for k, (field, label) in enumerate((("unprojected", "not projected"), ("projected", "projected"),
                                            ("auto", "auto"))):
            ax.bar(x + (k - 1) * 0.27, [max(e[field], 1e-9) for e in methods.values()], 0.27, label=label)
        ax.set_xticks(x, [e["label"].split(" (")[0] for e in methods.values()], rotation=20, fontsize=7)
        ax.set_yscale("log")
        ax.set_title(family.replace("_", " "), fontsize=9)
        ax.grid(True, axis="y", which="both")
    np.atleast_1d(axes)[0].set_ylabel("rel. feedforward error, test reference")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    return save_figure(fig, out / PROJECTION_FAMILIES_FIGURE,
                       title="Projecting the network output at inference, by reference family (mean over seeds)")
