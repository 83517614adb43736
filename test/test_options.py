# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Options declared once: the dataclasses, the command line, the nodes and config/pipeline.yaml agree."""

import pytest
import yaml

from pgnn_ffw_ros.core.control import FeedbackGains, MeasurementModel
from pgnn_ffw_ros.core.data import DatasetOptions
from pgnn_ffw_ros.core.errors import OptionError, TrainingConfigError
from pgnn_ffw_ros.core.options import AUTO, OptionSpec, specs_of
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.references import ExcitationOptions
from pgnn_ffw_ros.core.training import TrainingOptions
from test_lint import ROOT

pytest.importorskip("rclpy")

from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardParameters  # noqa: E402
from pgnn_ffw_ros.nodes.plant_node import PlantParameters  # noqa: E402
from pgnn_ffw_ros.nodes.recorder_node import RecorderParameters  # noqa: E402
from pgnn_ffw_ros.nodes.reference_node import ReferenceParameters  # noqa: E402
from pgnn_ffw_ros.nodes.trainer_node import TrainerParameters  # noqa: E402

#: What each node declares, from which dataclasses.
NODE_OPTIONS = {
    "trainer_node": (TrainingOptions, DatasetOptions, TrainerParameters),
    "feedforward_node": (FeedforwardParameters,),
    "plant_node": (StribeckPlant, FeedbackGains, MeasurementModel, PlantParameters),
    "reference_node": (ReferenceParameters, ExcitationOptions),
    "recorder_node": (RecorderParameters,),
}
#: Where config/pipeline.yaml sets another value than the default, and why (the YAML says so too).
YAML_DEVIATIONS = {
    ("feedforward_node", "model_directory"): "the trainer writes its model into the working directory",
    ("plant_node", "kp"): "a 5 Hz PD for the 5 kg mass", ("plant_node", "kd"): "a 5 Hz PD for the 5 kg mass",
    ("plant_node", "encoder_resolution"): "a 1 µm encoder",
    ("recorder_node", "out"): "a new bag per run",
    ("recorder_node", "stop_after_idle_sec"): "close after the excitation",
    ("trainer_node", "model_path"): "the live loop's model", ("trainer_node", "train_on_recording"): "the live loop",
    ("trainer_node", "lowpass_hz"): "a quantised encoder needs it",
    ("reference_node", "mode"): "the live loop", ("reference_node", "wait_for_recorder"): "the live loop",
}


def _yaml():
    with open(ROOT / "config" / "pipeline.yaml") as fh:
        return yaml.safe_load(fh)


def test_the_parameters_file_lists_every_option_of_every_node():
    config = _yaml()
    assert set(config) == set(NODE_OPTIONS)
    for node, classes in NODE_OPTIONS.items():
        declared = {s.ros_parameter for cls in classes for s in specs_of(cls)}
        assert set(config[node]["ros__parameters"]) == declared, node


def test_the_parameters_file_holds_the_defaults_except_where_it_says_why():
    config = _yaml()
    for node, classes in NODE_OPTIONS.items():
        for cls in classes:
            for spec in specs_of(cls):
                value = config[node]["ros__parameters"][spec.ros_parameter]
                if (node, spec.ros_parameter) in YAML_DEVIATIONS:
                    continue
                assert spec.validate(spec.from_ros(value)) == spec.validate(spec.default), (node, spec.name, value)


def test_the_trainer_and_the_command_line_expose_the_same_training_options():
    from pgnn_ffw_ros.cli import build_parser

    train = build_parser()._subparsers._group_actions[0].choices["train"]
    cli = {a.dest for a in train._actions}
    node = {s.name for cls in NODE_OPTIONS["trainer_node"][:2] for s in specs_of(cls)}
    assert node <= cli


@pytest.mark.parametrize("spec,ros_value,core", [
    (OptionSpec("x", "float", "", None, low=0.0, low_open=True, off=0.0), 0.0, None),
    (OptionSpec("x", "float", "", None, low=0.0, low_open=True, off=0.0), 0, None),
    (OptionSpec("x", "text", "", None, off=""), "", None),
    (OptionSpec("x", "floats", "", None, off=""), "", None),
    (OptionSpec("x", "floats", "", None, off=""), "0,1.5", ("0", "1.5")),
    (OptionSpec("x", "float", "", 0.01, auto=True), AUTO, AUTO),
    (OptionSpec("x", "texts", "", ()), [""], ()),
    (OptionSpec("x", "choice", "", "auto", choices=("auto", "true", "false")), False, "false"),
])
def test_off_and_auto_have_one_spelling(spec, ros_value, core):
    assert spec.from_ros(ros_value) == core


def test_every_option_error_names_the_option():
    for kwargs in [dict(lam=-1), dict(hidden=(0,)), dict(tolerance=0.0), dict(seed=2**70), dict(network_inputs=("q",))]:
        with pytest.raises(TrainingConfigError) as info:
            TrainingOptions(**kwargs)
        assert info.value.option == next(iter(kwargs)) and info.value.exit_status == 2
    with pytest.raises(OptionError) as info:
        StribeckPlant(mass="heavy")
    assert info.value.option == "mass"
