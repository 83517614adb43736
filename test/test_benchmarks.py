# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Every benchmark runs at its smallest size (``--smoke``), so that none of them rots.

They run at once through ``benchmarks/run_all --parallel``, which also checks
run_all itself.  The figures are not checked here: a benchmark's targets are
measurements, reported by run_all, never timed unit tests.  bench_demo's smoke
is in test_demo.py, on the suite's own demo run.
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest
from background import command_result

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SMOKED = ("core", "plant", "csv", "training", "soak", "transport", "stream")


BACKGROUND_COMMANDS = {
    "benchmark_smoke": lambda out: [sys.executable, BENCHMARKS / "run_all", "--smoke", "--parallel", "--only",
                                    *SMOKED, "--out", out / "report.md"],
    "training_profile_smoke": lambda out: [sys.executable, BENCHMARKS / "profile_training.py", "--smoke"],
}


benchmark_smoke = command_result("benchmark_smoke")


training_profile_smoke = command_result("training_profile_smoke")


@pytest.mark.ros
@pytest.mark.slow
def test_every_benchmark_runs_at_its_smallest_size(benchmark_smoke):
    pytest.importorskip("rclpy")
    assert benchmark_smoke.returncode == 0, benchmark_smoke.output()
    text = (benchmark_smoke.out / "report.md").read_text()
    summary = text[text.index("## Summary"):]
    for name in SMOKED:
        assert f"## bench_{name}" in text and f"| bench_{name} " in summary, name
    assert "did not finish" not in summary and "0 benchmark(s) failed" in summary
    speed = re.search(r"additions in a Python loop took (\d+) ms at the start and (\d+) ms at the end", summary)
    assert speed and all(int(ms) > 0 for ms in speed.groups()), summary[-500:]
    # The stream's attribution of late intervals: the platform, and each bare loop's run-queue count.
    stream = text[text.index("## bench_stream"):]
    assert re.search(r"^platform: \S+ \S+, .+, \d+ CPUs$", stream, re.M), stream[:500]
    bare = re.findall(r"^\| bare Python loop.*\| (\d+) \| (\d+|n/a \(no schedstat\)) \| \d+/\d+ \|$", stream, re.M)
    assert len(bare) == 3, stream[:1500]
    if Path("/proc/self/schedstat").exists():
        assert all(q.isdigit() and int(q) <= int(late) for late, q in bare), bare
    if "REFUSED" not in stream:  # the default's pacing thread found by its SCHED_FIFO policy
        assert "the pacing thread waited for a CPU" in stream


def test_run_all_lists_every_benchmark():
    names = {p.stem.removeprefix("bench_") for p in BENCHMARKS.glob("bench_*.py")}
    text = (BENCHMARKS / "run_all").read_text()
    listed = text[text.index("BENCHMARKS = (") + len("BENCHMARKS = ("):].split(")")[0]
    assert {n.strip(' "') for n in listed.split(",") if n.strip()} == names
    assert names - set(SMOKED) == {"demo"}


@pytest.mark.slow
def test_the_training_profile_runs_at_its_smallest_size(training_profile_smoke):
    run = training_profile_smoke
    assert run.returncode == 0, run.output()
    assert "--- replaced ---" in run.stdout and "--- default ---" in run.stdout and "_lbfgs" in run.stdout


# A node in the domain given, then a benchmark's check of that domain (in a process of its own, as in
# test_ros_nodes's probe of the demo: Fast DDS may not show a participant to one created again in-process).
BENCH_DOMAIN_PROBE = """
import os, sys
import rclpy
sys.path.insert(0, sys.argv[3])
import common
domain, stray = sys.argv[1], sys.argv[2] == "stray"
os.environ["PGNN_BENCH_DOMAIN"] = domain
if stray:
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(domain))
    node = rclpy.create_node("stray_echo", context=ctx)
try:
    print(common.private_domain())
except RuntimeError as exc:
    print(exc)
finally:
    if stray:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
"""


@pytest.mark.ros
def test_a_benchmark_does_not_take_a_domain_in_which_another_node_runs():
    import os

    domain = os.environ["ROS_DOMAIN_ID"]

    def check(mode):
        return subprocess.run([sys.executable, "-c", BENCH_DOMAIN_PROBE, domain, mode, str(BENCHMARKS)],
                              capture_output=True, text=True, timeout=60, check=True).stdout.strip()

    assert check("quiet") == domain
    assert f"other ROS nodes run in the benchmark's domain (domain {domain}: /stray_echo" in check("stray")
