# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The examples run, and show what they say they show."""

import re
import sys
from pathlib import Path

from background import command_result

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

BACKGROUND_COMMANDS = {
    "rotary_joint_run": lambda out: [sys.executable, EXAMPLES / "rotary_joint.py", "--out", out, "--quick"],
}


rotary_joint_run = command_result("rotary_joint_run")


def test_the_rotary_joint_example_finds_gravity_and_tracks_better_with_its_basis(rotary_joint_run):
    assert rotary_joint_run.returncode == 0, rotary_joint_run.output()
    out = rotary_joint_run.stdout
    assert "If r is the angle of a rotary joint" in out and "sin(r) and cos(r)" in out  # the hint, on the default
    rows = {m.group(1): (m.group(2), float(m.group(3)), float(m.group(4)))
            for m in re.finditer(r"^\| ([^|]+) \| ([^|]*) \| ([0-9.e+-]+) \| ([0-9.e+-]+) \|$", out, re.M)}
    feedback = rows["feedback alone"]
    gravity = rows["J_P, gravity basis"]
    default = rows["J_P, default basis"]
    for k in (1, 2):  # similar, dissimilar: ten times better than feedback alone, and than the default basis
        assert gravity[k] < feedback[k] / 10
    assert gravity[2] < default[2] / 3
    # The physics model alone recovers the joint: inertia 0.05, G cos φ and G sin φ for G = 2, φ = 0.3.
    theta = dict(re.findall(r"(\S+) ([0-9.e+-]+)(?:,|$)", rows["model alone, gravity basis"][0]))
    for name, truth in (("d2r", 0.05), ("sin(r)", 2.0 * 0.955336), ("cos(r)", 2.0 * 0.295520)):
        assert abs(float(theta[name]) - truth) < 0.01 * truth, (name, theta)
    assert (rotary_joint_run.out / "recording" / "metadata.yaml").is_file()
