# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""``pgnn-ffw reproduce``: the simulation study of Section V, with seeds, a λ sweep and beyond.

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
* the outside-region penalty as a further column, a second study on data
  mostly inside ``X`` (``inside_x.png``, θ against the true ``a``), and the hard
  case, the same data from plants with a spring ``k_s`` (``hard_case.png``);
* ``theta_profile.png``: how sharply ``J_LS`` and ``J_P`` determine each
  coefficient of ``θ`` (:mod:`~pgnn_ffw_ros.core.identifiability`);
* ``projection_families.png``: each filter with and without ``Π₂(r)`` at
  inference, and with ``auto``, on four families of references
  (:mod:`~pgnn_ffw_ros.study.families`);
* the candidate defaults (network inputs, region, λ, projection) against the
  old ones on the paper's data, the inside-X data with its springs, and the
  EMPS record, with the rule that picks them.

Modules: ``definitions`` (methods, scenario, grids), ``families`` (reference
families), ``runner`` (the jobs, in a process pool of one-thread workers),
``statistics``, ``report`` (tables) and ``figures``.
"""

from __future__ import annotations

import json
import os

from ..core.files import results_directory
from .definitions import (DEFAULT_CANDIDATES, DEFAULT_DATASETS, FAMILIES, FIGURE_METHODS, HARD_METHODS,
                          INSIDE_METHODS, LAMBDA_GRID, METHODS, PAPER_SCENARIO, PROFILE_COSTS, PROFILE_OFFSETS,
                          PROJECTION_METHODS, REGION, SPRINGS, Method, StudyScenario)
from .figures import FIGURE_FILES, hard_figure, inside_figure, paper_figures, profile_figure, projection_figure
from .report import (defaults_markdown, hard_markdown, inside_markdown, main_markdown, profile_markdown,
                     projection_markdown)
from .runner import Job, evaluate_on_references, run_jobs, run_profiles
from .statistics import defaults_summary, projection_summary, summary, with_model_for_every_seed

__all__ = ["run_study", "Method", "METHODS", "INSIDE_METHODS", "HARD_METHODS", "SPRINGS", "LAMBDA_GRID",
           "FIGURE_METHODS", "PROFILE_COSTS", "PROFILE_OFFSETS", "REGION", "StudyScenario", "PAPER_SCENARIO", "Job",
           "run_jobs", "evaluate_on_references", "FAMILIES", "PROJECTION_METHODS", "DEFAULT_CANDIDATES",
           "DEFAULT_DATASETS"]


#: What a run writes or replaces in its directory.
REPLACED = ("report.md", "results.json", *FIGURE_FILES)


def study_jobs(seeds: int, *, quick: bool, scenario: StudyScenario) -> list[Job]:
    """Every training of the study, in the order the summaries expect."""
    lam_grid = (1e-3, 1e-1, 10.0) if quick else LAMBDA_GRID
    jobs = [Job(METHODS[0], 0, quick, keep_signals=True, scenario=scenario)]
    jobs += [Job(m, s, quick, keep_signals=s == 0, scenario=scenario) for m in METHODS[1:] for s in range(seeds)]
    jobs += [Job(Method("sweep", "p", lam, "λ sweep"), 0, quick, scenario=scenario) for lam in lam_grid]
    jobs += [Job(INSIDE_METHODS[0], 0, quick, dataset="inside", scenario=scenario)]
    jobs += [Job(m, s, quick, dataset="inside", scenario=scenario) for m in INSIDE_METHODS[1:] for s in range(seeds)]
    for ks in (SPRINGS[:1] if quick else SPRINGS):
        jobs += [Job(HARD_METHODS[0], 0, quick, dataset="inside", stiffness=ks, scenario=scenario)]
        jobs += [Job(m, s, quick, dataset="inside", stiffness=ks, scenario=scenario)
                 for m in HARD_METHODS[1:] for s in range(seeds)]
    for family in FAMILIES:
        jobs += [Job(PROJECTION_METHODS[0], 0, quick, dataset=family, scenario=scenario, section="projection")]
        jobs += [Job(m, s, quick, dataset=family, scenario=scenario, section="projection")
                 for m in PROJECTION_METHODS[1:] for s in range(seeds)]
    datasets = DEFAULT_DATASETS[:1] + DEFAULT_DATASETS[-1:] if quick else DEFAULT_DATASETS  # quick: paper, EMPS
    jobs += [Job(m, s, quick, dataset=ds, stiffness=ks, scenario=scenario, section="defaults")
             for ds, ks in datasets for m in DEFAULT_CANDIDATES for s in range(seeds)]
    return jobs


def _strip(r: dict) -> dict:
    return {k: v for k, v in r.items() if k != "eval"} | {
        "eval": {ref: {k: v for k, v in e.items() if k != "signals"} for ref, e in r["eval"].items()}}


def run_study(out_dir: "str | os.PathLike", *, seeds: int = 5, quick: bool = False, workers: int | None = None,
              scenario: StudyScenario = PAPER_SCENARIO) -> str:
    """Run the study, write its files into ``out_dir`` and return the Markdown report."""
    out = results_directory(out_dir, replaces=REPLACED, what="the study's report",
                            report=("results.json", ("summary", "runs", "figures")))
    workers = workers or min(2, os.cpu_count() or 1)
    everything = run_jobs(study_jobs(seeds, quick=quick, scenario=scenario), workers)
    results = [r for r in everything if r["section"] == "main"]
    projection = projection_summary([r for r in everything if r["section"] == "projection"])
    defaults = defaults_summary([r for r in everything if r["section"] == "defaults"])
    profiles = run_profiles(PROFILE_COSTS, quick=quick, workers=workers, scenario=scenario,
                            offsets=PROFILE_OFFSETS[1:3] if quick else PROFILE_OFFSETS)
    hard_runs = [r for r in results if r["stiffness"] != 0.0]
    hard = {}
    for ks in sorted({r["stiffness"] for r in hard_runs}):
        runs, theta_ks = with_model_for_every_seed([r for r in hard_runs if r["stiffness"] == ks], seeds)
        hard[ks] = summary(runs, theta_ks, HARD_METHODS, stiffness=ks)
    inside, theta_inside = with_model_for_every_seed(
        [r for r in results if r["dataset"] == "inside" and r["stiffness"] == 0.0], seeds)
    inside_summary = summary(inside, theta_inside, INSIDE_METHODS)
    paper = [r for r in results if r["dataset"] == "paper"]
    main, theta_model = with_model_for_every_seed([r for r in paper if r["key"] != "sweep"], seeds)
    sweep = sorted((r for r in paper if r["key"] == "sweep"), key=lambda r: r["lam"])
    main_summary = summary(main, theta_model)
    seed0 = {r["key"]: r for r in main if r["seed"] == 0}
    figures = paper_figures(out, seed0, sweep, theta_model)
    report = (main_markdown(main_summary, sweep, seeds) + "\n" + profile_markdown(profiles) + "\n"
              + inside_markdown(inside_summary, seeds) + "\n" + hard_markdown(hard, seeds) + "\n"
              + projection_markdown(projection, seeds) + "\n" + defaults_markdown(defaults, seeds))
    figures += [profile_figure(out, profiles), inside_figure(out, inside_summary), hard_figure(out, hard),
                projection_figure(out, projection)]
    (out / "report.md").write_text(report)
    (out / "results.json").write_text(json.dumps(
        {"summary": main_summary, "runs": [_strip(r) for r in main], "lambda_sweep": [_strip(r) for r in sweep],
         "inside_x": {"summary": inside_summary, "runs": [_strip(r) for r in inside]},
         "hard_case": {"summary": {str(ks): v for ks, v in hard.items()}, "runs": [_strip(r) for r in hard_runs]},
         "theta_profile": [p.as_dict() for p in profiles], "projection_families": projection,
         "defaults": defaults, "figures": figures, "quick": quick}, indent=2))
    return report
