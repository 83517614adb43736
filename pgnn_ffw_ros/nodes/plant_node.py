# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""plant_node: the simulated Stribeck plant of the paper (eq. 23) as a machine on ROS topics.

It executes each trajectory it receives as JointTrajectoryController does with
an ``effort`` command interface and trajectory feedforward
(:mod:`~pgnn_ffw_ros.core.control`): ``positions`` is the reference,
``velocities`` its derivative (computed by eq. 3 where absent), ``effort`` the
feedforward (absent: feedback only), and ``kp, ki, kd`` close the loop (all 0:
open loop).  Each trajectory starts at rest at its first position.  While it
runs, ``joint_states`` carries one ``sensor_msgs/JointState`` per control
sample (measured position, backward-difference velocity, applied effort),
stamped at the simulated sample time and paced at ``realtime_factor`` times
real time, as a ros2_control machine records it.

A trajectory whose ``time_from_start`` is uniform runs at its own rate.  One
that is not (a planner's waypoints) runs at ``sample_rate``, sampled on the
spline JointTrajectoryController runs through the same points
(:mod:`~pgnn_ffw_ros.core.waypoints`: linear, cubic or quintic by the fields
given), its effort interpolated linearly; ``response`` answers on that grid.
A field given for some joints only, or with NaN or inf, is refused.

* in: ``feedforward`` (JointTrajectory: one message is a whole move),
  ``feedforward_samples`` paired in order with ``reference_samples``
  (Float64MultiArray, samples × joints; a rejected reference is answered with an
  empty array, which drops its pair), ``commands`` (effort per joint, one sample
  per message, open loop as a JointGroupEffortController passes it on)
* out: ``joint_states``, ``response`` (JointTrajectory: positions, velocities,
  accelerations of ``y``), ``tracking_error`` (Float64MultiArray, ``e = r − y``),
  and per trajectory a report on ``/diagnostics``: RMS and max |e|, the
  saturation count and the feedback's share of the effort.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from ..core.checks import DEFAULT_MAX_SAMPLES
from ..core.control import FeedbackGains, LoopState, MeasurementModel, simulate_loop
from ..core.errors import OptionError, PGNNError, SignalError, failure_text
from ..core.options import option, validate_fields
from ..core.plant import StribeckPlant
from ..core.signals import discrete_derivatives
from ..core.timebase import nanoseconds_to_sec_nanosec
from ..core.waypoints import load_interpolation
from .common import advertise, guarded, listen, publish_blocking, run_node, shutting_down
from .conversions import (MessageError, array_to_samples, decoded_from_message, grid_time_from_start, is_waypoints,
                          optional_values, reference_values, samples_to_array, waypoint_values)
from .pacing import paced
from .parameters import check_update, declare_options, read_options
from .qos import OUTPUT_QOS, REFERENCE_QOS, STREAM_QOS
from .status import ERROR, OK, WARN, Counters, StatusReporter
from ..core.trajectory_codec import (DecodedTrajectory, UnsupportedEncoding, decode_joint_trajectory,
                                     encode_joint_trajectory)

__all__ = ["PlantNode", "PlantParameters", "main"]


@dataclass(frozen=True)
class PlantParameters:
    """The parameters of plant_node beyond the plant, the gains and the measurement."""

    sample_rate: float = option(1000.0, "f_s [Hz] of sample arrays and of streaming", "float", low=0.0,
                                low_open=True, high=1e7)
    realtime_factor: float = option(1.0, "pace joint_states at this many times real time (0: as fast as possible)",
                                    "float", low=0.0, high=1000.0)
    publish_joint_states: bool = option(True, "publish one JointState per control sample", "bool")
    pairing_timeout_sec: float = option(30.0, "drop a reference_samples message that got no feedforward within this "
                                              "time", "float", low=0.0, high=1e6)
    max_samples: int = option(DEFAULT_MAX_SAMPLES, "refuse trajectories with more samples", "int", low=2,
                              high=10**9)
    max_pending: int = option(100, "trajectories waiting to run, and reference_samples waiting for their pair",
                              "int", low=1, high=100_000)
    joint_names: tuple[str, ...] = option(("joint",), "joint names of joint_states when streaming commands", "texts")

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)


@dataclass
class _Job:
    """A trajectory to execute."""

    source: str
    joints: list[str]
    r: np.ndarray
    rd: np.ndarray
    ff: np.ndarray
    fs: float
    decoded: DecodedTrajectory | None = None


@dataclass
class _PendingReference:
    r: np.ndarray | None  # None: the message was unusable
    received: float = field(default_factory=time.monotonic)


class PlantNode(Node):
    """Simulates the response to feedforward setpoints and reports the tracking."""

    default_name = "plant_node"

    def __init__(self, node_name: str = "plant_node", **kwargs):
        super().__init__(node_name, **kwargs)
        for cls in (StribeckPlant, FeedbackGains, MeasurementModel, PlantParameters):
            declare_options(self, cls)
        self._read_parameters()
        self.add_on_set_parameters_callback(lambda ps: check_update(ps, self._read_parameters_checked))
        self.add_post_set_parameters_callback(lambda ps: self._read_parameters())
        self.counts = Counters("trajectories", "rejected", "dropped", "saturated", "joint_states", "held_back")
        self.status = StatusReporter(self, self._summary)
        self.results: deque[dict] = deque(maxlen=1000)  # the newest reports, for tests and the demo
        self._pending: deque[_PendingReference] = deque()
        self._lock = threading.Lock()
        self._jobs: queue.Queue = queue.Queue(maxsize=self.params.max_pending)
        self._stop = threading.Event()
        self._stream_state: dict[int, LoopState] = {}
        self._pub_states = advertise(self, JointState, "joint_states", STREAM_QOS)
        self._pub_response = advertise(self, JointTrajectory, "response", OUTPUT_QOS)
        self._pub_error = advertise(self, Float64MultiArray, "tracking_error", OUTPUT_QOS)
        listen(self, JointTrajectory, "feedforward", self._on_trajectory, REFERENCE_QOS, raw=True)
        listen(self, Float64MultiArray, "reference_samples", self._on_reference_samples, REFERENCE_QOS)
        listen(self, Float64MultiArray, "feedforward_samples", self._on_feedforward_samples, REFERENCE_QOS)
        listen(self, Float64MultiArray, "commands", self._on_command, STREAM_QOS)
        load_interpolation()  # for a planner's waypoints: now, not in the first message's job
        self._worker = threading.Thread(target=self._run_jobs, name="plant", daemon=True)
        self._worker.start()

    # ----------------------------------------------------------- parameters
    def _read_parameters_checked(self, overrides: dict | None = None):
        plant = read_options(self, StribeckPlant, overrides)
        params = read_options(self, PlantParameters, overrides)
        plant.check_solvable(params.sample_rate)
        return plant, read_options(self, FeedbackGains, overrides), read_options(self, MeasurementModel, overrides), \
            params

    def _read_parameters(self) -> None:
        self.plant, self.gains, self.measurement, self.params = self._read_parameters_checked()

    def _summary(self):
        values = {**self.counts.snapshot(), "pending": self._jobs.qsize(), "closed_loop": self.gains.closed}
        last = self.results[-1] if self.results else None
        if last:
            values.update(last_rms=f"{last['rms']:.6g}", last_feedback_share=f"{last['feedback_share']:.4g}")
        return OK, f"{'closed' if self.gains.closed else 'open'}-loop plant, {self.counts['trajectories']} " \
                   f"trajectories run", values

    # ------------------------------------------------------------- executing
    def _reject(self, source: str, exc: Exception) -> None:
        if shutting_down(self):  # e.g. "publisher's context is invalid" while Ctrl-C stops the node
            return
        self.counts.add("rejected")
        self.status.event(ERROR, f"cannot run {source}: {failure_text(exc)}", {"source": source})

    def _submit(self, job: _Job) -> None:
        try:
            self._jobs.put_nowait(job)
        except queue.Full:
            raise MessageError(f"{self.params.max_pending} trajectories are waiting already (max_pending)") from None

    def _run_jobs(self) -> None:
        while not self._stop.is_set():
            try:
                job = self._jobs.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                self._execute(job)
            except Exception as exc:
                self._reject(job.source, exc)

    def _execute(self, job: _Job) -> None:
        n_run = self.counts["trajectories"]
        results = []
        for j in range(job.r.shape[1]):
            measurement = self.measurement
            if measurement.position_noise_std or measurement.effort_noise_std:
                measurement = MeasurementModel(measurement.encoder_resolution, measurement.position_noise_std,
                                               measurement.effort_noise_std, measurement.noise_seed + n_run * 97 + j)
            results.append(simulate_loop(self.plant, job.r[:, j], job.rd[:, j], job.ff[:, j], job.fs,
                                         gains=self.gains, measurement=measurement))
        if self.params.publish_joint_states:
            self._publish_states(job, results)
        y = np.stack([res.y for res in results], axis=1)
        e = job.r - y
        self._publish_response(job, y)
        self._pub_error.publish(array_to_samples(e))
        report = {"source": job.source, **self._combine(results)}
        self.counts.add("trajectories")
        self.counts.add("saturated", report["saturated"])
        self.results.append(report)
        self.status.event(OK, f"tracking of {job.source}: RMS {report['rms']:.6g}, max |e| {report['max_abs']:.6g} "
                              f"over {report['n_samples']} samples, feedback share {report['feedback_share']:.4g}, "
                              f"{report['saturated']} saturated",
                          {k: report[k] for k in ("rms", "max_abs", "saturated", "feedback_share", "source")})

    @staticmethod
    def _combine(results) -> dict:
        e = np.concatenate([res.error for res in results])
        u = np.concatenate([res.u for res in results])
        u_fb = np.concatenate([res.u_feedback for res in results])
        norm_u = float(np.linalg.norm(u))
        return {"rms": float(np.sqrt(np.mean(e**2))), "max_abs": float(np.max(np.abs(e))),
                "n_samples": int(results[0].y.size), "saturated": int(sum(res.saturated for res in results)),
                "feedback_share": float(np.linalg.norm(u_fb) / norm_u) if norm_u > 0 else 0.0}

    def _publish_states(self, job: _Job, results) -> None:
        start_ns = time.time_ns()
        stamps = start_ns + np.rint(np.arange(job.r.shape[0]) * (1e9 / job.fs)).astype(np.int64)
        sec, nsec = nanoseconds_to_sec_nanosec(stamps)
        pos = np.stack([res.y_measured for res in results], axis=1).tolist()
        vel = np.stack([res.v_measured for res in results], axis=1).tolist()
        eff = np.stack([res.effort_measured for res in results], axis=1).tolist()
        sec_l, nsec_l = sec.tolist(), nsec.tolist()

        def emit(k: int) -> None:
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec_l[k], nsec_l[k]
            msg.name = job.joints
            msg.position, msg.velocity, msg.effort = pos[k], vel[k], eff[k]
            if retries := publish_blocking(self._pub_states, msg):  # no lock per sample unless held back
                self.counts.add("held_back", retries)

        paced(job.r.shape[0], job.fs * self.params.realtime_factor, emit, stop=self._stop)
        self.counts.add("joint_states", job.r.shape[0])

    def _publish_response(self, job: _Job, y: np.ndarray) -> None:
        if job.decoded is None:
            return
        d = job.decoded
        deriv = [discrete_derivatives(y[:, j], job.fs, 2) for j in range(y.shape[1])]
        self._pub_response.publish(encode_joint_trajectory(
            stamp_sec=d.stamp_sec, stamp_nanosec=d.stamp_nanosec, frame_id=d.frame_id, joint_names=d.joint_names,
            sec=d.sec, nanosec=d.nanosec, positions=y, velocities=np.stack([x[1] for x in deriv], axis=1),
            accelerations=np.stack([x[2] for x in deriv], axis=1)))

    # ---------------------------------------------------------- trajectories
    def _decode(self, data: bytes) -> DecodedTrajectory:
        try:
            return decode_joint_trajectory(data, max_points=self.params.max_samples)
        except UnsupportedEncoding:
            try:
                return decoded_from_message(deserialize_message(data, JointTrajectory))
            except Exception as exc:
                raise MessageError(f"cannot deserialize the JointTrajectory ({type(exc).__name__})") from None

    def _on_trajectory(self, data: bytes):
        source = "feedforward"
        try:
            d = self._decode(data)
            source = f"trajectory stamp {d.stamp_sec}.{d.stamp_nanosec:09d}"
            if is_waypoints(d):  # run on the controller's grid, as JointTrajectoryController interpolates
                d, r, fs = self._resampled(d, source)
            else:
                _, r, fs = reference_values(d, field="positions", max_samples=self.params.max_samples)
            self.plant.check_solvable(fs)
            rd = optional_values(d, "velocities", max_samples=self.params.max_samples)
            if rd is None:
                rd = np.stack([discrete_derivatives(r[:, j], fs, 1)[1] for j in range(r.shape[1])], axis=1)
            ff = optional_values(d, "effort", max_samples=self.params.max_samples)
            self._submit(_Job(source, list(d.joint_names), r, rd, np.zeros_like(r) if ff is None else ff, fs, d))
        except Exception as exc:
            self._reject(source, exc)

    def _resampled(self, d: DecodedTrajectory, source: str) -> tuple[DecodedTrajectory, np.ndarray, float]:
        """Waypoints sampled at ``sample_rate`` on JointTrajectoryController's spline; effort linearly between them.

        Returns the trajectory on that grid (its velocities from eq. 3), the positions and the rate.
        """
        fs = self.params.sample_rate
        _, r, resampled = waypoint_values(d, sample_rate=fs, max_samples=self.params.max_samples)
        for warning in resampled.warnings:
            self.status.event(WARN, f"{source}: {warning}", {"source": source})
        effort = np.empty((r.shape[0], 0))
        if (given := optional_values(d, "effort", max_samples=self.params.max_samples)) is not None:
            # past the last waypoint the last effort holds, as the position does
            effort = np.stack([np.interp(resampled.time, d.time_from_start, given[:, j]) for j in range(r.shape[1])],
                              axis=1)
        sec, nsec = grid_time_from_start(d, resampled)
        return DecodedTrajectory(d.stamp_sec, d.stamp_nanosec, d.frame_id, d.joint_names, sec, nsec, positions=r,
                                 velocities=np.empty((r.shape[0], 0)), accelerations=np.empty((r.shape[0], 0)),
                                 effort=effort), r, fs

    # --------------------------------------------------------------- samples
    def _expire_locked(self) -> None:
        limit = self.params.pairing_timeout_sec
        now = time.monotonic()
        while self._pending and now - self._pending[0].received > limit:
            self._pending.popleft()
            self.counts.add("dropped")
            self.status.event(WARN, f"a reference_samples message got no feedforward within {limit} s; dropped")

    def _on_reference_samples(self, msg: Float64MultiArray):
        try:
            r = samples_to_array(msg, max_samples=self.params.max_samples)
        except PGNNError as exc:
            # the feedforward node rejects it too and answers with an empty array
            r = None
            self.status.event(ERROR, f"reference_samples unusable: {exc}")
        with self._lock:
            self._expire_locked()
            if len(self._pending) >= self.params.max_pending:
                self._pending.popleft()
                self.counts.add("dropped")
                self.status.event(WARN, f"more than max_pending = {self.params.max_pending} reference_samples wait "
                                        "for their feedforward; dropped the oldest")
            self._pending.append(_PendingReference(r))

    def _pop_pair(self, f: np.ndarray) -> np.ndarray | None:
        with self._lock:
            self._expire_locked()
            if not self._pending:
                self.status.event(WARN, "feedforward_samples with no pending reference_samples; dropped")
                return None
            ref = self._pending.popleft()
            if f.shape[0] == 0:
                return None  # the feedforward node rejected this reference
            # a reference that was never answered sits ahead of this answer: skip it
            while ref.r is None or ref.r.shape != f.shape:
                self.counts.add("dropped")
                self.status.event(WARN, "a reference_samples message got no matching feedforward; dropped")
                if not self._pending:
                    return None
                ref = self._pending.popleft()
            return ref.r

    def _on_feedforward_samples(self, msg: Float64MultiArray):
        try:
            f = samples_to_array(msg, max_samples=self.params.max_samples)
            r = self._pop_pair(f)
            if r is None:
                return
            fs = self.params.sample_rate
            rd = np.stack([discrete_derivatives(r[:, j], fs, 1)[1] for j in range(r.shape[1])], axis=1)
            self._submit(_Job("reference_samples", [f"joint{j}" for j in range(r.shape[1])], r, rd, f, fs))
        except Exception as exc:
            self._reject("feedforward_samples", exc)

    # ------------------------------------------------------------- streaming
    def _report_command(self, exc: Exception) -> None:
        self._reject("command", exc)

    @guarded(_report_command)
    def _on_command(self, msg: Float64MultiArray):
        values = np.asarray(msg.data, dtype=np.float64)
        if values.size == 0 or not np.all(np.isfinite(values)) or values.size > 1024:
            raise SignalError("a command must hold 1 to 1024 finite values")
        step = self.plant.stepper(self.params.sample_rate)
        names = list(self.params.joint_names)
        js = JointState()
        js.header.stamp = self.get_clock().now().to_msg()
        js.name = names if len(names) == values.size else [f"joint{j}" for j in range(values.size)]
        pos, vel = [], []
        for j, fj in enumerate(values.tolist()):
            st = self._stream_state.setdefault(j, LoopState())
            y, v = step(fj, st.y, st.v)
            st.y, st.v = y, v
            pos.append(self.measurement.quantise(y))
            vel.append(v)
        js.position, js.velocity, js.effort = pos, vel, values.tolist()
        if retries := publish_blocking(self._pub_states, js):
            self.counts.add("held_back", retries)

    def destroy_node(self):
        self._stop.set()
        self._worker.join(timeout=2.0)
        return super().destroy_node()


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
