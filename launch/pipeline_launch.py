"""Starts the whole pipeline: trainer, feedforward, plant and reference nodes.

    ros2 launch pgnn_ffw_ros pipeline_launch.py params_file:=/path/to/pipeline.yaml

``params_file`` defaults to the installed ``config/pipeline.yaml``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("pgnn_ffw_ros"), "config", "pipeline.yaml")
    params = LaunchConfiguration("params_file")
    nodes = [Node(package="pgnn_ffw_ros", executable=name, name=name, parameters=[params], output="screen")
             for name in ("trainer_node", "feedforward_node", "plant_node", "reference_node")]
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="YAML file with one ros__parameters section per node"),
        *nodes,
    ])
