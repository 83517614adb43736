# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Model files: round trip, atomic writes, no code execution, and clear mismatch errors."""

import json
import os
import threading

import numpy as np
import pytest
import torch
from safetensors.numpy import save

from pgnn_ffw_ros.core.errors import ModelFileError
from pgnn_ffw_ros.core.model import Approximator, FeedforwardFilter
from pgnn_ffw_ros.core.model_file import MAX_MODEL_BYTES, load_model, save_model
from pgnn_ffw_ros.core.references import MoveBounds


def _model(cost="p"):
    torch.manual_seed(0)
    net = Approximator(3, (5, 5), "tanh", input_mean=[0.1, 0.2, 0.3], input_scale=[1.0, 2.0, 3.0])
    return FeedforwardFilter(basis="r,dr,d2r", sample_rate=1000.0, theta=[0.0, 1.1, 5.0], network=net, cost=cost,
                             lam=0.01, metadata={"training": {"final_loss": 1e-5}, "dataset": {"fingerprint": "abc"}})


def test_round_trip_gives_identical_output(tmp_path):
    m = _model()
    save_model(m, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    r = np.sin(np.linspace(0, 4, 300))
    a, b = m(r), back(r)
    np.testing.assert_array_equal(a.f, b.f)
    assert back.cost == "p" and back.lam == 0.01 and back.basis.names == ("r", "dr", "d2r")
    assert back.metadata["dataset"]["fingerprint"] == "abc"
    assert back.metadata["package_version"]


def test_pickle_is_not_a_model(tmp_path):
    p = tmp_path / "evil.safetensors"
    p.write_bytes(b"\x80\x04\x95" + b"cos\nsystem\n" * 10)
    with pytest.raises(ModelFileError, match="not a readable safetensors"):
        load_model(p)


def _rewrite(tmp_path, mutate_header=None, mutate_tensors=None):
    src = tmp_path / "m.safetensors"
    save_model(_model(), src)
    from safetensors import safe_open

    with safe_open(str(src), framework="numpy") as fh:
        header = json.loads(fh.metadata()["pgnn_ffw"])
        tensors = {k: fh.get_tensor(k) for k in fh.keys()}
    if mutate_header:
        mutate_header(header)
    if mutate_tensors:
        mutate_tensors(tensors)
    out = tmp_path / "bad.safetensors"
    out.write_bytes(save(tensors, metadata={"pgnn_ffw": json.dumps(header)}))
    return out


def test_version_and_shape_mismatches_are_explained(tmp_path):
    with pytest.raises(ModelFileError, match="format version 99"):
        load_model(_rewrite(tmp_path, lambda h: h.update(format_version=99)))
    with pytest.raises(ModelFileError, match="written by pgnn_ffw_ros 7.0.0"):
        load_model(_rewrite(tmp_path, lambda h: h.update(package_version="7.0.0")))
    with pytest.raises(ModelFileError, match=r"theta has shape \(2,\)"):
        load_model(_rewrite(tmp_path, mutate_tensors=lambda t: t.update(theta=np.zeros(2))))
    with pytest.raises(ModelFileError, match=r"network.layers.0.weight has shape \(4, 3\)"):
        load_model(_rewrite(tmp_path, mutate_tensors=lambda t: t.update({"network.layers.0.weight": np.zeros((4, 3))})))
    with pytest.raises(ModelFileError, match="missing"):
        load_model(_rewrite(tmp_path, mutate_tensors=lambda t: t.pop("network.layers.2.weight")))
    with pytest.raises(ModelFileError, match="header field basis"):
        load_model(_rewrite(tmp_path, lambda h: h.update(basis=["r", "warp"])))
    with pytest.raises(ModelFileError, match="not a pgnn_ffw_ros model"):
        p = tmp_path / "plain.safetensors"
        p.write_bytes(save({"x": np.zeros(2)}))
        load_model(p)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "missing.safetensors")


def test_a_path_that_is_not_a_regular_file_is_refused_at_once(tmp_path):
    """A FIFO used to block the load until some writer opened it: a node on it hung, serving nothing."""
    os.mkfifo(tmp_path / "fifo.safetensors")
    done = []
    loader = threading.Thread(target=lambda: done.append(_error_of(lambda: load_model(tmp_path / "fifo.safetensors"))),
                              daemon=True)
    loader.start()
    loader.join(timeout=10.0)
    if not done:  # unblock the reader so that the test process can end
        with open(tmp_path / "fifo.safetensors", "wb"):
            pass
        loader.join(timeout=10.0)
    assert done and "not a regular file" in done[0], done
    assert "not a regular file" in _error_of(lambda: load_model("/dev/zero"))
    assert "is a directory" in _error_of(lambda: load_model(tmp_path))
    big = tmp_path / "big.safetensors"
    with open(big, "wb") as fh:
        fh.truncate(MAX_MODEL_BYTES + 1)  # sparse: no 64 MiB written
    assert f"larger than the {MAX_MODEL_BYTES}-byte limit" in _error_of(lambda: load_model(big))


def _error_of(call) -> str:
    with pytest.raises(ModelFileError) as caught:
        call()
    return str(caught.value)


def test_the_training_data_s_range_round_trips_exactly_and_a_file_without_it_loads_without_the_check(tmp_path):
    m = _model()
    m.network.input_range = np.array([[0.0, 1.0 / 3.0], [-0.994013, 0.994013], [-2.9235676, 2.9235676]])
    save_model(m, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    np.testing.assert_array_equal(back.network.input_range, m.network.input_range)  # JSON keeps float64 exactly
    assert back.network.output_range is None  # none was recorded
    far = MoveBounds(distance=3.0, velocity=0.6, acceleration=1.5, jerk=15.0, snap=200.0).sample(1000.0)
    (warning,) = back(far).warnings  # r up to 3, beyond the data's 1/3; dr and d2r inside theirs
    assert "r spans 0 … 3 (the data: 0 … 0.333)" in warning and "dr spans" not in warning
    assert warning.endswith("or train with network_inputs dr,d2r where no force depends on position)")
    m.network.input_range = None  # as a file written before the range was recorded
    save_model(m, tmp_path / "old.safetensors")
    data = (tmp_path / "old.safetensors").read_bytes()
    entries = json.loads(data[8:8 + int.from_bytes(data[:8], "little")])
    assert "input_range" not in json.loads(entries["__metadata__"]["pgnn_ffw"])["network"]
    old = load_model(tmp_path / "old.safetensors")
    assert old.network.input_range is None and old(far).warnings == ()
    np.testing.assert_array_equal(old(far).f, back(far).f)


def test_the_network_s_output_range_round_trips_exactly_and_a_file_without_it_is_not_held(tmp_path):
    m = _model()
    far = MoveBounds(distance=3.0, velocity=3.0, acceleration=60.0, jerk=3000.0, snap=2e5).sample(1000.0)
    free = m(far)
    m.network.output_range = (-0.1 / 3.0, 0.02)
    save_model(m, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    assert back.network.output_range == m.network.output_range  # JSON keeps float64 exactly
    held = back(far)
    assert any("held at" in w for w in held.warnings) and not np.array_equal(held.f, free.f)
    lo, hi = m.network.output_range
    np.testing.assert_array_equal(held.f_C, np.clip(free.f_C, lo - (hi - lo), hi + (hi - lo)))  # OUTPUT_MARGIN 1
