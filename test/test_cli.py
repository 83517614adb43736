"""The pgnn-ffw command line: outputs, JSON, and one-line errors with a non-zero exit."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from pgnn_ffw_ros.cli import main
from pgnn_ffw_ros.core.datasets import read_dataset, write_dataset
from pgnn_ffw_ros.core.model_file import load_model


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, small_dataset):
    d = tmp_path_factory.mktemp("cli")
    write_dataset(small_dataset, d / "data.csv")
    return d


def _train(workdir, capsys, *extra, out="m.safetensors"):
    rc = main(["train", "--dataset", str(workdir / "data.csv"), "--out", str(workdir / out), "--json",
               "--max-iterations", "200", *extra])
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
    from pgnn_ffw_ros.core.datasets import read_reference_csv
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    vmax = lambda r: np.abs(discrete_derivatives(r, 1000.0, 1)[1]).max()  # noqa: E731
    dis = read_reference_csv(tmp_path / "paper_dissimilar.csv").trajectories[0].r
    assert vmax(dis) > 2 * max(vmax(t.r) for t in ds.trajectories)
    assert np.ptp(dis) > max(np.ptp(t.r) for t in ds.trajectories)


def test_dataset_command_writes_bags(tmp_path, capsys):
    assert main(["dataset", "--out", str(tmp_path / "bag"), "--format", "mcap"]) == 0
    assert len(read_dataset(tmp_path / "bag")) == 9


def test_train_json_and_predict_columns(workdir, capsys):
    summary = _train(workdir, capsys, "--cost", "p", "--lam", "0.01")
    for key in ("theta", "cost", "lam", "final_loss", "iterations", "seconds"):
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
    expected = load_model(workdir / "m.safetensors")(tr.r)
    np.testing.assert_allclose(data[:, 1], expected.f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 1], data[:, 2] + data[:, 3], atol=1e-12)


def test_train_with_a_held_theta(workdir, capsys):
    summary = _train(workdir, capsys, "--cost", "ls", "--fixed-theta", "0,1,5", out="held.safetensors")
    assert summary["theta"] == {"r": 0.0, "dr": 1.0, "d2r": 5.0} and summary["fixed_theta"] == [0.0, 1.0, 5.0]
    assert load_model(workdir / "held.safetensors").theta.tolist() == [0.0, 1.0, 5.0]


def test_evaluate_reports_per_trajectory_and_overall(workdir, capsys):
    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    assert main(["evaluate", "--model", str(workdir / "model.safetensors"), "--dataset", str(workdir / "data.csv"),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["trajectories"]) == {"0", "1", "2"}
    for e in list(res["trajectories"].values()) + [res["overall"]]:
        assert e["rms"] > 0 and e["max"] >= e["rms"] and 0 < e["relative"] < 1


@pytest.mark.parametrize("argv,code,needle", [
    (["train", "--dataset", "nope.csv", "--out", "x"], 1, "no such file"),
    (["train", "--dataset", "d", "--out", "x", "--cost", "magic"], 2, "invalid choice"),
    (["train", "--dataset", "d", "--out", "x", "--lam", "-1"], 2, "must be finite and >= 0"),
    (["train", "--dataset", "d", "--out", "x", "--hidden", "5,a"], 2, "comma-separated"),
    (["train", "--dataset", "d", "--out", "x", "--theta-init", "random"], 2, "invalid choice"),
    (["train", "--dataset", "d", "--out", "x", "--fixed-theta", "1,x,2"], 1, "comma-separated list of numbers"),
    (["train", "--dataset", "d", "--out", "x", "--cost", "pinf", "--fixed-theta", "1,2,3"], 1, "fixed_theta combines"),
    (["predict", "--model", "missing.safetensors", "--reference", "r.csv", "--out", "o.csv"], 1, "no such model file"),
    (["frobnicate"], 2, "invalid choice"),
    ([], 2, "required"),
])
def test_bad_arguments_give_one_line_errors(tmp_path, monkeypatch, capsys, argv, code, needle):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_bad_basis_and_rate_mismatch(workdir, tmp_path, capsys):
    assert main(["train", "--dataset", str(workdir / "data.csv"), "--out", str(tmp_path / "m"), "--basis", "r,zz"]) == 1
    assert "unknown basis" in capsys.readouterr().err
    _train(workdir, capsys, "--cost", "model", out="model.safetensors")
    ref = tmp_path / "slow.csv"
    ref.write_text("t,r\n" + "".join(f"{k * 0.01},{np.sin(k / 10)}\n" for k in range(50)))
    assert main(["predict", "--model", str(workdir / "model.safetensors"), "--reference", str(ref),
                 "--out", str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err
    assert "100 Hz" in err and "200 Hz" in err


def test_module_entry_point_runs(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pgnn_ffw_ros", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("pgnn-ffw ")
    proc = subprocess.run([sys.executable, "-m", "pgnn_ffw_ros", "evaluate", "--model", "x", "--dataset", "y"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
