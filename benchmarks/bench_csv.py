# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Reading a large CSV dataset: wall time and peak RSS against the reader it replaced.

    python benchmarks/bench_csv.py [--smoke]

Writes a CSV of 4.5 M rows (450 trajectories of 1e4 samples, 12 significant
digits, about 200 MB: a large machine recording; 50 distinct trajectories
cycled under new ids), then reads it in fresh subprocesses with
``read_dataset`` and, as the baseline, with the reader this package used
before: the ``csv`` module row by row, one Python float per field, grouped in
dicts of lists (transcribed below).  Peak RSS is the subprocess's
``ru_maxrss``, less what the interpreter and imports hold before reading.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, table  # noqa: E402

READ = """
import json, resource, sys, time
import numpy as np
from pgnn_ffw_ros.core.data import read_dataset

def replaced(path):
    import csv
    groups = {}
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = [h.strip() for h in next(reader)]
        idx = {c: header.index(c) for c in ("trajectory_id", "t", "r", "f")}
        records = [(k, row) for k, row in enumerate(reader, start=2) if row]
    for lineno, row in records:
        g = groups.setdefault(row[idx["trajectory_id"]].strip(), {"rows": [], "t": [], "r": [], "f": []})
        g["rows"].append(lineno)
        for c in ("t", "r", "f"):
            g[c].append(float(row[idx[c]]))
    return [(tid, np.array(g["t"]), np.array(g["r"]), np.array(g["f"])) for tid, g in groups.items()]

before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t = time.perf_counter()
if sys.argv[2] == "replaced":
    n = sum(tr[1].size for tr in replaced(sys.argv[1]))
else:
    n = read_dataset(sys.argv[1]).n_samples
print(json.dumps({"rows": n, "seconds": time.perf_counter() - t, "before_mb": before,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


#: Distinct trajectories formatted; the file cycles through them under new ids (formatting floats is
#: what took the time, and the readers parse every row whatever its values).
DISTINCT = 50


def _write(path: Path, n_traj: int, length: int) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(length) / 1000.0
    blocks = []
    for _ in range(min(n_traj, DISTINCT)):
        r = np.cumsum(rng.standard_normal(length)) * 1e-3
        f = rng.standard_normal(length)
        blocks.append([f"{a:.10g},{b:.12g},{c:.12g}\n" for a, b, c in zip(t.tolist(), r.tolist(), f.tolist())])
    with open(path, "w") as fh:
        fh.write("trajectory_id,t,r,f\n")
        for j in range(n_traj):
            prefix = f"{j},"
            fh.write("".join([prefix + line for line in blocks[j % len(blocks)]]))


def _read(path: Path, reader: str) -> dict:
    out = subprocess.run([sys.executable, "-c", READ, str(path), reader], capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"{reader} failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    n_traj, length = (20, 1000) if args.smoke else (450, 10_000)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "large.csv"
        _write(path, n_traj, length)
        size_mb = path.stat().st_size / 2**20
        new, old = _read(path, "read_dataset"), _read(path, "replaced")
    rows = [[name, f"{r['rows']:,}", f"{r['seconds']:.1f}", f"{r['peak_mb']:.0f}",
             f"{r['peak_mb'] - r['before_mb']:.0f}",
             f"{(r['peak_mb'] - r['before_mb']) / size_mb:.2f}"]
            for name, r in (("replaced reader (baseline)", old), ("read_dataset", new))]
    print(f"file: {size_mb:.0f} MB, {n_traj * length:,} rows")
    print(table(["reader", "rows", "seconds", "peak RSS [MB]", "peak RSS − before reading [MB]", "× file size"], rows))
    growth = (new["peak_mb"] - new["before_mb"]) / size_mb
    return [Target(f"CSV of {size_mb:.0f} MB: ≥ 5× faster than the replaced reader",
                   f"{new['seconds']:.1f} s vs {old['seconds']:.1f} s ({old['seconds'] / new['seconds']:.2f}×)",
                   old["seconds"] >= 5 * new["seconds"]),
            Target("CSV: peak RSS ≤ 3× the file size", f"{growth:.2f}× ({new['peak_mb'] - new['before_mb']:.0f} MB "
                   f"for {size_mb:.0f} MB; baseline {(old['peak_mb'] - old['before_mb']) / size_mb:.2f}×)",
                   growth <= 3.0)]


if __name__ == "__main__":
    sys.exit(emit(main))
