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
    from pgnn_ffw_ros.core.errors import ROS_DEPENDENCIES

    deps = {d.name for d in pkg.exec_depends}
    for name in sorted(ROS_DEPENDENCIES) + ["python3-numpy", "python3-scipy", "python3-torch", "python3-matplotlib",
                                            "python3-yaml"]:
        assert name in deps, name
    # python3-torch has no rosdep definition either: the README's rosdep command skips it, by name.
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "rosdep install --from-paths src --ignore-src -y --skip-keys python3-torch" in readme
    from pgnn_ffw_ros import __version__

    assert pkg.version == __version__  # one version: package.xml's


def _imports_from_outside(path: Path) -> set[str]:
    """The top-level modules that ``path`` imports from outside the package and the standard library.

    An import inside a ``try`` whose handler catches ImportError has a fallback there, and is left out.
    """
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    optional = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
                isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
                for h in node.handlers):
            optional.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    names = set()
    for node in ast.walk(tree):
        if id(node) in optional:
            continue
        if isinstance(node, ast.Import):
            names.update(a.name.partition(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.partition(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "pgnn_ffw_ros"}


def test_every_module_the_package_imports_from_outside_is_a_dependency_it_can_name_when_missing():
    """So that a missing one is a MissingDependencyError that says what to install, not an internal error."""
    from pgnn_ffw_ros.core.errors import PYTHON_DEPENDENCIES, ROS_DEPENDENCIES

    sources = sorted((ROOT / "pgnn_ffw_ros").rglob("*.py")) + sorted((ROOT / "launch").glob("*.py"))
    imported = {name: str(p.relative_to(ROOT)) for p in sources for name in _imports_from_outside(p)}
    assert {"torch", "safetensors", "rosbags", "rclpy", "numpy"} <= set(imported), imported  # the scan works
    unknown = {n: p for n, p in imported.items() if n not in PYTHON_DEPENDENCIES | ROS_DEPENDENCIES}
    assert not unknown, unknown
    # and what setup.py asks pip for is among them (an import name, not a distribution's, but these agree)
    import re

    required = re.search(r"install_requires=\[([^\]]*)\]", (ROOT / "setup.py").read_text(encoding="utf-8")).group(1)
    names = {re.split(r"[<>=!\s]", n.strip().strip("\"'"))[0] for n in required.split(",") if n.strip()}
    assert {"torch", "safetensors", "rosbags"} <= names and names - {"setuptools"} <= PYTHON_DEPENDENCIES, names


def test_a_missing_dependency_is_told_apart_from_a_bug():
    from pgnn_ffw_ros.core.errors import (INTERNAL_ERROR_STATUS, MISSING_DEPENDENCY_STATUS, DatasetError,
                                          MissingDependencyError, as_package_error, failure_status,
                                          failure_text)

    for name, remedy, kind in (("torch", "README", ModuleNotFoundError),
                               ("rosbags.rosbag2", "README", ModuleNotFoundError),
                               ("rclpy", "source /opt/ros/jazzy", ModuleNotFoundError),
                               ("sensor_msgs.msg", "source /opt/ros/jazzy", ModuleNotFoundError),
                               ("torch", "README", ImportError)):  # a version without a name the package imports
        error = as_package_error(kind(f"No module named {name!r}", name=name))
        assert isinstance(error, MissingDependencyError) and error.exit_status == MISSING_DEPENDENCY_STATUS
        assert str(error).startswith(f"{name.partition('.')[0]}, which pgnn_ffw_ros needs, is not installed")
        assert remedy in str(error) and failure_text(error) == str(error)
        assert failure_status(kind("", name=name)) == MISSING_DEPENDENCY_STATUS
    assert MISSING_DEPENDENCY_STATUS != INTERNAL_ERROR_STATUS
    data = DatasetError("row 3: t is not increasing")
    assert as_package_error(data) is data and failure_text(data) == "row 3: t is not increasing"
    assert failure_status(data) == data.exit_status == 1
    for bug in (ModuleNotFoundError("No module named 'pgnn_ffw_ros.nope'", name="pgnn_ffw_ros.nope"),
                ModuleNotFoundError("no name"), KeyError("x"), ImportError("cannot import name 'f'", name="sympy")):
        assert as_package_error(bug) is None and failure_status(bug) == INTERNAL_ERROR_STATUS
        assert failure_text(bug).startswith(f"internal error: {type(bug).__name__}: ")
