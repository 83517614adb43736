# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""reference_node: publishes fourth-order (make4) references and excitations.

Modes (parameter ``mode``):

* ``move``: one move of ``distance`` within ``max_velocity … max_snap``
  (``back_and_forth`` adds the return), on ``reference`` (``format``
  ``trajectory``) or ``reference_samples`` (``samples``); once, or every
  ``period`` seconds.
* ``excitation``: the excitation of :class:`~pgnn_ffw_ros.core.references.ExcitationOptions`
  (K back-and-forth moves with bounds drawn from ranges, parameters
  ``excitation_*``) as one JointTrajectory with positions, velocities and
  accelerations and no effort, on ``excitation_topic`` (default ``feedforward``:
  the plant runs it with feedback only).  This is the paper's 9-reference
  design played to a machine.
* ``excite_then_test``: the excitation, then, once a feedforward node announces
  a model on ``model_loaded``, ``test_count`` test moves on ``reference``: the
  record → train → deploy loop of the launch file.

With ``wait_for_recorder`` the excitation waits until something subscribes to
``joint_states``, so that a recorder sees its first sample.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from ..core.checks import DEFAULT_MAX_SAMPLES
from ..core.errors import OptionError
from ..core.options import option, validate_fields
from ..core.references import ExcitationOptions, back_and_forth, excitation, point_to_point
from ..core.signals import discrete_derivatives
from .common import advertise, listen, run_node
from .conversions import array_to_samples, decoded_from_arrays
from .parameters import check_update, declare_options, read_options
from .qos import ANNOUNCE_READER_QOS, OUTPUT_QOS
from .status import OK, StatusReporter
from ..core.trajectory_codec import encode_joint_trajectory

__all__ = ["ReferenceNode", "ReferenceParameters", "MODES", "main"]

MODES = ("move", "excitation", "excite_then_test")


@dataclass(frozen=True)
class ReferenceParameters:
    """The parameters of reference_node beyond the excitation."""

    mode: str = option("move", "what to publish", "choice", choices=MODES)
    distance: float = option(1.0, "move length [m]", "float")
    max_velocity: float = option(0.6, "velocity bound [m/s]", "float", low=0.0, low_open=True)
    max_acceleration: float = option(1.5, "acceleration bound [m/s²]", "float", low=0.0, low_open=True)
    max_jerk: float = option(15.0, "jerk bound [m/s³]", "float", low=0.0, low_open=True)
    max_snap: float = option(200.0, "snap bound [m/s⁴]", "float", low=0.0, low_open=True)
    sample_rate: float = option(1000.0, "f_s [Hz]", "float", low=0.0, low_open=True, high=1e7)
    back_and_forth: bool = option(True, "add the return move, as in the paper's dataset", "bool")
    joint_name: str = option("joint", "the joint of the references", "text")
    format: str = option("trajectory", "trajectory (on reference) or samples (on reference_samples)", "choice",
                         choices=("trajectory", "samples"))
    period: float = option(0.0, "0: send once; > 0: every period seconds", "float", low=0.0, high=1e6)
    start_delay: float = option(1.0, "seconds before the first send, so subscribers can connect", "float", low=0.0,
                                high=1e6)
    excitation_topic: str = option("feedforward", "where the excitation goes (the plant's input)", "text")
    wait_for_recorder: bool = option(False, "send the excitation once something subscribes to joint_states", "bool")
    test_count: int = option(2, "excite_then_test: test moves sent after the model is loaded", "int", low=0,
                             high=10_000)
    max_samples: int = option(DEFAULT_MAX_SAMPLES, "refuse references longer than this", "int", low=2, high=10**9)

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)
        if not self.joint_name:
            raise OptionError("joint_name must not be empty", option="joint_name")


class ReferenceNode(Node):
    default_name = "reference_node"

    def __init__(self, node_name: str = "reference_node", **kwargs):
        super().__init__(node_name, **kwargs)
        declare_options(self, ReferenceParameters)
        declare_options(self, ExcitationOptions)
        self._configure()  # fail early on infeasible bounds
        self.add_on_set_parameters_callback(lambda ps: check_update(ps, self._build))
        self.add_post_set_parameters_callback(lambda ps: self._configure())
        self.status = StatusReporter(self, lambda: (OK, f"{self.params.mode}: sent {self.sent}", {"sent": self.sent}))
        self._pub_traj = advertise(self, JointTrajectory, "reference", OUTPUT_QOS)
        self._pub_samples = advertise(self, Float64MultiArray, "reference_samples", OUTPUT_QOS)
        self._pub_excitation = advertise(self, JointTrajectory, self.params.excitation_topic, OUTPUT_QOS)
        self.sent = 0
        self.excited = False
        self._model_loaded = False
        if self.params.mode == "excite_then_test":
            listen(self, String, "model_loaded", self._on_model_loaded, ANNOUNCE_READER_QOS)
        self._timer = self.create_timer(max(self.params.start_delay, 1e-3), self._tick)

    def _build(self, overrides: dict | None = None):
        params = read_options(self, ReferenceParameters, overrides)
        exc = read_options(self, ExcitationOptions, overrides)
        fn = back_and_forth if params.back_and_forth else point_to_point
        move = fn(params.distance, params.max_velocity, params.max_acceleration, params.max_jerk, params.max_snap,
                  params.sample_rate, max_samples=params.max_samples)
        excite = excitation(exc, params.sample_rate, max_samples=params.max_samples) \
            if params.mode != "move" else None
        return params, move, excite

    def _configure(self) -> None:
        self.params, self.move, self.excitation = self._build()

    def _on_model_loaded(self, msg: String) -> None:
        self._model_loaded = True

    def _tick(self) -> None:
        mode = self.params.mode
        if mode != "move" and not self.excited:
            if self.params.wait_for_recorder and self.count_subscribers("joint_states") < 1:
                return
            if self._pub_excitation.get_subscription_count() < 1:
                return
            self.publish_excitation()
            if mode == "excitation":
                self._timer.cancel()
            return
        if mode == "excite_then_test":
            if not self._model_loaded or self.sent >= self.params.test_count:
                if self.sent >= self.params.test_count:
                    self._timer.cancel()
                return
        self.publish_once()
        if mode == "move":
            self._timer.cancel()
            if self.params.period > 0:
                self._timer = self.create_timer(self.params.period, self.publish_once)

    def _trajectory(self, r: np.ndarray, *, with_derivatives: bool) -> bytes:
        fs = self.params.sample_rate
        stamp = time.time_ns()
        fields = {"positions": r[:, None]}
        if with_derivatives:
            d = discrete_derivatives(r, fs, 2)
            fields.update(velocities=d[1][:, None], accelerations=d[2][:, None])
        d = decoded_from_arrays(stamp // 1_000_000_000, stamp % 1_000_000_000, "", [self.params.joint_name],
                                np.arange(r.size) / fs, **fields)
        return encode_joint_trajectory(stamp_sec=d.stamp_sec, stamp_nanosec=d.stamp_nanosec, frame_id="",
                                       joint_names=d.joint_names, sec=d.sec, nanosec=d.nanosec,
                                       positions=d.positions, velocities=d.velocities,
                                       accelerations=d.accelerations)

    def publish_excitation(self) -> None:
        self._pub_excitation.publish(self._trajectory(self.excitation, with_derivatives=True))
        self.excited = True
        seconds = self.excitation.size / self.params.sample_rate
        self.status.event(OK, f"sent the excitation: {self.excitation.size} samples ({seconds:.1f} s) on "
                              f"{self.params.excitation_topic}")

    def publish_once(self) -> None:
        if self.params.format == "samples":
            self._pub_samples.publish(array_to_samples(self.move[:, None]))
        else:
            self._pub_traj.publish(self._trajectory(self.move, with_derivatives=False))
        self.sent += 1
        self.get_logger().info(f"sent reference {self.sent}: {self.move.size} samples, {self.params.format}")


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
