# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The ament linters as tests: flake8 (120 columns, setup.cfg), pep257 docstrings, copyright, package.xml."""

import sys
from pathlib import Path

import pytest
from background import command_result

ROOT = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ("pgnn_ffw_ros", "launch", "benchmarks", "test")
EXTRA_SOURCES = [ROOT / "setup.py", ROOT / "benchmarks" / "run_all"]
PYTHON_SOURCES = sorted(p for d in SOURCE_DIRS for p in (ROOT / d).rglob("*.py")) + EXTRA_SOURCES


# Run in the session's background (test/background.py), from their own directory: the configuration is given.
BACKGROUND_COMMANDS = {
    "flake8_run": lambda out: [sys.executable, "-m", "flake8", "--config", ROOT / "setup.cfg", *PYTHON_SOURCES],
    "pydocstyle_run": lambda out: [sys.executable, "-m", "pydocstyle", ROOT / "pgnn_ffw_ros"],
}


flake8_run = command_result("flake8_run")


pydocstyle_run = command_result("pydocstyle_run")


def test_flake8(flake8_run):
    pytest.importorskip("flake8")
    assert flake8_run.returncode == 0, flake8_run.output()


def test_pep257(pydocstyle_run):
    pytest.importorskip("pydocstyle")
    assert pydocstyle_run.returncode == 0, pydocstyle_run.output()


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
