# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Discrete derivatives of a reference and the regressor matrix ``M(r)``.

This module holds eq. (3) and eq. (13) of Kon et al.:

* eq. (3): ``y^(n+1)(k) = f_s (y^(n)(k) - y^(n)(k-1))``, with the system at
  rest before the first sample, so that every derivative is 0 there;
* eq. (13): the stacked model response ``f_M = M(r) θ`` with
  ``M(r) = [r̃(1) … r̃(N)]ᵀ ∈ ℝ^{N×N_θ}``.

The basis of the physics model is a list of names (see :data:`BASIS_NAMES`).
The same names are used in the Python API, on the command line and in model
files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from .checks import as_float, finite_array
from .errors import BasisError, SignalError
from .timebase import MAX_SAMPLE_RATE

__all__ = [
    "BASIS_NAMES",
    "DEFAULT_BASIS",
    "Basis",
    "discrete_derivatives",
    "regressor",
    "regressor_of_derivatives",
    "model_output_of_derivatives",
    "check_signal",
    "check_sample_rate",
    "check_full_rank",
    "moving_start",
    "DERIVATIVE_NAMES",
    "derivative_order",
    "ROUNDOFF_SHARE",
]

#: Every basis function the physics model understands, with the highest
#: derivative of ``r`` it needs.  ``sign(dr)`` models Coulomb friction,
#: ``1`` a constant offset, and ``sin(r)`` with ``cos(r)`` the gravity on a
#: rotary joint, ``m g l sin(r + φ) = θ_s sin r + θ_c cos r`` for any angle φ
#: of the centre of mass (``r`` in radians) (Remark 1: any model linear in its
#: parameters).
BASIS_NAMES: dict[str, int] = {
    "r": 0,
    "dr": 1,
    "d2r": 2,
    "d3r": 3,
    "d4r": 4,
    "sign(dr)": 1,
    "1": 0,
    "sin(r)": 0,
    "cos(r)": 0,
}

#: The paper's model, ``θ₀ r + θ₁ r⁽¹⁾ + θ₂ r⁽²⁾`` (Section V).
DEFAULT_BASIS: tuple[str, ...] = ("r", "dr", "d2r")

#: The signals ``r, r⁽¹⁾, …, r⁽⁴⁾``: the possible inputs of the network ``C_φ``.
DERIVATIVE_NAMES: tuple[str, ...] = ("r", "dr", "d2r", "d3r", "d4r")


def derivative_order(name: str) -> int:
    """The order of the derivative named ``name`` (``"d2r"`` → 2)."""
    return DERIVATIVE_NAMES.index(name)


def check_sample_rate(sample_rate: float) -> float:
    """Return ``sample_rate`` as a float, or raise unless it is positive and at most ``MAX_SAMPLE_RATE``."""
    return as_float(sample_rate, "sample rate", low=0.0, low_open=True, high=MAX_SAMPLE_RATE, error=SignalError)


def check_signal(values, *, name: str = "reference", min_length: int = 1) -> np.ndarray:
    """Return ``values`` as a 1-D float64 array, or raise :class:`SignalError`.

    The check rejects non-numeric data, other shapes, NaN, inf and magnitudes
    that would overflow the derivatives (naming the first bad sample), and
    signals shorter than ``min_length``.
    """
    return finite_array(values, name, ndim=1, min_length=min_length)


def discrete_derivatives(signal, sample_rate: float, order: int) -> np.ndarray:
    r"""Backward-difference derivatives of a signal at rest before its first sample.

    Implements eq. (3) of the paper,

    .. math:: y^{(n+1)}(k) = f_s\,\bigl(y^{(n)}(k) - y^{(n)}(k-1)\bigr),

    with ``y(k) = y(1)`` for ``k < 1`` (the system is at rest before the first
    sample), so that every derivative is zero at the first sample.

    Parameters
    ----------
    signal : array_like, shape (N,)
        The samples ``y(1) … y(N)``.
    sample_rate : float
        ``f_s`` in Hz.
    order : int
        Highest derivative wanted, ``0 ≤ order``.

    Returns
    -------
    numpy.ndarray, shape (order + 1, N)
        Row ``n`` holds ``y^(n)``.
    """
    y = check_signal(signal, name="signal")
    fs = check_sample_rate(sample_rate)
    if int(order) != order or order < 0:
        raise SignalError(f"derivative order must be a non-negative integer, got {order!r}")
    out = np.empty((int(order) + 1, y.size))
    out[0] = y
    for n in range(1, int(order) + 1):
        # Written into its row, with no temporaries (the filter's hot path);
        # "at rest before the first sample": the first difference is zero for every order.
        row = out[n]
        np.subtract(out[n - 1, 1:], out[n - 1, :-1], out=row[1:])
        row[:1] = 0.0
        row *= fs
    return out


#: A reference starts at rest unless a derivative over its first samples exceeds this many times its peak after.
START_SPIKE_FACTOR = 2.0
#: Training data: the share of a derivative's energy in that start above which θ is at stake.
START_SHARE_WARNING = 0.05
#: A force error, residual or network output whose RMS is below this share of the measured force's RMS is
#: round-off (a linear plant fitted exactly): nothing is read into it.
ROUNDOFF_SHARE = 1e-6


def moving_start(derivatives: np.ndarray, *, name: str = "the reference", min_share: float = 0.0) -> str | None:
    """What eq. (3)'s rest before the first sample does to a signal that starts moving; ``None`` if it does not.

    ``derivatives`` is :func:`discrete_derivatives`' output.  A signal moving
    at ``v₀`` in its first sample gets ``d2r = v₀ f_s`` at the second (and
    ``d^n r`` of order ``v₀ f_s^{n-1}`` in the first ``n`` samples): a filter's
    output spikes there although the reference never asks for it, and a
    training trajectory's regressor carries an outlier.  It starts moving when
    the ``n``-th derivative (``n ≥ 2``) over its first ``n + 1`` samples exceeds
    :data:`START_SPIKE_FACTOR` times its peak over the rest, and that start
    holds more than ``min_share`` of the derivative's energy (training data:
    :data:`START_SHARE_WARNING`; a single outlier among 1e4 samples does not
    move θ).  A profile whose derivatives below the ``n``-th start at zero
    passes at order ``n``; a jump in acceleration (``1 − cos``) passes for a
    model of ``d2r`` and not for one of ``d3r``, whose jerk it does ask for.
    Noise is as large later as at the start.
    """
    for n in range(2, derivatives.shape[0]):
        row = derivatives[n]
        head = np.abs(row[:n + 1])
        rest = row[n + 1:]
        after = max(float(rest.max()), -float(rest.min())) if rest.size else 0.0  # no |·| copy: the hot path
        k = int(np.argmax(head))
        if head[k] > START_SPIKE_FACTOR * after and head[k] > 0.0 and (
                min_share <= 0.0 or float(head @ head) > min_share * float(row @ row)):
            return (f"{name} does not start at rest, as eq. (3) assumes: its {DERIVATIVE_NAMES[n - 1]} is "
                    f"{derivatives[n - 1, k]:.3g} at sample {k}, where eq. (3) has it 0 before the first sample, so "
                    f"{DERIVATIVE_NAMES[n]} jumps to {row[k]:.3g} there (at most {after:.3g} after)")
    return None


@dataclass(frozen=True)
class Basis:
    """The basis functions of the physics model ``M_θ(r) = θᵀ r̃``.

    Parameters
    ----------
    names : sequence of str
        Names from :data:`BASIS_NAMES`, in the order of ``θ``.

    Examples
    --------
    >>> Basis.parse("r,dr,d2r").names
    ('r', 'dr', 'd2r')
    """

    names: tuple[str, ...] = DEFAULT_BASIS

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names:
            raise BasisError("the basis must name at least one function")
        unknown = [n for n in names if n not in BASIS_NAMES]
        if unknown:
            raise BasisError(
                f"unknown basis function(s) {unknown}; choose from {list(BASIS_NAMES)}"
            )
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise BasisError(f"basis names must be unique, repeated: {dupes}")
        object.__setattr__(self, "names", names)

    @classmethod
    def parse(cls, spec: "str | Iterable[str] | Basis") -> "Basis":
        """Build a basis from a comma-separated string, a list of names or a Basis."""
        if isinstance(spec, Basis):
            return spec
        if isinstance(spec, str):
            items = [s.strip() for s in spec.split(",") if s.strip()]
        elif isinstance(spec, (list, tuple)) and all(isinstance(s, str) for s in spec):
            items = [s.strip() for s in spec]
        else:
            raise BasisError(f"a basis is a comma-separated string or a list of names, got {spec!r}")
        return cls(tuple(items))

    @property
    def size(self) -> int:
        """``N_θ``, the number of model parameters."""
        return len(self.names)

    @property
    def max_order(self) -> int:
        """Highest derivative of ``r`` that the basis needs."""
        return max(BASIS_NAMES[n] for n in self.names)

    @property
    def network_inputs(self) -> tuple[str, ...]:
        """The signals ``r̃ = [r, r⁽¹⁾, …]`` fed to the approximator ``C_φ``.

        These are all derivatives up to the highest one the basis uses; the
        constant and sign functions add nothing a network could not build.
        """
        return DERIVATIVE_NAMES[: self.max_order + 1]

    def __str__(self) -> str:
        return ",".join(self.names)


def regressor_of_derivatives(derivatives: np.ndarray, basis: Basis) -> np.ndarray:
    """``M(r)`` of eq. (13) from the rows of :func:`discrete_derivatives` (up to ``basis.max_order`` at least)."""
    return np.stack([_column(n, derivatives) for n in basis.names], axis=1)


def model_output_of_derivatives(derivatives: np.ndarray, basis: Basis, theta: np.ndarray) -> np.ndarray:
    r"""``M(r) θ = Σᵢ θᵢ mᵢ(r)`` (eq. 13) from the rows of :func:`discrete_derivatives`, without building ``M``.

    The same values as ``regressor_of_derivatives(derivatives, basis) @ theta``
    up to the order of summation; one output array, no N×N_θ copy.
    """
    out = np.zeros(derivatives.shape[1])
    term = np.empty_like(out)
    for name, value in zip(basis.names, np.asarray(theta, dtype=np.float64).reshape(-1)):
        if name == "1":
            out += value
        else:
            np.multiply(_column(name, derivatives), value, out=term)
            out += term
    return out


def _column(name: str, derivatives: np.ndarray) -> np.ndarray:
    if name == "1":
        return np.ones(derivatives.shape[1])
    if name == "sign(dr)":
        return np.sign(derivatives[1])
    if name == "sin(r)":
        return np.sin(derivatives[0])
    if name == "cos(r)":
        return np.cos(derivatives[0])
    return derivatives[DERIVATIVE_NAMES.index(name)]


def regressor(reference, sample_rate: float, basis: "Basis | Sequence[str] | str" = DEFAULT_BASIS,
              *, min_rank_check: bool = False) -> np.ndarray:
    r"""The regressor matrix ``M(r)`` of eq. (13).

    .. math:: \underline f_{\mathcal M} = M(\underline r)\,\theta,\qquad
              M(\underline r) = [\tilde r(1)\;\dots\;\tilde r(N)]^T

    Parameters
    ----------
    reference : array_like, shape (N,)
    sample_rate : float
    basis : Basis or names
    min_rank_check : bool, keyword-only
        If true, raise :class:`SignalError` unless ``N > N_θ`` and ``M`` has
        full column rank (Assumption 3).

    Returns
    -------
    numpy.ndarray, shape (N, N_θ)
    """
    basis = Basis.parse(basis)
    M = regressor_of_derivatives(discrete_derivatives(reference, sample_rate, basis.max_order), basis)
    if min_rank_check:
        check_full_rank(M, basis)
    return M


#: A column-scaled singular value of ``M`` at most this many ``max(N, N_θ)·eps`` of the largest counts as zero.
RANK_TOLERANCE = 1e3


def column_norms(M: np.ndarray, basis: Basis, *, name: str = "reference") -> np.ndarray:
    """The norm of each column of ``M``; :class:`SignalError` naming a column too large to square and sum.

    One BLAS dot product per strided column: ``np.linalg.norm(M, axis=0)``
    reduces across the row-major layout, 2 ms against 0.07 ms on 1e5×3, and
    the two agree to 1e-14 relative.
    """
    M = np.asarray(M, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.sqrt(np.array([np.dot(M[:, i], M[:, i]) for i in range(M.shape[1])], dtype=np.float64))
    if not np.all(np.isfinite(scale)):
        i = int(np.flatnonzero(~np.isfinite(scale))[0])
        raise SignalError(f"{name}: basis function {basis.names[i]!r} overflows (its values are too large to "
                          "square and sum); rescale the signal")
    return scale


def scaled_singular_values(triangle: np.ndarray, scale: np.ndarray, *, name: str = "reference",
                           compute_uv: bool = False):
    """The singular values of ``R D`` (``D`` = 1/``scale``), with its left singular vectors if ``compute_uv``."""
    try:
        return np.linalg.svd(np.asarray(triangle) / scale, full_matrices=False, compute_uv=compute_uv)
    except np.linalg.LinAlgError:
        raise SignalError(f"{name}: the singular values of M(r) could not be computed") from None


def significant(s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Which singular values ``s`` (largest first) of a column-scaled ``N×N_θ`` matrix are not zero."""
    return s > s[0] * max(shape) * np.finfo(float).eps * RANK_TOLERANCE if s.size else s > 0


def check_full_rank(M: np.ndarray, basis: Basis, *, name: str = "reference", triangle=None) -> None:
    """Raise :class:`SignalError` unless ``M`` (N×N_θ) has ``N > N_θ`` and full column rank.

    The test is on the singular values of ``M D``, ``D`` scaling each column to
    unit norm, computed as those of ``R D`` from ``M = QR``: ``triangle`` is
    that ``R`` if the caller has factorised ``M`` already (the projection does),
    so a long reference is factorised once.  Householder QR errs per column
    relative to the column's norm, so ``R D`` is as accurate as ``M D``.
    """
    n, p = M.shape
    if n <= p:
        raise SignalError(f"{name}: {n} samples, but the basis {list(basis.names)} needs more than {p}")
    # Column scaling first: derivatives differ by orders of f_s, which would
    # make an absolute singular-value threshold meaningless.
    scale = column_norms(M, basis, name=name)
    zero = np.flatnonzero(scale == 0.0)
    if zero.size:
        raise SignalError(
            f"{name}: basis function {basis.names[zero[0]]!r} is zero over the whole signal, "
            "so M(r) is rank deficient (Assumption 3); the reference does not excite it"
        )
    if triangle is None:
        try:
            triangle = np.linalg.qr(M, mode="r")
        except np.linalg.LinAlgError:
            raise SignalError(f"{name}: the singular values of M(r) could not be computed") from None
    s = scaled_singular_values(triangle, scale, name=name)
    if not significant(s, M.shape)[-1]:
        raise SignalError(
            f"{name}: M(r) is rank deficient for basis {list(basis.names)} "
            f"(condition number {s[0] / max(s[-1], 1e-300):.3g}); the reference is not persistently exciting"
        )
