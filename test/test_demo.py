"""The main job, `pgnn-ffw demo`, in its quick form: separate node processes end to end."""

import json

import pytest

pytest.importorskip("rclpy")

from pgnn_ffw_ros.cli import main  # noqa: E402

pytestmark = pytest.mark.ros


def test_demo_quick_runs_end_to_end(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--quick"]) == 0
    out = capsys.readouterr().out
    assert "ROS_DOMAIN_ID=" in out and "| F with J_P" in out
    res = json.loads((tmp_path / "tracking.json").read_text())
    assert set(res) == {"model", "ls", "p"}
    for by_ref in res.values():
        for e in by_ref.values():
            assert 0 < e["rms"] <= e["max_abs"]
    assert (tmp_path / "tracking.png").stat().st_size > 10_000
    for log in (tmp_path / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
