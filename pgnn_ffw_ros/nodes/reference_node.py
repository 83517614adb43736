"""reference_node: publishes fourth-order (make4) references.

Parameters ``distance``, ``max_velocity``, ``max_acceleration``, ``max_jerk``,
``max_snap``, ``sample_rate``, ``joint_name``, ``format`` (``trajectory`` on
``reference`` or ``samples`` on ``reference_samples``) and ``period`` (0: send
once; > 0: send every ``period`` seconds).  ``back_and_forth`` adds the
return move, as in the paper's dataset.
"""

from __future__ import annotations

import sys

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import JointTrajectory

from ..core.errors import PGNNError
from ..core.references import back_and_forth, point_to_point
from .common import run_node
from .conversions import array_to_samples, array_to_trajectory

__all__ = ["ReferenceNode", "main"]

_BOUNDS = ("max_velocity", "max_acceleration", "max_jerk", "max_snap", "sample_rate")


class ReferenceNode(Node):
    default_name = "reference_node"

    def __init__(self, node_name: str = "reference_node", **kwargs):
        super().__init__(node_name, **kwargs)
        positive = [FloatingPointRange(from_value=1e-12, to_value=1e12)]
        self.declare_parameter("distance", 1.0, ParameterDescriptor(description="move length [m]"))
        for name, default in zip(_BOUNDS, (0.6, 1.5, 15.0, 200.0, 1000.0)):
            self.declare_parameter(name, default, ParameterDescriptor(floating_point_range=positive))
        self.declare_parameter("joint_name", "joint")
        self.declare_parameter("format", "trajectory", ParameterDescriptor(description="trajectory | samples"))
        self.declare_parameter("back_and_forth", True)
        self.declare_parameter("period", 0.0, ParameterDescriptor(
            description="0: send once; > 0: every period seconds",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)]))
        self.declare_parameter("start_delay", 1.0, ParameterDescriptor(
            description="seconds before the first send, so subscribers can connect",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)]))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub_traj = self.create_publisher(JointTrajectory, "reference", 10)
        self._pub_samples = self.create_publisher(Float64MultiArray, "reference_samples", 10)
        self.sent = 0
        self._build()  # fail early on infeasible bounds
        self._timer = self.create_timer(max(float(self.get_parameter("start_delay").value), 1e-3), self._first)

    def _values(self, overrides=None) -> dict:
        v = {n: self.get_parameter(n).value for n in ("distance", "joint_name", "format", "back_and_forth", *_BOUNDS)}
        v.update(overrides or {})
        return v

    def _build(self, overrides=None) -> np.ndarray:
        v = self._values(overrides)
        if v["format"] not in ("trajectory", "samples"):
            raise PGNNError(f"format must be 'trajectory' or 'samples', got {v['format']!r}")
        if not v["joint_name"]:
            raise PGNNError("joint_name must not be empty")
        fn = back_and_forth if v["back_and_forth"] else point_to_point
        return fn(v["distance"], v["max_velocity"], v["max_acceleration"], v["max_jerk"], v["max_snap"], v["sample_rate"])

    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            self._build({p.name: p.value for p in params})
        except PGNNError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _first(self):
        self._timer.cancel()
        self.publish_once()
        period = float(self.get_parameter("period").value)
        if period > 0:
            self._timer = self.create_timer(period, self.publish_once)

    def publish_once(self):
        r = self._build()
        v = self._values()
        if v["format"] == "samples":
            self._pub_samples.publish(array_to_samples(r[:, None]))
        else:
            header = Header(stamp=self.get_clock().now().to_msg(), frame_id="")
            t = np.arange(r.size) / float(v["sample_rate"])
            self._pub_traj.publish(array_to_trajectory(header, [v["joint_name"]], t, positions=r[:, None]))
        self.sent += 1
        self.get_logger().info(f"sent reference {self.sent}: {r.size} samples, {v['format']}")


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
