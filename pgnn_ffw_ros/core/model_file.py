# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Model files: one safetensors file holds everything needed to run a filter.

The tensors are ``theta`` and the network's ``network.*`` weights and input
normalisation, all float64.  The safetensors header's metadata holds one JSON
document under the key ``pgnn_ffw``: format version, package version, basis,
``f_s``, cost, ``λ``, network architecture, inputs and the training data's range
of each input (optional: files written before it have none), and the training's
metadata (dataset fingerprint, options, statistics, projection recommendation).

Loading trusts nothing in the file:

* it is read into memory first, up to :data:`MAX_MODEL_BYTES`, and parsed from
  those bytes (a file rewritten during the load gives a parse error, never a
  fault in a memory map);
* nothing is executed (safetensors holds only arrays and strings; no pickle);
* the header is checked against a schema, with types and bounds, and every
  tensor's dtype and shape against the architecture, *before* anything is
  allocated; every value must be finite and the input scale positive.

Every failure is a :class:`~pgnn_ffw_ros.core.errors.ModelFileError` that names
the file and the field.  Writes are atomic (:func:`~pgnn_ffw_ros.core.files.atomic_write`).
"""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path

import numpy as np
import torch

from .._version import __version__
from .checks import as_float
from .costs import COST_NAMES
from .errors import ModelFileError, PGNNError, TrainingConfigError
from .files import atomic_write, read_bytes_limited
from .options import AUTO, spec_named
from .region import check_output_range
from .training_options import TrainingOptions
from .model import ACTIVATIONS, MAX_HIDDEN_LAYERS, MAX_LAYER_WIDTH, Approximator, FeedforwardFilter
from .signals import BASIS_NAMES, DERIVATIVE_NAMES, Basis

__all__ = ["save_model", "load_model", "is_model_file", "FORMAT_VERSION", "MAX_MODEL_BYTES"]

FORMAT_VERSION = 1
#: A filter of the largest allowed architecture is far smaller; anything bigger is not a model.
MAX_MODEL_BYTES = 64 * 1024 * 1024
_META_KEY = "pgnn_ffw"
_DTYPES = {"F64": np.dtype("<f8"), "F32": np.dtype("<f4")}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None  # JSON has no NaN
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def save_model(model: FeedforwardFilter, path: "str | os.PathLike") -> Path:
    """Write ``model`` to ``path`` atomically and return the path."""
    from safetensors.numpy import save

    tensors = {"theta": np.ascontiguousarray(model.theta, dtype=np.float64)}
    network = None
    if model.network is not None:
        for k, v in model.network.state_dict().items():
            tensors[f"network.{k}"] = np.ascontiguousarray(v.detach().cpu().numpy(), dtype=np.float64)
        network = {"n_inputs": model.network.n_inputs, "hidden": list(model.network.hidden),
                   "activation": model.network.activation, "inputs": list(model.network.input_names)}
        if model.network.input_range is not None:
            network["input_range"] = {name: [float(lo), float(hi)]
                                      for name, (lo, hi) in zip(model.network.input_names, model.network.input_range)}
        if model.network.output_range is not None:
            network["output_range"] = [float(v) for v in model.network.output_range]
    header = {
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "basis": list(model.basis.names),
        "sample_rate": model.sample_rate,
        "cost": model.cost,
        "lam": model.lam,
        "network": network,
        "metadata": _jsonable(model.metadata),
    }
    blob = save(tensors, metadata={_META_KEY: json.dumps(header, allow_nan=False)})
    return atomic_write(path, lambda fh: fh.write(blob), binary=True, error=ModelFileError)


# ------------------------------------------------------------------ schema

def _finite(value) -> float | None:
    """A JSON number as a finite float, else ``None`` (also for an integer too large for a float, and a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):  # JSON's types: text is not a number here
        return None
    try:
        return as_float(value, "value", error=ModelFileError)
    except ModelFileError:
        return None


class _Field:
    """Reads one header field with its type and bounds, naming it on failure."""

    def __init__(self, path: Path, header: dict, prefix: str = ""):
        self.path, self.header, self.prefix = path, header, prefix

    def fail(self, name: str, message: str) -> ModelFileError:
        return ModelFileError(f"{self.path}: header field {self.prefix}{name} {message}")

    def get(self, name: str, kind, *, optional: bool = False):
        if name not in self.header:
            if optional:
                return None
            raise self.fail(name, "is missing")
        value = self.header[name]
        ok = isinstance(value, kind) and not (kind in (int, float, (int, float)) and isinstance(value, bool))
        if not ok:
            raise self.fail(name, f"has the wrong type ({type(value).__name__}: {str(value)[:60]!r})")
        return value

    def number(self, name: str, *, low: float, low_open: bool = False) -> float:
        raw = self.get(name, (int, float))
        value = _finite(raw)
        if value is None or value < low or (low_open and value == low):
            raise self.fail(name, f"must be finite and {'>' if low_open else '>='} {low:g}, got {str(raw)[:40]}")
        return value

    def names(self, name: str, allowed, *, min_items: int = 1, max_items: int) -> list[str]:
        value = self.get(name, list)
        if not min_items <= len(value) <= max_items or not all(isinstance(v, str) and v in allowed for v in value):
            raise self.fail(name, f"must list {min_items} to {max_items} of {list(allowed)}, got {str(value)[:80]}")
        if len(set(value)) != len(value):
            raise self.fail(name, f"repeats a name: {value}")
        return value


def _parse_network(fields: _Field, basis: Basis) -> dict | None:
    arch = fields.get("network", (dict, type(None)))
    if arch is None:
        return None
    sub = _Field(fields.path, arch, "network.")
    n_inputs = sub.get("n_inputs", int)
    if not 1 <= n_inputs <= len(DERIVATIVE_NAMES):
        raise sub.fail("n_inputs", f"must be 1 to {len(DERIVATIVE_NAMES)}, got {n_inputs}")
    hidden = sub.get("hidden", list)
    if not 1 <= len(hidden) <= MAX_HIDDEN_LAYERS or not all(
            isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_LAYER_WIDTH for h in hidden):
        raise sub.fail("hidden", f"must list 1 to {MAX_HIDDEN_LAYERS} widths of 1 to {MAX_LAYER_WIDTH}, "
                                 f"got {str(hidden)[:80]}")
    activation = sub.get("activation", str)
    if activation not in ACTIVATIONS:
        raise sub.fail("activation", f"must be one of {list(ACTIVATIONS)}, got {activation[:40]!r}")
    inputs = sub.names("inputs", DERIVATIVE_NAMES, max_items=len(DERIVATIVE_NAMES)) if "inputs" in arch \
        else list(basis.network_inputs)
    if len(inputs) != n_inputs:
        raise sub.fail("inputs", f"names {len(inputs)} signals but n_inputs is {n_inputs}")
    return {"n_inputs": n_inputs, "hidden": [int(h) for h in hidden], "activation": activation, "inputs": inputs,
            "input_range": _parse_input_range(sub, inputs), "output_range": _parse_output_range(sub)}


def _interval(sub: _Field, name: str, pair) -> list[float]:
    """``pair`` as ``[lo, hi]``: two JSON numbers, finite, ``lo <= hi``, else the field's ModelFileError."""
    values = [_finite(v) for v in pair] if isinstance(pair, list) and len(pair) == 2 else [None]
    ok = None not in values  # JSON's own types first: a bool, text or an integer beyond a float
    if ok:
        try:
            check_output_range(values)  # then the interval's rule, which the network applies too
        except TrainingConfigError:
            ok = False
    if not ok:
        raise sub.fail(name, f"must be [lo, hi], finite, lo <= hi, got {str(pair)[:60]}")
    return values


def _parse_output_range(sub: _Field) -> list[float] | None:
    """``network.output_range``, ``[lo, hi]`` of the network's output on its training data; optional."""
    pair = sub.get("output_range", list, optional=True)
    return None if pair is None else _interval(sub, "output_range", pair)


def _parse_input_range(sub: _Field, inputs: list[str]) -> list[list[float]] | None:
    """``network.input_range``, ``{signal: [lo, hi]}`` for every input; optional (older files have none)."""
    box = sub.get("input_range", dict, optional=True)
    if box is None:
        return None
    if sorted(box) != sorted(inputs):
        raise sub.fail("input_range", f"must name the inputs {inputs}, got {sorted(box)[:8]}")
    return [_interval(sub, f"input_range.{name}", box[name]) for name in inputs]


def _parse_conditioning(fields: _Field, metadata: dict) -> dict:
    """``metadata`` with ``dataset.preprocessing``'s ``lowpass_hz`` and ``decimate`` checked as the options are.

    ``evaluate`` applies them to the data it judges the model on, so a file
    cannot hand the low-pass a cut-off that is text or an integer beyond a float.
    """
    dataset = metadata.get("dataset")
    if dataset is None:
        return metadata
    if not isinstance(dataset, dict):
        raise fields.fail("metadata.dataset", f"must be an object, got {type(dataset).__name__}")
    record = dataset.get("preprocessing")
    if record is None:
        return metadata
    if not isinstance(record, dict):
        raise fields.fail("metadata.dataset.preprocessing", f"must be an object, got {type(record).__name__}")
    checked = dict(record)
    for name in ("lowpass_hz", "decimate"):
        if record.get(name) is None:
            continue
        try:
            value = spec_named(TrainingOptions, name).validate(record[name], ModelFileError)
        except ModelFileError as exc:
            raise fields.fail(f"metadata.dataset.preprocessing.{name}",
                              f"is not one the training records: {str(exc)[:160]}") from None
        if value == AUTO:
            raise fields.fail(f"metadata.dataset.preprocessing.{name}", "must be the value used, not 'auto'")
        checked[name] = value
    return {**metadata, "dataset": {**dataset, "preprocessing": checked}}


def _parse_header(path: Path, header) -> dict:
    if not isinstance(header, dict):
        raise ModelFileError(f"{path}: the model header is a JSON {type(header).__name__}, expected an object")
    fields = _Field(path, header)
    fmt = header.get("format_version")
    if fmt != FORMAT_VERSION or isinstance(fmt, bool):
        raise ModelFileError(f"{path}: model format version {repr(fmt)[:20]}, but this package "
                             f"(pgnn_ffw_ros {__version__}) reads version {FORMAT_VERSION}")
    written_by = fields.get("package_version", str)
    if _major(written_by) != _major(__version__):
        raise ModelFileError(f"{path}: written by pgnn_ffw_ros {written_by[:20]}, which is not compatible with "
                             f"{__version__} (different major version); retrain or convert the model")
    basis = Basis(tuple(fields.names("basis", BASIS_NAMES, max_items=len(BASIS_NAMES))))
    cost = fields.get("cost", str)
    if cost not in COST_NAMES:
        raise fields.fail("cost", f"must be one of {list(COST_NAMES)}, got {cost[:40]!r}")
    metadata = _parse_conditioning(fields, fields.get("metadata", dict, optional=True) or {})
    projection = metadata.get("projection")
    if projection is not None and not (isinstance(projection, dict) and isinstance(projection.get("project"), bool)):
        raise fields.fail("metadata.projection", "must be an object with a boolean 'project'")
    return {"package_version": written_by, "basis": basis, "cost": cost,
            "sample_rate": fields.number("sample_rate", low=0.0, low_open=True),
            "lam": fields.number("lam", low=0.0) if "lam" in header else 0.0,
            "network": _parse_network(fields, basis), "metadata": metadata}


def _major(version: str) -> int:
    try:
        return int(str(version).split(".")[0])
    except ValueError:
        return -1


# ----------------------------------------------------------------- tensors

def _split(path: Path, data: bytes) -> tuple[dict, dict]:
    """The safetensors header (tensor entries) and the parsed ``pgnn_ffw`` document, from the raw bytes."""
    if len(data) < 8:
        raise ModelFileError(f"{path}: not a readable safetensors model file (only {len(data)} bytes)")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8 or n > 10_000_000:
        raise ModelFileError(f"{path}: not a readable safetensors model file (header length {n} for a "
                             f"{len(data)}-byte file)")
    try:
        entries = json.loads(data[8:8 + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: not a readable safetensors model file ({type(exc).__name__})") from None
    if not isinstance(entries, dict):
        raise ModelFileError(f"{path}: not a readable safetensors model file (the header is not an object)")
    meta = entries.pop("__metadata__", None) or {}
    if not isinstance(meta, dict) or _META_KEY not in meta:
        raise ModelFileError(f"{path}: a safetensors file, but not a pgnn_ffw_ros model (no {_META_KEY!r} metadata)")
    if not isinstance(meta[_META_KEY], str):
        raise ModelFileError(f"{path}: the model header is not a JSON string")
    try:
        header = json.loads(meta[_META_KEY])
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: the model header is not valid JSON ({exc})") from None
    return entries, header


def _expected_shapes(parsed: dict) -> dict[str, tuple[int, ...]]:
    shapes = {"theta": (parsed["basis"].size,)}
    arch = parsed["network"]
    if arch is not None:
        width = arch["n_inputs"]
        shapes["network.input_mean"] = shapes["network.input_scale"] = (width,)
        for i, h in enumerate(arch["hidden"]):
            shapes[f"network.layers.{2 * i}.weight"] = (h, width)
            shapes[f"network.layers.{2 * i}.bias"] = (h,)
            width = h
        shapes[f"network.layers.{2 * len(arch['hidden'])}.weight"] = (1, width)
    return shapes


def _check_entries(path: Path, entries: dict, expected: dict[str, tuple[int, ...]]) -> None:
    missing, extra = sorted(set(expected) - set(entries)), sorted(set(entries) - set(expected))
    if "theta" in missing:
        raise ModelFileError(f"{path}: theta is missing from the tensors")
    if missing or extra:
        raise ModelFileError(f"{path}: network tensors do not match the architecture: missing {missing[:6]}, "
                             f"unexpected {extra[:6]}")
    for name, shape in expected.items():
        entry = entries[name]
        if not isinstance(entry, dict):
            raise ModelFileError(f"{path}: tensor {name} has a malformed header entry")
        if entry.get("dtype") not in _DTYPES:
            raise ModelFileError(f"{path}: tensor {name} has dtype {str(entry.get('dtype'))[:10]}; model tensors are "
                                 "F64 (float64) or F32 (float32, read without loss)")
        found = entry.get("shape")
        if not isinstance(found, list) or tuple(found) != shape:
            what = "theta" if name == "theta" else f"tensor {name}"
            need = "the basis needs" if name == "theta" else "the architecture needs"
            raise ModelFileError(f"{path}: {what} has shape {tuple(found) if isinstance(found, list) else found}, "
                                 f"{need} {shape}")


def _tensors(path: Path, data: bytes, expected: dict) -> dict[str, np.ndarray]:
    from safetensors import SafetensorError
    from safetensors.numpy import load

    try:
        raw = load(data)
    except (SafetensorError, ValueError, TypeError) as exc:
        raise ModelFileError(f"{path}: not a readable safetensors model file ({exc})") from None
    out = {}
    for name in expected:
        arr = np.asarray(raw[name], dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ModelFileError(f"{path}: tensor {name} holds {float(arr.flat[bad[0]])!r}; every value must be finite")
        out[name] = arr
    scale = out.get("network.input_scale")
    if scale is not None and np.any(scale <= 0):
        raise ModelFileError(f"{path}: tensor network.input_scale has a value <= 0 ({float(scale.min())!r}); the input "
                             "normalisation divides by it")
    return out


def is_model_file(path: "str | os.PathLike") -> bool:
    """Whether ``path`` is a safetensors file with this package's model header (readable or not by this version).

    What an output may replace (:func:`~pgnn_ffw_ros.core.files.check_output`):
    a model over a model, never a recording or another file given by mistake.
    """
    try:
        _split(Path(path), read_bytes_limited(path, limit=MAX_MODEL_BYTES, what="model file", error=ModelFileError))
    except ModelFileError:
        return False
    return True


def load_model(path: "str | os.PathLike") -> FeedforwardFilter:
    """Read and check a model file written by :func:`save_model` (see the module docstring).

    Raises
    ------
    ModelFileError
        For anything that makes the file unusable, naming the field or tensor.
    """
    path = Path(path)
    data = read_bytes_limited(path, limit=MAX_MODEL_BYTES, what="model file", error=ModelFileError)
    entries, header = _split(path, data)
    parsed = _parse_header(path, header)
    expected = _expected_shapes(parsed)
    _check_entries(path, entries, expected)
    tensors = _tensors(path, data, expected)
    network = None
    arch = parsed["network"]
    if arch is not None:
        # The weights come from the file: a generator of its own, so no draw from the global state.
        network = Approximator(arch["n_inputs"], arch["hidden"], arch["activation"], input_names=arch["inputs"],
                               input_range=arch["input_range"], output_range=arch["output_range"],
                               generator=torch.Generator())
        network.load_state_dict({k[len("network."):]: torch.from_numpy(v) for k, v in tensors.items()
                                 if k.startswith("network.")})
        network.requires_grad_(False)
    try:
        return FeedforwardFilter(basis=parsed["basis"], sample_rate=parsed["sample_rate"], theta=tensors["theta"],
                                 network=network, cost=parsed["cost"], lam=parsed["lam"],
                                 metadata=dict(parsed["metadata"], package_version=parsed["package_version"]))
    except PGNNError as exc:
        raise ModelFileError(f"{path}: inconsistent model header ({exc})") from None
