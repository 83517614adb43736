# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Finding and running the package's installed executables, as ``ros2 run`` would.

``ros2 run PKG EXE`` looks up ``PKG`` in the ament index on
``AMENT_PREFIX_PATH`` (the marker ``share/ament_index/resource_index/packages/PKG``)
and runs ``<prefix>/lib/PKG/EXE``.  PyPI has no ``ros2`` CLI, so the demo and the
tests use this module instead; a plain ``pip install`` (console scripts in
``bin/``) is the fall-back.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

__all__ = ["find_executable", "installed_file", "package_prefix", "NodeProcess", "PACKAGE"]

PACKAGE = "pgnn_ffw_ros"


def package_prefix(package: str = PACKAGE, env: dict | None = None) -> Path | None:
    """The first prefix on ``AMENT_PREFIX_PATH`` whose ament index lists ``package``."""
    env = os.environ if env is None else env
    for prefix in filter(None, env.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package).is_file():
            return Path(prefix)
    return None


def installed_file(relative: str, env: dict | None = None) -> Path | None:
    """A file that setup.py installs to ``share/pgnn_ffw_ros/<relative>``, else None.

    Looked up in the source tree first (a checkout, or an editable install, which
    installs no data files), then under ``sys.prefix`` (pip) and each prefix on
    ``AMENT_PREFIX_PATH`` (colcon).
    """
    env = os.environ if env is None else env
    here = Path(__file__).resolve().parents[1] / relative
    prefixes = [sys.prefix, *filter(None, env.get("AMENT_PREFIX_PATH", "").split(os.pathsep))]
    for candidate in [here] + [Path(p) / "share" / PACKAGE / relative for p in prefixes]:
        if candidate.is_file():
            return candidate
    return None


def find_executable(name: str, env: dict | None = None) -> Path:
    """``<prefix>/lib/pgnn_ffw_ros/<name>`` from the ament index, else ``<name>`` beside this Python."""
    prefix = package_prefix(env=env)
    if prefix is not None:
        exe = prefix / "lib" / PACKAGE / name
        if exe.is_file() and os.access(exe, os.X_OK):
            return exe
    exe = Path(sys.executable).parent / name
    if exe.is_file():
        return exe
    found = shutil.which(name)
    if found:
        return Path(found)
    raise FileNotFoundError(f"executable {name!r} of {PACKAGE} not found: not in the ament index on AMENT_PREFIX_PATH, "
                            f"beside {sys.executable}, nor on PATH")


class NodeProcess:
    """One node started as its own process; ended with SIGINT (then SIGKILL) on :meth:`stop`."""

    def __init__(self, executable: str, *ros_args: str, env: dict | None = None, log_path: Path | None = None,
                 cwd: Path | None = None):
        self.executable = find_executable(executable, env)
        self.log_path = log_path
        self._log = open(log_path, "w") if log_path else subprocess.DEVNULL
        cmd = [str(self.executable), "--ros-args", *ros_args]
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, cwd=cwd)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout)
            except ProcessLookupError:
                pass
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
