# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The EMPS benchmark record (Janot, Gautier and Brunot, 2019): a real ball-screw axis in closed loop.

``data/emps/emps_estimation.csv`` holds the measured position and the applied
force at 1 kHz.  Read as a dataset, ``r`` is the measured position and ``f``
the force: by Definition 1 of the paper the input that produced the measured
output satisfies ``aᵀỹ + g(ỹ) = f``, whatever controller produced it.
:data:`PUBLISHED` is the benchmark's IDIM-LS model on the basis
``d2r, dr, sign(dr), 1``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.data import Dataset, DatasetOptions, read_dataset
from .core.files import results_directory


__all__ = ["EMPS_CSV", "EMPS_COLUMNS", "EMPS_BASIS", "EMPS_LOWPASS_HZ", "PUBLISHED", "emps_dataset", "first_part",
           "relative_force_error", "emps_report"]


def _find_csv() -> Path:
    """The record in the source tree, or where setup.py installs it (``share/pgnn_ffw_ros/data/emps``)."""
    from .launcher import installed_file

    relative = "data/emps/emps_estimation.csv"
    return installed_file(relative) or Path(__file__).resolve().parents[1] / relative


EMPS_CSV = _find_csv()
#: The record's columns in the roles of a dataset.
EMPS_COLUMNS = "r=measured_position,f=force"
#: The benchmark's model: force = M q̈ + Fv q̇ + Fc sign(q̇) + offset.
EMPS_BASIS = ("d2r", "dr", "sign(dr)", "1")
#: The benchmark's filter: a 4th-order Butterworth, forward and backward.
EMPS_LOWPASS_HZ = 100.0
#: The published IDIM-LS coefficients, in the order of :data:`EMPS_BASIS`.
PUBLISHED = {"d2r": 95.1089, "dr": 203.5034, "sign(dr)": 20.3935, "1": -3.1648}
#: What :func:`emps_report` writes or replaces in its directory.
REPORT_FILES = ("emps.md", "emps.json", "emps_force.png")


def emps_dataset(path: "str | Path" = EMPS_CSV) -> Dataset:
    """The record as a one-trajectory dataset (``r`` measured position, ``f`` force)."""
    return read_dataset(path, options=DatasetOptions(columns=EMPS_COLUMNS))


def first_part(dataset: Dataset, fraction: float = 0.8) -> Dataset:
    """The first ``fraction`` of each trajectory: the training part of a split in time."""
    return dataset.first_part(fraction)


def relative_force_error(model, dataset: Dataset, *, since: float = 0.0,
                         lowpass_hz: float | None = EMPS_LOWPASS_HZ,
                         project_network_output: "bool | str" = False) -> float:
    """``‖f − f̂‖/‖f̂‖`` of a filter on the (filtered) record, over the samples from the fraction ``since`` on.

    The filter runs over the whole record and only its error after ``since`` is
    counted: its output at a sample depends on the measured positions up to
    that sample alone (backward differences), so the samples after the training
    part are unseen data, and no segment starts with a derivative's warm-up.
    With ``project_network_output`` true, Π₂ spans the whole record, the unseen
    part included.
    """
    from .core.data import preprocess

    err = norm = 0.0
    for tr in preprocess(dataset, lowpass_hz=lowpass_hz).trajectories:
        k = int(round(since * len(tr)))
        f = model(tr.r, sample_rate=dataset.sample_rate, project_network_output=project_network_output).f
        err += float(np.sum((f[k:] - tr.f[k:]) ** 2))
        norm += float(np.sum(tr.f[k:] ** 2))
    return float(np.sqrt(err / norm))


def emps_report(out_dir: "str | Path", *, options=None, fits: dict | None = None) -> str:
    """Train the model-only fit and J_P on the record; write ``emps.json``, ``emps.md`` and ``emps_force.png``.

    Each filter is trained on the whole record and on its first 80%; the
    errors are :func:`relative_force_error` on the whole record and on the last
    20% (unseen by the second fit).  θ stands beside :data:`PUBLISHED`.
    ``fits`` (``{cost: (on the record, on its first 80%)}``) skips the trainings.
    Returns the Markdown table.
    """
    import json

    from .core.training import TrainingOptions, train

    out = results_directory(out_dir, replaces=REPORT_FILES, what="the EMPS report",
                            report=(REPORT_FILES[1], ("published", "results")))
    options = options or TrainingOptions(basis=EMPS_BASIS, lowpass_hz=EMPS_LOWPASS_HZ, validation_folds=0)
    record = emps_dataset()
    results, models = {}, {}
    for cost in ("model", "p"):
        full, part = fits[cost] if fits else (train(record, options=options.replace(cost=cost)),
                                              train(first_part(record), options=options.replace(cost=cost)))
        models[cost] = part
        results[cost] = {"theta": full.theta_by_name, "theta_first_80": part.theta_by_name,
                         "error_record": relative_force_error(full, record),
                         "error_last_20": relative_force_error(part, record, since=0.8)}
    names = list(EMPS_BASIS)
    lines = ["| filter | " + " | ".join(f"θ {n}" for n in names) + " | error, whole record | error, last 20% "
             "(trained on the first 80%) |", "|---|" + "---|" * (len(names) + 2),
             "| published IDIM-LS | " + " | ".join(f"{PUBLISHED[n]:.4g}" for n in names) + " | | |"]
    labels = {"model": "M_θ (model only)", "p": "J_P (λ=0.01)"}
    for cost, res in results.items():
        lines.append(f"| {labels[cost]} | " + " | ".join(f"{res['theta'][n]:.4g}" for n in names) +
                     f" | {res['error_record']:.2%} | {res['error_last_20']:.2%} |")
    text = "\n".join(lines) + "\n"
    table, report, figure = (out / name for name in REPORT_FILES)
    table.write_text(text)
    report.write_text(json.dumps({"published": PUBLISHED, "results": results}, indent=2))
    _force_figure(figure, record, models, labels)
    return text


def _force_figure(path: Path, record: Dataset, models: dict, labels: dict) -> None:
    from .core.data import preprocess
    from .plotting import pyplot, save_figure

    plt = pyplot()
    tr = preprocess(record, lowpass_hz=EMPS_LOWPASS_HZ).trajectories[0]
    split = tr.t[int(round(0.8 * len(tr)))]
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    axes[0].plot(tr.t, tr.f, "k", lw=1.0, label="measured force (100 Hz zero-phase)")
    for i, (cost, model) in enumerate(models.items()):
        f = model(tr.r, sample_rate=record.sample_rate, project_network_output=False).f
        axes[0].plot(tr.t, f, color=f"C{i}", lw=0.8, label=f"{labels[cost]}, trained on the first 80%")
        axes[1].plot(tr.t, f - tr.f, color=f"C{i}", lw=0.8, label=labels[cost])
    # The derivatives' warm-up at t = 0 (backward differences from the first sample) spikes; keep the scale
    # on the record.
    peak = float(np.max(np.abs(tr.f)))
    axes[0].set_ylim(-1.3 * peak, 1.3 * peak)
    axes[1].set_ylim(-0.3 * peak, 0.3 * peak)
    for ax in axes:
        ax.axvline(split, color="0.5", ls="--", lw=0.8)
        ax.grid(True)
    axes[0].set_ylabel("force [N]")
    axes[1].set_ylabel("prediction − measured [N]")
    axes[1].set_xlabel("time [s] (unseen data right of the dashed line)")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    save_figure(fig, path)
