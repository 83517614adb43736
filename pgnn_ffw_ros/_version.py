# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The package's version: ``package.xml`` holds it, and everything else reads it from there.

setup.py copies it into the installed metadata, which is what this reads; a
source tree that was never installed falls back to ``package.xml`` itself.
"""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path


def _from_package_xml() -> str:
    text = (Path(__file__).resolve().parents[1] / "package.xml").read_text(encoding="utf-8")
    match = re.search(r"<version>\s*([^<\s]+)\s*</version>", text)
    if match is None:
        raise RuntimeError("package.xml has no <version>")
    return match.group(1)


try:
    __version__ = metadata.version("pgnn_ffw_ros")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = _from_package_xml()
