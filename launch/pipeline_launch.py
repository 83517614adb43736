# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The record → train → deploy loop, live: excite, record, train, load, serve.

    ros2 launch pgnn_ffw_ros pipeline_launch.py [params_file:=/path/to/pipeline.yaml]

``params_file`` defaults to the installed ``config/pipeline.yaml``.  With it,
reference_node plays the excitation through the closed-loop plant_node while
recorder_node records ``joint_states``; trainer_node trains on the recording
and announces the model; feedforward_node loads it; reference_node's test moves
then run with feedforward.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ("plant_node", "recorder_node", "trainer_node", "feedforward_node", "reference_node")


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("pgnn_ffw_ros"), "config", "pipeline.yaml")
    params = LaunchConfiguration("params_file")
    nodes = [Node(package="pgnn_ffw_ros", executable=name, name=name, parameters=[params], output="screen")
             for name in NODES]
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="YAML file with one ros__parameters section per node"),
        *nodes,
    ])
