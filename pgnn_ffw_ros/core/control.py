# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
r"""The plant in closed loop, as ros2_control runs an axis: feedback, feedforward and measurement.

JointTrajectoryController with an ``effort`` command interface and trajectory
feedforward reads the state, compares it with the desired state of the same
instant, and writes ``u``, which acts until the next cycle.  In the indexing of
eq. (23), where ``f(k)`` is the force that produces ``y(k)``, the latest
measurement when ``u(k)`` is computed is that of sample ``k − 1`` (one sample of
computation delay), so

.. math:: u(k) = f_{ff}(k) + k_p\,e(k-1) + k_d\,(\dot r(k-1) - \dot y_m(k-1))
          + k_i \sum_{i < k} e(i) / f_s, \qquad e(i) = r(i) - y_m(i)

saturated at ``±effort_limit``.  A perfect feedforward (``y = r``) then leaves
the feedback at zero.  The plant (eq. 23) then moves under
``u``.  The measurement is what an encoder gives: ``y_m = q(y + n_y)`` with
``q`` the quantisation to ``encoder_resolution``, ``ẏ_m`` its backward
difference, and the recorded effort ``u + n_u``.  With all gains 0 the loop is
open and ``u = f_ff``.

:func:`simulate_loop` runs a whole trajectory; :class:`LoopResult` holds what
happened and :meth:`LoopResult.report` the figures a control engineer asks
for, among them the feedback's share of the effort ``‖u_fb‖ / ‖u‖``: the number
that shows a feedforward is doing its job.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import OptionError, SignalError
from .evaluation import error_metrics
from .options import option, validate_fields
from .plant import StribeckPlant

__all__ = ["FeedbackGains", "MeasurementModel", "LoopState", "LoopResult", "simulate_loop", "pd_gains"]


@dataclass(frozen=True)
class FeedbackGains:
    """The feedback of the loop; all gains 0 is open loop."""

    kp: float = option(0.0, "proportional gain on the position error [N/m]", "float", low=0.0)
    ki: float = option(0.0, "integral gain on the position error [N/(m s)]", "float", low=0.0)
    kd: float = option(0.0, "derivative gain on the velocity error [N s/m]", "float", low=0.0)
    effort_limit: float | None = option(None, "saturation of the applied effort |u| [N]", "float", low=0.0,
                                        low_open=True, off=0.0)

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)

    @property
    def closed(self) -> bool:
        return self.kp > 0 or self.ki > 0 or self.kd > 0

    def replace(self, **changes) -> "FeedbackGains":
        return replace(self, **changes)


def pd_gains(mass: float, bandwidth_hz: float, *, damping_ratio: float = 0.7) -> FeedbackGains:
    """A PD loop of about ``bandwidth_hz`` on a mass: ``k_p = m ω²``, ``k_d = 2 ζ m ω``."""
    w = 2.0 * math.pi * bandwidth_hz
    return FeedbackGains(kp=mass * w * w, kd=2.0 * damping_ratio * mass * w)


@dataclass(frozen=True)
class MeasurementModel:
    """How the loop sees the plant: encoder quantisation and noise, all seedable and off by default."""

    encoder_resolution: float | None = option(None, "quantisation step of the measured position [m]", "float",
                                              low=0.0, low_open=True, off=0.0)
    position_noise_std: float = option(0.0, "white noise on the measured position [m]", "float", low=0.0)
    effort_noise_std: float = option(0.0, "white noise on the recorded effort [N]", "float", low=0.0)
    noise_seed: int = option(0, "seed of the measurement noise", "int", low=0, high=2**63 - 1)

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)

    def quantise(self, y: float) -> float:
        q = self.encoder_resolution
        return y if q is None else q * math.floor(y / q + 0.5)


@dataclass
class LoopState:
    """Where the loop stands between two samples, so that a stream can run in pieces."""

    y: float = 0.0
    v: float = 0.0
    y_measured: float = 0.0
    v_measured: float = 0.0
    integral: float = 0.0
    reference: float | None = None  # the desired state of the last sample (None: at rest where the next one starts)
    reference_velocity: float = 0.0

    @classmethod
    def at_rest(cls, position: float, measurement: MeasurementModel) -> "LoopState":
        y_m = measurement.quantise(position)
        return cls(y=position, y_measured=y_m)


@dataclass
class LoopResult:
    """One trajectory through the loop (arrays of length N, one entry per control sample)."""

    reference: np.ndarray
    y: np.ndarray
    v: np.ndarray
    y_measured: np.ndarray
    v_measured: np.ndarray
    u: np.ndarray
    u_feedback: np.ndarray
    effort_measured: np.ndarray
    saturated: int
    state: LoopState

    @property
    def error(self) -> np.ndarray:
        """The tracking error ``e = r − y`` of the true position."""
        return self.reference - self.y

    def report(self) -> dict:
        """RMS and max |e|, saturation count and the feedback's share ``‖u_fb‖/‖u‖``."""
        out = error_metrics(self.error)
        norm_u = float(np.linalg.norm(self.u))
        out["saturated"] = int(self.saturated)
        out["feedback_share"] = float(np.linalg.norm(self.u_feedback) / norm_u) if norm_u > 0 else 0.0
        return out


def simulate_loop(plant: StribeckPlant, positions, velocities, effort, sample_rate: float, *,
                  gains: FeedbackGains | None = None, measurement: MeasurementModel | None = None,
                  state: LoopState | None = None) -> LoopResult:
    """Run one trajectory through the loop of the module docstring.

    Parameters
    ----------
    plant : StribeckPlant
    positions, velocities, effort : array_like, shape (N,)
        The reference ``r``, its velocity ``ṙ`` and the feedforward ``f_ff``.
    sample_rate : float
    gains, measurement : optional
        Default: open loop, perfect measurement.
    state : LoopState, optional
        Where the loop starts; default at rest at ``positions[0]``.

    Raises
    ------
    SignalError
        For arrays of different lengths.
    PlantError
        When the loop diverges (unstable gains, absurd inputs).
    """
    gains = gains or FeedbackGains()
    measurement = measurement or MeasurementModel()
    r, rd, ff = (np.asarray(a, dtype=np.float64) for a in (positions, velocities, effort))
    if not (r.shape == rd.shape == ff.shape) or r.ndim != 1:
        raise SignalError(f"positions, velocities and effort need one equal length, got {r.shape}, {rd.shape}, "
                          f"{ff.shape}")
    step = plant.stepper(sample_rate)
    fs = float(sample_rate)
    st = state or LoopState.at_rest(float(r[0]) if r.size else 0.0, measurement)
    n = r.size
    rng = np.random.default_rng(measurement.noise_seed)
    noise_y = rng.standard_normal(n) * measurement.position_noise_std if measurement.position_noise_std else None
    noise_u = rng.standard_normal(n) * measurement.effort_noise_std if measurement.effort_noise_std else None
    kp, ki, kd = gains.kp, gains.ki, gains.kd
    limit = gains.effort_limit if gains.effort_limit is not None else math.inf
    quantise = measurement.quantise
    # Plain lists and locals: this loop runs once per sample.
    ys, vs, yms, vms, us, ufbs = ([0.0] * n for _ in range(6))
    y, v, y_m, v_m, integral, saturated = st.y, st.v, st.y_measured, st.v_measured, st.integral, 0
    r_l, rd_l, ff_l = r.tolist(), rd.tolist(), ff.tolist()
    noise_l = noise_y.tolist() if noise_y is not None else [0.0] * n
    r_prev, rd_prev = (st.reference, st.reference_velocity) if st.reference is not None else (r_l[0], 0.0)
    for k in range(n):
        e = r_prev - y_m  # the desired and the measured state of the same instant, k − 1
        integral += e / fs
        u_fb = kp * e + kd * (rd_prev - v_m) + ki * integral
        r_prev, rd_prev = r_l[k], rd_l[k]
        u = ff_l[k] + u_fb
        if u > limit or u < -limit:
            u = limit if u > 0 else -limit
            saturated += 1
        y, v = step(u, y, v)
        measured = quantise(y + noise_l[k])
        v_m, y_m = (measured - y_m) * fs, measured
        ys[k], vs[k], yms[k], vms[k], us[k], ufbs[k] = y, v, y_m, v_m, u, u - ff_l[k]
    u_arr = np.array(us)
    return LoopResult(reference=r, y=np.array(ys), v=np.array(vs), y_measured=np.array(yms),
                      v_measured=np.array(vms), u=u_arr, u_feedback=np.array(ufbs),
                      effort_measured=u_arr + noise_u if noise_u is not None else u_arr.copy(),
                      saturated=saturated, state=LoopState(y, v, y_m, v_m, integral, r_prev, rd_prev))
