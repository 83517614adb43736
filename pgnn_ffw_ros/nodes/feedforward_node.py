"""feedforward_node: whole reference trajectories in, force setpoints out.

For each reference it computes, for the whole finite reference,
``f = M(r)θ + Π₂(r) C_φ(r)`` (projected; always for a ``J_P,∞`` model, and for
any model while ``project_network_output`` is true) or ``M(r)θ + C_φ(r)``,
exactly as ``pgnn-ffw predict`` does: both call the same core function.

Topics (relative, so they can be remapped):

* in: ``reference`` (JointTrajectory, positions), ``reference_samples``
  (Float64MultiArray, samples × joints), ``model_updated`` (String, a model
  path; transient_local)
* out: ``feedforward`` (JointTrajectory, effort = f), ``feedforward_samples``
  (Float64MultiArray), ``feedforward_components`` (Float64MultiArray,
  components × samples × joints with components ``f_M, f_C``), ``commands``
  (Float64MultiArray, one value per joint, when streaming), ``/diagnostics``

A rejected ``reference_samples`` message is answered with an *empty*
``feedforward_samples`` (0 samples), so that a consumer pairing the two
streams in order never shifts.
"""

from __future__ import annotations

import sys

import array
import threading
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult, FloatingPointRange
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.errors import PGNNError
from ..core.model_file import load_model
from .common import report, run_node
from .conversions import (MessageError, array_to_samples, array_to_trajectory, samples_to_array,
                          trajectory_to_array)

__all__ = ["FeedforwardNode", "main", "MODEL_UPDATED_QOS"]

#: Late joiners still get the last model path.
MODEL_UPDATED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                               reliability=ReliabilityPolicy.RELIABLE)
_RATE_RTOL = 1e-6


class FeedforwardNode(Node):
    default_name = "feedforward_node"

    """Serves a trained filter per joint on reference messages."""

    def __init__(self, node_name: str = "feedforward_node", **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter("model_path", "", ParameterDescriptor(
            description="model file for a single joint (any joint name is accepted)"))
        self.declare_parameter("joint_names", [""], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, description="joints, one model each (with model_paths)"))
        self.declare_parameter("model_paths", [""], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, description="one model file per entry of joint_names"))
        self.declare_parameter("project_network_output", True, ParameterDescriptor(
            description="apply Π₂(r) to every model's network output (a J_P,∞ model is always projected)"))
        self.declare_parameter("stream_rate_hz", 0.0, ParameterDescriptor(
            description="> 0: also play setpoints out on 'commands', one sample per tick",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=100000.0)]))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._lock = threading.Lock()
        self._models: dict[str, object] = {}
        self._paths: dict[str, str] = {}
        self._single = True
        self._stream: deque = deque()
        self._stream_timer = None
        self._diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_traj = self.create_publisher(JointTrajectory, "feedforward", 10)
        self._pub_samples = self.create_publisher(Float64MultiArray, "feedforward_samples", 10)
        self._pub_components = self.create_publisher(Float64MultiArray, "feedforward_components", 10)
        self._pub_commands = self.create_publisher(Float64MultiArray, "commands", 10)
        self.create_subscription(JointTrajectory, "reference", self._on_trajectory, 10)
        self.create_subscription(Float64MultiArray, "reference_samples", self._on_samples, 10)
        self.create_subscription(String, "model_updated", self._on_model_updated, MODEL_UPDATED_QOS)
        self.create_service(Trigger, "~/reload_model", self._on_reload)
        self.n_answered = 0
        self.n_rejected = 0

        problem = self._check_model_params(self._param_dict())
        if problem:
            raise PGNNError(f"bad parameters: {problem}")
        ok, msg = self._load_all(self._param_dict())
        if not ok:
            self.get_logger().error(msg)
        self._configure_stream(float(self.get_parameter("stream_rate_hz").value))

    # ----------------------------------------------------------- parameters
    def _param_dict(self, overrides=None) -> dict:
        d = {n: self.get_parameter(n).value for n in ("model_path", "joint_names", "model_paths", "stream_rate_hz")}
        d.update(overrides or {})
        return d

    @staticmethod
    def _clean(names) -> list[str]:
        return [n for n in (names or []) if n]

    def _check_model_params(self, p: dict) -> str | None:
        single = bool(p["model_path"])
        joints, paths = self._clean(p["joint_names"]), self._clean(p["model_paths"])
        if single and (joints or paths):
            return "set either model_path or joint_names with model_paths, not both"
        if len(joints) != len(paths):
            return f"joint_names has {len(joints)} entries but model_paths has {len(paths)}"
        if len(set(joints)) != len(joints):
            return f"joint_names repeat: {joints}"
        if p["stream_rate_hz"] < 0:
            return "stream_rate_hz must be >= 0"
        return None

    def _on_set_parameters(self, params) -> SetParametersResult:
        overrides = {p.name: p.value for p in params}
        problem = self._check_model_params(self._param_dict(overrides))
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        for p in params:
            if p.name == "stream_rate_hz":
                self._configure_stream(float(p.value))

    # --------------------------------------------------------------- models
    def _load_all(self, p: dict, *, only_path: str | None = None) -> tuple[bool, str]:
        """Load every configured model; on any failure keep the previous set."""
        if p["model_path"]:
            wanted = {"*": p["model_path"]}
        else:
            wanted = dict(zip(self._clean(p["joint_names"]), self._clean(p["model_paths"])))
        if not wanted:
            return False, "no model configured: set model_path, or joint_names with model_paths"
        if only_path is not None and only_path not in wanted.values():
            return False, f"model_updated names {only_path!r}, which no joint of this node uses"
        loaded = {}
        for joint, path in wanted.items():
            try:
                loaded[joint] = load_model(path)
            except PGNNError as exc:
                msg = f"model for joint {joint!r} failed to load, keeping the previous model: {exc}"
                self._report(DiagnosticStatus.ERROR, msg)
                return False, msg
        with self._lock:
            self._models = loaded
            self._paths = wanted
            self._single = "*" in wanted
        desc = ", ".join(f"{j}: {m.cost} θ={np.round(m.theta, 6).tolist()}" for j, m in loaded.items())
        msg = f"loaded {len(loaded)} model(s): {desc}"
        self._report(DiagnosticStatus.OK, msg, {f"model_path[{j}]": p for j, p in wanted.items()})
        return True, msg

    def _on_reload(self, request, response):
        ok, msg = self._load_all(self._param_dict())
        response.success, response.message = ok, msg
        return response

    def _on_model_updated(self, msg: String):
        path = msg.data
        p = self._param_dict()
        if p["model_path"] and path != p["model_path"]:
            # a new file for the single joint: switch to it if it loads
            ok, text = self._load_all(dict(p, model_path=path))
            if ok:
                self.set_parameters([Parameter("model_path", value=path)])
        else:
            ok, text = self._load_all(p, only_path=path if not p["model_path"] else None)
        if ok:
            self.get_logger().info(f"model_updated {path!r}: {text}")
        else:
            self.get_logger().error(f"model_updated {path!r}: {text}")

    def model_for(self, joint: str):
        with self._lock:
            if self._single:
                return self._models.get("*")
            return self._models.get(joint)

    # ------------------------------------------------------------ computing
    def _report(self, level, message: str, values: dict | None = None):
        report(self, self._diag, level, message, values)

    def compute(self, joint_names, r: np.ndarray, sample_rate: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f, f_M, f_C)`` (samples × joints) for references ``r`` (samples × joints)."""
        with self._lock:
            single = self._single
            if not self._models:
                raise MessageError("no model is loaded")
        if single and len(joint_names) != 1:
            raise MessageError(f"model_path serves one joint, the reference has {len(joint_names)}: {list(joint_names)}")
        project = bool(self.get_parameter("project_network_output").value)
        f, f_m, f_c = (np.empty_like(r) for _ in range(3))
        for j, joint in enumerate(joint_names):
            model = self.model_for(joint)
            if model is None:
                raise MessageError(f"no model for joint {joint!r}; configured joints are {sorted(self._paths)}")
            if sample_rate is not None and abs(sample_rate - model.sample_rate) > _RATE_RTOL * model.sample_rate:
                raise MessageError(f"joint {joint!r}: the reference is sampled at {sample_rate:.9g} Hz but its model "
                                   f"was trained at {model.sample_rate:.9g} Hz")
            try:
                out = model(r[:, j], project_network_output=project)
            except PGNNError as exc:
                raise MessageError(f"joint {joint!r}: {exc}") from None
            f[:, j], f_m[:, j], f_c[:, j] = out.f, out.f_M, out.f_C
        return f, f_m, f_c

    def _reject(self, source: str, exc: Exception):
        self.n_rejected += 1
        self._report(DiagnosticStatus.ERROR, f"rejected {source}: {exc}", {"source": source})

    def _on_trajectory(self, msg: JointTrajectory):
        stamp = f"{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"
        try:
            t, r, fs = trajectory_to_array(msg, field="positions")
            f, f_m, f_c = self.compute(msg.joint_names, r, fs)
        except PGNNError as exc:
            self._reject(f"reference (stamp {stamp})", exc)
            return
        out = array_to_trajectory(msg.header, msg.joint_names, t, effort=f, positions=r,
                                  time_from_start=[p.time_from_start for p in msg.points])
        self._pub_traj.publish(out)
        self._publish_components(f_m, f_c)
        self._enqueue_stream(f)
        self.n_answered += 1

    def _on_samples(self, msg: Float64MultiArray):
        with self._lock:
            joints = ["joint"] if self._single else list(self._paths)
        try:
            r = samples_to_array(msg, n_joints=len(joints))
            f, f_m, f_c = self.compute(joints, r, None)
        except PGNNError as exc:
            self._reject("reference_samples", exc)
            # an empty answer keeps in-order pairing of the two streams aligned
            self._pub_samples.publish(array_to_samples(np.empty((0, len(joints)))))
            return
        self._pub_samples.publish(array_to_samples(f))
        self._publish_components(f_m, f_c)
        self._enqueue_stream(f)
        self.n_answered += 1

    def _publish_components(self, f_m: np.ndarray, f_c: np.ndarray):
        n, j = f_m.shape
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label="components", size=2, stride=2 * n * j),
                          MultiArrayDimension(label="samples", size=n, stride=n * j),
                          MultiArrayDimension(label="joints", size=j, stride=j)]
        msg.data = array.array("d", np.concatenate([f_m.ravel(), f_c.ravel()]).tobytes())
        self._pub_components.publish(msg)

    # ------------------------------------------------------------ streaming
    def _configure_stream(self, rate: float):
        if self._stream_timer is not None:
            self.destroy_timer(self._stream_timer)
            self._stream_timer = None
        if rate > 0:
            self._stream_timer = self.create_timer(1.0 / rate, self._on_stream_tick)

    def _enqueue_stream(self, f: np.ndarray):
        if self._stream_timer is not None:
            with self._lock:
                self._stream.extend(f)

    def _on_stream_tick(self):
        with self._lock:
            if not self._stream:
                return
            row = self._stream.popleft()
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label="joints", size=len(row), stride=len(row))]
        msg.data = [float(x) for x in row]
        self._pub_commands.publish(msg)


def main(args=None):
    return run_node(FeedforwardNode, args)


if __name__ == "__main__":
    sys.exit(main())
