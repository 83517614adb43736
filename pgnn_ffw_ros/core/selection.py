# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Choices made from the data: λ, the coordinates of the region, and whether to project at inference.

Each choice holds out whole trajectories, as a new reference is a whole new
trajectory (Π₂(r) depends on all of it), or the end of the only one:

* **λ** (``lam auto``): K-fold over trajectories, ``K = min(5, N_D)``; J_P is
  trained for every λ of :data:`LAMBDA_GRID` on each fold's training part,
  warm-started along the grid from large to small λ, and scored by the relative
  error ``‖f − f̂‖ / ‖f̂‖`` on its held-out part.  The chosen λ is the largest
  whose mean error is within one standard error of the best (the
  one-standard-error rule: the most regularised model that the data cannot
  tell from the best).  Then J_P is trained on all data with it.  One
  trajectory is split in time, as below: one split has no standard error, so
  its λ is the one of the lowest held-out error.
* **the region** (``region auto``): J_P is trained once without the penalty, and
  each network input scores its influence on the output,
  ``s_i = mean_k |∂C_φ/∂x_i| · std(x_i)`` (a change of one standard deviation,
  in output units).  Coordinates with ``s_i ≥`` :data:`REGION_SCORE_THRESHOLD`
  ``· max_j s_j`` are bounded, to the data's range on them; the others are
  free.  If the network does nothing (``max_j s_j <`` :data:`REGION_NOISE_FLOOR`
  ``· std(f̂)``), no coordinate is bounded and the training goes on without the
  penalty, saying so.
* **projection** (``project_network_output auto``): on ``validation_folds``
  folds the filter is evaluated on its held-out trajectories with and without
  ``Π₂(r)``; the model file records both errors, and projection is recommended
  only if it lowers the error clearly in every fold (:data:`PROJECTION_GAIN`).
  With ``lam auto`` the sweep's folds at the chosen λ give the errors, under
  the same rule.
  A dataset of one trajectory (a continuous excitation, a recording without
  rests) is split in time instead, for λ, projection and the check below:
  the filter is trained on its first :data:`TIME_SPLIT` and scored on the rest, run over the whole trajectory so
  that the scored part starts without a derivative's warm-up.
* **whether the network helps at all**, for every cost with a network (J_P,∞ too, which projects by
  construction): the same folds also fit the physics
  model alone (closed form; ``fixed_theta`` if given) and score it on the same held-out trajectories.
  Where the network's held-out error, as inference will run it, is not below
  that (:func:`network_gain_warning`), the training warns: on new references
  the filter would do worse than its model alone.  Where it is at least
  :data:`NETWORK_DROP_RATIO` times that (:func:`network_drop_due`), the network
  fits the data's noise, not the machine, and training drops it
  (``drop_unhelpful_network``): the filter is the model alone.

What was chosen, and why, goes into ``metadata["selection"]`` and
``metadata["projection"]``.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
import torch

from .data import Dataset
from .errors import PGNNError, TrainingConfigError
from .options import AUTO
from .region import RegionSpec
from .signals import ROUNDOFF_SHARE
from .training_options import TrainingOptions

__all__ = ["LAMBDA_GRID", "REGION_SCORE_THRESHOLD", "REGION_NOISE_FLOOR", "trajectory_folds", "direction_groups",
           "validation_splits", "validation_error", "choose_lambda", "choose_region", "recommend_projection",
           "projection_from_fold_errors", "region_scores", "PROJECTION_GAIN", "choices_made", "model_only_error",
           "network_gain_warning", "network_drop_due", "NETWORK_DROP_RATIO", "model_alone_options",
           "what_was_trained"]

#: λ swept by ``lam auto``: one per decade, 1e-4 … 1e2.
LAMBDA_GRID = (1e2, 1e1, 1.0, 1e-1, 1e-2, 1e-3, 1e-4)
#: A coordinate is bounded when its score reaches this fraction of the largest.
REGION_SCORE_THRESHOLD = 0.05
#: Below this fraction of std(f̂), the network's largest score is round-off: nothing to bound.
REGION_NOISE_FLOOR = ROUNDOFF_SHARE
#: Where the network's held-out error, as inference runs it, is at least this many times the physics model
#: alone's, training drops the network (``drop_unhelpful_network``).  On 100 simulated closed-loop JointState
#: recordings (back-and-forth, one-directional, with rests, sine sweeps; plain, gravity, cogging and spring
#: plants; encoder steps of 1e-6 or 1e-5 of the moves' scale, effort noise up to 0.03 N per kg; README), 24
#: reached 2×, and dropping their networks made 43 of their 45 test moves better (by up to 107×) and 2 worse
#: (1.7× and 2.1×).  Below 2× lie the cogging plants on which the network is worse held out but better on a
#: larger move (the study's: 1.13–1.52× held out, 2× better on its dissimilar reference), so those only warn.
NETWORK_DROP_RATIO = 2.0
#: Iterations of each warm-started λ after the first, as a fraction of ``lbfgs_iterations``.
_WARM_FRACTION = 1 / 3


#: The share of a one-trajectory dataset that validation trains on; the rest is held out (a split in time).
TIME_SPLIT = 0.8


#: A trajectory moves in a direction when it travels that way by this share of the dataset's longest travel.
DIRECTION_SHARE = 0.1


def direction_groups(dataset: Dataset) -> list[str]:
    """Which directions each trajectory moves in: ``"+"``, ``"-"``, ``"+-"`` or ``""`` (it holds still).

    A trajectory moves forward when its largest forward travel, ``max_k (r_k − min_{i≤k} r_i)``, passes
    :data:`DIRECTION_SHARE` of the longest travel in the dataset, either way; backward likewise.  Travel,
    not velocity: a sensor's noise at rest travels nowhere.
    """
    travel = [(float(np.max(tr.r - np.minimum.accumulate(tr.r))), float(np.max(np.maximum.accumulate(tr.r) - tr.r)))
              if len(tr) else (0.0, 0.0) for tr in dataset.trajectories]
    threshold = DIRECTION_SHARE * max((max(t) for t in travel), default=0.0)
    return [("+" if forward > threshold else "") + ("-" if backward > threshold else "")
            for forward, backward in travel]


def trajectory_folds(n_trajectories: int, k: int, *, groups: Sequence[str] | None = None
                     ) -> list[tuple[list[int], list[int]]]:
    """``k`` (training, held-out) splits of whole trajectories, dealt round the folds group by group.

    The trajectories are taken group by group (groups in order of first
    appearance, each in its own order), and the ``p``-th goes to fold
    ``p mod k``: with one group (the default), trajectory ``j`` is held out in
    fold ``j mod k``.  With ``groups`` from :func:`direction_groups`, every fold
    holds out, and trains on, each direction the data move in: moves there and
    back cut at their rests alternate, and ``j mod 2`` would train each fold
    on one direction and score it on the other, whose friction its network
    never saw (held-out errors 10× the model alone's, for a filter 10× better
    than it on new moves).  A group of fewer than ``k`` trajectories cannot be
    held out in every fold and trained on in every fold, so it is only trained
    on (unless every group is that small): two moves forward and one back, held
    out as {forward, back} and {forward}, trained one fold on the forward move
    alone and scored it on the move back.
    """
    groups = list(groups) if groups is not None else [""] * n_trajectories
    if len(groups) != n_trajectories:
        raise ValueError(f"groups names {len(groups)} trajectories, not {n_trajectories}")
    order = sorted(range(n_trajectories), key=lambda j: (groups.index(groups[j]), j))
    dealt = [j for j in order if groups.count(groups[j]) >= k] or order
    fold_of = {j: p % k for p, j in enumerate(dealt)}
    return [([j for j in range(n_trajectories) if fold_of.get(j) != fold],
             sorted(j for j in dealt if fold_of[j] == fold)) for fold in range(k)]


def validation_error(model, held_out: Dataset, *, project: bool, since: float = 0.0) -> float:
    """``‖f − f̂‖ / ‖f̂‖`` over the held-out trajectories, the filter projected or not.

    With ``since``, the filter runs over each whole trajectory and only its
    samples from ``round(since · N_j)`` on are counted (a split in time).
    """
    err = norm = 0.0
    for tr in held_out.trajectories:
        k = int(round(since * len(tr)))
        f = model(tr.r, sample_rate=held_out.sample_rate, project_network_output=project).f
        err += float(np.sum((f[k:] - tr.f[k:]) ** 2))
        norm += float(np.sum(tr.f[k:] ** 2))
    return math.sqrt(err / norm) if norm > 0 else math.sqrt(err)


def model_only_error(train_part: Dataset, held_out: Dataset, options: TrainingOptions, *,
                     since: float = 0.0) -> float:
    """The held-out error of the physics model alone: fitted in closed form on ``train_part``, or ``fixed_theta``."""
    from .model import FeedforwardFilter
    from .training import train_once

    if options.fixed_theta is not None:
        model = FeedforwardFilter(options.basis, train_part.sample_rate, np.asarray(options.fixed_theta))
    else:
        model = train_once(train_part, options=model_alone_options(options))
    return validation_error(model, held_out, project=False, since=since)


def model_alone_options(options: TrainingOptions) -> TrainingOptions:
    """``options`` for the physics model alone: cost ``model`` (closed form), without what only a network uses."""
    return options.replace(cost="model", region=None, validation_folds=0)


def _lambda_path(args) -> tuple[float, list[tuple[float, float, float]]]:
    """One split: the model-only error, and J_P along the λ grid, warm-started (λ, error unprojected, projected).

    ``args`` is ``(train_part, held_out, since, options)``: ``since`` as in :func:`validation_error`.
    """
    train_part, held_out, since, options = args
    from .training import train_once

    torch.set_num_threads(1)
    baseline = model_only_error(train_part, held_out, options, since=since)
    out, previous = [], None
    warm_iterations = max(1, int(round(options.lbfgs_iterations * _WARM_FRACTION)))
    for lam in LAMBDA_GRID:
        opts = options.replace(lam=lam, lbfgs_iterations=options.lbfgs_iterations if previous is None
                               else warm_iterations)
        previous = train_once(train_part, options=opts, warm_start=previous)
        out.append((lam, validation_error(previous, held_out, project=False, since=since),
                    validation_error(previous, held_out, project=True, since=since)))
    return baseline, out


def validation_splits(dataset: Dataset, k: int) -> list[tuple[Dataset, Dataset, float]]:
    """The ``(train_part, held_out, since)`` of each validation split; ``since`` as in :func:`validation_error`.

    ``k`` folds of whole trajectories, dealt by direction (:func:`trajectory_folds`); a dataset of one
    trajectory has one split, in time: its first :data:`TIME_SPLIT` against the rest.
    """
    if len(dataset) == 1:
        return [(dataset.first_part(TIME_SPLIT), dataset, TIME_SPLIT)]
    folds = trajectory_folds(len(dataset), k, groups=direction_groups(dataset))
    return [(dataset.subset(tr), dataset.subset(va), 0.0) for tr, va in folds]


def choose_lambda(dataset: Dataset, options: TrainingOptions, *, map: Callable = map) -> tuple[float, dict]:
    """λ by validation and the one-standard-error rule; returns λ and the record of the sweep.

    On ``K`` folds of whole trajectories the chosen λ is the largest whose mean
    held-out error is within one standard error of the lowest.  A dataset of one
    trajectory has one split, in time, and no standard error: λ is the one of the
    lowest error on the held-out rest.

    Raises
    ------
    TrainingConfigError
        For one trajectory whose first part cannot be trained on alone (it does not excite the basis).
    """
    base = options.replace(lam=0.01, validation_folds=0)
    splits = [(*split, base) for split in validation_splits(dataset, min(5, len(dataset)))]
    k = len(splits)
    try:
        baselines, paths = zip(*map(_lambda_path, splits))
    except PGNNError as exc:
        if k > 1:
            raise
        raise TrainingConfigError(f"lam auto on one trajectory trains on its first {TIME_SPLIT:.0%} and scores the "
                                  f"rest, and that part cannot be trained on alone ({exc}); give lam a value, or "
                                  "record more trajectories (a recording is cut at rests: see --split-at-rest)",
                                  option="lam") from None
    errors = np.array([[e for _, e, _ in path] for path in paths])  # folds × λ
    projected = np.array([[p for _, _, p in path] for path in paths])
    mean = errors.mean(axis=0)
    se = errors.std(axis=0, ddof=1) / math.sqrt(k) if k > 1 else np.zeros_like(mean)
    best = int(np.argmin(mean))
    within = [i for i in range(len(LAMBDA_GRID)) if mean[i] <= mean[best] + se[best]]
    chosen = max(within, key=lambda i: LAMBDA_GRID[i])
    rule = ("one-standard-error: the largest λ within one standard error of the lowest mean validation error"
            if k > 1 else f"the lowest validation error on one split in time (trained on the first {TIME_SPLIT:.0%}, "
                          "the rest held out), which has no standard error")
    record = {"grid": list(LAMBDA_GRID), "folds": k, "mean_error": mean.tolist(), "standard_error": se.tolist(),
              "mean_error_projected": projected.mean(axis=0).tolist(), "fold_errors": errors.tolist(),
              "fold_errors_projected": projected.tolist(), "fold_errors_model_only": list(baselines),
              "best": LAMBDA_GRID[best], "chosen": LAMBDA_GRID[chosen], "rule": rule}
    return float(LAMBDA_GRID[chosen]), record


def region_scores(model, dataset: Dataset) -> np.ndarray:
    """``s_i = mean_k |∂C_φ/∂x_i(x_k)| · std(x_i)`` over every sample of the dataset, per network input."""
    from .model import network_inputs

    x = torch.from_numpy(np.concatenate([network_inputs(tr.r, dataset.sample_rate, model.network_input_names)
                                         for tr in dataset.trajectories])).requires_grad_(True)
    (grad,) = torch.autograd.grad(model.network(x).sum(), x)
    return grad.abs().mean(dim=0).numpy() * x.detach().numpy().std(axis=0)


def choose_region(dataset: Dataset, options: TrainingOptions) -> tuple[str | None, dict]:
    """The region of ``region auto``: a box on the coordinates the nonlinearity depends on (module docstring)."""
    from .model import network_inputs
    from .training import train_once

    probe = train_once(dataset, options=options.replace(region=None, lam=0.01 if options.lam == AUTO else options.lam,
                                                        validation_folds=0))
    names = probe.network_input_names
    scores = region_scores(probe, dataset)
    f_std = float(np.std(np.concatenate([tr.f for tr in dataset.trajectories])))
    record = {"scores": dict(zip(names, scores.tolist())), "threshold": REGION_SCORE_THRESHOLD,
              "rule": f"bound the coordinates scoring >= {REGION_SCORE_THRESHOLD:g} x the largest score, "
                      "score = mean |dC/dx_i| * std(x_i)"}
    if scores.max() < REGION_NOISE_FLOOR * max(f_std, 1e-300):
        record.update(chosen=[], note="no coordinate passes: the network's output is round-off on these data, so "
                                      "it trains without the outside-region penalty")
        return None, record
    chosen = [n for n, s in zip(names, scores) if s >= REGION_SCORE_THRESHOLD * scores.max()]
    x = np.concatenate([network_inputs(tr.r, dataset.sample_rate, names) for tr in dataset.trajectories])
    bounds = []
    for name in chosen:
        column = x[:, names.index(name)]
        bounds.append((name, float(column.min()), float(column.max())))
    region = str(RegionSpec(auto=False, bounds=tuple(bounds)))
    record.update(chosen=chosen, region=region)
    return region, record


#: Projection is recommended only when it lowers the held-out error by this factor in every fold.  Projecting
#: throws away whatever the network learned in the model's output space, and the fold models see less data
#: than the final one, which favours projection: one fold whose model went wrong both ways must not decide.
PROJECTION_GAIN = 0.9


def recommend_projection(dataset: Dataset, options: TrainingOptions) -> dict:
    """Held-out errors with and without Π₂(r) on ``validation_folds`` folds, and whether to project.

    The folds are :func:`validation_splits`' (one trajectory: one split in time).  Projects
    when, in every fold, the held-out error projected is at most :data:`PROJECTION_GAIN` times
    the error not projected.  A J_P,∞ filter projects by construction (eq. (21)), so
    only its error as inference runs it is measured, beside the model alone's
    (:func:`network_gain_warning`).
    """
    from .costs import cost_spec
    from .training import train_once

    always = cost_spec(options.cost).projects_network
    outcome = ("no check of the network; J_P,∞ projects by construction" if always else
               "no recommendation, auto does not project")
    one = len(dataset) == 1
    k = min(options.validation_folds, len(dataset))
    if k < 1 or (k < 2 and not one):
        return {"project": always, "note": f"{len(dataset)} trajectory(ies): nothing to hold out, so {outcome}"}
    errs = {False: [], True: [], "model": []}
    try:
        for train_part, held_out, since in validation_splits(dataset, k):
            model = train_once(train_part, options=options.replace(validation_folds=0))
            for project in (True,) if always else (False, True):
                errs[project].append(validation_error(model, held_out, project=project, since=since))
            errs["model"].append(model_only_error(train_part, held_out, options, since=since))
    except PGNNError as exc:  # one trajectory's first part: too short, or it does not excite the basis (Assumption 3)
        if not one:
            raise
        return {"project": always, "note": f"one trajectory, and its first {TIME_SPLIT:.0%} cannot be trained on "
                                           f"alone ({exc}); {outcome}"}
    source = (f"one trajectory split in time: trained on its first {TIME_SPLIT:.0%}, the rest held out" if one
              else "held-out trajectories")
    return projection_from_fold_errors(None if always else errs[False], errs[True], source=source,
                                       model_only=errs["model"])


def projection_from_fold_errors(unprojected, projected, *, source: str, model_only=None) -> dict:
    """The recommendation from each fold's held-out error without and with Π₂(r).

    The rule of :func:`recommend_projection`; ``source`` says which folds measured the errors, and
    ``model_only`` (optional) are the same folds' errors of the physics model alone.
    ``unprojected`` ``None``: the filter projects by construction (J_P,∞), and the record says so.
    """
    projected = [float(e) for e in projected]
    if unprojected is None:
        out = {"project": True, "error_projected": float(np.mean(projected)), "fold_errors": projected,
               "folds": len(projected), "method": f"{source}, relative error ‖f − f̂‖/‖f̂‖; J_P,∞ projects by "
                                                  "construction, so only its projected error is measured"}
    else:
        unprojected = [float(e) for e in unprojected]
        ratios = [p / u if u > 0 else math.inf for p, u in zip(projected, unprojected)]
        out = {"project": all(q <= PROJECTION_GAIN for q in ratios), "error_projected": float(np.mean(projected)),
               "error_unprojected": float(np.mean(unprojected)), "fold_ratios": ratios, "folds": len(ratios),
               "method": f"{source}, relative error ‖f − f̂‖/‖f̂‖; projects only if every fold's error "
                         f"projected is at most {PROJECTION_GAIN:g}× its error not projected"}
    if model_only is not None:
        out["error_model_only"] = float(np.mean([float(e) for e in model_only]))
    return out


def network_gain_warning(projection: dict, *, projected: bool, dropped: bool = False) -> str | None:
    """A warning when the network, run as inference will run it, does not beat the model alone on held-out data.

    ``projection`` is the record of :func:`projection_from_fold_errors`; the
    comparison is of the mean held-out errors over the same folds.  Relative
    errors at round-off (:data:`~pgnn_ffw_ros.core.signals.ROUNDOFF_SHARE`: a
    linear plant, fitted exactly either way) say nothing, whichever is larger.
    ``dropped``: the sentence for a filter whose network training dropped
    (:func:`network_drop_due`).
    """
    baseline = projection.get("error_model_only")
    if baseline is None:
        return None
    with_network = projection["error_projected" if projected else "error_unprojected"]
    if with_network < baseline or with_network <= ROUNDOFF_SHARE:
        return None
    how = "projected" if projected else "not projected"
    held_out, where = (("held-out trajectories", f"{projection['folds']} folds") if projection["folds"] > 1 else
                       ("held-out data", f"trained on the first {TIME_SPLIT:.0%} of one trajectory, the rest held out"))
    evidence = (f"the network does not lower the error on {held_out}: {with_network:.3g} with it ({how}) "
                f"against {baseline:.3g} for the physics model alone ({where})")
    if dropped:
        return (evidence + f", at least {NETWORK_DROP_RATIO:g}× that: the network fits the data's noise, not the "
                "machine, so it was dropped and this filter is the physics model alone (cost model); more varied "
                "or less noisy training moves, or a low-pass, may let a network help, and "
                "drop_unhelpful_network false keeps it")
    return (evidence + ", so on new references this filter can do worse than its model alone; more varied "
            "training moves, other network_inputs or a larger network may help, or train cost model")


def network_drop_due(projection: dict, *, projected: bool) -> bool:
    """Whether the network's held-out error is at least :data:`NETWORK_DROP_RATIO` times the model alone's.

    The same comparison as :func:`network_gain_warning` (which warns from
    1×), and never where that one is silent (round-off).
    """
    if network_gain_warning(projection, projected=projected) is None:
        return False
    with_network = projection["error_projected" if projected else "error_unprojected"]
    return with_network >= NETWORK_DROP_RATIO * projection["error_model_only"]


def what_was_trained(model) -> str:
    """The filter's cost, and the cost whose network training dropped (:func:`network_drop_due`)."""
    dropped = model.metadata.get("network_dropped")
    return model.cost if dropped is None else f"{model.cost} (the network of cost {dropped['cost']} was dropped)"


def choices_made(model) -> list[str]:
    """What the data chose for a trained model, one line each (only where a choice was left to them)."""
    from .signals import DERIVATIVE_NAMES

    chosen = model.metadata.get("selection", {})
    lines = []
    auto = model.metadata.get("dataset", {}).get("preprocessing", {}).get("lowpass_auto")
    if auto and auto["suggested_lowpass_hz"]:
        lines.append(f"lowpass auto: {DERIVATIVE_NAMES[auto['order']]} of r was about {auto['share']:.0%} noise, so "
                     f"r and f were low-passed at {auto['suggested_lowpass_hz']:g} Hz")
    edge = model.metadata.get("dataset", {}).get("preprocessing", {}).get("edge_trimmed")
    if edge:
        short = f"; {len(edge['left_out'])} no longer than twice that were left out" if edge["left_out"] else ""
        lines.append(f"low-pass edge: {edge['trajectories']} trajectory(ies) end moving and lost their last "
                     f"{edge['samples']} samples, where the zero-phase filter is off{short}")
    if "region" in chosen:
        r = chosen["region"]
        lines.append(r.get("note") or f"region auto bounded {r['chosen']}: {r['region']} (scores {r['scores']})")
    if "lam" in chosen:
        how = (f"{chosen['lam']['folds']}-fold, one-standard-error rule" if chosen["lam"]["folds"] > 1 else
               f"one trajectory split in time at {TIME_SPLIT:.0%}, the lowest held-out error")
        lines.append(f"lam auto chose λ = {chosen['lam']['chosen']:g} ({how})")
    return lines
