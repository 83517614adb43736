# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Reliability: every file and value a user can hand the core is accepted with finite output or refused
with the package's own error, for whole classes of input (hypothesis), and each defect found once stays fixed."""

import json
import os
import struct
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safetensors.numpy import save

from pgnn_ffw_ros.cli import main
from pgnn_ffw_ros.core.data import Dataset, Trajectory, read_dataset, write_dataset
from pgnn_ffw_ros.core.errors import DatasetError, ModelFileError, PGNNError, SignalError
from pgnn_ffw_ros.core.evaluation import evaluate_model
from pgnn_ffw_ros.core.files import RESULTS_MARKER, atomic_write, check_output, results_directory
from pgnn_ffw_ros.core.model import Approximator, FeedforwardFilter
from pgnn_ffw_ros.core.model_file import is_model_file, load_model, save_model

EXAMPLES = int(os.environ.get("PGNN_HYPOTHESIS_EXAMPLES", "1000"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _model(cost="p", theta=(0.0, 1.1, 5.0)):
    net = Approximator(3, (5, 5), "tanh", input_mean=[0.1, 0.2, 0.3], input_scale=[1.0, 2.0, 3.0],
                       input_range=[[0.0, 1.0], [-1.0, 1.0], [-3.0, 3.0]], generator=torch.Generator().manual_seed(0))
    return FeedforwardFilter(basis="r,dr,d2r", sample_rate=1000.0, theta=theta, network=net, cost=cost, lam=0.01,
                             metadata={"dataset": {"preprocessing": {"lowpass_hz": 100.0, "decimate": 1}}})


def _parts(path):
    data = path.read_bytes()
    (n,) = struct.unpack("<Q", data[:8])
    entries = json.loads(data[8:8 + n])
    header = json.loads(entries["__metadata__"]["pgnn_ffw"])
    tensors = {}
    from safetensors.numpy import load

    tensors = load(data)
    return header, tensors


@pytest.fixture(scope="module")
def good_model(tmp_path_factory):
    p = tmp_path_factory.mktemp("good") / "m.safetensors"
    save_model(_model(), p)
    return p


def _write(tmp_path, header, tensors, name="bad.safetensors"):
    p = tmp_path / name
    p.write_bytes(save(tensors, metadata={"pgnn_ffw": json.dumps(header) if not isinstance(header, str) else header}))
    return p


# ----------------------------------------------------------------- model files

@pytest.mark.parametrize("change,needle", [
    (lambda h, t: t.update(theta=np.array([0.0, np.nan, 5.0])), "tensor theta holds nan"),
    (lambda h, t: t.update(theta=np.array([0.0, np.inf, 5.0])), "tensor theta holds inf"),
    (lambda h, t: t.update({"network.layers.0.weight": np.full((5, 3), -np.inf)}), "every value must be finite"),
    (lambda h, t: t.update(theta=np.array([0, 1, 5], dtype=np.int64)), "dtype I64"),
    (lambda h, t: t.update(theta=np.array([0, 1, 5], dtype=np.float16)), "dtype F16"),
    (lambda h, t: t.update({"network.input_scale": np.zeros(3)}), "input_scale has a value <= 0"),
    (lambda h, t: h.update(lam="abc"), "header field lam has the wrong type"),
    (lambda h, t: h["network"].update(hidden=["x"]), "header field network.hidden must list"),
    (lambda h, t: h.update(basis=5), "header field basis has the wrong type"),
    (lambda h, t: h["network"].update(n_inputs=-1), "header field network.n_inputs must be 1 to 5"),
    (lambda h, t: h["network"].update(hidden=[100000, 100000]), "network.hidden must list 1 to 16 widths"),
    (lambda h, t: h["network"].update(hidden=[1024] * 16), "network tensors do not match the architecture"),
    (lambda h, t: h.update(cost="magic"), "header field cost must be one of"),
    (lambda h, t: h.update(sample_rate=-1.0), "header field sample_rate must be finite and > 0"),
    (lambda h, t: h.update(metadata={"projection": "yes"}), "metadata.projection must be an object"),
    # An integer beyond a float's range is valid JSON; float() of it raised OverflowError, an internal error.
    (lambda h, t: h.update(sample_rate=10 ** 400), "header field sample_rate must be finite and > 0"),
    (lambda h, t: h.update(lam=10 ** 400), "header field lam must be finite and >= 0"),
    (lambda h, t: h["network"].update(input_range={"r": [0, 1], "dr": [-1, 1]}), "network.input_range must name"),
    (lambda h, t: h["network"]["input_range"].update(dr=[1, -1]), "network.input_range.dr must be .lo, hi."),
    (lambda h, t: h["network"]["input_range"].update(dr=[0, 10 ** 400]), "network.input_range.dr must be"),
    (lambda h, t: h["network"]["input_range"].update(dr=[0, True]), "network.input_range.dr must be"),
    (lambda h, t: h["network"]["input_range"].update(dr=[0, float("nan")]), "network.input_range.dr must be"),
    (lambda h, t: h["network"].update(input_range=[[0, 1]] * 3), "network.input_range has the wrong type"),
    (lambda h, t: h["network"].update(output_range=[1, -1]), "network.output_range must be .lo, hi."),
    (lambda h, t: h["network"].update(output_range=[0, float("nan")]), "network.output_range must be"),
    (lambda h, t: h["network"].update(output_range=[0, 10 ** 400]), "network.output_range must be"),
    (lambda h, t: h["network"].update(output_range=[0, True]), "network.output_range must be"),
    (lambda h, t: h["network"].update(output_range=[0, 1, 2]), "network.output_range must be"),
    (lambda h, t: h["network"].update(output_range={"lo": 0}), "network.output_range has the wrong type"),
    # What evaluate applies to the data it judges the model on: text, a list or a huge integer was an internal
    # error (ValueError, TypeError, OverflowError) before the schema checked them.
    (lambda h, t: h["metadata"].update(dataset="abc"), "metadata.dataset must be an object, got str"),
    (lambda h, t: h["metadata"]["dataset"].update(preprocessing=[1]), "metadata.dataset.preprocessing must be an"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(decimate="x"), "preprocessing.decimate is not"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(decimate=[1]), "preprocessing.decimate is not"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(decimate=10 ** 400), "decimate must be <="),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(lowpass_hz="abc"), "lowpass_hz must be a num"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(lowpass_hz=10 ** 400), "lowpass_hz must be a"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(lowpass_hz=-5), "lowpass_hz must be > 0"),
    (lambda h, t: h["metadata"]["dataset"]["preprocessing"].update(lowpass_hz="auto"), "not 'auto'"),
])
def test_every_bad_model_field_is_refused_naming_it(good_model, tmp_path, change, needle):
    header, tensors = _parts(good_model)
    change(header, tensors)
    with pytest.raises(ModelFileError, match=needle.replace("(", r"\(")):
        load_model(_write(tmp_path, header, tensors))


@pytest.mark.parametrize("metadata", ['[1, 2]', '"a string"', "not json {", "null"])
def test_a_header_that_is_not_an_object_is_refused(good_model, tmp_path, metadata):
    _, tensors = _parts(good_model)
    with pytest.raises(ModelFileError):
        load_model(_write(tmp_path, metadata, tensors))


def test_the_architecture_is_checked_against_the_tensors_before_anything_is_built(good_model, tmp_path, monkeypatch):
    """A small file that declares a huge network is refused without allocating it."""
    header, tensors = _parts(good_model)
    header["network"]["hidden"] = [1024] * 16
    bad = _write(tmp_path, header, tensors)
    built = []
    monkeypatch.setattr(Approximator, "__init__", lambda *a, **k: built.append(1) or 1 / 0)
    with pytest.raises(ModelFileError, match="do not match the architecture"):
        load_model(bad)
    assert not built and bad.stat().st_size < 10_000


def test_a_model_is_read_into_memory_not_mapped(good_model, monkeypatch):
    """safetensors' safe_open memory-maps: a file rewritten during a load would fault (SIGBUS)."""
    import safetensors

    monkeypatch.setattr(safetensors, "safe_open", lambda *a, **k: 1 / 0)
    assert load_model(good_model).cost == "p"


def test_a_model_rewritten_in_place_while_loading_gives_a_model_or_a_clean_error(good_model, tmp_path):
    good = good_model.read_bytes()
    target = tmp_path / "live.safetensors"
    target.write_bytes(good)
    stop = threading.Event()

    def rewrite():  # as `cp` does: truncate, then write in chunks
        while not stop.is_set():
            with open(target, "r+b") as fh:
                fh.truncate(0)
                for i in range(0, len(good), 700):
                    fh.write(good[i:i + 700])
                    fh.flush()

    writer = threading.Thread(target=rewrite)
    writer.start()
    outcomes = {"model": 0, "error": 0}
    try:
        for _ in range(300):
            try:
                load_model(target)
                outcomes["model"] += 1
            except ModelFileError:
                outcomes["error"] += 1
    finally:
        stop.set()
        writer.join()
    assert outcomes["model"] + outcomes["error"] == 300


def test_a_finite_but_huge_model_gives_a_rejected_reference_not_inf(tmp_path, capsys):
    model = _model(theta=(1e308, 1.0, 5.0))
    save_model(model, tmp_path / "huge.safetensors")
    r = 1.5 + np.sin(np.linspace(0, 3, 200))  # θ₀ r overflows where r > 1
    # The values as plain floats, as everywhere a message quotes a number.
    with pytest.raises(SignalError, match=r"not finite at sample \d+ \(f_M = -?inf, f_C = -?[0-9.e+-]+\)"):
        load_model(tmp_path / "huge.safetensors")(r)
    (tmp_path / "r.csv").write_text("t,r\n" + "".join(f"{k / 1000},{float(x)!r}\n" for k, x in enumerate(r)))
    assert main(["predict", "--model", str(tmp_path / "huge.safetensors"), "--reference", str(tmp_path / "r.csv"),
                 "--out", str(tmp_path / "o.csv")]) == 1
    assert "not finite" in capsys.readouterr().err and not (tmp_path / "o.csv").exists()


@SETTINGS
@given(st.binary(max_size=600))
def test_random_bytes_are_never_a_crash_of_the_model_loader(tmp_path_factory, data):
    p = tmp_path_factory.getbasetemp() / "random.safetensors"
    p.write_bytes(data)
    with pytest.raises(ModelFileError):
        load_model(p)


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                     max_leaves=12)


@SETTINGS
@given(st.dictionaries(st.sampled_from(["format_version", "package_version", "basis", "sample_rate", "cost", "lam",
                                        "network", "metadata", "x"]), _json, max_size=9), st.booleans())
def test_random_json_headers_are_accepted_whole_or_refused(good_model, tmp_path_factory, fields, keep_valid):
    header, tensors = _parts(good_model)
    header = dict(header, **fields) if keep_valid else fields
    p = tmp_path_factory.getbasetemp() / "header.safetensors"
    p.write_bytes(save(tensors, metadata={"pgnn_ffw": json.dumps(header)}))
    try:
        model = load_model(p)
    except ModelFileError:
        return
    # A sample rate above 1e9 Hz is refused with the header (its derivatives would overflow), so every model
    # that loads answers with finite setpoints: the tensors, θ included, are the good model's.
    out = model(np.sin(np.linspace(0, 3, 100)), project_network_output=False)
    assert np.all(np.isfinite(out.f))


_number = (st.floats() | st.integers() | st.integers(min_value=10 ** 300, max_value=10 ** 400)
           | st.sampled_from(["auto", "50", True]))
_pair = st.lists(_number, min_size=2, max_size=2) | st.tuples(st.floats(-5, 0), st.floats(0, 5)).map(list)
_conditioning = _number | _json | st.floats(1.0, 400.0) | st.integers(1, 3)


@pytest.fixture(scope="module")
def one_move():
    """One back-and-forth move at the model's 1 kHz."""
    from pgnn_ffw_ros.core.references import back_and_forth

    r = back_and_forth(0.3, 0.5, 2.0, 20.0, 300.0, 1000.0, dwell=0.05)
    return Dataset([Trajectory("0", np.arange(r.size) / 1000.0, r, 5.0 * r)], 1000.0, source="one move")


def test_a_model_file_s_conditioning_and_input_range_are_used_whole_or_refused(good_model, tmp_path_factory,
                                                                               one_move):
    """``evaluate`` low-passes and decimates the data as the file records, and the filter reads its input range:
    random values give finite errors or the package's own error (a ModelFileError; a DatasetError or SignalError
    where the recorded cut-off or decimation does not fit the data's rate), and both outcomes occur."""
    seen = set()

    @SETTINGS
    @given(st.dictionaries(st.sampled_from(["lowpass_hz", "decimate", "x"]), _conditioning, max_size=3),
           st.sampled_from(["preprocessing", "dataset", "metadata"]),
           st.none() | _json | st.fixed_dictionaries({"r": _pair, "dr": _pair, "d2r": _pair}))
    def check(record, level, box):
        header, tensors = _parts(good_model)
        if level == "preprocessing":
            header["metadata"]["dataset"]["preprocessing"] = record
        elif level == "dataset":
            header["metadata"]["dataset"] = record
        else:
            header["metadata"] = record
        if box is None:  # a file written before the range was recorded
            del header["network"]["input_range"]
        else:
            header["network"]["input_range"] = box
        p = tmp_path_factory.getbasetemp() / "conditioning.safetensors"
        p.write_bytes(save(tensors, metadata={"pgnn_ffw": json.dumps(header)}))
        try:
            model = load_model(p)
            metrics = evaluate_model(model, one_move, project_network_output=False)
        except PGNNError:
            seen.add("refused")
            return
        seen.add("evaluated")
        assert np.isfinite(metrics["overall"]["rms"])
        assert all(isinstance(w, str) for ws in metrics["warnings"].values() for w in ws)

    check()
    assert seen == {"refused", "evaluated"}


# ---------------------------------------------------------------------- CSV

HEADER = "trajectory_id,t,r,f\n"


@pytest.mark.parametrize("content,needle", [
    (b"\xff\xfe" + "trajectory_id,t,r,f\n0,0,0,0\n".encode("utf-16-le"), "not UTF-8 text"),
    (bytes(range(256)) * 8, "not UTF-8 text"),
    ((HEADER + "0,0," + "1" * 200_000 + ",0\n").encode(), "row 2"),
    ((HEADER + "0,0,0\x00,0\n").encode(), "row 2"),
    ((HEADER + '0,0,"' + "1" * 200_000 + '",0\n').encode(), "line 2"),
])
def test_unreadable_csv_gives_one_line_from_every_command(tmp_path, capsys, content, needle):
    p = tmp_path / "bad.csv"
    p.write_bytes(content)
    for argv in (["train", "--dataset", str(p), "--out", str(tmp_path / "m")],
                 ["evaluate", "--model", str(tmp_path / "m"), "--dataset", str(p)],
                 ["predict", "--model", str(tmp_path / "m"), "--reference", str(p), "--out", str(tmp_path / "o")]):
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert code == 1 and len(err.splitlines()) == 1 and "Traceback" not in err, (argv, err)
    with pytest.raises(DatasetError, match=needle):
        read_dataset(p)


def _damage_metadata(bag):
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n  version: 5\n")


def _damage_storage(bag):
    data = next(p for p in bag.iterdir() if p.name != "metadata.yaml")
    data.write_bytes(data.read_bytes()[:len(data.read_bytes()) // 2])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("damage,needle", [
    (_damage_metadata, "Could not load YAML"),  # the parser's message spans five lines
    (_damage_storage, "cannot read as rosbag2"),
    (lambda bag: (bag / "metadata.yaml").write_text(""), "cannot read as rosbag2"),
    (lambda bag: (bag / "metadata.yaml").unlink(), "no metadata.yaml"),
])
def test_a_damaged_bag_gives_one_line_from_every_command(tmp_path, capsys, small_dataset, storage, damage, needle):
    bag = tmp_path / "bag"
    write_dataset(small_dataset, bag, format=storage)
    damage(bag)
    for argv in (["train", "--dataset", str(bag), "--out", str(tmp_path / "m")],
                 ["evaluate", "--model", str(tmp_path / "m"), "--dataset", str(bag)]):
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert code == 1 and len(err.splitlines()) == 1 and "Traceback" not in err, (argv, err)
    with pytest.raises(DatasetError, match=needle):
        read_dataset(bag)


def test_a_utf8_bom_is_accepted(tmp_path, small_dataset):
    write_dataset(small_dataset, tmp_path / "d.csv")
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + (tmp_path / "d.csv").read_bytes())
    assert read_dataset(bom).fingerprint() == small_dataset.fingerprint()


@pytest.mark.parametrize("steps,needle", [
    (np.r_[np.arange(500), np.arange(501, 1000)], "not uniform at row 502"),
    (np.arange(1000) + np.where(np.arange(1000) == 400, 0.4, 0.0), "not uniform at row 402"),
])
def test_non_uniform_epoch_time_is_detected(tmp_path, steps, needle):
    """At t ≈ 1.7e9 s a tolerance relative to |t| would be 1.7 ms, more than the 1 ms step."""
    t = 1.7e9 + steps * 1e-3
    rows = "".join(f"a,{float(x)!r},{float(np.sin(k / 50))!r},{float(np.cos(k / 50))!r}\n" for k, x in enumerate(t))
    (tmp_path / "e.csv").write_text(HEADER + rows)
    with pytest.raises(DatasetError, match=needle):
        read_dataset(tmp_path / "e.csv")
    ok = 1.7e9 + np.arange(1000) * 1e-3
    (tmp_path / "ok.csv").write_text(HEADER + "".join(f"a,{float(x)!r},{k!r},0\n" for k, x in enumerate(ok)))
    assert read_dataset(tmp_path / "ok.csv").sample_rate == pytest.approx(1000.0, rel=1e-6)


def test_huge_values_are_refused_before_they_overflow(tmp_path, small_dataset, capsys):
    ds = read_dataset_copy = Dataset([Trajectory(t.trajectory_id, t.t, t.r * (1e308 if k == 1 else 1.0), t.f)
                                      for k, t in enumerate(small_dataset.trajectories)], small_dataset.sample_rate)
    write_dataset(read_dataset_copy, tmp_path / "huge.csv")
    assert main(["train", "--dataset", str(tmp_path / "huge.csv"), "--out", str(tmp_path / "m")]) == 1
    err = capsys.readouterr().err
    assert "trajectory '1'" in err and "overflow" in err and not (tmp_path / "m").exists()
    assert ds is read_dataset_copy


def test_a_non_finite_loss_writes_no_model(tmp_path, small_csv, capsys):
    assert main(["train", "--dataset", str(small_csv), "--out", str(tmp_path / "m"), "--lam", "1e308"]) == 1
    assert "not finite" in capsys.readouterr().err and not (tmp_path / "m").exists()


_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
                  st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=6))


@SETTINGS
@given(st.lists(st.lists(_cell, min_size=0, max_size=5), max_size=30), st.booleans())
def test_random_csv_rows_are_a_dataset_or_a_dataset_error(tmp_path_factory, rows, numeric_ids):
    p = tmp_path_factory.getbasetemp() / "rows.csv"
    with open(p, "w", encoding="utf-8", newline="") as fh:
        fh.write(HEADER)
        for k, row in enumerate(rows):
            if numeric_ids and len(row) == 4:
                row = [str(k % 3)] + row[1:]
            fh.write(",".join(c.replace("\n", " ").replace("\r", " ") for c in row) + "\n")
    try:
        ds = read_dataset(p)
    except DatasetError:
        return
    for tr in ds.trajectories:
        assert np.all(np.isfinite(tr.r)) and np.all(np.isfinite(tr.f)) and np.all(np.isfinite(tr.t))


# ------------------------------------------------------------------- filter

@SETTINGS
@given(theta=st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3), scale=st.floats(1e-6, 1e6),
       r=st.lists(st.floats(-1e90, 1e90), min_size=0, max_size=50), fs=st.floats(1e-3, 1e6),
       project=st.sampled_from([False, True, "auto"]), seed=st.integers(0, 2**32 - 1))
def test_finite_in_finite_out(theta, scale, r, fs, project, seed):
    """Any valid model and reference: finite setpoints, or the reference is refused."""
    net = Approximator(3, (4,), "tanh", input_scale=[scale] * 3, generator=torch.Generator().manual_seed(seed))
    model = FeedforwardFilter(basis="r,dr,d2r", sample_rate=fs, theta=theta, network=net, cost="p")
    try:
        out = model(np.array(r), project_network_output=project)
    except SignalError:
        return
    assert np.all(np.isfinite(out.f))


# ---------------------------------------------------------------------- files

def test_a_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "m.safetensors"
    save_model(_model(), p)
    before = p.read_bytes()

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(ModelFileError, match="m.safetensors: cannot write"):
        save_model(_model("ls"), p)
    assert p.read_bytes() == before and [x.name for x in tmp_path.iterdir()] == ["m.safetensors"]


def test_stale_temporaries_of_dead_processes_are_removed_on_the_next_write(tmp_path):
    p = tmp_path / "m.bin"
    dead = tmp_path / ".m.bin.tmp999999999"  # no such process
    dead.write_bytes(b"half a model")
    atomic_write(p, lambda fh: fh.write(b"new"), binary=True, error=PGNNError)
    assert p.read_bytes() == b"new" and not dead.exists()


def test_an_output_never_replaces_an_input_or_a_file_of_another_kind(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model, recording, empty = tmp_path / "m.safetensors", tmp_path / "rec.csv", tmp_path / "new.safetensors"
    save_model(_model(), model)
    recording.write_text("t,r,f\n0,0,0\n")
    empty.touch()
    (tmp_path / "link.csv").symlink_to(recording)
    assert is_model_file(model) and not is_model_file(recording) and not is_model_file(empty)

    def refused(path, needle, **kw):
        with pytest.raises(ModelFileError) as exc:
            check_output(path, what="model file", error=ModelFileError, **{"replaceable": is_model_file, **kw})
        assert str(exc.value) == needle

    # The same file through a link, and by another spelling, is still the input; whatever may be replaced.
    for out, named in ((tmp_path / "link.csv", recording), (Path("rec.csv"), tmp_path / "rec.csv"),
                       (tmp_path / "sub" / ".." / "rec.csv", "rec.csv")):
        (tmp_path / "sub").mkdir(exist_ok=True)
        refused(out, f"{out}: is also an input of this command ({named}), and writing would destroy it: write the "
                     "model file to another path", inputs=[named], replaceable=True)
    refused(recording, f"{recording}: exists and is not a model file, so writing would destroy it: write to another "
                       "path or remove the file first")
    refused(recording, f"{recording}: exists, so writing would destroy it: write to another path, remove the file "
                       "first, or pass --force", replaceable=False, hint="pass --force")
    refused(tmp_path, f"{tmp_path}: is a directory; give the path of the model file to write")
    refused(tmp_path / "no" / "m", f"{tmp_path / 'no' / 'm'}: directory {tmp_path / 'no'} does not exist")
    refused(recording / "m", f"{recording / 'm'}: {recording} is not a directory")
    # A model over a model, anything over an empty file or where a caller allows it, and a new path.
    for path, replaceable in ((model, is_model_file), (empty, False), (recording, True), (tmp_path / "n", False)):
        assert check_output(path, what="model file", replaceable=replaceable, inputs=[tmp_path / "other"]) == path
    assert recording.read_text() == "t,r,f\n0,0,0\n"
    (tmp_path / "gone").symlink_to(tmp_path / "missing.safetensors")
    with pytest.raises(ModelFileError, match=r"gone: a symbolic link to no file \(its target is missing\)$"):
        load_model(tmp_path / "gone")


def test_a_write_goes_through_a_link_and_into_a_fifo_never_replacing_either(tmp_path):
    """``--out /dev/null`` or ``/dev/stdout`` must not put a regular file in the device's place (as root it could)."""
    model, link = tmp_path / "v3.safetensors", tmp_path / "current.safetensors"
    save_model(_model(), model)
    link.symlink_to(model.name)
    save_model(_model("ls"), link)
    assert link.is_symlink() and os.readlink(link) == model.name and load_model(model).cost == "ls"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["current.safetensors", "v3.safetensors"]

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    atomic_write(fifo, lambda fh: fh.write(b"through the pipe"), binary=True, error=PGNNError)
    reader.join(10)
    assert got == [b"through the pipe"] and fifo.is_fifo()
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    with pytest.raises(PGNNError, match="loop: cannot examine it"):
        atomic_write(tmp_path / "loop", lambda fh: fh.write(b"x"), binary=True, error=PGNNError)


def _refused_within(seconds, read):
    """What ``read()`` raised, from a daemon thread: a read that blocks (a FIFO) fails the test, not the suite."""
    raised = []

    def run():
        try:
            read()
        except Exception as exc:  # any type: the test says which it must be
            raised.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "the read blocked"
    return raised[0] if raised else None


def test_a_fifo_or_a_device_as_an_input_is_refused_at_once(tmp_path, small_dataset):
    """Opening a FIFO waits for a writer: trainer_node's training would hang on a dataset_path that is one."""
    from pgnn_ffw_ros.core.data import read_reference_csv

    fifo = tmp_path / "data.csv"
    os.mkfifo(fifo)
    for read in (lambda: read_dataset(fifo), lambda: read_reference_csv(fifo), lambda: read_dataset("/dev/zero")):
        exc = _refused_within(10, read)
        assert isinstance(exc, DatasetError) and str(exc).endswith(
            ": not a regular file (a FIFO, a device or a socket), so not a CSV file"), exc
    bag = tmp_path / "bag"
    write_dataset(small_dataset, bag, format="mcap")
    (bag / "metadata.yaml").unlink()
    os.mkfifo(bag / "metadata.yaml")
    exc = _refused_within(10, lambda: read_dataset(bag))
    assert isinstance(exc, DatasetError) and "metadata.yaml is not a regular file" in str(exc), exc
    # A binary file's first "line" can be a megabyte: the refusal quotes its start only.
    (tmp_path / "long.csv").write_text("x" * 100_000 + "\n")
    with pytest.raises(DatasetError, match=r"the header is \['x{290,}… \(name the file's own columns") as long:
        read_dataset(tmp_path / "long.csv")
    assert len(str(long.value)) < 600


def test_read_only_inputs_are_enough(tmp_path, small_dataset):
    """Datasets and models are opened read-only: read-only files in a read-only directory work."""
    d = tmp_path / "ro"
    d.mkdir()
    write_dataset(small_dataset, d / "d.csv")
    save_model(_model(), d / "m.safetensors")
    for f in d.iterdir():
        f.chmod(0o444)
    d.chmod(0o555)
    try:
        assert len(read_dataset(d / "d.csv")) == 3 and load_model(d / "m.safetensors").cost == "p"
    finally:
        d.chmod(0o755)


def test_a_results_directory_is_claimed_only_where_its_files_are_its_own(tmp_path):
    """The rule of reproduce, emps and the demo: their fixed names are replaced only in pgnn-ffw's directory."""
    names = ("report.md", "figure.png")
    users = tmp_path / "notes"
    users.mkdir()
    (users / "figure.png").write_text("a user's figure")
    (users / "other.txt").write_text("untouched")
    with pytest.raises(PGNNError, match=r"figure.png: exists, and .*notes is not a directory of pgnn-ffw's results "
                                        r"\(it has no \.pgnn-ffw\), so the report would replace it"):
        results_directory(users, replaces=names, what="the report")
    assert not (users / RESULTS_MARKER).exists()
    # An earlier run's directory from before the marker is recognised by its report, then marked.
    (users / "report.json").write_text('{"results": 1}')
    with pytest.raises(PGNNError, match="figure.png: exists"):  # a JSON file, but not the report
        results_directory(users, replaces=names, what="the report", report=("report.json", ("results", "runs")))
    (users / "report.json").write_text('{"results": 1, "runs": []}')
    assert results_directory(users, replaces=names, what="the report",
                             report=("report.json", ("results", "runs"))) == users
    assert (users / RESULTS_MARKER).is_file()
    assert results_directory(users, replaces=names, what="the report") == users  # marked: claimed again
    # A dangling link of one of the names counts as a file there.
    links = tmp_path / "links"
    links.mkdir()
    (links / "report.md").symlink_to(tmp_path / "nowhere")
    with pytest.raises(PGNNError, match="report.md: exists"):
        results_directory(links, replaces=names, what="the report")
    # A new directory, or one without any of the names, is made and marked.
    new = tmp_path / "new" / "results"
    assert results_directory(new, replaces=names, what="the report") == new and (new / RESULTS_MARKER).is_file()
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("kept")
    assert results_directory(other, replaces=names, what="the report") == other
    assert (other / RESULTS_MARKER).is_file() and (other / "notes.txt").read_text() == "kept"
    (tmp_path / "file").write_text("x")
    with pytest.raises(PGNNError, match="is not a directory"):
        results_directory(tmp_path / "file", replaces=names, what="the report")
