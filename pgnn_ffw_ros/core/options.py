# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Options declared once, on dataclass fields: type, range, help and the spelling of "off".

An options dataclass (:class:`~pgnn_ffw_ros.core.training.TrainingOptions`,
:class:`~pgnn_ffw_ros.core.data.RecordingOptions`, the plant and controller
parameters, ...) declares each field with :func:`option`.  From that one
declaration

* the dataclass validates itself (:func:`validate_fields`, called from
  ``__post_init__``): the core is the only validator;
* the command line builds its arguments and parses their text
  (:meth:`OptionSpec.from_text`);
* the ROS nodes declare their parameters and convert the values
  (:meth:`OptionSpec.to_ros`, :meth:`OptionSpec.from_ros`).

"Off" is ``None`` in the core.  An adapter spells it with :attr:`OptionSpec.off`:
``0`` for a number whose valid values are all positive (``lowpass_hz``), and
``""`` for text and lists; the command line also accepts the word ``off``.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any, Callable

from .checks import as_bool, as_choice, as_float, as_int
from .errors import OptionError, PGNNError

__all__ = ["OptionSpec", "option", "specs_of", "validate_fields", "spec_named", "KINDS", "AUTO"]

_KEY = "pgnn_option"
#: The word that asks the training to choose a value from the data.
AUTO = "auto"
#: What each kind of option holds in the core.
KINDS = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "choice": "one of the listed words",
    "text": "text",
    "ints": "a comma-separated list of integers",
    "floats": "a comma-separated list of numbers",
    "names": "a comma-separated list of names",
    "texts": "a list of strings (may be empty)",
}
_NO_OFF = object()


@dataclass(frozen=True)
class OptionSpec:
    """How one option is typed, bounded, described and spelled (see the module docstring)."""

    name: str
    kind: str
    help: str
    default: Any
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: Callable[[], tuple] | tuple = ()
    off: Any = _NO_OFF
    auto: bool = False
    ros_name: str | None = None
    cli_flag: str | None = None
    max_items: int = 64
    adapters: tuple[str, ...] = ("cli", "ros")

    # ------------------------------------------------------------- naming
    @property
    def ros_parameter(self) -> str:
        return self.ros_name or self.name

    @property
    def flag(self) -> str:
        return self.cli_flag or "--" + self.name.replace("_", "-")

    @property
    def optional(self) -> bool:
        """Whether the option can be off (``None`` in the core)."""
        return self.off is not _NO_OFF

    def choice_list(self) -> tuple:
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def describe(self) -> str:
        """The help text with the range, the choices and the spelling of off and auto."""
        parts = [self.help]
        if self.kind in ("float", "int", "ints") and (self.low is not None or self.high is not None):
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            parts.append(f"range {'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open else ']'}")
        if self.kind == "choice":
            parts.append("one of " + ", ".join(self.choice_list()))
        if self.optional:
            parts.append(f"off: {self.off!r}")
        if self.auto:
            parts.append(f"'{AUTO}': chosen from the data")
        return "; ".join(parts)

    # --------------------------------------------------------- validation
    def validate(self, value, error: type[PGNNError] = OptionError):
        """``value`` in its canonical core type, or ``error`` naming the option."""
        if value is None:
            if self.optional:
                return None
            raise error(f"{self.name} must be set (it cannot be off)", **_kw(error, self.name))
        if self.auto and value == AUTO:
            return AUTO
        if self.kind == "texts":
            items = [value] if isinstance(value, str) else list(value) if isinstance(value, (list, tuple)) else None
            if items is None or not all(isinstance(v, str) for v in items):
                raise error(f"{self.name} must be a list of strings, got {value!r}", **_kw(error, self.name))
            return tuple(v.strip() for v in items if v.strip())
        if self.kind in ("ints", "floats", "names"):
            items = _items(value, self, error)
            return tuple(self._one(v, error) for v in items)
        return self._one(value, error)

    def _one(self, value, error):
        name, kind = self.name, self.kind
        if kind in ("float", "floats"):
            return as_float(value, name, low=self.low, high=self.high, low_open=self.low_open,
                            high_open=self.high_open, error=error)
        if kind in ("int", "ints"):
            return as_int(value, name, low=None if self.low is None else int(self.low),
                          high=None if self.high is None else int(self.high), error=error)
        if kind == "bool":
            return as_bool(value, name, error=error)
        if kind in ("choice", "names") and self.choice_list():
            return as_choice(value, name, self.choice_list(), error=error)
        if not isinstance(value, str):
            raise error(f"{name} must be text, got {value!r}", **_kw(error, name))
        return value

    # ----------------------------------------------------------- adapters
    def from_text(self, text: str):
        """A command-line value as the core value (unvalidated beyond its syntax)."""
        text = text.strip()
        if self.optional and (text == "off" or text == str(self.off) or _numeric_off(text, self.off)):
            return None
        if self.auto and text == AUTO:
            return AUTO
        if self.kind in ("ints", "floats", "names", "texts"):
            return tuple(s.strip() for s in text.split(",") if s.strip())
        return text

    def from_ros(self, value):
        """A ROS parameter value as the core value (unvalidated beyond its syntax)."""
        if self.optional and _same(value, self.off):
            return None
        if self.auto and value == AUTO:
            return AUTO
        if isinstance(value, str) and self.kind in ("ints", "floats", "names"):
            return self.from_text(value)
        if self.kind == "texts" and isinstance(value, (list, tuple)):
            return tuple(v for v in value if v != "")  # [""] is how ROS spells an empty list
        if self.kind == "choice" and isinstance(value, bool) and str(value).lower() in self.choice_list():
            return str(value).lower()  # `-p option:=true` arrives as a boolean
        return value

    def to_ros(self, value):
        """A core value as a typed ROS parameter value (the declared default)."""
        if value is None:
            return self.off
        if self.auto and value == AUTO:
            return AUTO
        if self.kind == "texts":
            return list(value) or [""]  # ROS cannot declare an empty array
        if self.kind == "names" or (self.kind == "floats" and self.optional):
            # ROS cannot declare an empty array, so lists that can be off are text
            return ",".join(str(v) for v in value)
        if self.kind == "floats":
            return [float(v) for v in value]
        if self.kind == "ints":
            return [int(v) for v in value]
        if self.kind == "float":
            return float(value)
        return value


def _numeric_off(text: str, off) -> bool:
    """Whether ``text`` is a number equal to a numeric ``off`` (``0`` as well as ``0.0``)."""
    if isinstance(off, bool) or not isinstance(off, (int, float)):
        return False
    try:
        return float(text) == off
    except ValueError:
        return False


def _kw(error, name):
    return {"option": name} if issubclass(error, OptionError) else {}


def _same(value, off) -> bool:
    """Whether a ROS value is the spelling of off: ``""`` (or an empty list) for text, ``0`` for numbers."""
    if off == "":
        return value == "" or (isinstance(value, (list, tuple)) and all(v == "" for v in value))
    if isinstance(value, bool) or isinstance(off, bool):
        return value is off
    return isinstance(value, (int, float)) and value == off


def _items(value, spec: OptionSpec, error) -> list:
    if isinstance(value, str):
        items = [s.strip() for s in value.split(",") if s.strip()]
    else:
        try:
            items = list(value)
        except TypeError:
            raise error(f"{spec.name} must be {KINDS[spec.kind]}, got {value!r}", **_kw(error, spec.name)) from None
    if not items:
        raise error(f"{spec.name} must name at least one value", **_kw(error, spec.name))
    if len(items) > spec.max_items:
        raise error(f"{spec.name} has {len(items)} values, more than the {spec.max_items} allowed",
                    **_kw(error, spec.name))
    return items


def option(default, help: str, kind: str, **spec) -> Any:
    """Declare a dataclass field as an option; ``spec`` holds the rest of :class:`OptionSpec`'s fields."""
    if kind not in KINDS:
        raise ValueError(f"unknown option kind {kind!r}")
    return field(default=default, metadata={_KEY: dict(kind=kind, help=help, **spec)})


@functools.lru_cache(maxsize=None)
def specs_of(cls) -> tuple[OptionSpec, ...]:
    """The :class:`OptionSpec` of every option field of the dataclass ``cls``, in field order."""
    out = []
    for f in dataclasses.fields(cls):
        if _KEY in f.metadata:
            out.append(OptionSpec(name=f.name, default=f.default, **f.metadata[_KEY]))
    return tuple(out)


def spec_named(cls, name: str) -> OptionSpec:
    """The spec of option ``name`` of ``cls``."""
    for s in specs_of(cls):
        if s.name == name:
            return s
    raise KeyError(name)


def validate_fields(obj, error: type[PGNNError] = OptionError) -> None:
    """Validate and canonicalise every option field of the frozen dataclass ``obj`` in place."""
    for spec in specs_of(type(obj)):
        object.__setattr__(obj, spec.name, spec.validate(getattr(obj, spec.name), error))
