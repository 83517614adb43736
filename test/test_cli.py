# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The pgnn-ffw command line: outputs, JSON, and one-line errors with the exit status of the contract."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pgnn_ffw_ros import cli
from pgnn_ffw_ros.cli import build_parser, main
from pgnn_ffw_ros.core.data import (Dataset, DatasetOptions, Trajectory, read_dataset, read_reference_csv,
                                    write_dataset, write_reference_csv)
from pgnn_ffw_ros.core.errors import BROKEN_PIPE_STATUS
from pgnn_ffw_ros.core.model_file import load_model
from pgnn_ffw_ros.core.options import specs_of
from pgnn_ffw_ros.core.signals import discrete_derivatives
from pgnn_ffw_ros.core.training import TrainingOptions


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, small_dataset):
    d = tmp_path_factory.mktemp("cli")
    write_dataset(small_dataset, d / "data.csv")
    return d


def _train(workdir, capsys, *extra, out="m.safetensors"):
    rc = main(["train", "--dataset", str(workdir / "data.csv"), "--out", str(workdir / out), "--json",
               "--lbfgs-iterations", "20", *extra])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    return json.loads(captured.out)


def test_dataset_command_writes_data_and_two_references(tmp_path, capsys):
    assert main(["dataset", "--out", str(tmp_path / "paper.csv"), "--seed", "3"]) == 0
    ds = read_dataset(tmp_path / "paper.csv")
    assert len(ds) == 9 and ds.sample_rate == pytest.approx(1000.0)
    for name in ("similar", "dissimilar"):
        with open(tmp_path / f"paper_{name}.csv") as fh:
            assert next(csv.reader(fh)) == ["t", "r"]
    # the dissimilar reference is faster and longer than anything in the data
    vmax = lambda r: np.abs(discrete_derivatives(r, 1000.0, 1)[1]).max()  # noqa: E731
    dis = read_reference_csv(tmp_path / "paper_dissimilar.csv").trajectories[0].r
    assert vmax(dis) > 2 * max(vmax(t.r) for t in ds.trajectories)
    assert np.ptp(dis) > max(np.ptp(t.r) for t in ds.trajectories)


def test_the_command_line_keeps_freed_memory_for_reuse_as_the_nodes_do(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(cli, "reuse_freed_memory", lambda: calls.append("applied") or True)
    assert main(["dataset", "--out", str(tmp_path / "paper.csv")]) == 0
    assert calls == ["applied"]


def test_dataset_command_writes_bags(tmp_path, capsys):
    assert main(["dataset", "--out", str(tmp_path / "bag"), "--format", "mcap"]) == 0
    assert len(read_dataset(tmp_path / "bag")) == 9


def test_every_training_and_dataset_option_is_a_flag():
    """The command line is generated from the dataclasses: each option has its flag, with its default said once."""
    train = build_parser()._subparsers._group_actions[0].choices["train"]
    flags = {a.dest: a for a in train._actions}
    for cls in (TrainingOptions, DatasetOptions):
        for spec in specs_of(cls):
            assert spec.name in flags, spec.name
            assert spec.flag in flags[spec.name].option_strings
            text = flags[spec.name].help
            assert text.count("(default:") == 1, text  # once: its own words, or the value
            if "(default:" not in spec.help:
                assert f"(default: {spec.to_ros(spec.default) if spec.to_ros(spec.default) != '' else 'off'})" in text


def test_train_json_and_predict_columns(workdir, capsys):
    summary = _train(workdir, capsys, "--cost", "p", "--lam", "0.01")
    for key in ("theta", "cost", "lam", "final_loss", "iterations", "seconds", "network_inputs"):
        assert key in summary
    assert set(summary["theta"]) == {"r", "dr", "d2r"} and summary["cost"] == "p"
    ref = workdir / "ref.csv"
    tr = read_dataset(workdir / "data.csv").trajectories[0]
    with open(ref, "w") as fh:
        fh.write("trajectory_id,t,r\n" + "".join(f"a,{float(t)!r},{float(r)!r}\n" for t, r in zip(tr.t, tr.r)))
    assert main(["predict", "--model", str(workdir / "m.safetensors"), "--reference", str(ref),
                 "--out", str(workdir / "pred.csv")]) == 0
    with open(workdir / "pred.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["trajectory_id", "t", "f", "f_M", "f_C"]
    assert len(rows) == 1 + len(tr)
    data = np.array([[float(x) for x in row[1:]] for row in rows[1:]])
    # the default projection is the node's, so the CLI and feedforward_node give the same setpoints
    from pgnn_ffw_ros.core.model import DEFAULT_PROJECTION
    from pgnn_ffw_ros.nodes.feedforward_node import FeedforwardParameters

    assert FeedforwardParameters().project_network_output == DEFAULT_PROJECTION
    expected = load_model(workdir / "m.safetensors")(tr.r, project_network_output=DEFAULT_PROJECTION)
    np.testing.assert_allclose(data[:, 1], expected.f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 1], data[:, 2] + data[:, 3], atol=1e-12)
    assert "warning" not in capsys.readouterr().err  # the dataset's references start at rest
    k = int(np.argmax(np.abs(np.diff(tr.r))))  # from where it moves fastest: not at rest
    with open(ref, "w") as fh:
        fh.write("t,r\n" + "".join(f"{float(t)!r},{float(r)!r}\n" for t, r in zip(tr.t[k:] - tr.t[k], tr.r[k:])))
    assert main(["predict", "--model", str(workdir / "m.safetensors"), "--reference", str(ref),
                 "--out", str(workdir / "pred.csv")]) == 0
    err = capsys.readouterr().err
    assert "pgnn-ffw: warning:" in err and "does not start at rest" in err and "start the reference at rest" in err
    t = np.arange(3 * len(tr)) / 200.0  # the data's first move, three times as far and fast
    with open(ref, "w") as fh:
        fh.write("t,r\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, np.concatenate(
            [3 * tr.r, np.full(2 * len(tr), 3 * tr.r[-1])]))))
    assert main(["predict", "--model", str(workdir / "m.safetensors"), "--reference", str(ref),
                 "--out", str(workdir / "pred.csv")]) == 0
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"pgnn-ffw: warning: {ref}: trajectory ") and "leaves the range of the training" in line


def test_predict_samples_waypoints_as_feedforward_node_does(workdir, capsys):
    """Waypoints with velocities (cubic) in a CSV: refused by default, sampled at f_s with the flag."""
    from pgnn_ffw_ros.core.waypoints import resample_waypoints

    _train(workdir, capsys, "--cost", "model", out="w.safetensors")
    model = load_model(workdir / "w.safetensors")
    tr = read_dataset(workdir / "data.csv").trajectories[0]
    index = np.unique(np.r_[0, np.random.default_rng(0).choice(len(tr), 12), len(tr) - 1])
    dr = discrete_derivatives(tr.r, model.sample_rate, 1)[1]
    ref = workdir / "waypoints.csv"
    with open(ref, "w") as fh:
        fh.write("t,r,dr\n" + "".join(f"{float(tr.t[i])!r},{float(tr.r[i])!r},{float(dr[i])!r}\n" for i in index))
    args = ["predict", "--model", str(workdir / "w.safetensors"), "--reference", str(ref),
            "--out", str(workdir / "wpred.csv")]
    assert main(args) == 1  # a bad input file
    assert "not uniform" in (err := capsys.readouterr().err) and "taken with --resample-waypoints" in err
    assert main(args + ["--resample-waypoints"]) == 0
    assert f"{index.size} waypoints, cubic, sampled at {model.sample_rate:g} Hz" in capsys.readouterr().err
    with open(workdir / "wpred.csv") as fh:
        data = np.array([[float(x) for x in row] for row in list(csv.reader(fh))[1:]])
    expected = resample_waypoints(tr.t[index], tr.r[index], velocities=dr[index], sample_rate=model.sample_rate)
    np.testing.assert_allclose(data[:, 0], expected.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 1], model(expected.positions[:, 0]).f, rtol=0, atol=1e-12)
    with open(ref, "w") as fh:  # positions only: linear, and the warning says why that spikes
        fh.write("t,r\n" + "".join(f"{float(tr.t[i])!r},{float(tr.r[i])!r}\n" for i in index))
    assert main(args + ["--resample-waypoints"]) == 0
    err = capsys.readouterr().err
    assert "linear, sampled at" in err and "pgnn-ffw: warning:" in err and "interpolated linearly" in err


def test_train_with_a_held_theta(workdir, capsys):
    summary = _train(workdir, capsys, "--cost", "ls", "--fixed-theta", "0,1,5", out="held.safetensors")
    assert summary["theta"] == {"r": 0.0, "dr": 1.0, "d2r": 5.0} and summary["fixed_theta"] == [0.0, 1.0, 5.0]
    assert load_model(workdir / "held.safetensors").theta.tolist() == [0.0, 1.0, 5.0]


def test_off_is_spelled_the_same_way_everywhere(workdir, capsys):
    """``0`` or ``off`` turns an optional number off, ``""`` or ``off`` an optional text: None in the core."""
    summary = _train(workdir, capsys, "--lowpass-hz", "off", "--region", "off", out="off.safetensors")
    opts = load_model(workdir / "off.safetensors").metadata["options"]
    assert opts["lowpass_hz"] is None and opts["region"] is None and summary["cost"] == "p"


def test_evaluate_reports_per_trajectory_and_overall(workdir, capsys):
    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    assert main(["evaluate", "--model", str(workdir / "model.safetensors"), "--dataset", str(workdir / "data.csv"),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["trajectories"]) == {"0", "1", "2"}
    for e in list(res["trajectories"].values()) + [res["overall"]]:
        assert e["rms"] > 0 and e["max_abs"] >= e["rms"] and 0 < e["relative"] < 1
    assert res["warnings"] == {}


def test_evaluate_warns_of_trajectories_beyond_the_training_data(workdir, tmp_path, capsys):
    """The training data's trajectory 1, twice as far and fast, beside the data themselves."""
    _train(workdir, capsys, "--cost", "p", out="p.safetensors")
    data = read_dataset(workdir / "data.csv")
    farther = Dataset([*data.trajectories, Trajectory("far", data.trajectories[1].t, 2 * data.trajectories[1].r,
                                                      2 * data.trajectories[1].f)], data.sample_rate, source="x")
    write_dataset(farther, tmp_path / "farther.csv")
    assert main(["evaluate", "--model", str(workdir / "p.safetensors"), "--dataset", str(tmp_path / "farther.csv"),
                 "--json"]) == 0
    captured = capsys.readouterr()
    assert list(json.loads(captured.out)["warnings"]) == ["far"]
    (line,) = captured.err.splitlines()
    assert line.startswith(f"pgnn-ffw: warning: {tmp_path / 'farther.csv'}: trajectory 'far': the reference leaves")


def test_evaluate_prints_what_the_reader_warned_of_in_the_data(workdir, tmp_path, capsys):
    """As `train` does (there the reader's warnings are the model's): a pairs bag cut after a reference."""
    from rosbags.rosbag2 import Reader

    from pgnn_ffw_ros.core.data import BagWriter
    from pgnn_ffw_ros.core.data.bag_format import TRAJECTORY

    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    write_dataset(read_dataset(workdir / "data.csv"), tmp_path / "whole", format="mcap")
    with Reader(tmp_path / "whole") as reader:
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    with BagWriter(tmp_path / "cut") as bag:
        for topic in ("reference", "input"):
            bag.add_topic(topic, TRAJECTORY)
        for topic, t, raw in messages[:-1]:
            bag.write(topic, t, raw)
    assert messages[-1][0] == "input"
    for bag in ("whole", "cut"):
        assert main(["evaluate", "--model", str(workdir / "model.safetensors"), "--dataset", str(tmp_path / bag),
                     "--json"]) == 0
        captured = capsys.readouterr()
        warned = [line for line in captured.err.splitlines() if line.startswith("pgnn-ffw: warning: ")]
        if bag == "whole":
            assert warned == [] and len(json.loads(captured.out)["trajectories"]) == 3
        else:
            assert warned == [f"pgnn-ffw: warning: {tmp_path / 'cut'}: left out 1 message(s) whose partner is "
                              "missing (the first: trajectory '2' (stamp 3000000000 ns): no message on 'input' "
                              "with the same header.stamp): a bag cut short or recovered ends so; the "
                              "trajectories they held are not in the dataset"]
            assert len(json.loads(captured.out)["trajectories"]) == 2


def test_evaluate_json_is_valid_when_an_input_is_all_zero(workdir, tmp_path, capsys):
    """A trajectory whose f is all zero has no relative error: JSON null, never a bare NaN."""
    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    ds = read_dataset(workdir / "data.csv")
    ds.trajectories[0].f = np.zeros_like(ds.trajectories[0].f)
    write_dataset(ds, tmp_path / "zero.csv")
    assert main(["evaluate", "--model", str(workdir / "model.safetensors"), "--dataset", str(tmp_path / "zero.csv"),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)  # json.loads refuses NaN: it would raise
    assert res["trajectories"]["0"]["relative"] is None


@pytest.mark.parametrize("argv,code,needle", [
    (["train", "--dataset", "nope.csv", "--out", "x"], 1, "no such file"),
    (["train", "--dataset", "d", "--out", "x", "--cost", "magic"], 2, "--cost: must be one of"),
    (["train", "--dataset", "d", "--out", "x", "--lam", "-1"], 2, "--lam: must be >= 0"),
    (["train", "--dataset", "d", "--out", "x", "--hidden", "5,a"], 2, "--hidden: must be an integer"),
    (["train", "--dataset", "d", "--out", "x", "--hidden", "100000,100000"], 2, "--hidden: must be <= 1024"),
    (["train", "--dataset", "d", "--out", "x", "--basis", "r,zz"], 2, "--basis: must be one of"),
    (["train", "--dataset", "d", "--out", "x", "--seed", "2**70"], 2, "--seed: must be an integer"),
    (["train", "--dataset", "d", "--out", "x", "--seed", str(2**70)], 2, "--seed: must be <="),
    (["train", "--dataset", "d", "--out", "x", "--seed", "-1", "--region", "auto"], 2, "--seed: must be >= 0"),
    (["train", "--dataset", "d", "--out", "x", "--theta-init", "random"], 2, "--theta-init: must be one of"),
    (["train", "--dataset", "d", "--out", "x", "--fixed-theta", "1,x,2"], 2, "--fixed-theta: must be a number"),
    (["train", "--dataset", "d", "--out", "x", "--cost", "pinf", "--fixed-theta", "1,2,3"], 2,
     "--fixed-theta: combines with cost"),
    (["train", "--dataset", "d", "--out", "x", "--tolerance", "0"], 2, "--tolerance: must be > 0"),
    (["train", "--dataset", "d", "--out", "x", "--max-gap", "0.5"], 2, "--max-gap: must be > 1"),
    (["predict", "--model", "missing.safetensors", "--reference", "r.csv", "--out", "o.csv"], 1, "no such model file"),
    (["predict", "--model", "m", "--reference", "r", "--out", "o", "--project-network-output", "maybe"], 2,
     "invalid choice"),
    (["reproduce", "--out", "d", "--quick"], 1, "d: is not a directory; give a directory for the study's report"),
    (["emps", "--out", "d"], 1, "d: is not a directory; give a directory for the EMPS report"),
    (["demo", "--out", "d", "--quick"], 1, "d: is not a directory; give a directory for the demo's results"),
    (["dataset", "--out", "no_dir/p.csv"], 1, "no_dir/p.csv: directory no_dir does not exist"),
    (["dataset", "--out", "no_dir/bag", "--format", "mcap"], 1, "no_dir/bag_similar.csv: directory no_dir does not"),
    (["frobnicate"], 2, "invalid choice"),
    ([], 2, "required"),
])
def test_bad_arguments_give_one_line_errors(tmp_path, monkeypatch, capsys, argv, code, needle):
    """Usage errors exit with 2, data errors with 1 (core/errors.py), in one line."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "d").write_text("trajectory_id,t,r,f\n")
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("hidden,argv", [
    (("safetensors", "safetensors.numpy"), ["predict", "--model", "{model}", "--reference", "{ref}", "--out", "{out}"]),
    (("rosbags", "rosbags.rosbag2", "rosbags.typesys"), ["train", "--dataset", "{bag}", "--out", "{out}"]),
])
def test_a_dependency_this_install_lacks_is_one_line_that_says_what_to_install(workdir, tmp_path, monkeypatch,
                                                                               capsys, stiff_axis_recording, hidden,
                                                                               argv):
    """safetensors and rosbags have no rosdep keys: a ROS install without them gets the remedy, not a bug's 70."""
    from pgnn_ffw_ros.core.errors import MISSING_DEPENDENCY_STATUS

    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    tr = read_dataset(workdir / "data.csv").trajectories[0]
    write_reference_csv(tmp_path / "ref.csv", tr.t, tr.r)
    for name in hidden:  # as if not installed: importing it raises ModuleNotFoundError
        monkeypatch.setitem(sys.modules, name, None)
    paths = {"model": workdir / "model.safetensors", "ref": tmp_path / "ref.csv", "bag": stiff_axis_recording,
             "out": tmp_path / "out"}
    assert main([a.format(**paths) for a in argv]) == MISSING_DEPENDENCY_STATUS
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error" not in err, err
    assert err.startswith(f"pgnn-ffw: error: {hidden[0]}, which pgnn_ffw_ros needs, is not installed") and \
        "README" in err, err
    assert not (tmp_path / "out").exists()


def test_rate_mismatch_and_unwritable_output(workdir, tmp_path, capsys):
    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    ref = tmp_path / "slow.csv"
    ref.write_text("t,r\n" + "".join(f"{k * 0.01},{np.sin(k / 10)}\n" for k in range(50)))
    assert main(["predict", "--model", str(workdir / "model.safetensors"), "--reference", str(ref),
                 "--out", str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err
    assert "100 Hz" in err and "200 Hz" in err
    assert main(["predict", "--model", str(workdir / "model.safetensors"), "--reference", str(workdir / "ref.csv"),
                 "--out", str(tmp_path / "no_dir" / "o.csv")]) == 1
    err = capsys.readouterr().err
    assert "no_dir/o.csv" in err and ".tmp" not in err  # the error names --out, not the temporary


# The commands that do not compute with torch, in one process: their statuses, then whether torch was imported.
TORCH_FREE_PROBE = """
import sys
from pgnn_ffw_ros import cli
out = sys.argv[1]
statuses = [cli.main(["dataset", "--out", out + "/paper.csv"]),
            cli.main(["record", "--out", out + "/bag", "--topics", "joint_states", "--duration", "0.2",
                      "--flush-period", "0.05"]),
            cli.main(["record", "--out", out + "/bad", "--duration", "0.2", "--flush-period", "-1"])]
from pgnn_ffw_ros.core.data import BagWriter
left_open = BagWriter(out + "/open")  # never closed, as a killed recorder's
left_open.add_topic("joint_states", "sensor_msgs/msg/JointState")
left_open.write("joint_states", 1, bytes(4))
left_open.sync()
statuses.append(cli.main(["recover", out + "/open"]))
try:
    cli.main(["--version"])
except SystemExit as exc:
    statuses.append(exc.code)
print(*statuses, "torch" in sys.modules)
"""


def test_the_commands_that_do_not_compute_with_torch_never_import_it(tmp_path):
    assert cli.TORCH_FREE_COMMANDS == {"dataset", "record", "recover"}
    proc = subprocess.run([sys.executable, "-c", TORCH_FREE_PROBE, str(tmp_path)], capture_output=True, text=True,
                          timeout=60)
    # dataset, record, a refused --flush-period (a usage error), recover, --version; and torch never imported
    assert proc.stdout.splitlines()[-1].split() == ["0", "0", "2", "0", "0", "False"], proc.stdout + proc.stderr
    assert "flush_period_sec" in proc.stderr and not (tmp_path / "bad").exists()
    assert (tmp_path / "paper.csv").is_file() and (tmp_path / "bag").is_dir()
    assert (tmp_path / "open_recovered" / "metadata.yaml").is_file()


def test_module_entry_point_runs(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pgnn_ffw_ros", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("pgnn-ffw ")
    proc = subprocess.run([sys.executable, "-m", "pgnn_ffw_ros", "evaluate", "--model", "x", "--dataset", "y"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_an_output_whose_reader_went_away_ends_quietly_as_sigpipe_ends_a_tool(workdir, tmp_path, capsys):
    """``pgnn-ffw … | head``: no error line and no traceback, and the status the shell gives a tool SIGPIPE ended."""
    _train(workdir, capsys, "--cost", "model", out="pipe.safetensors")
    model, data = str(workdir / "pipe.safetensors"), str(workdir / "data.csv")
    for argv in (["predict", "--model", model, "--reference", data, "--out", "/dev/stdout"],
                 ["evaluate", "--model", model, "--dataset", data]):
        read_end, write_end = os.pipe()
        os.close(read_end)  # the reader is gone before the first write: every write fails with EPIPE
        try:
            proc = subprocess.run([sys.executable, "-m", "pgnn_ffw_ros", *argv], stdout=write_end,
                                  stderr=subprocess.PIPE, text=True, timeout=120)
        finally:
            os.close(write_end)
        assert proc.returncode == BROKEN_PIPE_STATUS and proc.stderr == "", (argv[0], proc.stderr)


def _contents(*paths):
    return [p.read_bytes() for p in paths]


def test_no_output_destroys_an_input_or_a_file_it_did_not_make(workdir, tmp_path, capsys):
    """``--out`` replaces a file only where it is recognisably the kind being written, and never an input."""
    data, ref, model = tmp_path / "data.csv", tmp_path / "ref.csv", tmp_path / "m.safetensors"
    data.write_bytes((workdir / "data.csv").read_bytes())
    first = read_dataset(data).trajectories[0]
    write_reference_csv(ref, first.t, first.r)
    before = _contents(data, ref)
    for argv, needle in [
        (["train", "--dataset", str(data), "--out", str(data)], f"{data}: is also an input of this command"),
        (["train", "--dataset", str(data), "--out", str(ref)],
         f"{ref}: exists and is not a model file, so writing would destroy it: write to another path, remove the "
         "file first, or pass --overwrite"),
    ]:
        assert main([*argv, "--cost", "model"]) == 1
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, err
    assert _contents(data, ref) == before

    # A model over a model, and a prediction over a prediction, need no flag: that is the workflow.
    for _ in range(2):
        assert main(["train", "--dataset", str(data), "--out", str(model), "--cost", "model"]) == 0
    out = tmp_path / "f.csv"
    for _ in range(2):
        assert main(["predict", "--model", str(model), "--reference", str(ref), "--out", str(out)]) == 0
    capsys.readouterr()
    for argv, needle in [
        (["predict", "--model", str(model), "--reference", str(ref), "--out", str(ref)], "is also an input"),
        (["predict", "--model", str(model), "--reference", str(ref), "--out", str(model)], "is also an input"),
        (["predict", "--model", str(model), "--reference", str(ref), "--out", str(data)],
         "exists and is not a prediction CSV"),
        (["predict", "--model", str(model), "--reference", str(ref), "--out", str(ref), "--overwrite"],
         "is also an input"),  # --overwrite never reaches an input
        (["train", "--dataset", str(data), "--out", str(out), "--cost", "model"], "exists and is not a model file"),
        (["train", "--dataset", str(data), "--out", str(tmp_path), "--cost", "model"], "is a directory"),
    ]:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert needle in err, (argv, err)
    assert _contents(data, ref) == before and load_model(model).cost == "model"

    # With --overwrite a file that is not an input is replaced; an empty file holds nothing to lose.
    victim, empty = tmp_path / "victim.csv", tmp_path / "empty.safetensors"
    victim.write_text("t,r\n0,0\n")
    empty.touch()
    assert main(["predict", "--model", str(model), "--reference", str(ref), "--out", str(victim), "--overwrite"]) == 0
    assert victim.read_text().startswith("t,f,f_M,f_C\n")
    assert main(["train", "--dataset", str(data), "--out", str(empty), "--cost", "model"]) == 0
    assert load_model(empty).cost == "model"


def test_the_dataset_command_replaces_only_a_copy_of_what_it_writes(tmp_path, capsys):
    """Its files are in a recording's format: a recording of the same name must not be lost."""
    out = tmp_path / "paper.csv"
    assert main(["dataset", "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main(["dataset", "--out", str(out)]) == 0 and out.read_bytes() == first  # a run again: its own data
    assert main(["dataset", "--out", str(out), "--seed", "1"]) == 1  # other data there: not its own
    err = capsys.readouterr().err
    assert f"{out}: exists and is not a copy of this dataset, so writing would destroy it: write to another " \
           "path, remove the file first, or pass --overwrite" in err and out.read_bytes() == first
    recording = tmp_path / "paper_similar.csv"
    recording.write_text("t,r\n0,1\n")  # a user's file of a reference's name
    out.unlink()
    assert main(["dataset", "--out", str(out)]) == 1  # the references are checked before anything is written
    assert f"{recording}: exists and is not a copy of this reference" in capsys.readouterr().err
    assert not out.exists() and recording.read_text() == "t,r\n0,1\n"
    assert main(["dataset", "--out", str(out), "--overwrite"]) == 0
    assert out.read_bytes() == first and recording.read_text().startswith("t,r\n0.0,")


def test_written_csv_files_end_their_lines_with_newline_only(workdir, tmp_path, capsys):
    assert main(["dataset", "--out", str(tmp_path / "paper.csv")]) == 0
    capsys.readouterr()
    _train(workdir, capsys, "--cost", "model", out="lf.safetensors")
    first = read_dataset(workdir / "data.csv").trajectories[0]
    write_reference_csv(tmp_path / "r.csv", first.t, first.r)
    assert main(["predict", "--model", str(workdir / "lf.safetensors"), "--reference", str(tmp_path / "r.csv"),
                 "--out", str(tmp_path / "f.csv")]) == 0
    for name in ("paper.csv", "paper_similar.csv", "paper_dissimilar.csv", "r.csv", "f.csv"):
        text = (tmp_path / name).read_bytes()
        assert b"\r" not in text and text.endswith(b"\n") and text.count(b"\n") > 100, name


def test_the_demo_never_deletes_a_recording_it_did_not_make(tmp_path, capsys):
    from pgnn_ffw_ros.core.files import RESULTS_MARKER

    users = tmp_path / "data"
    (users / "recording").mkdir(parents=True)
    (users / "recording" / "metadata.yaml").write_text("a user's bag")
    assert main(["demo", "--out", str(users), "--quick"]) == 1  # refused before any process starts
    err = capsys.readouterr().err
    assert f"{users / 'recording'}: exists, and {users} is not a directory of pgnn-ffw's results (it has no " \
           f"{RESULTS_MARKER}), so the demo's results would replace it: give --out a new or empty directory" in err
    assert (users / "recording" / "metadata.yaml").read_text() == "a user's bag"
    assert not (users / RESULTS_MARKER).exists()


@pytest.mark.parametrize("command, name", [("reproduce", "report.md"), ("reproduce", "fig3_friction.png"),
                                           ("emps", "emps.md"), ("emps", "emps_force.png"),
                                           ("demo", "tracking.md"), ("demo", "filter_p.safetensors")])
def test_a_results_command_never_replaces_a_file_it_did_not_make(tmp_path, capsys, command, name):
    """reproduce, emps and the demo write files of fixed names: a user's file of one of them is refused, kept."""
    users = tmp_path / "notes"
    users.mkdir()
    (users / name).write_text("a user's notes")
    assert main([command, "--out", str(users), *([] if command == "emps" else ["--quick"])]) == 1
    err = capsys.readouterr().err
    assert f"{users / name}: exists, and {users} is not a directory of pgnn-ffw's results" in err
    assert (users / name).read_text() == "a user's notes" and sorted(p.name for p in users.iterdir()) == [name]
