# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The README's main job, ``pgnn-ffw demo``: its wall time and phases.

    python benchmarks/bench_demo.py [--smoke] [--from DIR]

Runs the demo (``--quick`` with ``--smoke``) in a subprocess, as a user would,
and reads the phases it records in ``tracking.json`` (excite: the plant runs
the excitation at ``realtime_factor`` while the recorder writes the bag; train:
three trainer_node processes; deploy: four filters in closed loop).
``--smoke`` runs ``demo --quick``; ``--from DIR`` reports a demo that already
ran into ``DIR`` (the test suite's run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, table  # noqa: E402


def summarise(report: dict, wall: float | None, label: str) -> list[Target]:
    """The phase table of a demo's ``tracking.json``, and the 3-minute target."""
    phases = report["phases_sec"]
    wall = report["total_sec"] if wall is None else wall
    rows = [[name, f"{sec:.1f}"] for name, sec in phases.items()]
    rows += [["total (the demo's own clock)", f"{report['total_sec']:.1f}"], ["wall, with start-up", f"{wall:.1f}"]]
    print(table(["phase", "seconds"], rows))
    return [Target(f"pgnn-ffw demo{label} under 3 minutes on 2 cores",
                   f"{wall:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in phases.items()) + ")", wall < 180)]


def main(argv=None) -> list[Target]:
    p = parser(__doc__)
    p.add_argument("--from", dest="source", metavar="DIR", help="report the demo that ran into DIR")
    args = p.parse_args(argv)
    if args.source:
        return summarise(json.loads((Path(args.source) / "tracking.json").read_text()), None, " (as run before)")
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "pgnn_ffw_ros", "demo", "--out", d] + (["--quick"] if args.smoke else [])
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        wall = time.perf_counter() - t
        if proc.returncode:
            raise RuntimeError(f"the demo failed ({proc.returncode}): {proc.stderr[-3000:]}")
        report = json.loads((Path(d) / "tracking.json").read_text())
    return summarise(report, wall, " --quick" if args.smoke else "")


if __name__ == "__main__":
    sys.exit(emit(main))
