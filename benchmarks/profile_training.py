# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Where one J_P training spends its time: pyinstrument on the replaced schedule and on the defaults.

    python benchmarks/profile_training.py [--smoke]

Prints, for each schedule, the wall time and the iterations of each phase, and
pyinstrument's call tree cut at 5% of the time.
One torch thread, seed 0, the paper dataset.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, parser, table  # noqa: E402


def main(argv=None) -> list:
    args = parser(__doc__).parse_args(argv)
    import torch
    from pyinstrument import Profiler

    from pgnn_ffw_ros.core.training import TrainingOptions, train_once
    from pgnn_ffw_ros.scenario import paper_dataset
    from pgnn_ffw_ros.study.definitions import PAPER_SCHEDULE

    torch.set_num_threads(1)
    dataset = paper_dataset(n=3) if args.smoke else paper_dataset()
    base = TrainingOptions(seed=0, validation_folds=0)
    schedules = {"replaced": base.replace(**dict(PAPER_SCHEDULE)), "default": base}
    if args.smoke:
        schedules = {k: v.replace(lbfgs_iterations=10, max_iterations=20 if k == "replaced" else 0)
                     for k, v in schedules.items()}
    rows, trees = [], []
    for name, options in schedules.items():
        profiler = Profiler(interval=0.001)
        t0 = time.perf_counter()
        profiler.start()
        result = train_once(dataset, options=options)
        profiler.stop()
        wall = time.perf_counter() - t0
        stats = result.metadata["training"]
        rows.append([name, f"{wall:.2f}", stats["lbfgs_iterations"], stats["adam_iterations"],
                     stats.get("polish_iterations", 0), stats["stop_reason"]])
        tree = profiler.output_text(unicode=True, color=False, short_mode=True, time="percent_of_total",
                                    processor_options={"filter_threshold": 0.05})
        trees.append(f"--- {name} ---\n{tree}")
    print(table(["schedule", "wall [s]", "L-BFGS iterations", "Adam iterations", "polish iterations",
                 "Adam stopped on"], rows))
    for tree in trees:
        print(tree)
    return []


if __name__ == "__main__":
    sys.exit(emit(main))
