# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""feedforward_node: whole reference trajectories in, force setpoints out.

For each reference it computes, for the whole finite reference,
``f = M(r)θ + Π₂(r) C_φ(r)`` (projected, as ``project_network_output`` and the
model say) or ``M(r)θ + C_φ(r)``, exactly as ``pgnn-ffw predict`` does: both
call the same core function.

Topics (relative, so they can be remapped; QoS in :mod:`~pgnn_ffw_ros.nodes.qos`):

* in: ``reference`` (JointTrajectory, positions), ``reference_samples``
  (Float64MultiArray, samples × joints), ``model_updated`` (String, a model
  path; accepted only under ``model_directory``)
* out: ``feedforward`` (JointTrajectory: the reference's positions, the
  velocities and accelerations of eq. (3) that the model uses, and effort =
  ``f``; one message is all that a JointTrajectoryController or the plant node
  needs), ``feedforward_samples`` (Float64MultiArray), ``feedforward_components``
  (components × samples × joints: ``f_M, f_C``), ``commands``
  (Float64MultiArray, one value per joint, when streaming), ``model_loaded``
  (String), ``/diagnostics`` (events, and a status every second)
* service ``~/reload_model`` (std_srvs/Trigger)

With ``resample_waypoints: true``, a JointTrajectory that is not uniform at the
model's rate (a planner's waypoints) is sampled at it on the spline that
JointTrajectoryController runs (:mod:`~pgnn_ffw_ros.core.waypoints`), and
``feedforward`` answers on that grid.

JointTrajectory messages are decoded and encoded with numpy
(:mod:`~pgnn_ffw_ros.core.trajectory_codec`); a message the codec cannot read
falls back to rclpy's objects.  A rejected ``reference_samples`` message is
answered with an *empty* ``feedforward_samples`` (0 samples), so that a consumer
pairing the two streams in order never shifts.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.checks import DEFAULT_MAX_SAMPLES
from ..core.errors import OptionError, PGNNError, failure_text
from ..core.filter_options import DEFAULT_PROJECTION, MAX_THREADS, MIN_SAMPLES_PER_THREAD, PROJECTION_CHOICES
from ..core.options import option, validate_fields
from ..core.signals import discrete_derivatives
from ..core.timebase import rates_match
from ..core.waypoints import load_interpolation
from .common import DeliveryError, advertise, guarded, listen, publish_blocking, run_node, shutting_down
from .conversions import (MessageError, array_to_samples, components_message, decoded_from_message,
                          grid_time_from_start, message_from_decoded, reference_values, samples_to_array,
                          waypoint_values)
from .pacing import DEFAULT_PRIORITY, MAX_PRIORITY, Pacer
from .parameters import check_update, declare_options, read_options
from .qos import ANNOUNCE_QOS, ANNOUNCE_READER_QOS, OUTPUT_QOS, REFERENCE_QOS, STREAM_QOS
from .status import ERROR, OK, WARN, Counters, Durations, StatusReporter
from ..core.trajectory_codec import (DecodedTrajectory, UnsupportedEncoding, decode_joint_trajectory,
                                     encode_joint_trajectory)

__all__ = ["FeedforwardNode", "FeedforwardParameters", "main"]

RESAMPLE_HINT = "a planner's waypoints are taken with resample_waypoints: true"


def velocities_and_accelerations(r: np.ndarray, sample_rate: float, outputs) -> tuple[np.ndarray, np.ndarray]:
    """The answer's ``r⁽¹⁾`` and ``r⁽²⁾`` (samples × joints) by eq. (3).

    Taken from the pass each joint's filter made (``outputs[j].derivatives``) where it went to the second
    order, else computed at ``sample_rate``: an unmodelled joint (None), a basis and network of first order.
    """
    velocities, accelerations = np.empty_like(r), np.empty_like(r)
    for j, out in enumerate(outputs):
        d = None if out is None else out.derivatives
        if d is None or d.shape[0] < 3:
            d = discrete_derivatives(r[:, j], sample_rate, 2)
        velocities[:, j], accelerations[:, j] = d[1], d[2]
    return velocities, accelerations


@dataclass(frozen=True)
class FeedforwardParameters:
    """The parameters of feedforward_node."""

    model_path: str | None = option(None, "model file for a single joint (any joint name is accepted)", "text", off="")
    joint_names: tuple[str, ...] = option((), "joints, one model each (with model_paths)", "texts")
    model_paths: tuple[str, ...] = option((), "one model file per entry of joint_names", "texts")
    unmodelled_joints: tuple[str, ...] = option((), "joints without a model, answered with effort 0 (no "
                                                    "feedforward): the other joints of a controller's group",
                                                "texts")
    project_network_output: str = option(DEFAULT_PROJECTION, "apply Π₂(r) to the network output; auto follows the "
                                                             "model (a J_P,∞ model is always projected)",
                                         "choice", choices=PROJECTION_CHOICES)
    stream_rate_hz: float = option(0.0, "> 0: also play setpoints out on 'commands', one sample per tick",
                                   "float", low=0.0, high=100_000.0)
    stream_busy_wait: bool = option(False, "spin between stream ticks instead of sleeping: immune to wake-up "
                                           "latency, costs one core while streaming", "bool")
    stream_thread_priority: int = option(DEFAULT_PRIORITY, f"1–{MAX_PRIORITY}: the stream thread sleeps under "
                                                           "SCHED_FIFO at this priority, below controller_manager's "
                                                           "50 (it needs an rtprio limit, as ros2_control does; "
                                                           "refused: a WARN, normal scheduling); 0: normal "
                                                           "scheduling. A busy-waiting thread always runs at normal "
                                                           "priority", "int", low=0, high=MAX_PRIORITY)
    max_samples: int = option(DEFAULT_MAX_SAMPLES, "refuse references with more samples", "int", low=2,
                              high=10**9)
    model_directory: str | None = option(None, "model_updated may name only files under this directory (default: "
                                               "the directory of the configured model)", "text", off="")
    late_after_sec: float = option(0.5, "a reference answered later than this after it was sent is reported late",
                                   "float", low=0.0, low_open=True)
    use_codec: bool = option(True, "decode and encode JointTrajectory with numpy; false: rclpy's per-point objects",
                             "bool")
    resample_waypoints: bool = option(False, "a reference whose time_from_start is not uniform at the model's rate "
                                             "(a planner's waypoints) is sampled at it on the spline "
                                             "JointTrajectoryController runs (linear, cubic or quintic by the "
                                             "fields given), and answered on that grid", "bool")
    compute_threads: int = option(1, f"threads for the network on a long reference (from "
                                     f"{MIN_SAMPLES_PER_THREAD:,} samples a thread); the same setpoints. torch's own "
                                     f"pool is one thread (unless OMP_NUM_THREADS or MKL_NUM_THREADS is set)", "int",
                                  low=1, high=MAX_THREADS)

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)
        if self.model_path and (self.joint_names or self.model_paths):
            raise OptionError("set either model_path or joint_names with model_paths, not both", option="model_path")
        if len(self.joint_names) != len(self.model_paths):
            raise OptionError(f"joint_names has {len(self.joint_names)} entries but model_paths has "
                              f"{len(self.model_paths)}", option="joint_names")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise OptionError(f"joint_names repeat: {list(self.joint_names)}", option="joint_names")
        if both := sorted(set(self.joint_names) & set(self.unmodelled_joints)):
            raise OptionError(f"joints {both} are in both joint_names and unmodelled_joints",
                              option="unmodelled_joints")

    @property
    def wanted(self) -> dict[str, str]:
        """Joint → model path; ``"*"`` for the single-joint model."""
        return {"*": self.model_path} if self.model_path else dict(zip(self.joint_names, self.model_paths))

    def allowed_directory(self) -> Path | None:
        if self.model_directory:
            return Path(self.model_directory).resolve()
        paths = list(self.wanted.values())
        return Path(paths[0]).resolve().parent if paths else None


class FeedforwardNode(Node):
    """Serves a trained filter per joint on reference messages."""

    default_name = "feedforward_node"
    #: Its filters compute with torch: the process sets torch's threads (:func:`~.common.run_node`).
    uses_torch = True

    def __init__(self, node_name: str = "feedforward_node", **kwargs):
        super().__init__(node_name, **kwargs)
        declare_options(self, FeedforwardParameters)
        self.params = read_options(self, FeedforwardParameters)
        self.add_on_set_parameters_callback(lambda ps: check_update(ps, lambda o: read_options(
            self, FeedforwardParameters, o)))
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._lock = threading.Lock()
        self._models: dict[str, object] = {}
        self._paths: dict[str, str] = {}
        self.counts = Counters("received", "answered", "rejected", "warned", "resampled", "late", "fallback",
                               "held_back", "stream_dropped")
        # From a reference's callback to its setpoints' publication: what the node adds to the transport's time.
        self.answer_times = Durations("answer")
        self.status = StatusReporter(self, self._summary)
        self._pub_traj = advertise(self, JointTrajectory, "feedforward", OUTPUT_QOS)
        self._pub_samples = advertise(self, Float64MultiArray, "feedforward_samples", OUTPUT_QOS)
        self._pub_components = advertise(self, Float64MultiArray, "feedforward_components", OUTPUT_QOS)
        self._pub_commands = advertise(self, Float64MultiArray, "commands", STREAM_QOS)
        self._pub_loaded = advertise(self, String, "model_loaded", ANNOUNCE_QOS)
        listen(self, JointTrajectory, "reference", self._on_reference, REFERENCE_QOS, raw=True)
        listen(self, Float64MultiArray, "reference_samples", self._on_samples, REFERENCE_QOS)
        listen(self, String, "model_updated", self._on_model_updated, ANNOUNCE_READER_QOS)
        self.create_service(Trigger, "~/reload_model", self._on_reload)
        self._pacer: Pacer | None = None
        self._configure_stream(self.params.stream_rate_hz)
        if self.params.wanted:
            try:
                self.load(self.params)
            except PGNNError:
                pass  # reported; the node serves once a model loads (model_updated, ~/reload_model)
        else:  # the pipeline's start (the trainer announces one); said once in the log, not only on /diagnostics
            self.status.event(OK, "no model configured yet (model_path, or joint_names with model_paths): "
                                  "references are rejected until model_updated or ~/reload_model loads one")

    # ---------------------------------------------------------------- state
    def _summary(self):
        counts = self.counts.snapshot()
        with self._lock:
            paths = dict(self._paths)
            models = dict(self._models)
        values = {**counts, **self.answer_times.values(), "project_network_output": self.params.project_network_output}
        values.update({f"model[{j}]": p for j, p in paths.items()})
        if self._pacer is not None:
            values.update(stream_queued=self._pacer.queued, stream_missed=self._pacer.missed)
        if not models:
            configured = ", ".join(self.params.wanted.values()) or "none"
            return WARN, f"no model loaded (configured: {configured}); waiting for model_updated or ~/reload_model", \
                values
        desc = "; ".join(f"{j}: {m.cost}" for j, m in models.items())
        return OK, f"serving {len(models)} model(s) ({desc})", values

    def _after_set_parameters(self, params) -> None:
        old = self.params
        self.params = read_options(self, FeedforwardParameters)
        stream = ("stream_rate_hz", "stream_busy_wait", "stream_thread_priority")
        if any(getattr(self.params, k) != getattr(old, k) for k in stream):
            self._configure_stream(self.params.stream_rate_hz)

    def model_for(self, joint: str):
        with self._lock:
            return self._models.get("*") or self._models.get(joint)

    # --------------------------------------------------------------- models
    def load(self, params: FeedforwardParameters, *, only_path: str | None = None) -> str:
        """Load every configured model; on any failure keep the previous set (and raise)."""
        wanted = params.wanted
        if not wanted:
            raise OptionError("no model configured: set model_path, or joint_names with model_paths")
        if only_path is not None and only_path not in wanted.values():
            raise OptionError(f"model_updated names {only_path!r}, which no joint of this node uses")
        # Here, not at the top: torch loads with the first model, so that a bad parameter is refused in
        # the second a node takes to start, not after the three that importing torch takes.
        from ..core.model_file import load_model

        load_interpolation()  # for a planner's waypoints: with the model, not at the first message

        loaded = {}
        for joint, path in wanted.items():
            try:
                loaded[joint] = load_model(path)
            except PGNNError as exc:
                self.status.event(ERROR, f"model for joint {joint!r} failed to load, keeping the previous model: {exc}")
                raise
        with self._lock:
            self._models, self._paths = loaded, dict(wanted)
        desc = ", ".join(f"{j}: {m.cost} θ={np.round(m.theta, 6).tolist()}" for j, m in loaded.items())
        message = f"loaded {len(loaded)} model(s): {desc}"
        self.status.event(OK, message, {f"model_path[{j}]": p for j, p in wanted.items()})
        self._pub_loaded.publish(String(data=",".join(wanted.values())))
        return message

    def _on_reload(self, request, response):
        try:
            response.success, response.message = True, self.load(self.params)
        except Exception as exc:  # never leave a service call unanswered
            response.success, response.message = False, failure_text(exc)
        return response

    def _report_update(self, exc: Exception) -> None:
        self.status.event(ERROR, f"model_updated refused: {failure_text(exc)}")

    @guarded(_report_update)
    def _on_model_updated(self, msg: String):
        path = msg.data
        allowed = self.params.allowed_directory()
        resolved = Path(path).resolve()
        if allowed is None or not resolved.is_relative_to(allowed):
            raise OptionError(f"{path!r} is not under the allowed model directory {str(allowed)!r} "
                              "(parameter model_directory)")
        single = not self.params.joint_names  # a single-joint node, configured or still waiting for its model
        if single and path != self.params.model_path:
            self.load(replace(self.params, model_path=path))  # raises, keeping the old model, if the file is bad
            self.set_parameters([Parameter("model_path", value=path)])
        else:
            self.load(self.params, only_path=None if single else path)

    # ------------------------------------------------------------ computing
    def _models_for(self, joint_names) -> list:
        """The model of each joint in order (``None``: unmodelled); :class:`MessageError` if one has none."""
        with self._lock:
            single, models, configured = "*" in self._models, dict(self._models), sorted(self._paths)
        if not models:
            raise MessageError("no model is loaded")
        unmodelled = set(self.params.unmodelled_joints)
        modelled = [j for j in joint_names if j not in unmodelled]
        if not modelled:
            raise MessageError(f"every joint of the reference is in unmodelled_joints: {list(joint_names)[:8]}")
        if single and len(modelled) != 1:
            besides = " besides unmodelled_joints" if unmodelled else ""
            raise MessageError(f"model_path serves one joint, the reference has {len(modelled)}{besides}: "
                               f"{modelled[:8]}")
        chosen = []
        for joint in joint_names:
            model = None if joint in unmodelled else models.get("*") or models.get(joint)
            if model is None and joint not in unmodelled:
                raise MessageError(f"no model for joint {joint!r}; configured joints are {configured} (a joint "
                                   "to answer with effort 0 goes in unmodelled_joints)")
            chosen.append(model)
        return chosen

    def _sample_rate_for(self, joint_names) -> float:
        """The one ``f_s`` of the joints' models: a trajectory has one time grid."""
        pairs = [(j, m.sample_rate) for j, m in zip(joint_names, self._models_for(joint_names)) if m is not None]
        if not all(rates_match(x, pairs[0][1]) for _, x in pairs):
            listed = ", ".join(f"{j!r}: {x:g} Hz" for j, x in pairs)
            raise MessageError(f"the joints' models are sampled at different rates ({listed}); one trajectory "
                               "cannot be resampled for all of them")
        return pairs[0][1]

    def compute(self, joint_names, r: np.ndarray, sample_rate: float | None, source: str = "reference"):
        """``(f, f_M, f_C)`` (samples × joints) for references ``r`` (samples × joints), and the filters' outputs.

        The last item holds each joint's :class:`~pgnn_ffw_ros.core.model.FeedforwardOutput`, None for an
        unmodelled joint.  A joint's reference that does not start at rest is answered, and reported as a WARN
        event.
        """
        models = self._models_for(joint_names)
        project = self.params.project_network_output
        outputs = []
        for j, (joint, model) in enumerate(zip(joint_names, models)):
            if model is None:
                outputs.append(None)  # unmodelled: no feedforward
                continue
            try:
                out = model(r[:, j], sample_rate=sample_rate, project_network_output=project,
                            threads=self.params.compute_threads)
            except PGNNError as exc:
                raise MessageError(f"joint {joint!r}: {exc}") from None
            outputs.append(out)
            for warning in out.warnings:
                self.counts.add("warned")
                self.status.event(WARN, f"{source}, joint {joint!r}: {warning}", {"source": source})
        if len(outputs) == 1 and outputs[0] is not None:  # one joint: its own arrays as columns, no copies
            return (*(a[:, None] for a in (outputs[0].f, outputs[0].f_M, outputs[0].f_C)), outputs)
        f, f_m, f_c = (np.zeros_like(r) for _ in range(3))
        for j, out in enumerate(outputs):
            if out is not None:
                f[:, j], f_m[:, j], f_c[:, j] = out.f, out.f_M, out.f_C
        return f, f_m, f_c, outputs

    def _reject(self, source: str, exc: Exception) -> None:
        if shutting_down(self):  # e.g. "publisher's context is invalid" while Ctrl-C stops the node
            return
        self.counts.add("rejected")
        self.status.event(ERROR, f"rejected {source}: {failure_text(exc)}", {"source": source})

    def _check_latency(self, source: str, info) -> None:
        sent = (info or {}).get("source_timestamp") if isinstance(info, dict) else None
        if sent:
            age = time.time() - sent * 1e-9
            if age > self.params.late_after_sec:
                self.counts.add("late")
                self.status.event(WARN, f"{source} answered {age:.3f} s after it was sent "
                                        f"(late_after_sec = {self.params.late_after_sec:g})", {"source": source})

    def _decode(self, data: bytes) -> DecodedTrajectory:
        if self.params.use_codec:
            try:
                return decode_joint_trajectory(data, max_points=self.params.max_samples)
            except UnsupportedEncoding:
                self.counts.add("fallback")
        try:
            msg = deserialize_message(data, JointTrajectory)
        except Exception as exc:
            raise MessageError(f"cannot deserialize the JointTrajectory ({type(exc).__name__})") from None
        return decoded_from_message(msg)

    def _on_reference(self, data: bytes, info):  # two arguments: rclpy then passes the message info
        start = time.perf_counter()
        self.counts.add("received")
        source = "reference"
        try:
            d = self._decode(data)
            source = f"reference (stamp {d.stamp_sec}.{d.stamp_nanosec:09d})"
            sec, nsec = d.sec, d.nanosec
            if self.params.resample_waypoints:
                fs = self._sample_rate_for(d.joint_names)
                t, r, resampled = waypoint_values(d, sample_rate=fs, max_samples=self.params.max_samples)
                if resampled is not None:
                    self._report_resampled(source, resampled)
                    sec, nsec = grid_time_from_start(d, resampled)
            else:
                t, r, fs = reference_values(d, field="positions", max_samples=self.params.max_samples,
                                            hint=RESAMPLE_HINT)
            f, f_m, f_c, outputs = self.compute(d.joint_names, r, fs, source)
            vel, acc = velocities_and_accelerations(r, fs, outputs)
            out = DecodedTrajectory(d.stamp_sec, d.stamp_nanosec, d.frame_id, d.joint_names, sec, nsec,
                                    positions=r, velocities=vel, accelerations=acc, effort=f)
            self._pub_traj.publish(self._encode(out))
        except Exception as exc:
            self._reject(source, exc)
            return
        self._answered(source, info, f, f_m, f_c, start)

    def _report_resampled(self, source: str, resampled) -> None:
        self.counts.add("resampled")
        for warning in resampled.warnings:
            self.counts.add("warned")
            self.status.event(WARN, f"{source}: {warning}", {"source": source})

    def _encode(self, d: DecodedTrajectory):
        if self.params.use_codec:
            return encode_joint_trajectory(stamp_sec=d.stamp_sec, stamp_nanosec=d.stamp_nanosec, frame_id=d.frame_id,
                                           joint_names=d.joint_names, sec=d.sec, nanosec=d.nanosec,
                                           positions=d.positions, velocities=d.velocities,
                                           accelerations=d.accelerations, effort=d.effort)
        return message_from_decoded(d)

    def _on_samples(self, msg: Float64MultiArray, info):
        start = time.perf_counter()
        self.counts.add("received")
        with self._lock:
            joints = ["joint"] if "*" in self._models or not self._paths else list(self._paths)
        try:
            r = samples_to_array(msg, n_joints=len(joints), max_samples=self.params.max_samples)
            f, f_m, f_c, _ = self.compute(joints, r, None, "reference_samples")
            self._pub_samples.publish(array_to_samples(f))
        except Exception as exc:
            self._reject("reference_samples", exc)
            # an empty answer keeps in-order pairing of the two streams aligned
            self._pub_samples.publish(array_to_samples(np.empty((0, len(joints)))))
            return
        self._answered("reference_samples", info, f, f_m, f_c, start)

    def _answered(self, source: str, info, f, f_m, f_c, start: float) -> None:
        self.answer_times.add(time.perf_counter() - start)  # the setpoints are out
        if self._pub_components.get_subscription_count():  # twice the setpoints' size: only when someone listens
            self._pub_components.publish(components_message(f_m, f_c))
        self.counts.add("answered")
        if self._pacer is not None and not self._pacer.extend(f):
            self.status.event(ERROR, f"{source}: the stream queue is full ({self._pacer.queued} samples queued); "
                                     "its setpoints were not streamed")
        self._check_latency(source, info)

    # ------------------------------------------------------------ streaming
    def _configure_stream(self, rate: float) -> None:
        if self._pacer is not None:
            self._pacer.stop()
            self._pacer = None
        if rate > 0:
            self._pacer = Pacer(self._publish_command, rate, max_queued=self.params.max_samples, name="stream",
                                busy_wait=self.params.stream_busy_wait, priority=self.params.stream_thread_priority)
            if self._pacer.priority_error:
                self.status.event(WARN, f"commands: the stream thread runs at normal priority: "
                                        f"{self._pacer.priority_error}")
            else:
                how = ("busy-waiting at normal priority" if self._pacer.busy_wait else
                       f"sleeping under SCHED_FIFO at priority {self._pacer.priority}" if self._pacer.priority else
                       "sleeping at normal priority")
                self.get_logger().info(f"commands: streaming at {rate:g} Hz from a thread {how}")

    def _publish_command(self, row: np.ndarray) -> None:
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label="joints", size=len(row), stride=len(row))]
        msg.data = [float(x) for x in row]
        try:
            if retries := publish_blocking(self._pub_commands, msg):  # no lock per sample unless held back
                self.counts.add("held_back", retries)
        except DeliveryError as exc:
            self.counts.add("stream_dropped")
            self.status.event(ERROR, f"commands: {exc}")

    def destroy_node(self):
        if self._pacer is not None:
            self._pacer.stop()
        return super().destroy_node()


def main(args=None):
    return run_node(FeedforwardNode, args)


if __name__ == "__main__":
    sys.exit(main())
