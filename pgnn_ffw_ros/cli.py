"""The ``pgnn-ffw`` command line: a thin adapter over :mod:`pgnn_ffw_ros.core`.

Every bad argument or input ends in one line on stderr and a non-zero exit
status (2 for usage, 1 for bad data), never a traceback.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from ._version import __version__
from .core.datasets import DATASET_FORMATS, Dataset, read_dataset, read_reference_csv, write_dataset, write_reference_csv
from .core.errors import PGNNError
from .core.model import ACTIVATIONS, COSTS, FeedforwardFilter
from .core.model_file import load_model, save_model
from .core.signals import DEFAULT_BASIS, Basis
from .core.training import THETA_INITS, TrainingOptions, parse_fixed_theta, train

__all__ = ["main", "build_parser", "evaluate_model", "predict_dataset"]


class UsageError(Exception):
    """A bad command-line argument (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse would print the usage block; one line is enough
        raise UsageError(message)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite and > 0")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite and >= 0")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return v


def _widths(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(w) for w in text.split(",") if w.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None
    if not out or any(w < 1 for w in out):
        raise argparse.ArgumentTypeError(f"{text!r}: widths must be positive integers")
    return out


def add_training_arguments(p: argparse.ArgumentParser) -> None:
    """The training options shared by ``train`` and ``reproduce``."""
    p.add_argument("--basis", default=",".join(DEFAULT_BASIS), help="comma-separated basis (default r,dr,d2r)")
    p.add_argument("--hidden", type=_widths, default=(5, 5), help="hidden layer widths (default 5,5)")
    p.add_argument("--activation", choices=list(ACTIVATIONS), default="tanh")
    p.add_argument("--lowpass-hz", type=_positive_float, default=None, help="zero-phase Butterworth cut-off")
    p.add_argument("--decimate", type=_positive_int, default=1, help="keep every K-th sample")
    p.add_argument("--lbfgs-iterations", type=int, default=TrainingOptions.lbfgs_iterations)
    p.add_argument("--max-iterations", type=int, default=TrainingOptions.max_iterations, help="Adam iteration limit")
    p.add_argument("--tolerance", type=_positive_float, default=TrainingOptions.tolerance,
                   help="Adam stops when the best loss improves by less than this fraction over --window iterations")
    p.add_argument("--window", type=_positive_int, default=TrainingOptions.window)
    p.add_argument("--adam-lr", type=_positive_float, default=TrainingOptions.adam_lr)
    p.add_argument("--theta-init", choices=THETA_INITS, default=TrainingOptions.theta_init,
                   help="start θ at the model-only least squares (default) or at zero")
    p.add_argument("--no-output-layer-solve", dest="output_layer_solve", action="store_false",
                   help="skip the final closed-form solve of θ and the output layer")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pgnn-ffw", description="Physics-guided neural-network feedforward (Kon et al.)")
    parser.add_argument("--version", action="version", version=f"pgnn-ffw {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log training progress")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("dataset", help="write the paper's dataset and two test references")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--format", choices=DATASET_FORMATS, default=None, help="default: from --out's suffix, else csv")
    p.add_argument("--seed", type=int, default=0)

    p = sub.add_parser("train", help="train a feedforward filter")
    p.add_argument("--dataset", required=True, type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--cost", choices=COSTS, default="p")
    p.add_argument("--lam", type=_nonneg_float, default=0.01)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--region", default=None,
                   help="auto | SIGNAL=LO:HI[,...]: penalise the network outside this region (with --cost ls or p)")
    p.add_argument("--outside-weight", type=_nonneg_float, default=TrainingOptions.outside_weight)
    p.add_argument("--outside-samples", type=_positive_int, default=TrainingOptions.outside_samples)
    p.add_argument("--fixed-theta", default="", metavar="T0,T1,...",
                   help="hold θ at these values (one per basis function) and train only the network (--cost ls or p)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_training_arguments(p)

    p = sub.add_parser("predict", help="feedforward for references in a t,r CSV")
    p.add_argument("--model", required=True, type=Path)
    p.add_argument("--reference", required=True, type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--project-network-output", choices=("auto", "true", "false"), default="auto",
                   help="apply Π₂ to the network output: auto = only for a pinf model (default)")

    p = sub.add_parser("evaluate", help="errors of a model on a dataset")
    p.add_argument("--model", required=True, type=Path)
    p.add_argument("--dataset", required=True, type=Path)
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("reproduce", help="the paper's simulation study (Section V)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--seeds", type=_positive_int, default=5, help="seeds for the spread (default 5)")
    p.add_argument("--quick", action="store_true", help="fewer Adam iterations and λ values (a smoke run)")

    p = sub.add_parser("demo", help="the paper's scenario end to end on ROS 2")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--quick", action="store_true", help="fewer Adam iterations (a smoke run)")
    return parser


def _project_flag(text: str) -> bool | None:
    return {"auto": None, "true": True, "false": False}[text]


def _check_rate(model: FeedforwardFilter, sample_rate: float, source: str) -> None:
    if abs(sample_rate - model.sample_rate) > 1e-6 * model.sample_rate:
        raise PGNNError(f"{source} is sampled at {sample_rate:.9g} Hz but the model was trained at {model.sample_rate:.9g} Hz")


def predict_dataset(model: FeedforwardFilter, references: Dataset, *, project_network_output: bool | None = None):
    """Run the filter on every reference; yields ``(trajectory, FeedforwardOutput)``."""
    _check_rate(model, references.sample_rate, references.source)
    for tr in references.trajectories:
        try:
            yield tr, model(tr.r, project_network_output=project_network_output)
        except PGNNError as exc:
            raise PGNNError(f"{references.source}: trajectory {tr.trajectory_id!r}: {exc}") from None


def _errors(f: np.ndarray, f_hat: np.ndarray) -> dict:
    e = f - f_hat
    norm = float(np.linalg.norm(f_hat))
    return {"rms": float(np.sqrt(np.mean(e**2))), "max": float(np.max(np.abs(e))),
            "relative": float(np.linalg.norm(e) / norm) if norm > 0 else float("nan"), "n_samples": int(e.size)}


def evaluate_model(model: FeedforwardFilter, dataset: Dataset) -> dict:
    """RMS, maximum and relative error ``‖f − f̂‖/‖f̂‖`` per trajectory and overall."""
    per, fs, fhs = {}, [], []
    for tr, out in predict_dataset(model, dataset):
        per[tr.trajectory_id] = _errors(out.f, tr.f)
        fs.append(out.f)
        fhs.append(tr.f)
    return {"trajectories": per, "overall": _errors(np.concatenate(fs), np.concatenate(fhs))}


def _cmd_dataset(args) -> int:
    from .scenario import DISSIMILAR, SIMILAR, paper_dataset, reference

    fmt = args.format or {".mcap": "mcap", ".db3": "sqlite3"}.get(args.out.suffix, "csv")
    out = args.out
    if fmt != "csv" and out.suffix in (".mcap", ".db3"):
        out = out.with_suffix("")  # a bag is a directory
    if not out.parent.exists():
        raise PGNNError(f"{out.parent}: directory does not exist")
    ds = paper_dataset(seed=args.seed)
    write_dataset(ds, out, format=fmt)
    stem = out.with_suffix("") if fmt == "csv" else out
    written = [str(out)]
    for name, bounds in (("similar", SIMILAR), ("dissimilar", DISSIMILAR)):
        t, r = reference(bounds, ds.sample_rate)
        path = stem.parent / f"{stem.name}_{name}.csv"
        write_reference_csv(path, t, r)
        written.append(str(path))
    print("\n".join(written))
    return 0


def _options_from_args(args, cost: str | None = None) -> TrainingOptions:
    return TrainingOptions(
        cost=cost or args.cost, lam=args.lam, hidden=args.hidden, activation=args.activation, seed=args.seed,
        lbfgs_iterations=args.lbfgs_iterations, max_iterations=args.max_iterations, tolerance=args.tolerance,
        window=args.window, adam_lr=args.adam_lr, lowpass_hz=args.lowpass_hz, decimate=args.decimate,
        region=args.region, outside_weight=args.outside_weight, outside_samples=args.outside_samples,
        theta_init=args.theta_init, output_layer_solve=args.output_layer_solve,
        fixed_theta=parse_fixed_theta(getattr(args, "fixed_theta", "")),
    )


def _cmd_train(args) -> int:
    basis = Basis.parse(args.basis)
    options = _options_from_args(args)
    ds = read_dataset(args.dataset)
    model = train(ds, basis=basis, options=options)
    save_model(model, args.out)
    st = model.metadata["training"]
    summary = {"theta": model.theta_by_name, "cost": model.cost, "lam": model.lam, "final_loss": st["final_loss"],
               "iterations": st["iterations"], "seconds": st["seconds"], "stop_reason": st["stop_reason"],
               "model": str(args.out), "sample_rate": model.sample_rate, "basis": list(model.basis.names)}
    if "region" in st:
        summary.update(region=st["region"], outside_weight=options.outside_weight)
    if options.fixed_theta is not None:
        summary["fixed_theta"] = list(options.fixed_theta)
    if args.json:
        print(json.dumps(summary))
    else:
        theta = ", ".join(f"{k}={v:.6g}" for k, v in summary["theta"].items())
        print(f"trained {model.cost} in {st['seconds']:.1f} s ({st['iterations']} iterations, {st['stop_reason']}): "
              f"final loss {st['final_loss']:.6g}; theta: {theta}; wrote {args.out}")
    return 0


def _cmd_predict(args) -> int:
    model = load_model(args.model)
    refs = read_reference_csv(args.reference)
    with_id = refs.preprocessing.get("has_trajectory_id", False)
    rows = []
    for tr, out in predict_dataset(model, refs, project_network_output=_project_flag(args.project_network_output)):
        for k in range(len(tr)):
            row = [repr(float(tr.t[k])), repr(float(out.f[k])), repr(float(out.f_M[k])), repr(float(out.f_C[k]))]
            rows.append(([tr.trajectory_id] if with_id else []) + row)
    from .core.datasets import _atomic_text

    def write(fh):
        w = csv.writer(fh)
        w.writerow((["trajectory_id"] if with_id else []) + ["t", "f", "f_M", "f_C"])
        w.writerows(rows)

    _atomic_text(args.out, write)
    return 0


def _cmd_evaluate(args) -> int:
    model = load_model(args.model)
    ds = read_dataset(args.dataset)
    res = evaluate_model(model, ds)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{'trajectory':>12} {'rms':>12} {'max':>12} {'relative':>10}")
        for tid, e in list(res["trajectories"].items()) + [("overall", res["overall"])]:
            print(f"{tid:>12} {e['rms']:12.6g} {e['max']:12.6g} {e['relative']:10.4g}")
    return 0


def _cmd_reproduce(args) -> int:
    from .study import run_study

    report = run_study(args.out, seeds=args.seeds, quick=args.quick)
    print(report)
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(args.out, quick=args.quick)


_COMMANDS = {"dataset": _cmd_dataset, "train": _cmd_train, "predict": _cmd_predict, "evaluate": _cmd_evaluate,
             "reproduce": _cmd_reproduce, "demo": _cmd_demo}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pgnn-ffw``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"pgnn-ffw: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    try:
        return _COMMANDS[args.command](args)
    except PGNNError as exc:
        print(f"pgnn-ffw: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"pgnn-ffw: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pgnn-ffw: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
