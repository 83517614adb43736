# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Running a filter on references and measuring errors: the one definition of each error figure.

:func:`error_metrics` is used for feedforward errors (``f − f̂``), tracking
errors (``r − y``) and the study alike, with the same keys everywhere: ``rms``,
``max_abs``, ``relative`` (``‖e‖/‖reference‖``, ``None`` when the reference is
all zero, so JSON never holds a bare NaN) and ``n_samples``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterator

import numpy as np

from .errors import PGNNError

if TYPE_CHECKING:  # torch stays unloaded for users of error_metrics (the plant node)
    from .data import Dataset, Trajectory
    from .model import FeedforwardFilter, FeedforwardOutput

__all__ = ["error_metrics", "predict_dataset", "evaluate_model", "relative_error", "training_conditioning"]


def relative_error(estimate: np.ndarray, truth: np.ndarray) -> float | None:
    """``‖estimate − truth‖ / ‖truth‖``; ``None`` when ``truth`` is all zero."""
    norm = float(np.linalg.norm(truth))
    return float(np.linalg.norm(np.asarray(estimate) - np.asarray(truth)) / norm) if norm > 0 else None


def error_metrics(error: np.ndarray, reference: np.ndarray | None = None) -> dict:
    """RMS, maximum |e|, and (with ``reference``) ``‖e‖/‖reference‖`` of an error signal (any shape)."""
    e = np.asarray(error, dtype=np.float64)
    out = {"rms": float(np.sqrt(np.mean(e**2))) if e.size else 0.0,
           "max_abs": float(np.max(np.abs(e))) if e.size else 0.0, "n_samples": int(e.shape[0]) if e.ndim else 1}
    if reference is not None:
        norm = float(np.linalg.norm(reference))
        out["relative"] = float(np.linalg.norm(e) / norm) if norm > 0 else None
    return out


def predict_dataset(model: "FeedforwardFilter", references: "Dataset", *,
                    project_network_output: "bool | str | None" = None
                    ) -> "Iterator[tuple[Trajectory, FeedforwardOutput]]":
    """Run the filter on every reference; yields ``(trajectory, output)``.

    Errors name the file and the trajectory.
    """
    for tr in references.trajectories:
        try:
            out = model(tr.r, sample_rate=references.sample_rate, project_network_output=project_network_output)
        except PGNNError as exc:
            raise type(exc)(f"{references.source}: trajectory {tr.trajectory_id!r}: {exc}") from None
        yield tr, out


def training_conditioning(model: "FeedforwardFilter") -> dict:
    """The low-pass and decimation the model's training data went through (``lowpass_hz``, ``decimate``)."""
    record = (model.metadata.get("dataset") or {}).get("preprocessing") or {}
    return {"lowpass_hz": record.get("lowpass_hz"), "decimate": int(record.get("decimate") or 1)}


def evaluate_model(model: "FeedforwardFilter", dataset: "Dataset", *,
                   project_network_output: "bool | str | None" = None, condition: bool = True) -> dict:
    """Feedforward errors ``f − f̂`` per trajectory and overall (see :func:`error_metrics`), and the filter's warnings.

    ``warnings`` maps a trajectory id to the filter's warnings on it (a
    trajectory that starts moving, or leaves the training data's range).

    With ``condition`` (the default) the measured data are first low-passed and
    decimated as the model's training data were (:func:`training_conditioning`):
    a model trained on a quantised recording low-passed at 100 Hz is judged on
    the same recording low-passed at 100 Hz, not on twice-differentiated
    encoder steps, and a decimated model on data at its own rate.
    """
    if condition:
        from .data import preprocess

        dataset = preprocess(dataset, **training_conditioning(model))
    per, warnings, fs, fhs = {}, {}, [], []
    for tr, out in predict_dataset(model, dataset, project_network_output=project_network_output):
        per[tr.trajectory_id] = error_metrics(out.f - tr.f, tr.f)
        if out.warnings:
            warnings[tr.trajectory_id] = list(out.warnings)
        fs.append(out.f)
        fhs.append(tr.f)
    f, f_hat = np.concatenate(fs), np.concatenate(fhs)
    return {"trajectories": per, "overall": error_metrics(f - f_hat, f_hat), "warnings": warnings}
