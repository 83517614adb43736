# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The main job, `pgnn-ffw demo`: record → train → deploy in closed loop, each node its own process."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from background import command_result

pytest.importorskip("rclpy")

pytestmark = [pytest.mark.ros, pytest.mark.slow]


BACKGROUND_COMMANDS = {
    "demo": lambda out: [sys.executable, "-m", "pgnn_ffw_ros", "demo", "--out", out, "--quick"],
    "open_loop_demo": lambda out: [sys.executable, "-m", "pgnn_ffw_ros", "demo", "--out", out, "--open-loop",
                                   "--quick"],
}


@pytest.fixture(scope="module")
def demo(background_commands):
    """The quick demo: the same processes, messages and steps as the main job, with 4 excitation moves of 9.

    The full run is bench_demo's (its three minutes and its phases): in this suite on a slow 2-core machine
    it took 226 s, the quick one 55-63 s, and the tracking assertions below hold on both.  It runs as the
    user runs it, ``python -m pgnn_ffw_ros demo``, in the session's background.
    """
    run = background_commands.result("demo")
    assert run.returncode == 0, run.output()
    return run.out, json.loads((run.out / "tracking.json").read_text())


def test_jp_feedforward_tracks_far_better_than_the_model_and_than_feedback_alone(demo):
    """Thresholds set from an independent implementation of this loop (0.013x and 0.0013x there)."""
    _, res = demo
    sim = {k: v["similar"] for k, v in res["results"].items()}
    assert sim["p"]["rms"] <= 0.05 * sim["model"]["rms"], sim
    assert sim["p"]["rms"] <= 0.005 * sim["feedback"]["rms"], sim
    # the feedback's share of the effort shows the feedforward doing the work
    assert sim["feedback"]["feedback_share"] == pytest.approx(1.0)
    assert sim["p"]["feedback_share"] < sim["model"]["feedback_share"] < 0.1


def test_the_workflow_records_its_phases_and_logs_no_error(demo):
    """The three minutes are bench_demo's target: a timed test would fail on a slow machine, not on slow code."""
    out, res = demo
    assert set(res["phases_sec"]) == {"excite", "train", "deploy"} and all(v > 0 for v in res["phases_sec"].values())
    assert (out / "recording" / "metadata.yaml").exists() and (out / "tracking.png").stat().st_size > 10_000
    for log in (out / "logs").glob("*.log"):
        text = log.read_text()
        assert "Traceback" not in text and "[ERROR]" not in text, (log.name, text[-2000:])


open_loop_demo = command_result("open_loop_demo")


def test_the_open_loop_comparison_stays_available(open_loop_demo):
    run = open_loop_demo
    assert run.returncode == 0, run.output()
    res = json.loads((run.out / "tracking.json").read_text())
    assert not res["closed_loop"] and set(res["results"]) == {"model", "ls", "p"}
    assert res["results"]["p"]["similar"]["rms"] <= 0.1 * res["results"]["model"]["similar"]["rms"]


def test_the_demo_benchmark_reports_this_run(demo, tmp_path):
    """bench_demo's smoke: its report of the run above (running the demo again would double the suite's cost)."""
    out, _ = demo
    bench = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_demo.py"
    targets = tmp_path / "targets.json"
    proc = subprocess.run([sys.executable, str(bench), "--from", str(out), "--targets-json", str(targets)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "| excite |" in proc.stdout and json.loads(targets.read_text())[0]["name"].startswith("pgnn-ffw demo")
