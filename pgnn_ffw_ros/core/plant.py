# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
r"""The mass-damper plant with Stribeck-like friction of Section V (eq. 23).

.. math:: m\,y^{(2)}(k) + c_1 y^{(1)}(k)
          + \frac{c_2 - c_1}{\cosh(\alpha\,y^{(1)}(k))}\,y^{(1)}(k)
          + k_s\,y(k) = f(k)

with the discrete derivatives of eq. (3), plus an optional cogging force
``A sin(2π y / P)`` (``cogging_amplitude``, ``cogging_period``; 0 in the paper), a
nonlinearity of position rather than velocity, and an optional gravity
``G sin(y + φ)`` (``gravity``, ``gravity_angle``; 0 in the paper): the plant is
then a rotary joint, ``y`` its angle in radians, ``m`` its inertia and ``G`` its
``m g l``.  ``k_s`` (``stiffness``) is 0 in the paper; it gives the spring of the
hard case.  The linear part has coefficients ``a = [k_s, c_1, m]`` on the basis
``r, dr, d2r`` and the nonlinearity is
``g(y, ẏ) = (c_2 − c_1) ẏ / cosh(α ẏ) + A sin(2π y / P) + G sin(y + φ)``.  With
``c_2 = c_1`` and ``A = G = 0`` the plant is linear, through the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import OptionError, PlantError
from .options import option, validate_fields
from .signals import check_sample_rate, check_signal, discrete_derivatives

__all__ = ["StribeckPlant", "DIVERGENCE_LIMIT"]

# min over x of d/dx [x sech x] = sech x (1 − x tanh x), reached near x ≈ 1.5434.
_MIN_SLOPE_XSECHX = -0.22371
#: A simulation whose position or velocity exceeds this [m, m/s] has diverged.
DIVERGENCE_LIMIT = 1e9


def _sech(x):
    """Overflow-free ``1/cosh(x)``."""
    e = np.exp(-np.abs(x))
    return 2.0 * e / (1.0 + e * e)


@dataclass(frozen=True)
class StribeckPlant:
    """Parameters of eq. (23); the defaults are the paper's ``m=5, c₁=1, c₂=20, α=20``."""

    mass: float = option(5.0, "m [kg]", "float", low=0.0, low_open=True)
    viscous_damping: float = option(1.0, "c₁ [N s/m], the damping at high speed", "float")
    stribeck_damping: float = option(20.0, "c₂ [N s/m], the damping at zero speed", "float")
    stribeck_alpha: float = option(20.0, "α [s/m], how fast the damping falls from c₂ to c₁", "float", low=0.0)
    stiffness: float = option(0.0, "k_s [N/m], a spring to ground (0 in the paper)", "float")
    cogging_amplitude: float = option(0.0, "A [N] of a cogging force A sin(2π y / P) (0 in the paper)", "float")
    cogging_period: float = option(0.01, "P [m], the period of the cogging force", "float", low=0.0, low_open=True)
    gravity: float = option(0.0, "G [N m], a rotary joint's gravity G sin(y + φ) with y in radians and G = m g l "
                                 "(0 in the paper: a linear axis)", "float")
    gravity_angle: float = option(0.0, "φ [rad]: with gravity, the joint hangs at rest at y = −φ", "float")

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)

    def replace(self, **changes) -> "StribeckPlant":
        return replace(self, **changes)

    @property
    def linear_coefficients(self) -> np.ndarray:
        """``a = [k_s, c₁, m]``, the linear dynamics on the basis ``r, dr, d2r``."""
        return np.array([self.stiffness, self.viscous_damping, self.mass])

    def nonlinearity(self, velocity, position=None) -> np.ndarray:
        """``g(y, ẏ) = (c₂ − c₁) ẏ / cosh(α ẏ) + A sin(2π y / P) + G sin(y + φ)``: what the linear model misses."""
        v = np.asarray(velocity, dtype=np.float64)
        out = (self.stribeck_damping - self.viscous_damping) * v * _sech(self.stribeck_alpha * v)
        if self.cogging_amplitude and position is not None:
            out = out + self.cogging_amplitude * np.sin(2 * np.pi * np.asarray(position) / self.cogging_period)
        if self.gravity and position is not None:
            out = out + self.gravity * np.sin(np.asarray(position) + self.gravity_angle)
        return out

    def friction(self, velocity) -> np.ndarray:
        """Total friction force ``c₁ ẏ + g(ẏ)`` (Fig. 3)."""
        v = np.asarray(velocity, dtype=np.float64)
        return self.viscous_damping * v + self.nonlinearity(v)

    def inverse(self, reference, sample_rate: float) -> np.ndarray:
        """The optimal input ``f̂`` that makes the output follow ``reference`` exactly.

        The input enters eq. (23) linearly with no derivatives of ``f``
        (Remark 1), so ``f̂`` is eq. (23) evaluated at ``y = r``.
        """
        d = discrete_derivatives(reference, sample_rate, 2)
        return self.linear_coefficients @ d + self.nonlinearity(d[1], d[0])

    def check_solvable(self, sample_rate: float) -> float:
        """The least slope of the per-step equation in ``ẏ(k)``; it must be > 0 for a unique solution.

        Raises
        ------
        OptionError
            When the parameters make the implicit step ambiguous at this rate.
        """
        fs = check_sample_rate(sample_rate)
        lin = self.mass * fs + self.viscous_damping + self.stiffness / fs
        dc = self.stribeck_damping - self.viscous_damping
        worst = (dc * _MIN_SLOPE_XSECHX if dc > 0 else dc) - abs(self.cogging_amplitude) * 2 * math.pi / (
            self.cogging_period * fs) - abs(self.gravity) / fs
        if lin + worst <= 0:
            raise OptionError(
                f"the implicit step has no unique solution at f_s = {fs} Hz: "
                f"m f_s + c₁ + k_s/f_s = {lin:.6g} does not dominate the slope {worst:.6g} of the friction, cogging "
                "and gravity"
            )
        return lin + worst

    def stepper(self, sample_rate: float):
        r"""A function ``step(force, y_prev, v_prev) -> (y, v)`` advancing eq. (23) by one sample.

        The discrete ODE is implicit: with ``v = ẏ(k)``, ``y(k) = y(k−1) + v/f_s``
        and ``ÿ(k) = f_s (v − ẏ(k−1))``, each step solves the scalar equation

        .. math:: (m f_s + c_1 + k_s/f_s)\, v + g(v) = f(k) - k_s y(k-1) + m f_s\,\dot y(k-1)

        by Newton's method safeguarded with bisection: its left side is strictly
        increasing (:meth:`check_solvable`), so the root is bracketed by
        ``|v| ≤ |rhs| / min slope`` and the iteration always converges.  Plain
        floats throughout: this runs once per sample.
        """
        min_slope = self.check_solvable(sample_rate)
        fs = float(sample_rate)
        inv_fs = 1.0 / fs
        lin = self.mass * fs + self.viscous_damping + self.stiffness / fs
        dc = self.stribeck_damping - self.viscous_damping
        alpha, m_fs, ks = self.stribeck_alpha, self.mass * fs, self.stiffness
        cog, k_cog = self.cogging_amplitude, 2 * math.pi / self.cogging_period
        grav, grav_angle = self.gravity, self.gravity_angle
        of_position = bool(cog or grav)
        exp, fabs, sin, cos = math.exp, math.fabs, math.sin, math.cos

        def step(force: float, y_prev: float, v_prev: float) -> tuple[float, float]:
            rhs = force - ks * y_prev + m_fs * v_prev
            bound = (fabs(rhs) + fabs(cog) + fabs(grav)) / min_slope * (1.0 + 1e-12) + 1e-300
            lo, hi, v = -bound, bound, v_prev
            if not lo < v < hi:
                v = 0.0
            for _ in range(100):
                a = alpha * v
                e = exp(-fabs(a))
                e2 = e * e
                s = 2.0 * e / (1.0 + e2)
                th = (1.0 - e2) / (1.0 + e2)
                res = lin * v + dc * v * s - rhs
                slope = lin + dc * s * (1.0 - fabs(a) * th)
                if of_position:  # one test per iteration for the paper's plant, which has neither
                    y = y_prev + v * inv_fs
                    if cog:
                        phase = k_cog * y
                        res += cog * sin(phase)
                        slope += cog * k_cog * inv_fs * cos(phase)
                    if grav:
                        res += grav * sin(y + grav_angle)
                        slope += grav * inv_fs * cos(y + grav_angle)
                if res > 0.0:
                    hi = v
                else:
                    lo = v
                new = v - res / slope
                if not lo <= new <= hi:
                    new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
                if fabs(new - v) <= 1e-15 * (1.0 + fabs(new)):
                    v = new
                    break
                v = new
            y = y_prev + v * inv_fs
            if not (fabs(y) <= DIVERGENCE_LIMIT and fabs(v) <= DIVERGENCE_LIMIT):
                raise PlantError(f"the simulation diverged (|y| = {fabs(y):.3g} m, |ẏ| = {fabs(v):.3g} m/s "
                                 f"beyond {DIVERGENCE_LIMIT:g}); check the input and, in closed loop, the gains")
            return y, v

        return step

    def simulate(self, force, sample_rate: float, *, initial_position: float = 0.0,
                 initial_velocity: float = 0.0, return_velocity: bool = False):
        """Forward simulation of eq. (23) from a force sequence (open loop).

        Before the first sample the plant is at ``initial_position`` with
        discrete velocity ``initial_velocity`` (0: at rest), so a stream can be
        simulated in pieces.

        Returns
        -------
        numpy.ndarray, shape (N,)
            The output ``y``; with ``return_velocity`` also ``ẏ`` (eq. 3).

        Raises
        ------
        PlantError
            When the simulation diverges.
        """
        f = check_signal(force, name="force")
        step = self.stepper(sample_rate)
        y_prev, v_prev = float(initial_position), float(initial_velocity)
        ys, vs = [0.0] * f.size, [0.0] * f.size
        for k, fk in enumerate(f.tolist()):
            y_prev, v_prev = step(fk, y_prev, v_prev)
            ys[k], vs[k] = y_prev, v_prev
        y, vel = np.array(ys), np.array(vs)
        return (y, vel) if return_velocity else y
