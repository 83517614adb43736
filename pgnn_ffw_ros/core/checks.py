# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The shared input checkers: every "finite and positive" of the package is one of these.

Each returns the value in its canonical type or raises the given
:class:`~pgnn_ffw_ros.core.errors.PGNNError` subclass with a message that names
the value.  They accept numpy scalars, and refuse booleans where a number is
meant (``True`` is an ``int`` in Python, never a sample rate).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import OptionError, PGNNError, SignalError

__all__ = ["MAX_MAGNITUDE", "DEFAULT_MAX_SAMPLES", "as_float", "as_int", "as_bool", "as_choice", "finite_array"]

#: The longest reference, dataset trajectory or message any adapter accepts unless told otherwise:
#: 2e6 samples is 33 minutes at 1 kHz and 16 MB per signal.
DEFAULT_MAX_SAMPLES = 2_000_000
#: Largest magnitude accepted in signals: far beyond any physical quantity, and
#: small enough that differences, squares and sums over 1e9 samples stay finite.
MAX_MAGNITUDE = 1e100


def _fail(error: type[PGNNError], name: str, message: str):
    if issubclass(error, OptionError):
        return error(f"{name} {message}", option=name)
    return error(f"{name} {message}")


def as_float(value, name: str, *, low: float | None = None, high: float | None = None, low_open: bool = False,
             high_open: bool = False, error: type[PGNNError] = OptionError) -> float:
    """``value`` as a finite float within ``[low, high]`` (``(low, …`` with ``low_open``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, str)):
        raise _fail(error, name, f"must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise _fail(error, name, f"must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise _fail(error, name, f"must be finite, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise _fail(error, name, f"must be {'>' if low_open else '>='} {low:g}, got {value!r}")
    if high is not None and (v >= high if high_open else v > high):
        raise _fail(error, name, f"must be {'<' if high_open else '<='} {high:g}, got {value!r}")
    return v


def as_int(value, name: str, *, low: int | None = None, high: int | None = None,
           error: type[PGNNError] = OptionError) -> int:
    """``value`` as an int within ``[low, high]``; a float is accepted only when it is integral."""
    if isinstance(value, (bool, np.bool_)):
        raise _fail(error, name, f"must be an integer, got {value!r}")
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        v = int(value)
    elif isinstance(value, str):
        try:
            v = int(value.strip())
        except ValueError:
            raise _fail(error, name, f"must be an integer, got {value!r}") from None
    else:
        raise _fail(error, name, f"must be an integer, got {value!r}")
    if low is not None and v < low:
        raise _fail(error, name, f"must be >= {low}, got {v}")
    if high is not None and v > high:
        raise _fail(error, name, f"must be <= {high}, got {v}")
    return v


def as_bool(value, name: str, *, error: type[PGNNError] = OptionError) -> bool:
    """``value`` as a bool: ``True``/``False`` or the words true/false, yes/no, on/off, 1/0."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str):
        word = value.strip().lower()
        if word in ("true", "yes", "on", "1"):
            return True
        if word in ("false", "no", "off", "0"):
            return False
    raise _fail(error, name, f"must be true or false, got {value!r}")


def as_choice(value, name: str, choices, *, error: type[PGNNError] = OptionError) -> str:
    """``value`` if it is one of ``choices``, with the choices listed otherwise."""
    choices = list(choices)
    if not isinstance(value, str) or value not in choices:
        raise _fail(error, name, f"must be one of {choices}, got {value!r}")
    return value


def finite_array(values, name: str, *, ndim: int = 1, min_length: int = 0, where=lambda i: f"sample {i}",
                 error: type[PGNNError] = SignalError) -> np.ndarray:
    """``values`` as a float64 array, refusing NaN, inf and magnitudes above :data:`MAX_MAGNITUDE`.

    ``where(i)`` names the flat index ``i`` of the first bad value in the message.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name}: values are not numbers") from None
    if arr.ndim != ndim:
        raise error(f"{name}: expected {ndim} dimension(s), got shape {arr.shape}")
    if arr.shape[0] < min_length:
        raise error(f"{name}: needs at least {min_length} samples, got {arr.shape[0]}")
    # Two reductions without temporaries clear the common case; NaN fails both comparisons.
    if arr.size == 0 or (arr.min() >= -MAX_MAGNITUDE and arr.max() <= MAX_MAGNITUDE):
        return arr
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise error(f"{name}: {where(i)} is {float(arr.flat[i])!r} (NaN and inf are not allowed)")
    big = np.flatnonzero(np.abs(arr) > MAX_MAGNITUDE)
    if big.size:
        i = int(big[0])
        raise error(f"{name}: {where(i)} is {float(arr.flat[i])!r}; magnitudes above {MAX_MAGNITUDE:g} "
                    "overflow the derivatives and sums")
    return arr
