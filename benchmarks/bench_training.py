# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Training speed, quality and scale, on one core.

    python benchmarks/bench_training.py [--smoke]

The trainings in this process and the scale run keep freed memory for reuse, as
trainer_node and ``pgnn-ffw`` do (:func:`~pgnn_ffw_ros.allocator.reuse_freed_memory`).

* **Every cost**: the default training's wall time and iterations on the
  paper dataset, and the optimiser itself (L-BFGS, every parameter, the same
  iterations) on the stacked data beside the baseline: the same optimiser on a
  cost that loops over the trajectories with per-trajectory tensors.
* **Quality**: J_P with the defaults against the schedule it replaced
  (``study.PAPER_SCHEDULE``: 50 L-BFGS, 2000 Adam, 50 polish, no variable
  projection), over 5 seeds: wall time, θ and the similar reference's error.
  The replaced schedule's result is also continued to convergence (:data:`CONTINUED`
  more L-BFGS iterations from it): how far the replaced θ was from its own
  optimum, whether the default lands at that optimum or at another local
  minimum of the network, and which of the two has the lower loss.
* **λ auto**: ``train`` with ``lam auto`` (K-fold over trajectories, the λ
  grid warm-started, folds in a pool of 2 one-thread workers) against one
  default J_P training on the paper dataset, the mean of one just before and
  one just after.
* **Scale**: 100 trajectories of 1e4 samples, trained with the defaults
  (``train``, including the projection recommendation), in a subprocess; and
  the peak RSS of three subprocesses, one after another on the first core while the scale run
  finishes on the second, training 1e5, 1e6 and 2e6 samples (5 L-BFGS iterations: the memory does
  not depend on how many, 360.4 B/sample at 1e6 against 360.5 with 20),
  each above its RSS just before training, after a warm-up training on two trajectories (the peak is
  reset there, as bench_core does, so that the imports' and the data's own peak cannot hide the
  training's).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import MEASURED_MALLOC_ENV, Target, emit, parser, table  # noqa: E402

SCALE = """
import json, sys, time
import numpy as np, torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[4])
from common import reset_peak_rss, status_bytes
from pgnn_ffw_ros.core.data import Dataset, Trajectory
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.training import TrainingOptions, train
from pgnn_ffw_ros.scenario import dataset_bounds
n_traj, length, full = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "full"
if full:  # as trainer_node and pgnn-ffw train (the peak-RSS runs set their own allocator in the environment)
    from pgnn_ffw_ros.allocator import reuse_freed_memory
    reuse_freed_memory()
plant, trajs = StribeckPlant(), []
for j, b in enumerate(dataset_bounds(n_traj, seed=7)):
    r = b.sample(1000.0)[:length]
    r = np.concatenate([r, np.full(length - r.size, r[-1])])  # the move, then at rest
    trajs.append(Trajectory(str(j), np.arange(length) / 1000.0, r, plant.inverse(r, 1000.0)))
data = Dataset(trajs, 1000.0, source="scale")
options = TrainingOptions() if full else TrainingOptions(lbfgs_iterations=5, validation_folds=0)
if not full:  # torch's and the package's lazy set-up first, so that the peak is the data's alone
    train(Dataset(trajs[:2], 1000.0, source="warm-up"), options=TrainingOptions(lbfgs_iterations=2,
                                                                                validation_folds=0))
before = reset_peak_rss()
t = time.perf_counter()
model = train(data, options=options)
print(json.dumps({"samples": data.n_samples, "seconds": time.perf_counter() - t,
                  "rss_before_mb": before / 2**20, "peak_rss_mb": status_bytes("VmHWM") / 2**20,
                  "iterations": model.metadata["training"]["iterations"]}))
"""


#: L-BFGS iterations that continue the replaced schedule's result.  400 moved θ as far as 1000 to within
#: 0.001 percentage points on seeds 1-3 (0.458/0.150/0.421% against 0.458/0.150/0.422%, 2026-12-23 on the
#: 2-core EPYC); 200 left seed 3 at 0.151% of its 0.42%.
CONTINUED = 400


def _scale(n_traj: int, length: int, full: bool) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SCALE, str(n_traj), str(length), "full" if full else "memory",
                             str(Path(__file__).parent)],
                            env=dict(os.environ, **({} if full else MEASURED_MALLOC_ENV)),
                            stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"the scale subprocess failed ({proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def _lbfgs(objective, params, iterations: int) -> tuple[float, int]:
    """Seconds and objective evaluations of ``iterations`` L-BFGS iterations (the training's settings)."""
    import torch

    opt = torch.optim.LBFGS(params, max_iter=iterations, history_size=50, line_search_fn="strong_wolfe",
                            tolerance_grad=0.0, tolerance_change=0.0)
    evaluations = [0]

    def closure():
        opt.zero_grad()
        loss = objective()
        loss.backward()
        evaluations[0] += 1
        return loss

    t = time.perf_counter()
    opt.step(closure)
    return time.perf_counter() - t, evaluations[0]


def _optimiser_pair(dataset, cost: str, iterations: int) -> dict:
    """The same L-BFGS on the stacked cost and on a cost looping over per-trajectory tensors."""
    import torch

    from pgnn_ffw_ros.core.costs import cost_spec
    from pgnn_ffw_ros.core.model import Approximator
    from pgnn_ffw_ros.core.training import TrainingOptions, least_squares_theta, stack_dataset

    options = TrainingOptions(cost=cost)
    spec, names = cost_spec(cost), options.input_names
    data = stack_dataset(dataset, options.basis_spec, names)
    pieces = [(stack_dataset(dataset.subset([j]), options.basis_spec, names), len(tr) / data.n_samples)
              for j, tr in enumerate(dataset.trajectories)]

    def fresh():
        net = Approximator(len(names), options.hidden, options.activation, input_names=names,
                           generator=torch.Generator().manual_seed(0))
        net.fit_normalisation(data.inputs.numpy())
        theta = torch.from_numpy(least_squares_theta(data)).requires_grad_(spec.trains_theta)
        return net, theta, ([theta] if spec.trains_theta else []) + list(net.parameters())

    out = {}
    net, theta, params = fresh()
    out["stacked"] = _lbfgs(lambda: spec.loss(theta, net(data.inputs), data, options.lam), params, iterations)
    net, theta, params = fresh()
    out["loop"] = _lbfgs(lambda: sum(w * spec.loss(theta, net(d.inputs), d, options.lam) for d, w in pieces),
                         params, iterations)
    return out


def _costs(dataset, iterations: int, smoke: bool) -> list:
    from pgnn_ffw_ros.core.costs import COST_NAMES
    from pgnn_ffw_ros.core.training import TrainingOptions, train_once

    rows = []
    for cost in COST_NAMES:
        options = TrainingOptions(cost=cost, lbfgs_iterations=20) if smoke else TrainingOptions(cost=cost)
        model = train_once(dataset, options=options)
        st = model.metadata["training"]
        row = [cost, f"{st['seconds']:.2f}", st["iterations"]]
        if cost == "model":
            rows.append(row + ["closed form"] * 3)
            continue
        pair = _optimiser_pair(dataset, cost, iterations)
        (ts, es), (tl, el) = pair["stacked"], pair["loop"]
        rows.append(row + [f"{ts:.2f} ({es} evaluations)", f"{tl:.2f} ({el} evaluations)", f"{tl / ts:.1f}×"])
    return rows


def _theta_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _quality(dataset, seeds: int, smoke: bool) -> tuple[list, list[Target]]:
    from pgnn_ffw_ros.core.training import TrainingOptions, train_once
    from pgnn_ffw_ros.study import PAPER_SCENARIO, evaluate_on_references
    from pgnn_ffw_ros.study.definitions import PAPER_SCHEDULE

    refs = PAPER_SCENARIO.references(PAPER_SCENARIO.plant())
    schedule = dict(PAPER_SCHEDULE)
    if smoke:
        schedule.update(lbfgs_iterations=10, max_iterations=20, polish_iterations=5)
    rows, worst_theta, worst_ratio, times, moved, thetas = [], 0.0, 0.0, [], [], {"today": [], "new": []}
    for seed in range(seeds):
        base = TrainingOptions(seed=seed, validation_folds=0)
        today = train_once(dataset, options=base.replace(**schedule))
        new = train_once(dataset, options=base.replace(lbfgs_iterations=20) if smoke else base)
        continued = train_once(dataset, options=base.replace(lbfgs_iterations=50 if smoke else CONTINUED),
                               warm_start=today)
        err = {k: evaluate_on_references(m, refs)["similar"]["relative"] for k, m in
               (("today", today), ("new", new))}
        d = _theta_distance(new.theta, today.theta)
        ratio = err["new"] / err["today"]
        worst_theta, worst_ratio = max(worst_theta, d), max(worst_ratio, ratio)
        t_today, t_new = today.metadata["training"]["seconds"], new.metadata["training"]["seconds"]
        times.append(t_new)
        moved.append(_theta_distance(today.theta, continued.theta))
        thetas["today"].append(today.theta)
        thetas["new"].append(new.theta)
        rows.append([seed, f"{t_today:.1f}", f"{t_new:.1f}", f"{continued.metadata['training']['seconds']:.1f}",
                     f"{100 * d:.2f}%",
                     f"{100 * _theta_distance(today.theta, continued.theta):.2f}%",
                     f"{100 * _theta_distance(new.theta, continued.theta):.2f}%",
                     f"{err['today']:.2e}", f"{err['new']:.2e}", f"{ratio:.2f}",
                     *(f"{m.metadata['training']['final_loss']:.2e}" for m in (today, continued, new))])
    spread = {k: max(_theta_distance(a, b) for a in v for b in v) for k, v in thetas.items()}
    targets = [Target("J_P on the paper dataset in ≤ 5 s on one core", f"{max(times):.2f} s (slowest of {seeds} seeds)",
                      max(times) <= 5.0),
               Target("J_P θ within 0.1% of the replaced schedule's",
                      f"{100 * worst_theta:.2f}% (largest ‖Δθ‖/‖θ‖; continued, the replaced schedule's θ moves "
                      f"{100 * min(moved):.2f}–{100 * max(moved):.2f}%; across seeds, the replaced schedule's θ "
                      f"differ by up to {100 * spread['today']:.2f}%, the default's by {100 * spread['new']:.2f}%)",
                      worst_theta <= 1e-3),
               Target("J_P similar-reference error ≤ 1.2× the replaced schedule's",
                      f"{worst_ratio:.2f}× (largest of {seeds} seeds)", worst_ratio <= 1.2)]
    return rows, targets


def _lam_auto(dataset, smoke: bool) -> Target:
    """``lam auto`` against one default training, measured just before it and again just after.

    The baseline is the mean of the two, so that a phase of the machine that
    slows the minute of the sweep slows its baseline too.
    """
    from concurrent.futures import ProcessPoolExecutor

    from pgnn_ffw_ros.core.training import TrainingOptions, train, train_once
    from pgnn_ffw_ros.study.runner import one_thread

    options = TrainingOptions(lbfgs_iterations=20) if smoke else TrainingOptions()

    def single() -> float:
        return train_once(dataset, options=options).metadata["training"]["seconds"]

    before = single()
    with ProcessPoolExecutor(max_workers=2, initializer=one_thread) as pool:
        t = time.perf_counter()
        model = train(dataset, options=options.replace(lam="auto"), map=pool.map)
        auto = time.perf_counter() - t
    after = single()
    baseline = (before + after) / 2
    sweep = model.metadata["selection"]["lam"]
    print(f"\nlam auto: {auto:.1f} s (one training {before:.1f} s before it, {after:.1f} s after), chose "
          f"λ = {sweep['chosen']:g} from {len(sweep['grid'])} values on {sweep['folds']} folds (the one-standard-error "
          "rule)")
    return Target("lam auto within 10× one training (2 workers)", f"{auto:.1f} s vs {baseline:.1f} s "
                  f"({auto / baseline:.1f}×; one training {before:.1f} s before, {after:.1f} s after)",
                  auto <= 10 * baseline)


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    import torch

    from pgnn_ffw_ros.allocator import reuse_freed_memory
    from pgnn_ffw_ros.scenario import paper_dataset

    torch.set_num_threads(1)
    reuse_freed_memory()  # as the trainer node and pgnn-ffw train their models
    smoke = args.smoke
    dataset = paper_dataset(n=3) if smoke else paper_dataset()
    # The scale run takes the second core while this process measures on the first.
    scale = _scale(4, 1000, False) if smoke else _scale(100, 10_000, True)
    phases, t = {}, time.perf_counter()
    cost_rows = _costs(dataset, 10 if smoke else 100, smoke)
    phases["every cost"], t = time.perf_counter() - t, time.perf_counter()
    print(table(["cost", "default [s]", "iterations", "stacked L-BFGS [s]", "per-trajectory L-BFGS [s]", "speed-up"],
                cost_rows))
    quality_rows, quality_targets = _quality(dataset, 1 if smoke else 5, smoke)
    phases["quality"], t = time.perf_counter() - t, time.perf_counter()
    print()
    print(table(["seed", "replaced [s]", "default [s]", "continued [s]", "Δθ default–replaced", "Δθ replaced–continued",
                 "Δθ default–continued", "error replaced", "error default", "ratio", "loss replaced",
                 "loss continued", "loss default"],
                quality_rows))
    targets = quality_targets
    # One after another on this core while the scale run finishes on the other: each reports its own
    # process's peak RSS, which does not depend on what runs beside it.
    memory = [_result(_scale(n_traj, length, False)) for n_traj, length in
              (((2, 1000),) if smoke else ((10, 10_000), (100, 10_000), (200, 10_000)))]
    phases["peak RSS runs"], t = time.perf_counter() - t, time.perf_counter()
    run = _result(scale)
    if smoke:  # the smoke's scale run is a peak-RSS run itself (4 × 1,000 samples): one process fewer
        memory.append(run)
    phases["the rest of the scale run"], t = time.perf_counter() - t, time.perf_counter()
    targets.append(_lam_auto(dataset, smoke))  # both cores: after the scale run
    phases["lam auto"] = time.perf_counter() - t
    print()
    rows = [[f"{m['samples']:,}", f"{m['rss_before_mb']:.0f}", f"{m['peak_rss_mb']:.0f}",
             f"{(m['peak_rss_mb'] - m['rss_before_mb']) * 2**20 / m['samples']:.0f}"] for m in memory]
    print(table(["samples", "RSS before training [MB]", "peak RSS training [MB]", "training bytes / sample"],
                rows))
    per_sample = [(m["peak_rss_mb"] - m["rss_before_mb"]) / m["samples"] for m in memory]
    targets += [Target(f"scale: {run['samples']:,} samples train within 5 minutes",
                       f"{run['seconds']:.0f} s ({run['iterations']} iterations)", run["seconds"] <= 300),
                Target("memory linear in the data (training bytes/sample at every size within 25% of each other)",
                       " / ".join(f"{p * 2**20:.0f}" for p in per_sample) + " B/sample",
                       max(per_sample) <= 1.25 * min(per_sample) and min(per_sample) > 0)]
    print("\nphases: " + ", ".join(f"{k} {v:.0f} s" for k, v in phases.items()))
    return targets


if __name__ == "__main__":
    sys.exit(emit(main))
