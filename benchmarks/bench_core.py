# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The filter on one whole reference: time and memory linear in N, and the network's layout.

    python benchmarks/bench_core.py [--smoke]

* the trained filter (J_P) on a reference of N samples, with and without the
  projection Π₂(r), for N = 1e4 … 1e6, with the peak resident memory one
  projected call adds (numpy's and torch's), measured in a fresh process with
  glibc's mmap threshold fixed, so that freed arrays leave the process and the
  peak is not hidden in memory the allocator kept; the baseline is the regressor ``M(r)`` alone at the same N, which any
  filter of this model class must build;
* one evaluation of the J_P training objective (forward and backward) on the
  paper's dataset: the shipped feature-major network against a batch-major
  ``torch.nn.Sequential`` of the same weights;
* a planner's waypoints (7–113 ms apart, quintic) sampled at 1 kHz by
  ``resample_waypoints``, against scipy's ``BPoly.from_derivatives`` joint by
  joint on the same samples.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import MEASURED_MALLOC_ENV, Target, emit, parser, reset_peak_rss, status_bytes, table  # noqa: E402


def _best(fn, repeat: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _reference(n: int) -> np.ndarray:
    return 0.25 * (1 - np.cos(2 * np.pi * 5 * np.arange(n) / n))


def _peak_child(model_path: str, n: int) -> None:
    """In a fresh process: the peak RSS one projected call on N samples adds above the RSS before it."""
    import torch

    from pgnn_ffw_ros.core.model_file import load_model

    torch.set_num_threads(1)
    model = load_model(model_path)
    model(_reference(1000), project_network_output=True)  # every library loaded and initialised first
    r = _reference(n)
    before = reset_peak_rss()
    model(r, project_network_output=True)
    print(status_bytes("VmHWM") - before)


def _peak_bytes(model_path: Path, n: int) -> int:
    env = dict(os.environ, **MEASURED_MALLOC_ENV)
    out = subprocess.run([sys.executable, __file__, "--peak-child", str(model_path), str(n)], env=env,
                         check=True, capture_output=True, text=True, timeout=300)
    return int(out.stdout.split()[-1])


def _waypoint_rows(repeat: int, smoke: bool) -> list[list[str]]:
    from scipy.interpolate import BPoly

    from pgnn_ffw_ros.core.waypoints import resample_waypoints

    rows = []
    for n in (100,) if smoke else (100, 1000):
        rng = np.random.default_rng(n)
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.007, 0.113, n - 1))])
        p, v, a = rng.normal(size=(3, n, 6))
        for joints in (1, 6):
            def ours():
                return resample_waypoints(t, p[:, :joints], velocities=v[:, :joints], accelerations=a[:, :joints],
                                          sample_rate=1000.0)
            grid = ours().time

            def scipy_per_joint():
                return [BPoly.from_derivatives(t, np.stack([p[:, j], v[:, j], a[:, j]], axis=1))(np.minimum(
                    grid, t[-1])) for j in range(joints)]
            t_ours, t_scipy = _best(ours, 5 * repeat), _best(scipy_per_joint, repeat)
            rows.append([f"{n:,}", str(joints), f"{grid.size:,}", f"{t_ours * 1e3:.2f}", f"{t_scipy * 1e3:.1f}",
                         f"{t_scipy / t_ours:.0f}×"])
    return rows


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    import torch

    from pgnn_ffw_ros.core.costs import cost_p
    from pgnn_ffw_ros.core.model_file import save_model
    from pgnn_ffw_ros.core.signals import regressor
    from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train_once
    from pgnn_ffw_ros.scenario import paper_dataset

    torch.set_num_threads(1)
    dataset = paper_dataset(n=3 if args.smoke else 9)
    model = train_once(dataset, options=TrainingOptions(lbfgs_iterations=20))
    sizes = (10_000, 100_000) if args.smoke else (10_000, 100_000, 1_000_000)
    repeat = 1 if args.smoke else 3
    rows, per_sample = [], {}
    workdir = tempfile.TemporaryDirectory()
    model_path = save_model(model, Path(workdir.name) / "p.safetensors")
    for n in sizes:
        r = _reference(n)
        t_m = _best(lambda: regressor(r, model.sample_rate, model.basis), repeat)
        t_f = _best(lambda: model(r, project_network_output=False), repeat)
        t_p = _best(lambda: model(r, project_network_output=True), repeat)
        peak = _peak_bytes(model_path, n)
        per_sample[n] = (t_p / n, peak / n)
        rows.append([f"{n:,}", f"{t_m * 1e3:.1f}", f"{t_f * 1e3:.1f}", f"{t_p * 1e3:.1f}", f"{t_p / t_m:.1f}×",
                     f"{peak / 1e6:.1f}", f"{peak / n:.0f}"])
    print(table(["N", "M(r) alone [ms]", "filter [ms]", "filter with Π₂ [ms]", "with Π₂ / M(r)",
                 "peak memory, projected [MB]", "B/sample"], rows))

    data = stack_dataset(dataset, model.basis, model.network.input_names)
    net = model.network
    theta = torch.from_numpy(model.theta.copy()).requires_grad_(True)
    net.requires_grad_(True)
    batch_major = lambda x: net.layers((x - net.input_mean) / net.input_scale).squeeze(-1)  # noqa: E731

    def step(forward):
        return lambda: cost_p(theta, forward(data.inputs), data, 0.01).backward()

    t_feature, t_batch = _best(step(net), 5 * repeat), _best(step(batch_major), 5 * repeat)
    print()
    print(table(["J_P forward + backward", "samples", "ms"],
                [["feature-major (shipped)", f"{data.n_samples:,}", f"{t_feature * 1e3:.2f}"],
                 ["batch-major nn.Sequential", f"{data.n_samples:,}", f"{t_batch * 1e3:.2f}"]]))
    print()
    print(table(["waypoints (quintic)", "joints", "samples at 1 kHz", "resample_waypoints [ms]",
                 "BPoly.from_derivatives per joint [ms]", "ratio"], _waypoint_rows(repeat, args.smoke)))
    workdir.cleanup()
    small, large = sizes[-2], sizes[-1]
    return [Target(f"filter memory linear in N (bytes per sample at {large:,} within 1.5× of {small:,})",
                   f"{per_sample[large][1]:.0f} vs {per_sample[small][1]:.0f} B/sample",
                   per_sample[large][1] <= 1.5 * per_sample[small][1])]


if __name__ == "__main__":
    if sys.argv[1:2] == ["--peak-child"]:
        _peak_child(sys.argv[2], int(sys.argv[3]))
        sys.exit(0)
    sys.exit(emit(main))
