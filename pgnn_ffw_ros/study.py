"""``pgnn-ffw reproduce``: the simulation study of Section V, with seeds and a λ sweep.

For the paper's dataset and its two test references it trains the four
parametrisations (``model``, ``ls``, ``p`` with λ = 0.01, ``pinf``) over
several seeds, and writes

* ``report.md`` and ``results.json``: θ* of each method, the relative error
  ``‖f − f̂‖/‖f̂‖`` on the similar and dissimilar reference (mean and spread
  over seeds) and ``‖f_C‖/‖f‖`` on each;
* ``fig3_friction.png``: the friction curve (the paper's Fig. 3);
* ``fig4_feedforward.png``: optimal against generated feedforward with
  ``f_M`` and ``f_C``, similar (top) and dissimilar (bottom), one column per
  method (the paper's Fig. 4);
* ``lambda_sweep.png``: θ and the errors against λ on a log grid;
* issue 4: the outside-region method as a fifth column, a second study on
  data mostly inside ``X`` (``inside_x.png``, θ against the true ``a``), and
  the hard case, the same data from plants with a spring ``k_s``
  (``hard_case.png``, the stiffness and viscous estimates against the truth);
* ``theta_profile.png``: how sharply ``J_LS`` and ``J_P`` determine each
  coefficient of ``θ`` (:mod:`~pgnn_ffw_ros.core.identifiability`).

Runs go to a process pool (one torch thread each), so both cores work.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple
from pathlib import Path

import numpy as np

from .core.identifiability import theta_profile
from .core.plant import StribeckPlant
from .core.training import TrainingOptions, train
from .scenario import DISSIMILAR, INSIDE_X_RANGES, SIMILAR, paper_dataset, reference

__all__ = ["run_study", "Method", "METHODS", "evaluate_on_references"]

#: The region of issue 4's method: the friction lives at low speed.
REGION = "dr=-0.6:0.6"


class Method(NamedTuple):
    """One column of the study."""

    key: str
    cost: str
    lam: float
    label: str
    region: str | None = None
    theta_init: str = "least_squares"
    output_layer_solve: bool = True
    polish_iterations: int = TrainingOptions.polish_iterations
    max_iterations: int | None = None  # None: the study's budget


#: "Adam until convergence" (the paper's words) left to the tolerance rule: on
#: this dataset J_LS converges at 6000-15000 iterations.
PAPER_MAX_ITERATIONS = 20000

METHODS = [
    Method("model", "model", 0.0, "M_θ, J_LS"),
    Method("ls", "ls", 0.0, "F, J_LS"),
    # the same cost from θ = 0: J_LS's θ then depends on the network's initialisation (the non-uniqueness)
    Method("ls0", "ls", 0.0, "F, J_LS, θ from 0", theta_init="zero"),
    # J_LS exactly as Section V states it: θ from 0, 50 L-BFGS iterations, then Adam until convergence
    # (no polish, no closed-form step): does the library's procedure hide the paper's non-uniqueness?
    Method("ls_paper", "ls", 0.0, "F, J_LS, the paper's procedure", theta_init="zero", output_layer_solve=False,
           polish_iterations=0, max_iterations=PAPER_MAX_ITERATIONS),
    Method("p", "p", 0.01, "F, J_P (λ=0.01)"),
    Method("pinf", "pinf", 0.0, "F, J_P,∞"),
    Method("region", "p", 0.01, f"F, J_P + region {REGION}", REGION),
]
#: Issue 4's second study, on data mostly inside X: the methods compared there.
INSIDE_METHODS = [m for m in METHODS if m.key in ("model", "ls", "p", "region")]
#: Issue 4's hard case: springs to ground [N/m], and the methods compared: the
#: ``auto`` region (which also bounds r and d2r) beside the ``dr`` region, and
#: J_P trained the plain way (θ from 0, no closed-form step), which loses stiff springs.
SPRINGS = (10.0, 100.0, 1000.0)
HARD_METHODS = [m for m in METHODS if m.key in ("model", "p", "region")] + [
    Method("auto", "p", 0.01, "F, J_P + region auto", "auto"),
    Method("p0", "p", 0.01, "F, J_P, θ from 0, iterations only", theta_init="zero", output_layer_solve=False)]
LAMBDA_GRID = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
#: The columns of Fig. 4 (the paper-procedure J_LS looks like J_LS from 0).
FIGURE_METHODS = [m for m in METHODS if m.key != "ls_paper"]
#: Offsets δ of the θ profile, as fractions of ‖θ_model‖, and the costs profiled.
PROFILE_OFFSETS = (-0.2, -0.1, 0.1, 0.2)
PROFILE_COSTS = (("ls", 0.0, "J_LS"), ("p", 0.01, "J_P (λ=0.01)"))


def reference_signals(plant: StribeckPlant | None = None, sample_rate: float = 1000.0) -> dict:
    """``{name: (t, r, f̂)}`` of the similar and dissimilar reference."""
    plant = plant or StribeckPlant()
    out = {}
    for name, bounds in (("similar", SIMILAR), ("dissimilar", DISSIMILAR)):
        t, r = reference(bounds, sample_rate)
        out[name] = (t, r, plant.inverse(r, sample_rate))
    return out


def evaluate_on_references(model, refs: dict, *, keep_signals: bool = False) -> dict:
    """Relative error and ``‖f_C‖/‖f‖`` of a filter on each reference."""
    res = {}
    for name, (t, r, f_hat) in refs.items():
        out = model(r)
        entry = {"relative_error": float(np.linalg.norm(out.f - f_hat) / np.linalg.norm(f_hat)),
                 "rms_error": float(np.sqrt(np.mean((out.f - f_hat) ** 2))),
                 "fc_ratio": float(np.linalg.norm(out.f_C) / np.linalg.norm(out.f))}
        if keep_signals:
            entry["signals"] = {"t": t, "f_hat": f_hat, "f": out.f, "f_M": out.f_M, "f_C": out.f_C}
        res[name] = entry
    return res


@dataclass(frozen=True)
class _Job:
    method: Method
    seed: int
    max_iterations: int
    keep_signals: bool = False
    dataset: str = "paper"  # or "inside": issue 4's data mostly inside X
    stiffness: float = 0.0  # k_s of the plant (issue 4's hard case)


def _one_thread() -> None:
    # One torch thread per worker: the pool already uses every core, and results
    # are reproducible at a fixed thread count.
    import torch

    torch.set_num_threads(1)


def _run_job(job: _Job) -> dict:
    _one_thread()
    plant = StribeckPlant(stiffness=job.stiffness)
    ds = paper_dataset(plant=plant, ranges=INSIDE_X_RANGES if job.dataset == "inside" else None)
    m = job.method
    model = train(ds, options=TrainingOptions(cost=m.cost, lam=m.lam, seed=job.seed, region=m.region,
                                              max_iterations=job.max_iterations, theta_init=m.theta_init,
                                              output_layer_solve=m.output_layer_solve,
                                              polish_iterations=m.polish_iterations))
    st = model.metadata["training"]
    return {"key": m.key, "dataset": job.dataset, "stiffness": job.stiffness, "cost": m.cost, "lam": m.lam,
            "seed": job.seed, "theta": model.theta.tolist(),
            "seconds": st["seconds"], "iterations": st["iterations"], "final_loss": st["final_loss"],
            "stop_reason": st["stop_reason"],
            "eval": evaluate_on_references(model, reference_signals(plant), keep_signals=job.keep_signals)}


def _run_all(jobs: list[_Job], workers: int) -> list[dict]:
    if workers <= 1:
        return [_run_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers, initializer=_one_thread) as pool:
        return list(pool.map(_run_job, jobs))


def _profiles(max_iterations: int, offsets, workers: int) -> list:
    """The θ profile of each cost in :data:`PROFILE_COSTS` on the paper's dataset (seed 0)."""
    ds = paper_dataset()
    out = []
    with ProcessPoolExecutor(max_workers=workers, initializer=_one_thread) as pool:
        for cost, lam, _ in PROFILE_COSTS:
            options = TrainingOptions(cost=cost, lam=lam, max_iterations=max_iterations)
            out.append(theta_profile(ds, options=options, offsets=offsets,
                                     map=pool.map if workers > 1 else map))
    return out


def _profile_markdown(profiles: list) -> str:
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


def _profile_figure(out: Path, profiles: list) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = profiles[0].basis_names
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.4), sharey=True)
    for i, (ax, name) in enumerate(zip(axes, names)):
        for k, (prof, (_, _, label)) in enumerate(zip(profiles, PROFILE_COSTS)):
            order = np.argsort(np.concatenate([prof.offsets, [0.0]]))
            x = 100 * np.concatenate([prof.offsets, [0.0]])[order]
            ax.semilogy(x, np.concatenate([prof.losses[i], [prof.center_loss]])[order], "o-", color=f"C{k}", label=label)
            if prof.lam > 0:
                ax.semilogy(x, np.concatenate([prof.floors[i], [prof.center_floor]])[order], "x:", color=f"C{k}",
                            label=f"{label}: closed-form floor")
        ax.set_title(f"θ held off along {name}", fontsize=9)
        ax.set_xlabel("δ = Δθ / ‖θ_model‖ [%]")
        ax.grid(True, which="both")
    axes[0].set_ylabel("cost reached with θ held")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "theta_profile.png", dpi=110)
    plt.close(fig)
    return "theta_profile.png"



def _with_model_for_every_seed(runs: list[dict], seeds: int) -> tuple[list[dict], np.ndarray]:
    """The model-only fit has no seed: its one run stands for every seed.  Also returns its θ."""
    model = next(r for r in runs if r["key"] == "model")
    return runs + [dict(model, seed=s) for s in range(1, seeds)], np.array(model["theta"])


def _summary(results: list[dict], theta_model: np.ndarray, methods=METHODS, stiffness: float = 0.0) -> dict:
    out = {}
    true_a = StribeckPlant(stiffness=stiffness).linear_coefficients
    for method in methods:
        key, lam, label = method.key, method.lam, method.label
        rs = [r for r in results if r["key"] == key]
        thetas = np.array([r["theta"] for r in rs])
        entry = {"label": label, "lam": lam, "seeds": [r["seed"] for r in rs],
                 "theta_seed0": rs[0]["theta"], "theta_mean": thetas.mean(0).tolist(), "theta_std": thetas.std(0).tolist(),
                 "theta_rel_dev_from_model": [float(np.linalg.norm(t - theta_model) / np.linalg.norm(theta_model)) for t in thetas],
                 "theta_rel_dev_from_true": [float(np.linalg.norm(t - true_a) / np.linalg.norm(true_a)) for t in thetas],
                 # per coefficient: |θ_i − a_i| / |a_i| (absolute where a_i = 0)
                 "theta_coef_error": [(np.abs(t - true_a) / np.where(true_a == 0, 1.0, np.abs(true_a))).tolist()
                                      for t in thetas],
                 "seconds_mean": float(np.mean([r["seconds"] for r in rs])),
                 "iterations": [r["iterations"] for r in rs]}
        for ref in ("similar", "dissimilar"):
            errs = np.array([r["eval"][ref]["relative_error"] for r in rs])
            fcs = np.array([r["eval"][ref]["fc_ratio"] for r in rs])
            entry[ref] = {"relative_error_mean": float(errs.mean()), "relative_error_std": float(errs.std()),
                          "relative_error_min": float(errs.min()), "relative_error_max": float(errs.max()),
                          "fc_ratio_mean": float(fcs.mean()), "fc_ratio_std": float(fcs.std())}
        out[key] = entry
    return out


def _inside_markdown(summary: dict, n_seeds: int) -> str:
    fmt = lambda v: "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # noqa: E731
    lines = [f"### Issue 4: data mostly inside X = {{|dr| < 0.6}} ({n_seeds} seeds; mean ± std)", "",
             "| method | θ* (seed 0) | ‖θ−a‖/‖a‖ (mean, max) | rel. error, similar | rel. error, dissimilar | seconds |",
             "|---|---|---|---|---|---|"]
    for e in summary.values():
        dev = e["theta_rel_dev_from_true"]
        s, d = e["similar"], e["dissimilar"]
        lines.append(f"| {e['label']} | {fmt(e['theta_seed0'])} | {np.mean(dev):.2%}, {max(dev):.2%} | "
                     f"{s['relative_error_mean']:.2e} ± {s['relative_error_std']:.1e} | "
                     f"{d['relative_error_mean']:.2e} ± {d['relative_error_std']:.1e} | {e['seconds_mean']:.1f} |")
    lines += ["", "True linear coefficients a = [0, 1, 5]; the model-only θ is the (biased) BLA over these data."]
    return "\n".join(lines) + "\n"


def _markdown(summary: dict, sweep: list[dict], n_seeds: int) -> str:
    fmt = lambda v: "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # noqa: E731
    lines = [f"### Section V reproduced ({n_seeds} seed{'s' if n_seeds > 1 else ''}; mean ± std over seeds)", "",
             "| method | θ* (seed 0) [r, dr, d2r] | ‖Δθ‖/‖θ_model‖ (max over seeds) | rel. error, similar | rel. error, dissimilar | ‖f_C‖/‖f‖ similar | ‖f_C‖/‖f‖ dissimilar |",
             "|---|---|---|---|---|---|---|"]
    for key, e in summary.items():
        s, d = e["similar"], e["dissimilar"]
        lines.append(
            f"| {e['label']} | {fmt(e['theta_seed0'])} | {max(e['theta_rel_dev_from_model']):.2%} | "
            f"{s['relative_error_mean']:.2e} ± {s['relative_error_std']:.1e} | {d['relative_error_mean']:.2e} ± {d['relative_error_std']:.1e} | "
            f"{s['fc_ratio_mean']:.3f} | {d['fc_ratio_mean']:.3f} |")
    lines += ["", "True linear coefficients of the plant: a = [0, 1, 5].", "",
              "### λ sweep of J_P (seed 0)", "", "| λ | θ* | rel. error, similar | rel. error, dissimilar |", "|---|---|---|---|"]
    for r in sweep:
        lines.append(f"| {r['lam']:g} | {fmt(r['theta'])} | {r['eval']['similar']['relative_error']:.2e} | "
                     f"{r['eval']['dissimilar']['relative_error']:.2e} |")
    return "\n".join(lines) + "\n"


def _figures(out: Path, seed0: dict, sweep: list[dict], theta_model) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.tight_layout()
    fig.savefig(out / "fig3_friction.png", dpi=120)
    plt.close(fig)
    files.append("fig3_friction.png")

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
    fig.tight_layout()
    fig.savefig(out / "fig4_feedforward.png", dpi=110)
    plt.close(fig)
    files.append("fig4_feedforward.png")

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
        a2.loglog(lams, [r["eval"][ref]["relative_error"] for r in sweep], style, label=ref)
    a2.set_xlabel("λ")
    a2.set_ylabel("‖f − f̂‖/‖f̂‖")
    a2.grid(True, which="both")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lambda_sweep.png", dpi=110)
    plt.close(fig)
    files.append("lambda_sweep.png")
    return files


def _inside_figure(out: Path, summary: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.suptitle("Issue 4: data mostly inside X (|dr| < 0.6)")
    fig.tight_layout()
    fig.savefig(out / "inside_x.png", dpi=110)
    plt.close(fig)
    return "inside_x.png"


def _hard_markdown(hard: dict, n_seeds: int) -> str:
    lines = [f"### Issue 4, the hard case: a spring k_s on the data mostly inside X ({n_seeds} seeds)", "",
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


def _hard_figure(out: Path, hard: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
                             (axes[2], [d["relative_error_mean"] for d in dis], [d["relative_error_std"] for d in dis])):
            ax.bar(x + (k - (len(keys) - 1) / 2) * width, np.maximum(vals, 1e-7), width, yerr=sd, label=label)
    for ax, title in zip(axes, ("stiffness |θ₀ − k_s|/k_s", "viscous |θ₁ − c₁|/c₁", "rel. error, dissimilar")):
        ax.set_yscale("log")
        ax.set_xticks(x, [f"k_s = {ks:g}" for ks in springs])
        ax.set_title(title, fontsize=9)
        ax.grid(True, axis="y", which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle("Issue 4, hard case: Stribeck plant with a spring, data mostly inside X (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(out / "hard_case.png", dpi=110)
    plt.close(fig)
    return "hard_case.png"


def run_study(out_dir: "str | os.PathLike", *, seeds: int = 5, quick: bool = False, workers: int | None = None) -> str:
    """Run the study, write its files into ``out_dir`` and return the Markdown report."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    max_it = 300 if quick else TrainingOptions.max_iterations
    lam_grid = (1e-3, 1e-1, 10.0) if quick else LAMBDA_GRID
    workers = workers or min(2, os.cpu_count() or 1)
    jobs = [_Job(METHODS[0], 0, max_it, keep_signals=True)]
    jobs += [_Job(m, s, max_it if quick else (m.max_iterations or max_it), keep_signals=s == 0)
             for m in METHODS[1:] for s in range(seeds)]
    jobs += [_Job(Method("sweep", "p", lam, "λ sweep"), 0, max_it) for lam in lam_grid]
    jobs += [_Job(INSIDE_METHODS[0], 0, max_it, dataset="inside")]
    jobs += [_Job(m, s, max_it, dataset="inside") for m in INSIDE_METHODS[1:] for s in range(seeds)]
    springs = SPRINGS[:1] if quick else SPRINGS
    for ks in springs:
        jobs += [_Job(HARD_METHODS[0], 0, max_it, dataset="inside", stiffness=ks)]
        jobs += [_Job(m, s, max_it, dataset="inside", stiffness=ks) for m in HARD_METHODS[1:] for s in range(seeds)]
    results = _run_all(jobs, workers)
    profiles = _profiles(max_it, PROFILE_OFFSETS[1:3] if quick else PROFILE_OFFSETS, workers)
    hard_runs = [r for r in results if r["stiffness"] != 0.0]
    results = [r for r in results if r["stiffness"] == 0.0]
    hard = {}
    for ks in springs:
        runs, theta_ks = _with_model_for_every_seed([r for r in hard_runs if r["stiffness"] == ks], seeds)
        hard[ks] = _summary(runs, theta_ks, HARD_METHODS, stiffness=ks)
    inside, theta_inside = _with_model_for_every_seed([r for r in results if r["dataset"] == "inside"], seeds)
    inside_summary = _summary(inside, theta_inside, INSIDE_METHODS)
    results = [r for r in results if r["dataset"] == "paper"]
    main, theta_model = _with_model_for_every_seed([r for r in results if r["key"] != "sweep"], seeds)
    sweep = sorted((r for r in results if r["key"] == "sweep"), key=lambda r: r["lam"])
    summary = _summary(main, theta_model)
    seed0 = {r["key"]: r for r in main if r["seed"] == 0}
    figures = _figures(out, seed0, sweep, theta_model)
    report = (_markdown(summary, sweep, seeds) + "\n" + _profile_markdown(profiles) + "\n"
              + _inside_markdown(inside_summary, seeds) + "\n" + _hard_markdown(hard, seeds))
    figures += [_profile_figure(out, profiles), _inside_figure(out, inside_summary), _hard_figure(out, hard)]
    (out / "report.md").write_text(report)
    strip = lambda r: {k: v for k, v in r.items() if k != "eval"} | {  # noqa: E731
        "eval": {ref: {k: v for k, v in e.items() if k != "signals"} for ref, e in r["eval"].items()}}
    (out / "results.json").write_text(json.dumps(
        {"summary": summary, "runs": [strip(r) for r in main], "lambda_sweep": [strip(r) for r in sweep],
         "inside_x": {"summary": inside_summary, "runs": [strip(r) for r in inside]},
         "hard_case": {"summary": {str(ks): v for ks, v in hard.items()}, "runs": [strip(r) for r in hard_runs]},
         "theta_profile": [p.as_dict() for p in profiles],
         "figures": figures, "quick": quick}, indent=2))
    return report
