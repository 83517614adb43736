# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""ROS parameters from the core's option declarations: declared, read and checked in one way.

A node declares the fields of an options dataclass (``TrainingOptions``,
``StribeckPlant``, its own parameter dataclass) with :func:`declare_options`,
reads them back as that dataclass with :func:`read_options`, and refuses bad
updates in its ``on_set_parameters`` callback with :func:`check_update`.  The
dataclass validates (the core is the only validator); errors name the
parameter.  Parameters are declared with ``dynamic_typing`` so that
``mass:=5`` (an integer) is a valid double and ``lam:=auto`` a valid λ, and
the conversion of :class:`~pgnn_ffw_ros.core.options.OptionSpec` decides.
"""

from __future__ import annotations

from typing import Iterable

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from ..core.errors import OptionError, PGNNError
from ..core.options import OptionSpec, specs_of

__all__ = ["declare_options", "read_options", "check_update", "ros_specs", "parameter_error"]


def ros_specs(cls) -> tuple[OptionSpec, ...]:
    """The options of ``cls`` that are ROS parameters."""
    return tuple(s for s in specs_of(cls) if "ros" in s.adapters)


def declare_options(node, cls) -> None:
    """Declare a parameter per option of ``cls``, with its default, description and range."""
    for spec in ros_specs(cls):
        node.declare_parameter(spec.ros_parameter, spec.to_ros(spec.default),
                               ParameterDescriptor(description=spec.describe(), dynamic_typing=True))


def parameter_error(spec_or_name, exc: Exception) -> OptionError:
    """``exc`` as an :class:`OptionError` whose message names the ROS parameter."""
    name = spec_or_name.ros_parameter if isinstance(spec_or_name, OptionSpec) else str(spec_or_name)
    field = spec_or_name.name if isinstance(spec_or_name, OptionSpec) else name
    message = str(exc)
    for prefix in (f"{field} ", f"{name} "):
        if message.startswith(prefix):
            message = message[len(prefix):]
            break
    return OptionError(f"parameter {name} {message}", option=name)


def read_options(node, cls, overrides: dict | None = None, **fixed):
    """The current parameters (with ``overrides`` by ROS name) as an instance of ``cls``.

    Raises
    ------
    OptionError
        Naming the parameter whose value is wrong.
    """
    overrides = overrides or {}
    specs = ros_specs(cls)
    kwargs = dict(fixed)
    for spec in specs:
        value = overrides[spec.ros_parameter] if spec.ros_parameter in overrides \
            else node.get_parameter(spec.ros_parameter).value
        try:
            kwargs[spec.name] = spec.from_ros(value)
        except PGNNError as exc:
            raise parameter_error(spec, exc) from None
    try:
        return cls(**kwargs)
    except OptionError as exc:
        spec = next((s for s in specs if s.name == exc.option), None)
        raise parameter_error(spec or exc.option or "?", exc) from None


def check_update(params: Iterable, *checks) -> SetParametersResult:
    """Run each ``check(overrides)`` on a parameter update; refuse it with the first error's message."""
    overrides = {p.name: p.value for p in params}
    for check in checks:
        try:
            check(overrides)
        except PGNNError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)
