# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The package's exceptions, and the contract every adapter keeps with them.

The contract
------------
* Every check on user input raises a :class:`PGNNError`.  All of them subclass
  :class:`ValueError`, so a caller that only cares about "bad input" can catch
  that.
* Each class says what kind of mistake it is through :attr:`PGNNError.exit_status`:
  **2** for a usage error (an option, a parameter or an argument that cannot be
  right whatever the data: :class:`OptionError` and its subclasses) and **1**
  for a data error (a file, a message or a signal that cannot be used).
* The command line exits with that status and one line on stderr.  The ROS
  nodes report it on ``/diagnostics`` and in the log, one line, and keep
  serving; at start-up a node exits with it.
* A module that the package needs and this install lacks (torch, safetensors,
  rosbags, rclpy, ...) is neither: :func:`as_package_error` turns its
  ``ImportError`` into a :class:`MissingDependencyError`
  (:data:`MISSING_DEPENDENCY_STATUS`), which says what to install, wherever it
  happens (a node loading its first model, a command reading its first bag).
* Anything else that escapes the core is a bug.  The adapters still catch it at
  their boundary (:data:`INTERNAL_ERROR_STATUS`), so that no process dies from
  a message or a file, but the tests treat it as a failure.  :func:`failure_text`
  is the one line every adapter reports for any of them.
"""

from __future__ import annotations

__all__ = [
    "PGNNError",
    "OptionError",
    "BasisError",
    "TrainingConfigError",
    "ReferenceProfileError",
    "SignalError",
    "DatasetError",
    "ModelFileError",
    "PlantError",
    "TrainingError",
    "MissingDependencyError",
    "as_package_error",
    "failure_status",
    "failure_text",
    "USAGE_ERROR_STATUS",
    "DATA_ERROR_STATUS",
    "INTERNAL_ERROR_STATUS",
    "MISSING_DEPENDENCY_STATUS",
    "INTERRUPTED_STATUS",
    "BROKEN_PIPE_STATUS",
]

#: Exit status of a usage error (as argparse uses it).
USAGE_ERROR_STATUS = 2
#: Exit status of a data error.
DATA_ERROR_STATUS = 1
#: Exit status when something other than a :class:`PGNNError` escaped (a bug; EX_SOFTWARE).
INTERNAL_ERROR_STATUS = 70
#: Exit status when a module the package needs is not installed (EX_UNAVAILABLE).
MISSING_DEPENDENCY_STATUS = 69
#: Exit status after Ctrl-C on the command line (128 + SIGINT).
INTERRUPTED_STATUS = 130
#: Exit status when the reader of the output went away (``| head``): 128 + SIGPIPE, as the shell reports a
#: tool that SIGPIPE ended.
BROKEN_PIPE_STATUS = 141


class PGNNError(ValueError):
    """Base class of every input error raised by :mod:`pgnn_ffw_ros`: a data error unless a subclass says otherwise."""

    exit_status = DATA_ERROR_STATUS


class OptionError(PGNNError):
    """An option, parameter or argument with a value that cannot be right (a usage error).

    Parameters
    ----------
    message : str
    option : str, optional
        The option's name in the core (a dataclass field), so that each adapter
        can name it in its own spelling (``--max-iterations``, parameter
        ``max_iterations``).
    """

    exit_status = USAGE_ERROR_STATUS

    def __init__(self, message: str, *, option: str | None = None):
        super().__init__(message)
        self.option = option


class BasisError(OptionError):
    """An unknown or malformed physics-model basis."""


class TrainingConfigError(OptionError):
    """An invalid training option."""


class ReferenceProfileError(OptionError):
    """Infeasible or malformed bounds for a fourth-order reference."""


class SignalError(PGNNError):
    """A reference or input signal that cannot be used (NaN, too short, rank deficient, overflowing...)."""


class DatasetError(PGNNError):
    """A dataset file or trajectory that fails validation."""


class ModelFileError(PGNNError):
    """A model file that cannot be read, or does not match this package."""


class PlantError(PGNNError):
    """Invalid plant parameters, or a simulation that cannot go on (no solution, divergence)."""


class TrainingError(PGNNError):
    """A training that did not produce a usable filter (a non-finite loss or parameters)."""


class MissingDependencyError(PGNNError):
    """A module that the package imports is not installed here, or not whole (an install error)."""

    exit_status = MISSING_DEPENDENCY_STATUS


#: The modules from outside the package that it imports, by where an install gets them: the Python
#: packages from PyPI or rosdep (README, *On a ROS 2 Jazzy install*), the ROS ones from a sourced ROS 2.
PYTHON_DEPENDENCIES = frozenset({"numpy", "scipy", "torch", "safetensors", "rosbags", "matplotlib", "yaml",
                                 "lz4", "backports"})  # the last two: rosbags' own, for compressed bags
ROS_DEPENDENCIES = frozenset({"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "std_srvs",
                              "trajectory_msgs", "sensor_msgs", "diagnostic_msgs",
                              "ament_index_python", "launch", "launch_ros"})


def as_package_error(exc: BaseException) -> PGNNError | None:
    """``exc`` as the package's error, or None if it is a bug.

    A :class:`PGNNError` is itself; the ``ImportError`` (``ModuleNotFoundError``)
    of a module in :data:`PYTHON_DEPENDENCIES` or :data:`ROS_DEPENDENCIES` is a
    :class:`MissingDependencyError` that says what to install or source.
    """
    if isinstance(exc, PGNNError):
        return exc
    if not isinstance(exc, ImportError) or not exc.name:  # ImportError too: a version without a name we import
        return None
    top = exc.name.partition(".")[0]
    if top in PYTHON_DEPENDENCIES:
        remedy = ("install the package's Python dependencies as its README shows (*Two commands*, or *On a ROS 2 "
                  "Jazzy install*)")
    elif top in ROS_DEPENDENCIES:
        remedy = "source a ROS 2 Jazzy install first (source /opt/ros/jazzy/setup.bash)"
    else:
        return None
    error = MissingDependencyError(f"{top}, which pgnn_ffw_ros needs, is not installed here or not whole "
                                   f"({exc}): {remedy}")
    error.__cause__ = exc
    return error


def failure_status(exc: BaseException) -> int:
    """The exit status for ``exc``: the package error's own, else :data:`INTERNAL_ERROR_STATUS` (a bug)."""
    known = as_package_error(exc)
    return known.exit_status if known is not None else INTERNAL_ERROR_STATUS


def failure_text(exc: BaseException) -> str:
    """The one line an adapter reports for ``exc``: the package's error, or ``internal error: …`` (a bug)."""
    known = as_package_error(exc)
    return str(known) if known is not None else f"internal error: {type(exc).__name__}: {exc}"
