# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Running the study's trainings: one job per (method, seed, data), in a process pool of one-thread workers."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..core.errors import PGNNError
from ..core.evaluation import error_metrics
from ..core.identifiability import theta_profile
from ..core.training import train
from .definitions import PAPER_INPUTS, PAPER_SCENARIO, Method, StudyScenario

__all__ = ["Job", "run_job", "run_jobs", "run_profiles", "evaluate_on_references", "one_thread"]


def evaluate_on_references(model, refs: dict, *, keep_signals: bool = False) -> dict:
    """Feedforward errors (:func:`~pgnn_ffw_ros.core.evaluation.error_metrics`) and ``‖f_C‖/‖f‖`` on each reference.

    The errors are of the filter as trained (a J_P,∞ filter is always
    projected); ``relative_projected`` is the relative error with Π₂(r) on
    the network output, and ``relative_auto`` that of ``project_network_output:
    auto`` (``projects_auto`` says which one it is).
    """
    res = {}
    for name, (t, r, f_hat) in refs.items():
        out = model(r, project_network_output=False)
        entry = error_metrics(out.f - f_hat, f_hat)
        entry["fc_ratio"] = float(np.linalg.norm(out.f_C) / np.linalg.norm(out.f))
        entry["relative_projected"] = error_metrics(model(r, project_network_output=True).f - f_hat,
                                                    f_hat)["relative"]
        entry["projects_auto"] = bool(model.projects("auto"))
        entry["relative_auto"] = entry["relative_projected"] if entry["projects_auto"] else entry["relative"]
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
    section: str = "main"  # which part of the study the run belongs to


def one_thread() -> None:
    """Use one torch thread in this worker.

    The pool already uses every core, and results are reproducible at a fixed thread count.
    """
    import torch

    torch.set_num_threads(1)


def _evaluate_emps(model) -> dict:
    """The held-out error on the EMPS record: the last 20%, after training on the first 80%."""
    from ..emps import emps_dataset, relative_force_error

    record = emps_dataset()
    unprojected = relative_force_error(model, record, since=0.8)
    projected = relative_force_error(model, record, since=0.8, project_network_output=True)
    auto = bool(model.projects("auto"))
    return {"held_out": {"relative": unprojected, "relative_projected": projected, "projects_auto": auto,
                         "relative_auto": projected if auto else unprojected}}


def run_job(job: Job) -> dict:
    one_thread()
    plant = job.scenario.plant(job.dataset, stiffness=job.stiffness, linear=job.linear)
    ds = job.scenario.dataset(job.dataset, stiffness=job.stiffness, linear=job.linear)
    m = job.method
    head = {"key": m.key, "section": job.section, "dataset": job.dataset, "stiffness": job.stiffness,
            "linear": job.linear, "cost": m.cost, "lam": m.lam, "seed": job.seed}
    try:
        model = train(ds, options=job.scenario.options_for(job.dataset, m.options(seed=job.seed, quick=job.quick)))
    except PGNNError as exc:  # a choice the data cannot support (lam auto on a record it cannot split): a finding
        return head | {"error": str(exc)}
    st = model.metadata["training"]
    region = model.metadata.get("selection", {}).get("region", {})
    lam = model.metadata.get("selection", {}).get("lam", {}).get("chosen", m.lam)
    evaluation = (_evaluate_emps(model) if job.dataset == "emps" else
                  evaluate_on_references(model, job.scenario.references(plant, job.dataset),
                                         keep_signals=job.keep_signals))
    return head | {"lam_chosen": lam, "theta": model.theta.tolist(), "region_chosen": region.get("chosen"),
                   "seconds": st["seconds"], "cpu_seconds": st["cpu_seconds"], "iterations": st["iterations"],
                   "final_loss": st["final_loss"], "stop_reason": st["stop_reason"], "eval": evaluation}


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
            options = Method("profile", cost, lam, "", overrides=PAPER_INPUTS).options(seed=0, quick=quick)
            out.append(theta_profile(ds, options=options, offsets=offsets, map=mapper))

    if pool is not None:
        profile(pool.map)
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=one_thread) as executor:
            profile(executor.map)
    else:
        profile(map)
    return out
