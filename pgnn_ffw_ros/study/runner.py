# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Running the study's trainings: one job per (method, seed, data), in a process pool of one-thread workers."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..core.evaluation import error_metrics
from ..core.identifiability import theta_profile
from ..core.training import train
from .definitions import PAPER_SCENARIO, Method, StudyScenario

__all__ = ["Job", "run_job", "run_jobs", "run_profiles", "evaluate_on_references", "one_thread"]


def evaluate_on_references(model, refs: dict, *, keep_signals: bool = False) -> dict:
    """Feedforward errors (:func:`~pgnn_ffw_ros.core.evaluation.error_metrics`) and ``‖f_C‖/‖f‖`` on each reference."""
    res = {}
    for name, (t, r, f_hat) in refs.items():
        out = model(r, project_network_output=False)  # the filter as trained (a J_P,∞ filter is always projected)
        entry = error_metrics(out.f - f_hat, f_hat)
        entry["fc_ratio"] = float(np.linalg.norm(out.f_C) / np.linalg.norm(out.f))
        if keep_signals:
            entry["signals"] = {"t": t, "f_hat": f_hat, "f": out.f, "f_M": out.f_M, "f_C": out.f_C}
        res[name] = entry
    return res


@dataclass(frozen=True)
class Job:
    """One training of the study."""

    method: Method
    seed: int
    quick: bool = False
    keep_signals: bool = False
    dataset: str = "paper"  # or "inside": the data mostly inside X
    stiffness: float = 0.0  # k_s of the plant (the hard case)
    linear: bool = False  # c₂ = c₁: the linear plant of Corollary 1
    scenario: StudyScenario = PAPER_SCENARIO


def one_thread() -> None:
    """Use one torch thread in this worker.

    The pool already uses every core, and results are reproducible at a fixed thread count.
    """
    import torch

    torch.set_num_threads(1)


def run_job(job: Job) -> dict:
    one_thread()
    plant = job.scenario.plant(stiffness=job.stiffness, linear=job.linear)
    ds = job.scenario.dataset(job.dataset, stiffness=job.stiffness, linear=job.linear)
    m = job.method
    model = train(ds, options=m.options(seed=job.seed, quick=job.quick))
    st = model.metadata["training"]
    region = model.metadata.get("selection", {}).get("region", {})
    return {"key": m.key, "dataset": job.dataset, "stiffness": job.stiffness, "linear": job.linear, "cost": m.cost,
            "lam": m.lam, "seed": job.seed, "theta": model.theta.tolist(), "region_chosen": region.get("chosen"),
            "seconds": st["seconds"], "iterations": st["iterations"], "final_loss": st["final_loss"],
            "stop_reason": st["stop_reason"],
            "eval": evaluate_on_references(model, job.scenario.references(plant), keep_signals=job.keep_signals)}


def run_jobs(jobs: list[Job], workers: int, pool: ProcessPoolExecutor | None = None) -> list[dict]:
    """Every job's result, in order; in ``pool`` or a new pool of ``workers`` processes."""
    if pool is not None:
        return list(pool.map(run_job, jobs))
    if workers <= 1:
        return [run_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers, initializer=one_thread) as executor:
        return list(executor.map(run_job, jobs))


def run_profiles(costs, *, quick: bool, offsets, workers: int, scenario: StudyScenario = PAPER_SCENARIO,
                 pool: ProcessPoolExecutor | None = None) -> list:
    """The θ profile of each ``(cost, λ, label)`` on the scenario's dataset (seed 0)."""
    ds = scenario.dataset()
    out = []

    def profile(mapper):
        for cost, lam, _ in costs:
            options = Method("profile", cost, lam, "").options(seed=0, quick=quick)
            out.append(theta_profile(ds, options=options, offsets=offsets, map=mapper))

    if pool is not None:
        profile(pool.map)
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=one_thread) as executor:
            profile(executor.map)
    else:
        profile(map)
    return out
