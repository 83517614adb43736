"""Model files: one safetensors file holds everything needed to run a filter.

The tensors are ``theta`` and the network's ``network.*`` weights and input
normalisation.  The safetensors header's metadata holds one JSON document
under the key ``pgnn_ffw``: format version, package version, basis, ``f_s``,
cost, ``λ``, network architecture, dataset fingerprint, training options and
statistics.

* Loading never executes code from the file (safetensors holds only arrays
  and strings; no pickle).
* Writes are atomic: a temporary file in the same directory, ``fsync``, then
  ``os.replace``, so a reader never sees half a model.
* Loading checks the format version and every shape, and says what does not
  match.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from .._version import __version__
from .errors import ModelFileError, PGNNError
from .model import Approximator, FeedforwardFilter
from .signals import Basis, BASIS_NAMES

__all__ = ["save_model", "load_model", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_META_KEY = "pgnn_ffw"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def save_model(model: FeedforwardFilter, path: "str | os.PathLike") -> Path:
    """Write ``model`` to ``path`` atomically and return the path."""
    from safetensors.numpy import save

    path = Path(path)
    tensors = {"theta": np.ascontiguousarray(model.theta, dtype=np.float64)}
    network = None
    if model.network is not None:
        for k, v in model.network.state_dict().items():
            tensors[f"network.{k}"] = np.ascontiguousarray(v.detach().cpu().numpy(), dtype=np.float64)
        network = {"n_inputs": model.network.n_inputs, "hidden": list(model.network.hidden),
                   "activation": model.network.activation}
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
    blob = save(tensors, metadata={_META_KEY: json.dumps(header)})
    if not path.parent.exists():
        raise ModelFileError(f"{path}: directory {path.parent} does not exist")
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot write ({exc.strerror})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _major(version: str) -> int:
    try:
        return int(str(version).split(".")[0])
    except ValueError:
        return -1


def load_model(path: "str | os.PathLike") -> FeedforwardFilter:
    """Read a model file written by :func:`save_model`, checking version and shapes.

    Raises
    ------
    ModelFileError
        If the file is missing, not a safetensors file, from an unknown format
        version or another major package version, or any shape does not match.
    """
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        with safe_open(str(path), framework="numpy") as fh:
            meta = fh.metadata() or {}
            tensors = {k: fh.get_tensor(k) for k in fh.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelFileError(f"{path}: not a readable safetensors model file ({exc})") from None
    if _META_KEY not in meta:
        raise ModelFileError(f"{path}: a safetensors file, but not a pgnn_ffw_ros model (no {_META_KEY!r} metadata)")
    try:
        header = json.loads(meta[_META_KEY])
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: the model header is not valid JSON ({exc})") from None
    fmt = header.get("format_version")
    if fmt != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format version {fmt!r}, but this package (pgnn_ffw_ros {__version__}) reads version {FORMAT_VERSION}"
        )
    written_by = header.get("package_version", "?")
    if _major(written_by) != _major(__version__):
        raise ModelFileError(
            f"{path}: written by pgnn_ffw_ros {written_by}, which is not compatible with {__version__} "
            "(different major version); retrain or convert the model"
        )
    try:
        basis = Basis.parse(header["basis"])
    except (KeyError, PGNNError) as exc:
        raise ModelFileError(f"{path}: bad basis in the header ({exc}); known names are {list(BASIS_NAMES)}") from None
    theta = tensors.get("theta")
    if theta is None or theta.shape != (basis.size,):
        raise ModelFileError(
            f"{path}: theta has shape {None if theta is None else theta.shape}, "
            f"but the basis {list(basis.names)} needs ({basis.size},)"
        )
    network = None
    arch = header.get("network")
    if arch is not None:
        try:
            network = Approximator(arch["n_inputs"], arch["hidden"], arch["activation"])
        except (KeyError, TypeError, PGNNError) as exc:
            raise ModelFileError(f"{path}: bad network architecture {arch!r} ({exc})") from None
        if network.n_inputs != len(basis.network_inputs):
            raise ModelFileError(
                f"{path}: the network takes {network.n_inputs} inputs, but the basis {list(basis.names)} "
                f"gives {len(basis.network_inputs)} ({list(basis.network_inputs)})"
            )
        expected = network.state_dict()
        found = {k[len("network."):]: v for k, v in tensors.items() if k.startswith("network.")}
        missing = sorted(set(expected) - set(found))
        extra = sorted(set(found) - set(expected))
        if missing or extra:
            raise ModelFileError(f"{path}: network tensors do not match the architecture: missing {missing}, unexpected {extra}")
        for k, v in expected.items():
            if tuple(found[k].shape) != tuple(v.shape):
                raise ModelFileError(
                    f"{path}: tensor network.{k} has shape {tuple(found[k].shape)}, the architecture needs {tuple(v.shape)}"
                )
        network.load_state_dict({k: torch.from_numpy(np.array(found[k], dtype=np.float64)) for k in expected})
        network.requires_grad_(False)
    try:
        return FeedforwardFilter(basis=basis, sample_rate=header["sample_rate"], theta=theta,
                                 network=network, cost=header["cost"], lam=float(header.get("lam", 0.0)),
                                 metadata=dict(header.get("metadata") or {}, package_version=written_by))
    except (KeyError, PGNNError) as exc:
        raise ModelFileError(f"{path}: inconsistent model header ({exc})") from None
