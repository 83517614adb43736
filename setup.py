# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""ament_python package definition of pgnn_ffw_ros.

The console scripts go to ``lib/pgnn_ffw_ros`` (see setup.cfg), where
``ros2 run pgnn_ffw_ros <node>`` looks for them; the ament index marker,
package.xml, config and launch files go to ``share/pgnn_ffw_ros``.
Versions are not pinned here: the pins for this machine's PyPI install live
in ``requirements/constraints.txt``, so an apt-installed Jazzy works too.
"""

import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "pgnn_ffw_ros"
# package.xml is the one place of the version (ROS reads it from there too).
version = re.search(r"<version>\s*([^<\s]+)\s*</version>", (Path(__file__).parent / "package.xml").read_text()).group(1)

setup(
    name=package_name,
    version=version,
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + package_name + "/launch", glob("launch/*_launch.py")),
        ("share/" + package_name + "/data/emps", glob("data/emps/*")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "torch>=2.1", "safetensors", "rosbags>=0.10", "matplotlib"],
    extras_require={"test": ["pytest", "hypothesis"]},
    zip_safe=True,
    maintainer="pgnn_ffw_ros maintainers",
    maintainer_email="maintainers@pgnn-ffw-ros.dev",
    description="Physics-guided neural-network feedforward for ROS 2 (Kon et al.)",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "pgnn-ffw = pgnn_ffw_ros.cli:main",
            "feedforward_node = pgnn_ffw_ros.nodes.feedforward_node:main",
            "plant_node = pgnn_ffw_ros.nodes.plant_node:main",
            "trainer_node = pgnn_ffw_ros.nodes.trainer_node:main",
            "reference_node = pgnn_ffw_ros.nodes.reference_node:main",
            "recorder_node = pgnn_ffw_ros.nodes.recorder_node:main",
        ],
    },
)
