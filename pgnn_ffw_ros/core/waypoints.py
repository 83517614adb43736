# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A planner's waypoints as a reference sampled at the model's rate.

Motion planners (MoveIt's time parameterisations, for one) send trajectories of
a few waypoints at non-uniform times, and JointTrajectoryController executes
the spline through them.  Eq. (3) needs the reference at the model's ``f_s``,
so :func:`resample_waypoints` samples that same spline.  Each segment
``[t_i, t_{i+1}]`` is the polynomial of least degree that matches the values
given at both ends, as the controller's spline interpolator builds it:

* positions only: linear (degree 1);
* positions and velocities: cubic Hermite (degree 3);
* positions, velocities and accelerations: quintic Hermite (degree 5).

The samples are ``t_k = t_0 + k / f_s`` for ``k = 0 … K``, ``K`` the first
sample at or after the last waypoint; from there on the last position is held,
as the controller holds its last point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import DEFAULT_MAX_SAMPLES, finite_array
from .errors import SignalError
from .signals import check_sample_rate
from .timebase import NANOSECOND, UNIFORM_RTOL, rates_match, uniform_sample_rate

__all__ = ["INTERPOLATION_METHODS", "ResampledWaypoints", "bernstein_coefficients", "resample_waypoints",
           "resample_unless_sampled", "load_interpolation"]

#: The interpolation used, by how many of positions, velocities and accelerations are given.
INTERPOLATION_METHODS = ("linear", "cubic", "quintic")


@dataclass(frozen=True)
class ResampledWaypoints:
    """Waypoints sampled at ``sample_rate``: ``time`` [s] and ``positions`` (samples × joints)."""

    time: np.ndarray
    positions: np.ndarray
    sample_rate: float
    method: str
    warnings: tuple[str, ...] = ()


def _values(values, name: str, shape: tuple[int, int], where) -> np.ndarray | None:
    """``values`` as ``shape``, or None where none are given (absent, or 0 per point)."""
    if values is None:
        return None
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SignalError(f"{name}: values are not numbers") from None
    if a.ndim == 1 and shape[1] == 1:
        a = a[:, None]
    if a.size == 0:
        return None
    if a.shape != shape:
        raise SignalError(f"{name} has shape {a.shape}; {shape[0]} waypoints × {shape[1]} joint(s) expected")
    return finite_array(a, name, ndim=2, error=SignalError, where=where)


def bernstein_coefficients(h: np.ndarray, p: np.ndarray, v: np.ndarray | None = None,
                           a: np.ndarray | None = None) -> np.ndarray:
    r"""The Bernstein coefficients of each segment's Hermite polynomial, all segments and joints at once.

    On ``[t_i, t_i + h_i]`` with ``s = (t − t_i)/h_i``, a degree-``n`` Bernstein
    polynomial ``Σ b_k C(n,k) s^k (1−s)^(n−k)`` has ``B'(0) = n (b_1 − b_0)`` and
    ``B''(0) = n (n−1) (b_2 − 2 b_1 + b_0)``, and likewise at ``s = 1``; matching
    ``p``, ``v h`` and ``a h²`` at both ends gives

    * linear: ``p_i, p_{i+1}``;
    * cubic: ``p_i, p_i + v_i h/3, p_{i+1} − v_{i+1} h/3, p_{i+1}``;
    * quintic: ``p_i, p_i + v_i h/5, p_i + 2 v_i h/5 + a_i h²/20,
      p_{i+1} − 2 v_{i+1} h/5 + a_{i+1} h²/20, p_{i+1} − v_{i+1} h/5, p_{i+1}``.

    These are the coefficients scipy's ``BPoly.from_derivatives`` builds one
    segment and one joint at a time in Python; here they are numpy expressions
    over every segment and joint.  Shape ``(n + 1, segments, joints)``.
    """
    p0, p1 = p[:-1], p[1:]
    if v is None:
        return np.stack([p0, p1])
    v0, v1 = v[:-1] * h, v[1:] * h
    if a is None:
        return np.stack([p0, p0 + v0 / 3, p1 - v1 / 3, p1])
    a0, a1 = a[:-1] * h * h, a[1:] * h * h
    return np.stack([p0, p0 + v0 / 5, p0 + 2 * v0 / 5 + a0 / 20, p1 - 2 * v1 / 5 + a1 / 20, p1 - v1 / 5, p1])


def load_interpolation() -> None:
    """Import scipy's interpolation, which resampling waypoints uses, now.

    It is imported at the first resampling, not with this module: it is half a second and 40 MB of the
    start of every node that imports this module, and most of them never resample.  A node that resamples
    a planner's messages calls this once it has checked its parameters, so that no message waits for it.
    """
    import scipy.interpolate  # noqa: F401


def resample_waypoints(time, positions, *, sample_rate: float, velocities=None, accelerations=None,
                       max_samples: int = DEFAULT_MAX_SAMPLES, joint_names=None) -> ResampledWaypoints:
    """Sample the spline through waypoints at ``t_k = t_0 + k / f_s``.

    Parameters
    ----------
    time : array_like, shape (n,)
        Strictly increasing waypoint times [s].
    positions : array_like, shape (n, joints) or (n,)
        Positions at the waypoints.
    sample_rate : float
        ``f_s`` [Hz] of the result (the model's).
    velocities, accelerations : array_like, optional
        Derivatives at the waypoints, the same shape as ``positions``; they
        raise the degree of each segment to 3 and 5 (the module docstring).
        Accelerations need velocities.
    max_samples : int
        Refuse waypoints spanning more samples (checked before any is made).
    joint_names : sequence of str, optional
        Joint names, for the error messages.

    Returns
    -------
    ResampledWaypoints
        With ``warnings`` when the result is linear and moves: its velocity
        then jumps at every waypoint, and an acceleration term answers with a
        spike there.

    Raises
    ------
    SignalError
        For fewer than 2 waypoints, times that do not increase, values that are
        not finite or of the wrong shape, accelerations without velocities,
        or more than ``max_samples`` samples.
    """
    fs = check_sample_rate(sample_rate)
    t = finite_array(time, "waypoint times", error=SignalError, where=lambda i: f"waypoint {i}")
    try:
        p = np.asarray(positions, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SignalError("positions: values are not numbers") from None
    p = p[:, None] if p.ndim == 1 else p
    n = t.size
    if n < 2:
        raise SignalError(f"{n} waypoint(s): at least 2 are needed to interpolate")
    if p.ndim != 2 or p.shape[0] != n or p.shape[1] == 0:
        raise SignalError(f"positions have shape {p.shape}; {n} waypoints × at least 1 joint expected")
    names = list(joint_names) if joint_names is not None else [f"{j}" for j in range(p.shape[1])]
    where = lambda i: f"waypoint {i // p.shape[1]}, joint {names[i % p.shape[1]]!r}"  # noqa: E731
    p = finite_array(p, "positions", ndim=2, error=SignalError, where=where)
    v = _values(velocities, "velocities", p.shape, where)
    a = _values(accelerations, "accelerations", p.shape, where)
    if a is not None and v is None:
        raise SignalError("the waypoints give accelerations but no velocities; a quintic segment needs both "
                          "(send velocities too, or neither)")
    steps = np.diff(t)
    if not np.all(steps > 0):
        i = int(np.flatnonzero(~(steps > 0))[0]) + 1
        raise SignalError(f"waypoint times do not increase at waypoint {i} "
                          f"(t = {float(t[i])!r} after {float(t[i - 1])!r})")
    span = (float(t[-1]) - float(t[0])) * fs
    # A last waypoint within the uniform tolerance (and ROS's 1 ns stamps) of a sample is on it: no held sample.
    on_sample = UNIFORM_RTOL + 2 * NANOSECOND * fs
    last = max(1, math.ceil(span - on_sample)) if span <= max_samples else max_samples  # span may be inf
    if last + 1 > max_samples:
        raise SignalError(f"the waypoints span {t[-1] - t[0]:.9g} s: {span + 1:.6g} samples at {fs:g} Hz, more "
                          f"than max_samples = {max_samples}")
    grid = float(t[0]) + np.arange(last + 1) / fs
    at = np.minimum(grid, t[-1])
    method = INTERPOLATION_METHODS[sum(x is not None for x in (v, a))]
    from scipy.interpolate import BPoly, PPoly  # see load_interpolation

    # scipy's power-basis evaluation (Horner) is 10 times faster than its Bernstein one.
    out = PPoly.from_bernstein_basis(BPoly(bernstein_coefficients(np.diff(t)[:, None], p, v, a), t))(at)
    warnings = ()
    if method == "linear" and np.ptp(p, axis=0).max() > 0:
        warnings = ("the waypoints give positions only, so they are interpolated linearly (as "
                    "JointTrajectoryController does): the velocity jumps at every waypoint, and an acceleration "
                    "term answers with a spike there; send velocities (cubic) or velocities and accelerations "
                    "(quintic)",)
    return ResampledWaypoints(grid, out, fs, method, warnings)


def resample_unless_sampled(time, positions, *, sample_rate: float, velocities=None, accelerations=None,
                            max_samples: int = DEFAULT_MAX_SAMPLES, joint_names=None,
                            resolution: float | None = None) -> ResampledWaypoints | None:
    """``None`` if ``time`` is already uniform at ``sample_rate``, else :func:`resample_waypoints`.

    ``resolution`` is that of the time stamps
    (:func:`~pgnn_ffw_ros.core.timebase.uniform_sample_rate`).  A reference
    that is already the samples is left to the bit.
    """
    try:
        fs = uniform_sample_rate(time, name="waypoint times", resolution=resolution, error=SignalError)
    except SignalError:
        fs = None
    if fs is not None and rates_match(fs, sample_rate):
        return None
    return resample_waypoints(time, positions, sample_rate=sample_rate, velocities=velocities,
                              accelerations=accelerations, max_samples=max_samples, joint_names=joint_names)
