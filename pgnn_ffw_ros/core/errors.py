"""Domain exceptions of the numerical core.

Every check on user input raises one of these.  They all subclass
:class:`ValueError`, so callers that only care about "bad input" can catch
that, while the CLI and the ROS nodes can report the specific kind.
"""

from __future__ import annotations

__all__ = [
    "PGNNError",
    "BasisError",
    "SignalError",
    "DatasetError",
    "ModelFileError",
    "ReferenceProfileError",
    "TrainingConfigError",
    "PlantError",
]


class PGNNError(ValueError):
    """Base class of every input error raised by :mod:`pgnn_ffw_ros`."""


class BasisError(PGNNError):
    """An unknown or malformed physics-model basis."""


class SignalError(PGNNError):
    """A reference or input signal that cannot be used (NaN, too short, rank deficient...)."""


class DatasetError(PGNNError):
    """A dataset file or trajectory that fails validation."""


class ModelFileError(PGNNError):
    """A model file that cannot be read, or does not match this package."""


class ReferenceProfileError(PGNNError):
    """Infeasible or malformed bounds for a fourth-order reference."""


class TrainingConfigError(PGNNError):
    """An invalid training option."""


class PlantError(PGNNError):
    """Invalid plant parameters, or a step whose implicit equation has no solution."""
