# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The ament linters as tests: flake8 (120 columns, setup.cfg), pep257 docstrings, copyright, package.xml."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ("pgnn_ffw_ros", "launch", "benchmarks", "test")
EXTRA_SOURCES = [ROOT / "setup.py", ROOT / "benchmarks" / "run_all"]
PYTHON_SOURCES = sorted(p for d in SOURCE_DIRS for p in (ROOT / d).rglob("*.py")) + EXTRA_SOURCES


def test_flake8():
    pytest.importorskip("flake8")
    proc = subprocess.run([sys.executable, "-m", "flake8", *map(str, PYTHON_SOURCES)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_pep257():
    pytest.importorskip("pydocstyle")
    proc = subprocess.run([sys.executable, "-m", "pydocstyle", "pgnn_ffw_ros"], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_every_source_file_carries_the_copyright_and_license():
    missing = [str(p.relative_to(ROOT)) for p in PYTHON_SOURCES
               if "SPDX-License-Identifier: Apache-2.0" not in p.read_text(encoding="utf-8")[:400]]
    assert not missing, missing


def test_package_xml_is_valid_and_declares_every_direct_dependency():
    from catkin_pkg.package import parse_package
    from lxml import etree

    etree.parse(str(ROOT / "package.xml"))  # well-formed XML
    pkg = parse_package(str(ROOT / "package.xml"))
    pkg.validate()
    deps = {d.name for d in pkg.exec_depends}
    for name in ("rclpy", "std_msgs", "trajectory_msgs", "sensor_msgs", "std_srvs", "diagnostic_msgs", "rcl_interfaces",
                 "builtin_interfaces", "ament_index_python", "launch", "launch_ros", "python3-numpy",
                 "python3-scipy", "python3-torch", "python3-matplotlib", "python3-yaml"):
        assert name in deps, name
    from pgnn_ffw_ros import __version__

    assert pkg.version == __version__  # one version: package.xml's
