"""The numerical core of pgnn_ffw_ros: no ROS in here.

Each equation of Kon et al. lives in one module:

==================  ==========================================================
module              what
==================  ==========================================================
``signals``         discrete derivatives (eq. 3), basis, regressor ``M(r)`` (eq. 13)
``model``           ``M_θ`` (eq. 9), ``C_φ`` (Definition 2), the filter (eq. 11)
``projection``      ``Π₁ = U₁U₁ᵀ``, ``Π₂ = I − U₁U₁ᵀ`` (Lemma 1), linear in N
``costs``           ``J_LS`` (7), ``J_P`` (16–17), ``J_P,∞`` (21)
``training``        L-BFGS then Adam with a stated convergence rule
``identifiability`` the profile of a cost along θ; J_P's closed-form floor
``plant``           the Stribeck plant (eq. 23): exact inverse and forward simulation
``references``      fourth-order references (make4)
``datasets``        CSV and rosbag2 datasets, validation, filtering
``model_file``      safetensors model files
==================  ==========================================================
"""

from .datasets import Dataset, Trajectory, preprocess, read_dataset, read_reference_csv, write_dataset
from .errors import (
    BasisError,
    DatasetError,
    ModelFileError,
    PGNNError,
    PlantError,
    ReferenceProfileError,
    SignalError,
    TrainingConfigError,
)
from .identifiability import ThetaProfile, jp_cost_floor, theta_profile
from .model import Approximator, FeedforwardFilter, FeedforwardOutput
from .model_file import load_model, save_model
from .plant import StribeckPlant
from .projection import ModelSpaceProjector
from .references import FourthOrderProfile, make4, point_to_point, sample_profile
from .signals import BASIS_NAMES, DEFAULT_BASIS, Basis, discrete_derivatives, regressor
from .training import TrainingOptions, train

__all__ = [
    "Approximator", "BASIS_NAMES", "Basis", "BasisError", "DEFAULT_BASIS", "Dataset", "DatasetError",
    "FeedforwardFilter", "FeedforwardOutput", "FourthOrderProfile", "ModelFileError", "ModelSpaceProjector",
    "PGNNError", "PlantError", "ReferenceProfileError", "SignalError", "StribeckPlant", "TrainingConfigError",
    "ThetaProfile", "TrainingOptions", "Trajectory", "discrete_derivatives", "jp_cost_floor", "load_model", "make4",
    "point_to_point", "preprocess", "read_dataset", "read_reference_csv", "regressor", "sample_profile", "save_model",
    "theta_profile", "train", "write_dataset",
]
