# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The numerical core of pgnn_ffw_ros: no ROS in here.

Each equation of Kon et al. lives in one module:

====================  ========================================================
module                what
====================  ========================================================
``signals``           discrete derivatives (eq. 3), basis, regressor ``M(r)`` (eq. 13)
``model``             ``M_θ`` (eq. 9), ``C_φ`` (Definition 2), the filter (eq. 11)
``projection``        ``Π₁ = U₁U₁ᵀ``, ``Π₂ = I − U₁U₁ᵀ`` (Lemma 1), linear in N
``costs``             ``J_LS`` (7), ``J_P`` (16–17), ``J_P,∞`` (21); the cost registry
``training``          L-BFGS then Adam with a stated convergence rule, in phases
``training_options``  the training options, declared once
``selection``         choices made from the data: λ, the region's coordinates, projection
``identifiability``   the profile of a cost along θ; J_P's closed-form floor
``region``            the region X, virtual samples outside it; the data's box
``plant``             the Stribeck plant (eq. 23): exact inverse, forward simulation
``control``           the plant in closed loop, as ros2_control runs an axis
``references``        fourth-order references (make4) and excitations
``waypoints``         a planner's waypoints sampled at ``f_s`` on JointTrajectoryController's spline
``trajectory_codec``  JointTrajectory to and from its CDR bytes with numpy (the nodes, the pairs bags)
``data``              datasets: CSV, rosbag2 (recordings and pairs), checks, filtering
``evaluation``        running a filter on references; error figures
``model_file``        safetensors model files
``errors``, ``checks``, ``options``, ``timebase``, ``files``: the shared rules
====================  ========================================================

Names are imported lazily: ``import pgnn_ffw_ros.core.references`` does not
load torch, so the plant and reference nodes start without it.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Approximator": "model", "FeedforwardFilter": "model", "FeedforwardOutput": "model",
    "BASIS_NAMES": "signals", "DEFAULT_BASIS": "signals", "Basis": "signals", "discrete_derivatives": "signals",
    "regressor": "signals",
    "COSTS": "costs", "CostSpec": "costs",
    "Dataset": "data", "DatasetOptions": "data", "Trajectory": "data", "preprocess": "data", "read_dataset": "data",
    "read_reference_csv": "data", "recover_bag": "data", "write_dataset": "data",
    "BasisError": "errors", "DatasetError": "errors", "ModelFileError": "errors", "OptionError": "errors",
    "PGNNError": "errors", "PlantError": "errors", "ReferenceProfileError": "errors", "SignalError": "errors",
    "TrainingConfigError": "errors", "TrainingError": "errors", "MissingDependencyError": "errors",
    "error_metrics": "evaluation", "evaluate_model": "evaluation", "predict_dataset": "evaluation",
    "ThetaProfile": "identifiability", "jp_cost_floor": "identifiability", "theta_profile": "identifiability",
    "load_model": "model_file", "save_model": "model_file",
    "StribeckPlant": "plant",
    "FeedbackGains": "control", "MeasurementModel": "control", "simulate_loop": "control",
    "ModelSpaceProjector": "projection",
    "ExcitationOptions": "references", "FourthOrderProfile": "references", "MoveBounds": "references",
    "excitation": "references", "make4": "references", "point_to_point": "references",
    "sample_profile": "references",
    "TrainingOptions": "training_options", "train": "training",
    "ResampledWaypoints": "waypoints", "resample_waypoints": "waypoints",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
