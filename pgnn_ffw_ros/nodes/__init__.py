"""ROS 2 nodes: thin adapters between messages and :mod:`pgnn_ffw_ros.core`."""
