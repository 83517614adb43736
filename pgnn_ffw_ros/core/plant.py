"""The mass-damper plant with Stribeck-like friction of Section V (eq. 23).

.. math:: m\\,y^{(2)}(k) + c_1 y^{(1)}(k)
          + \\frac{c_2 - c_1}{\\cosh(\\alpha\\,y^{(1)}(k))}\\,y^{(1)}(k)
          + k_s\\,y(k) = f(k)

with the discrete derivatives of eq. (3).  ``k_s`` (``stiffness``) is 0 in the
paper; it gives the spring of issue 4's hard case.  The linear part has
coefficients ``a = [k_s, c_1, m]`` on the basis ``r, dr, d2r`` and the
nonlinearity is ``g(ẏ) = (c_2 − c_1) ẏ / cosh(α ẏ)``.  With ``c_2 = c_1`` the
plant is linear, through the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .errors import PlantError
from .signals import check_sample_rate, check_signal, discrete_derivatives

__all__ = ["StribeckPlant"]

# min over x of d/dx [x sech x] = sech x (1 − x tanh x), reached near x ≈ 1.5434.
_MIN_SLOPE_XSECHX = -0.22371


def _sech(x):
    """Overflow-free ``1/cosh(x)``."""
    e = np.exp(-np.abs(x))
    return 2.0 * e / (1.0 + e * e)


@dataclass(frozen=True)
class StribeckPlant:
    """Parameters of eq. (23); the defaults are the paper's ``m=5, c₁=1, c₂=20, α=20``.

    Parameters
    ----------
    mass : float
        ``m`` [kg], > 0.
    viscous_damping : float
        ``c₁`` [N s/m], the damping at high speed.
    stribeck_damping : float
        ``c₂`` [N s/m], the damping at zero speed.
    stribeck_alpha : float
        ``α`` [s/m], how fast the damping falls from ``c₂`` to ``c₁``; ≥ 0.
    stiffness : float
        ``k_s`` [N/m], a spring to ground (0 in the paper).
    """

    mass: float = 5.0
    viscous_damping: float = 1.0
    stribeck_damping: float = 20.0
    stribeck_alpha: float = 20.0
    stiffness: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "viscous_damping", "stribeck_damping", "stribeck_alpha", "stiffness"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PlantError(f"{name} must be a finite number, got {v!r}")
        if self.mass <= 0:
            raise PlantError(f"mass must be > 0, got {self.mass}")
        if self.stribeck_alpha < 0:
            raise PlantError(f"stribeck_alpha must be >= 0, got {self.stribeck_alpha}")

    @property
    def linear_coefficients(self) -> np.ndarray:
        """``a = [k_s, c₁, m]``, the linear dynamics on the basis ``r, dr, d2r``."""
        return np.array([self.stiffness, self.viscous_damping, self.mass])

    def nonlinearity(self, velocity) -> np.ndarray:
        """``g(ẏ) = (c₂ − c₁) ẏ / cosh(α ẏ)``, the part of the friction the linear model misses."""
        v = np.asarray(velocity, dtype=np.float64)
        return (self.stribeck_damping - self.viscous_damping) * v * _sech(self.stribeck_alpha * v)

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
        return self.linear_coefficients @ d + self.nonlinearity(d[1])

    def _check_solvable(self, fs: float) -> float:
        """The slope of the per-step equation in ``ẏ(k)``; it must stay > 0 for a unique solution."""
        lin = self.mass * fs + self.viscous_damping + self.stiffness / fs
        dc = self.stribeck_damping - self.viscous_damping
        worst = dc * _MIN_SLOPE_XSECHX if dc > 0 else dc
        if lin + worst <= 0:
            raise PlantError(
                f"the implicit step has no unique solution at f_s = {fs} Hz: "
                f"m f_s + c₁ + k_s/f_s = {lin:.6g} does not dominate the friction slope {worst:.6g}"
            )
        return lin

    def simulate(self, force, sample_rate: float, *, initial_position: float = 0.0,
                 initial_velocity: float = 0.0, return_velocity: bool = False):
        """Forward simulation of eq. (23) from a force sequence.

        The discrete ODE is implicit in ``y(k)``: with ``v = ẏ(k)``,
        ``y(k) = y(k−1) + v/f_s`` and ``ÿ(k) = f_s (v − ẏ(k−1))``, each step
        solves the scalar equation

        .. math:: (m f_s + c_1 + k_s/f_s)\\, v + g(v) = f(k) - k_s y(k-1) + m f_s\\,\\dot y(k-1)

        by Newton's method, with Brent's method as the fall-back.  Before the
        first sample the plant is at ``initial_position`` with discrete velocity
        ``initial_velocity`` (0: at rest), so a stream can be simulated in pieces.

        Returns
        -------
        numpy.ndarray, shape (N,)
            The output ``y``; with ``return_velocity`` also ``ẏ`` (eq. 3).
        """
        f = check_signal(force, name="force")
        fs = check_sample_rate(sample_rate)
        lin = self._check_solvable(fs)
        dc = self.stribeck_damping - self.viscous_damping
        alpha = self.stribeck_alpha
        m_fs = self.mass * fs
        ks = self.stiffness
        y = np.empty(f.size)
        vel = np.empty(f.size)
        y_prev = float(initial_position)
        v_prev = float(initial_velocity)

        def h(v: float, rhs: float) -> float:
            return lin * v + dc * v * float(_sech(alpha * v)) - rhs

        for k in range(f.size):
            rhs = float(f[k]) - ks * y_prev + m_fs * v_prev
            v = v_prev
            for _ in range(30):
                s = float(_sech(alpha * v))
                res = lin * v + dc * v * s - rhs
                slope = lin + dc * s * (1.0 - alpha * v * math.tanh(alpha * v))
                step = res / slope
                v -= step
                if abs(step) <= 1e-15 * max(1.0, abs(v)):
                    break
            else:
                # |g(v)| <= |c₂ − c₁| |v|, so the root lies within this bracket.
                bound = abs(rhs) / (lin - abs(dc)) if lin > abs(dc) else abs(rhs) / lin * 10 + 1.0
                v = brentq(h, -bound - 1.0, bound + 1.0, args=(rhs,), xtol=1e-15, rtol=4 * np.finfo(float).eps)
            y_prev = y_prev + v / fs
            v_prev = v
            y[k] = y_prev
            vel[k] = v
        return (y, vel) if return_velocity else y
