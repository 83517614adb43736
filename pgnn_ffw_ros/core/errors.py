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
* Anything else that escapes the core is a bug.  The adapters still catch it at
  their boundary (:data:`INTERNAL_ERROR_STATUS`), so that no process dies from
  a message or a file, but the tests treat it as a failure.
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
    "USAGE_ERROR_STATUS",
    "DATA_ERROR_STATUS",
    "INTERNAL_ERROR_STATUS",
    "INTERRUPTED_STATUS",
    "BROKEN_PIPE_STATUS",
]

#: Exit status of a usage error (as argparse uses it).
USAGE_ERROR_STATUS = 2
#: Exit status of a data error.
DATA_ERROR_STATUS = 1
#: Exit status when something other than a :class:`PGNNError` escaped (a bug; EX_SOFTWARE).
INTERNAL_ERROR_STATUS = 70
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
