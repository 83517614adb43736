"""plant_node: the simulated Stribeck plant of the paper (eq. 23) on ROS topics.

* in: ``feedforward`` (JointTrajectory with effort) or ``feedforward_samples``
  (Float64MultiArray, samples × joints), and the matching ``reference``
  (JointTrajectory) or ``reference_samples``; ``commands`` when streaming.
* out: ``response`` (JointTrajectory: positions, velocities, accelerations of
  ``y``), ``tracking_error`` (Float64MultiArray, ``e = r − y``), a summary
  (RMS and max |e|) on ``/diagnostics`` and in the log; ``joint_states`` when
  streaming.

Pairing: trajectories pair by ``header.stamp``, in either arrival order.
Sample arrays carry no stamp, so they pair in order: the feedforward node
answers every ``reference_samples`` message, a rejected one with an empty
array, which drops the matching reference here.  A reference whose answer
has a different shape, or that waits longer than ``pairing_timeout_sec``, is
dropped with a diagnostic, so one unanswered reference never shifts the
pairing of later ones.
"""

from __future__ import annotations

import sys

import threading
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from ..core.errors import PGNNError
from ..core.plant import StribeckPlant
from ..core.signals import discrete_derivatives
from .common import report, run_node
from .conversions import (MessageError, array_to_samples, array_to_trajectory, diagnostic, samples_to_array,
                          trajectory_to_array)

__all__ = ["PlantNode", "main", "tracking_summary"]

_PLANT_PARAMS = {
    "mass": ("mass", "m [kg]", 1e-9),
    "viscous_damping": ("viscous_damping", "c1 [N s/m]", None),
    "stribeck_damping": ("stribeck_damping", "c2 [N s/m]", None),
    "stribeck_alpha": ("stribeck_alpha", "alpha [s/m]", 0.0),
}


def tracking_summary(e: np.ndarray) -> dict:
    """RMS and maximum |e| over all samples and joints."""
    return {"rms": float(np.sqrt(np.mean(e**2))), "max_abs": float(np.max(np.abs(e))), "n_samples": int(e.shape[0])}


class PlantNode(Node):
    default_name = "plant_node"

    """Simulates the response to feedforward setpoints and reports the tracking error."""

    def __init__(self, node_name: str = "plant_node", **kwargs):
        super().__init__(node_name, **kwargs)
        defaults = StribeckPlant()
        for name, (attr, desc, low) in _PLANT_PARAMS.items():
            rng = [FloatingPointRange(from_value=low, to_value=1e12)] if low is not None else []
            self.declare_parameter(name, float(getattr(defaults, attr)),
                                   ParameterDescriptor(description=desc, floating_point_range=rng))
        self.declare_parameter("sample_rate", 1000.0, ParameterDescriptor(
            description="f_s [Hz] of sample arrays and of streaming",
            floating_point_range=[FloatingPointRange(from_value=1e-3, to_value=1e9)]))
        self.declare_parameter("pairing_timeout_sec", 30.0, ParameterDescriptor(
            description="drop a reference that got no feedforward within this time",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)]))
        self.declare_parameter("joint_names", ["joint"], ParameterDescriptor(
            description="joint names of joint_states when streaming"))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lock = threading.Lock()
        self._pending_traj_refs: dict[tuple, tuple] = {}
        self._pending_traj_ff: dict[tuple, JointTrajectory] = {}
        self._pending_samples: deque = deque()
        self._stream_state: dict[int, tuple[float, float]] = {}
        self.results: list[dict] = []  # summaries, newest last (for tests and the demo)

        self._diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_response = self.create_publisher(JointTrajectory, "response", 10)
        self._pub_error = self.create_publisher(Float64MultiArray, "tracking_error", 10)
        self._pub_states = self.create_publisher(JointState, "joint_states", 10)
        self.create_subscription(JointTrajectory, "reference", self._on_reference, 10)
        self.create_subscription(Float64MultiArray, "reference_samples", self._on_reference_samples, 10)
        self.create_subscription(JointTrajectory, "feedforward", self._on_feedforward, 10)
        self.create_subscription(Float64MultiArray, "feedforward_samples", self._on_feedforward_samples, 10)
        self.create_subscription(Float64MultiArray, "commands", self._on_command, 10)

    # ----------------------------------------------------------- parameters
    def plant(self, overrides: dict | None = None) -> StribeckPlant:
        values = {n: self.get_parameter(n).value for n in _PLANT_PARAMS}
        values.update(overrides or {})
        return StribeckPlant(**{_PLANT_PARAMS[n][0]: float(v) for n, v in values.items()})

    def _on_set_parameters(self, params) -> SetParametersResult:
        overrides = {p.name: p.value for p in params if p.name in _PLANT_PARAMS}
        try:
            self.plant(overrides)._check_solvable(float(self.get_parameter("sample_rate").value))
        except PGNNError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -------------------------------------------------------------- helpers
    def _report(self, level, message: str, values: dict | None = None):
        report(self, self._diag, level, message, values)

    def _simulate(self, r: np.ndarray, f: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
        plant = self.plant()
        y = np.empty_like(f)
        for j in range(f.shape[1]):
            y[:, j] = plant.simulate(f[:, j], fs, initial_position=r[0, j])
        return y, r - y

    def _finish(self, source: str, r, y, e, fs, header=None, joint_names=None, t=None, time_from_start=None):
        summary = tracking_summary(e)
        summary["source"] = source
        if header is not None:
            d = [discrete_derivatives(y[:, j], fs, 2) for j in range(y.shape[1])]
            msg = array_to_trajectory(header, joint_names, t, positions=y, time_from_start=time_from_start)
            for k, p in enumerate(msg.points):
                p.velocities = [float(dj[1, k]) for dj in d]
                p.accelerations = [float(dj[2, k]) for dj in d]
            self._pub_response.publish(msg)
        self._pub_error.publish(array_to_samples(e))
        with self._lock:
            self.results.append(summary)
        self._report(DiagnosticStatus.OK, f"tracking error for {source}: RMS {summary['rms']:.6g}, "
                     f"max |e| {summary['max_abs']:.6g} over {summary['n_samples']} samples",
                     {"rms": summary["rms"], "max_abs": summary["max_abs"], "source": source})

    # ---------------------------------------------------------- trajectories
    @staticmethod
    def _key(msg) -> tuple:
        return (msg.header.stamp.sec, msg.header.stamp.nanosec)

    def _on_reference(self, msg: JointTrajectory):
        try:
            t, r, fs = trajectory_to_array(msg, field="positions")
        except PGNNError as exc:
            self._report(DiagnosticStatus.ERROR, f"rejected reference: {exc}")
            return
        key = self._key(msg)
        with self._lock:
            ff = self._pending_traj_ff.pop(key, None)
            if ff is None:
                self._pending_traj_refs[key] = (t, r, fs, list(msg.joint_names), time.monotonic())
                self._expire_locked()
                return
        self._pair(key, (t, r, fs, list(msg.joint_names), 0.0), ff)

    def _on_feedforward(self, msg: JointTrajectory):
        key = self._key(msg)
        with self._lock:
            ref = self._pending_traj_refs.pop(key, None)
            if ref is None:
                self._pending_traj_ff[key] = msg
                return
        self._pair(key, ref, msg)

    def _pair(self, key, ref, ff: JointTrajectory):
        t, r, fs, joints, _ = ref
        source = f"reference stamp {key[0]}.{key[1]:09d}"
        try:
            _, f, fs_ff = trajectory_to_array(ff, field="effort")
            if list(ff.joint_names) != joints:
                raise MessageError(f"feedforward joints {list(ff.joint_names)} differ from reference joints {joints}")
            if f.shape != r.shape or abs(fs_ff - fs) > 1e-6 * fs:
                raise MessageError(f"feedforward has {f.shape[0]} samples at {fs_ff:.9g} Hz, reference {r.shape[0]} at {fs:.9g} Hz")
            y, e = self._simulate(r, f, fs)
        except PGNNError as exc:
            self._report(DiagnosticStatus.ERROR, f"cannot simulate {source}: {exc}")
            return
        self._finish(source, r, y, e, fs, header=ff.header, joint_names=joints, t=t,
                     time_from_start=[p.time_from_start for p in ff.points])

    # --------------------------------------------------------------- samples
    def _expire_locked(self):
        limit = float(self.get_parameter("pairing_timeout_sec").value)
        now = time.monotonic()
        for key in [k for k, v in self._pending_traj_refs.items() if now - v[4] > limit]:
            del self._pending_traj_refs[key]
            self._diag.publish(diagnostic(self.get_name(), DiagnosticStatus.WARN,
                                          f"reference stamp {key[0]}.{key[1]:09d} got no feedforward within {limit} s"))
        while self._pending_samples and now - self._pending_samples[0][1] > limit:
            self._pending_samples.popleft()
            self._diag.publish(diagnostic(self.get_name(), DiagnosticStatus.WARN,
                                          f"reference_samples got no feedforward within {limit} s; dropped"))

    def _on_reference_samples(self, msg: Float64MultiArray):
        try:
            r = samples_to_array(msg)
        except PGNNError as exc:
            # the feedforward node rejects it too and answers with an empty array
            r = None
            self._report(DiagnosticStatus.ERROR, f"reference_samples unusable: {exc}")
        with self._lock:
            self._expire_locked()
            self._pending_samples.append((r, time.monotonic()))

    def _on_feedforward_samples(self, msg: Float64MultiArray):
        try:
            f = samples_to_array(msg)
        except PGNNError as exc:
            self._report(DiagnosticStatus.ERROR, f"rejected feedforward_samples: {exc}")
            return
        with self._lock:
            self._expire_locked()
            if not self._pending_samples:
                self._diag.publish(diagnostic(self.get_name(), DiagnosticStatus.WARN,
                                              "feedforward_samples with no pending reference_samples; dropped"))
                return
            r, _ = self._pending_samples.popleft()
            if f.shape[0] == 0:
                return  # the feedforward node rejected this reference
            # a reference that was never answered sits ahead of this answer: skip it
            while r is None or r.shape != f.shape:
                self._diag.publish(diagnostic(self.get_name(), DiagnosticStatus.WARN,
                                              "a reference_samples message got no matching feedforward; dropped"))
                if not self._pending_samples:
                    return
                r, _ = self._pending_samples.popleft()
        fs = float(self.get_parameter("sample_rate").value)
        try:
            y, e = self._simulate(r, f, fs)
        except PGNNError as exc:
            self._report(DiagnosticStatus.ERROR, f"cannot simulate reference_samples: {exc}")
            return
        self._finish("reference_samples", r, y, e, fs)

    # ------------------------------------------------------------- streaming
    def _on_command(self, msg: Float64MultiArray):
        values = np.asarray(msg.data, dtype=np.float64)
        if values.size == 0 or not np.all(np.isfinite(values)):
            self._report(DiagnosticStatus.ERROR, "rejected command: empty, NaN or inf")
            return
        fs = float(self.get_parameter("sample_rate").value)
        plant = self.plant()
        names = list(self.get_parameter("joint_names").value)
        js = JointState()
        js.header.stamp = self.get_clock().now().to_msg()
        js.name = names if len(names) == values.size else [f"joint{j}" for j in range(values.size)]
        pos, vel = [], []
        for j, fj in enumerate(values):
            y0, v0 = self._stream_state.get(j, (0.0, 0.0))
            y, v = plant.simulate([fj], fs, initial_position=y0, initial_velocity=v0, return_velocity=True)
            self._stream_state[j] = (float(y[0]), float(v[0]))
            pos.append(float(y[0]))
            vel.append(float(v[0]))
        js.position, js.velocity, js.effort = pos, vel, [float(x) for x in values]
        self._pub_states.publish(js)


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
