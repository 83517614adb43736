# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The ``pgnn-ffw`` command line: a thin adapter over :mod:`pgnn_ffw_ros.core`.

The training and dataset options are generated from their dataclasses
(:mod:`~pgnn_ffw_ros.core.options`), so the command line, ``trainer_node`` and
``config/pipeline.yaml`` offer the same options with the same defaults.
Every bad argument or input ends in one line on stderr and the exit status of
the error contract (:mod:`~pgnn_ffw_ros.core.errors`): 2 for usage, 1 for bad
data, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from ._version import __version__
from .allocator import reuse_freed_memory
from .core.data import DATASET_FORMATS, STORAGES, DatasetOptions, read_dataset, read_reference_csv, recover_bag, \
    recovered_path, write_dataset, write_reference_csv
from .core.errors import BROKEN_PIPE_STATUS, INTERNAL_ERROR_STATUS, INTERRUPTED_STATUS, USAGE_ERROR_STATUS, \
    OptionError, PGNNError, failure_status, failure_text
from .core.evaluation import evaluate_model, predict_dataset, training_conditioning
from .core.data.csv_format import csv_writer
from .core.files import atomic_write, check_output
from .core.filter_options import DEFAULT_PROJECTION, PROJECTION_CHOICES
from .core.options import specs_of
from .core.training_options import TrainingOptions
from .threads import one_torch_thread

__all__ = ["main", "build_parser", "add_options", "options_from_args"]


class UsageError(Exception):
    """A bad command-line argument (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse would print the usage block; one line is enough
        raise UsageError(message)


def add_options(parser: argparse.ArgumentParser, cls, *, title: str) -> None:
    """One argument per option of the dataclass ``cls``; absent ones keep the dataclass default."""
    group = parser.add_argument_group(title)
    for spec in specs_of(cls):
        if "cli" not in spec.adapters:
            continue
        default = spec.to_ros(spec.default)
        # An option whose help says what its default does ("every derivative the basis uses") is not
        # followed by a bare "(default: off)", which reads as the opposite.
        shown = "" if "(default:" in spec.help else f" (default: {default if default != '' else 'off'})"
        help_text = f"{spec.describe()}{shown}".replace("%", "%%")
        if spec.kind == "bool":
            group.add_argument(spec.flag, dest=spec.name, action=argparse.BooleanOptionalAction,
                               default=argparse.SUPPRESS, help=help_text)
        else:
            group.add_argument(spec.flag, dest=spec.name, type=spec.from_text, default=argparse.SUPPRESS,
                               metavar=spec.name.upper(), help=help_text)


def options_from_args(args: argparse.Namespace, cls, **fixed):
    """The dataclass ``cls`` from the parsed arguments; an invalid value names its flag."""
    specs = [s for s in specs_of(cls) if "cli" in s.adapters]
    kwargs = {s.name: getattr(args, s.name) for s in specs if hasattr(args, s.name)}
    kwargs.update(fixed)
    try:
        return cls(**kwargs)
    except OptionError as exc:
        spec = next((s for s in specs if s.name == exc.option), None)
        if spec is None:
            raise
        message = str(exc)
        message = message[len(spec.name) + 1:] if message.startswith(spec.name + " ") else message
        raise OptionError(f"{spec.flag}: {message}", option=spec.name) from None


#: The columns of ``pgnn-ffw predict``'s output, after ``trajectory_id`` where the reference file has one.
PREDICTION_COLUMNS = ("t", "f", "f_M", "f_C")


def _add_overwrite(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--overwrite", action="store_true",
                        help=f"replace {what}; without it such a file is refused, so that no data is lost")


def _output(args, *, what: str, replaceable, inputs=(), path: "Path | None" = None) -> Path:
    """``--out`` (or ``path``) checked before anything is computed (:func:`~pgnn_ffw_ros.core.files.check_output`)."""
    return check_output(args.out if path is None else path, what=what, inputs=inputs,
                        replaceable=True if args.overwrite else replaceable,
                        hint="" if args.overwrite else "pass --overwrite")


def _holds(read, path: Path, expected) -> bool:
    """Whether ``read(path)`` gives exactly the trajectories ``expected``, ``(id or None, t, r, f or None)`` each."""
    try:
        found = read(path).trajectories
    except PGNNError:
        return False
    return len(found) == len(expected) and all(
        (tid is None or tr.trajectory_id == tid) and np.array_equal(tr.t, t) and np.array_equal(tr.r, r)
        and (f is None or np.array_equal(tr.f, f)) for tr, (tid, t, r, f) in zip(found, expected))


def _is_prediction_csv(path: Path) -> bool:
    """Whether ``path`` starts with the header of :data:`PREDICTION_COLUMNS` (a previous ``predict``'s output)."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            first = fh.readline(256).strip().split(",")
    except (OSError, UnicodeDecodeError):
        return False
    return first in (list(PREDICTION_COLUMNS), ["trajectory_id", *PREDICTION_COLUMNS])


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pgnn-ffw", description="Physics-guided neural-network feedforward (Kon et al.)")
    parser.add_argument("--version", action="version", version=f"pgnn-ffw {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log training progress")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("dataset", help="write the paper's dataset and two test references")
    p.add_argument("--out", required=True, type=Path,
                   help="the dataset (a CSV file, or a bag directory); the test references go beside it")
    p.add_argument("--format", choices=DATASET_FORMATS, default=None, help="default: from --out's suffix, else csv")
    p.add_argument("--seed", type=int, default=0, help="seeds the references' bounds (default 0, the paper's)")
    _add_overwrite(p, "existing files at the paths of the CSV files it writes that hold other data (a copy of "
                      "what it writes is replaced anyway)")

    p = sub.add_parser("train", help="train a feedforward filter")
    p.add_argument("--dataset", required=True, type=Path, help="CSV file or rosbag2 directory")
    p.add_argument("--out", required=True, type=Path, help="the model file to write (safetensors)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_overwrite(p, "a file at --out that is not a model file (a model file is replaced anyway)")
    add_options(p, TrainingOptions, title="training options")
    add_options(p, DatasetOptions, title="dataset options")

    p = sub.add_parser("predict", help="feedforward for references in a t,r CSV")
    p.add_argument("--model", required=True, type=Path, help="a model file of pgnn-ffw train or trainer_node")
    p.add_argument("--reference", required=True, type=Path,
                   help="a CSV of t,r (with trajectory_id: several references)")
    p.add_argument("--out", required=True, type=Path, help="the CSV to write: t,f,f_M,f_C")
    p.add_argument("--resample-waypoints", action="store_true",
                   help="a reference not uniform at the model's rate is taken as waypoints (optional columns dr, "
                        "d2r: their velocities and accelerations) and sampled at it on JointTrajectoryController's "
                        "spline, as feedforward_node's resample_waypoints; the output is on that grid")
    p.add_argument("--project-network-output", choices=PROJECTION_CHOICES, default=DEFAULT_PROJECTION,
                   help="apply Π₂ to the network output; auto follows the model (a pinf model is always "
                        f"projected; default {DEFAULT_PROJECTION}, as feedforward_node)")
    _add_overwrite(p, "a file at --out that is not a prediction CSV (a prediction CSV is replaced anyway)")

    p = sub.add_parser("evaluate", help="errors of a model on a dataset")
    p.add_argument("--model", required=True, type=Path, help="a model file of pgnn-ffw train or trainer_node")
    p.add_argument("--dataset", required=True, type=Path, help="CSV file or rosbag2 directory, read as train reads it")
    p.add_argument("--project-network-output", choices=PROJECTION_CHOICES, default=DEFAULT_PROJECTION,
                   help=f"as predict's (default {DEFAULT_PROJECTION})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_options(p, DatasetOptions, title="dataset options")

    p = sub.add_parser("record", help="record topics into a rosbag2 (MCAP) bag, as `ros2 bag record` does")
    p.add_argument("--out", required=True, type=Path, help="the bag to create")
    p.add_argument("--topics", default="joint_states", help="comma-separated topics (default joint_states)")
    p.add_argument("--duration", type=float, default=0.0, help="seconds; 0 (default): until Ctrl-C or SIGTERM")
    p.add_argument("--storage", choices=STORAGES, default="mcap")
    p.add_argument("--flush-period", type=float, default=None, metavar="S",
                   help="put the bag on disk every S seconds, so that a killed recorder loses at most that much "
                        "(pgnn-ffw recover); default: recorder_node's flush_period_sec, 1 s")

    p = sub.add_parser("recover", help="write the whole messages of a bag that was never closed (a killed "
                                       "recorder's), or that was cut or damaged since, into a new bag")
    p.add_argument("bag", type=Path, help="the bag directory: one without metadata.yaml, or one with it that does "
                                          "not read; it is only read")
    p.add_argument("--out", type=Path, default=None, help="the new bag (default: BAG_recovered beside BAG)")
    p.add_argument("--storage", choices=STORAGES, default=None, help="the new bag's storage (default: BAG's)")

    p = sub.add_parser("reproduce", help="the paper's simulation study (Section V)")
    p.add_argument("--out", required=True, type=Path, help="the directory for report.md, results.json and the figures")
    p.add_argument("--seeds", type=int, default=5, help="seeds for the spread (default 5)")
    p.add_argument("--quick", action="store_true", help="fewer Adam iterations and λ values (a smoke run)")

    p = sub.add_parser("emps", help="model-only and J_P on the EMPS record of a real axis: table and figure")
    p.add_argument("--out", required=True, type=Path, help="the directory for emps.md, emps.json and the figure")

    p = sub.add_parser("demo", help="record → train → deploy on ROS 2, in closed loop (the main job)")
    p.add_argument("--out", required=True, type=Path,
                   help="the directory for the recording, the filters, tracking.md, tracking.json and the figure")
    p.add_argument("--quick", action="store_true", help="a shorter excitation and fewer iterations (a smoke run)")
    p.add_argument("--open-loop", action="store_true", help="the open-loop comparison on the paper's dataset")
    return parser


def _cmd_dataset(args) -> int:
    from .scenario import DISSIMILAR, SIMILAR, paper_dataset, reference

    fmt = args.format or {".mcap": "mcap", ".db3": "sqlite3"}.get(args.out.suffix, "csv")
    out = args.out
    if fmt != "csv" and out.suffix in (".mcap", ".db3"):
        out = out.with_suffix("")  # a bag is a directory
    stem = out.with_suffix("") if fmt == "csv" else out
    ds = paper_dataset(seed=args.seed)
    bounds = {"similar": SIMILAR, "dissimilar": DISSIMILAR}
    paths = {name: stem.parent / f"{stem.name}_{name}.csv" for name in bounds}
    references = {name: reference(b, ds.sample_rate) for name, b in bounds.items()}
    # Its files are in a recording's format, so only a file that holds the very data it writes (a run before
    # with the same seed) is its own to replace; a recording of the same name is refused.
    if fmt == "csv":
        rows = [(tr.trajectory_id, tr.t, tr.r, tr.f) for tr in ds.trajectories]
        _output(args, what="copy of this dataset", replaceable=lambda p: _holds(read_dataset, p, rows))
    for name, path in paths.items():
        _output(args, what="copy of this reference", path=path,
                replaceable=lambda p, tr=references[name]: _holds(read_reference_csv, p, [(None, *tr, None)]))
    write_dataset(ds, out, format=fmt)
    written = [str(out)]
    for name, (t, r) in references.items():
        write_reference_csv(paths[name], t, r)
        written.append(str(paths[name]))
    print("\n".join(written))
    return 0


def _cmd_train(args) -> int:
    from .core.model_file import is_model_file, save_model
    from .core.selection import choices_made, what_was_trained
    from .core.training import train

    options = options_from_args(args, TrainingOptions)
    data_options = options_from_args(args, DatasetOptions)
    _output(args, what="model file", replaceable=is_model_file, inputs=[args.dataset])
    ds = read_dataset(args.dataset, options=data_options)
    _report_reading(args.dataset, ds, warnings=False)  # the reader's warnings are the model's, printed below
    model = train(ds, options=options)
    save_model(model, args.out)
    for line in choices_made(model):
        print(f"pgnn-ffw: {line}", file=sys.stderr)
    for warning in model.metadata.get("warnings", []):
        print(f"pgnn-ffw: warning: {warning}", file=sys.stderr)
    st = model.metadata["training"]
    summary = {"theta": model.theta_by_name, "cost": model.cost, "lam": model.lam, "final_loss": st["final_loss"],
               "iterations": st["iterations"], "seconds": st["seconds"], "stop_reason": st["stop_reason"],
               "model": str(args.out), "sample_rate": model.sample_rate, "basis": list(model.basis.names),
               "network_inputs": list(model.network_input_names), "n_trajectories": st["n_trajectories"]}
    if "region" in st:
        summary["region"] = st["region"]
    for key in ("selection", "projection", "network_dropped"):
        if key in model.metadata:
            summary[key] = model.metadata[key]
    if options.fixed_theta is not None:
        summary["fixed_theta"] = list(options.fixed_theta)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        theta = ", ".join(f"{k}={v:.6g}" for k, v in summary["theta"].items())
        print(f"trained {what_was_trained(model)} in {st['seconds']:.1f} s ({st['iterations']} iterations, "
              f"{st['stop_reason']}): "
              f"final loss {st['final_loss']:.6g}; theta: {theta}; wrote {args.out}")
    return 0


def _report_reading(path, ds, *, warnings: bool) -> None:
    """What the reader noted of the data at ``path`` on stderr, and, if asked, what it warned of."""
    for note in ds.preprocessing.get("notes", []):
        print(f"pgnn-ffw: {path}: {note}", file=sys.stderr)
    for warning in ds.preprocessing.get("warnings", []) if warnings else []:
        print(f"pgnn-ffw: warning: {path}: {warning}", file=sys.stderr)


def _warn(path, trajectory_id: str, warning: str) -> None:
    """One warning of the filter on one trajectory of a file, on stderr."""
    print(f"pgnn-ffw: warning: {path}: trajectory {trajectory_id!r}: {warning}", file=sys.stderr)


def _cmd_predict(args) -> int:
    from .core.model_file import load_model

    _output(args, what="prediction CSV", replaceable=_is_prediction_csv, inputs=[args.reference, args.model])
    model = load_model(args.model)
    refs = read_reference_csv(args.reference, sample_rate=model.sample_rate if args.resample_waypoints else None,
                              hint="a planner's waypoints are taken with --resample-waypoints")
    for tid, how in refs.preprocessing["resampled"].items():
        print(f"pgnn-ffw: {args.reference}: trajectory {tid!r}: {how['waypoints']} waypoints, {how['method']}, "
              f"sampled at {model.sample_rate:g} Hz", file=sys.stderr)
        for warning in how["warnings"]:
            _warn(args.reference, tid, warning)
    with_id = refs.preprocessing.get("has_trajectory_id", False)
    rows = []
    for tr, out in predict_dataset(model, refs, project_network_output=args.project_network_output):
        for warning in out.warnings:
            _warn(args.reference, tr.trajectory_id, warning)
        for k in range(len(tr)):
            row = [repr(float(tr.t[k])), repr(float(out.f[k])), repr(float(out.f_M[k])), repr(float(out.f_C[k]))]
            rows.append(([tr.trajectory_id] if with_id else []) + row)

    def write(fh):
        w = csv_writer(fh)
        w.writerow((["trajectory_id"] if with_id else []) + list(PREDICTION_COLUMNS))
        w.writerows(rows)

    atomic_write(args.out, write, error=PGNNError)
    return 0


def _cmd_evaluate(args) -> int:
    from .core.model_file import load_model

    model = load_model(args.model)
    ds = read_dataset(args.dataset, options=options_from_args(args, DatasetOptions))
    _report_reading(args.dataset, ds, warnings=True)
    conditioning = training_conditioning(model)
    if conditioning["lowpass_hz"] or conditioning["decimate"] > 1:
        how = ([f"low-passed at {conditioning['lowpass_hz']:g} Hz"] if conditioning["lowpass_hz"] else []) + \
            ([f"decimated by {conditioning['decimate']}"] if conditioning["decimate"] > 1 else [])
        print(f"pgnn-ffw: {args.dataset}: {' and '.join(how)}, as the model's training data were", file=sys.stderr)
    res = evaluate_model(model, ds, project_network_output=args.project_network_output)
    for tid, warnings in res["warnings"].items():
        for warning in warnings:
            _warn(args.dataset, tid, warning)
    if args.json:
        print(json.dumps(res, allow_nan=False))
    else:
        print(f"{'trajectory':>12} {'rms':>12} {'max_abs':>12} {'relative':>10}")
        for tid, e in list(res["trajectories"].items()) + [("overall", res["overall"])]:
            rel = f"{e['relative']:10.4g}" if e["relative"] is not None else f"{'n/a':>10}"
            print(f"{tid:>12} {e['rms']:12.6g} {e['max_abs']:12.6g} {rel}")
    return 0


def _cmd_record(args) -> int:
    from .nodes.recorder_node import record

    topics = [t.strip() for t in args.topics.split(",") if t.strip()]
    counts = record(str(args.out), topics, duration=args.duration, storage=args.storage,
                    flush_period_sec=args.flush_period, args=[])
    print(f"wrote {args.out}: " + ", ".join(f"{t}: {n}" for t, n in counts.items()))
    return 0


def _cmd_recover(args) -> int:
    recovery = recover_bag(args.bag, args.out or recovered_path(args.bag), storage=args.storage)
    print(recovery.summary())
    for what in recovery.damaged:
        print(f"pgnn-ffw: warning: left out, damaged: {what}", file=sys.stderr)
    for topic, n in recovery.missing.items():
        print(f"pgnn-ffw: warning: {n} message(s) on {topic} that the bag's metadata.yaml counts are not in the "
              "new bag", file=sys.stderr)
    return 0


def _cmd_reproduce(args) -> int:
    from .study import run_study

    if args.seeds < 1:
        raise OptionError("--seeds must be >= 1", option="seeds")
    print(run_study(args.out, seeds=args.seeds, quick=args.quick))
    return 0


def _cmd_emps(args) -> int:
    from .emps import emps_report

    print(emps_report(args.out))
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(args.out, quick=args.quick, open_loop=args.open_loop)


#: The commands that never compute with torch: they do not import it (``pgnn-ffw --version`` took 0.8 s and
#: 79 MB, against 2.4 s and 268 MB with torch).
TORCH_FREE_COMMANDS = frozenset({"dataset", "record", "recover"})
_COMMANDS = {"dataset": _cmd_dataset, "train": _cmd_train, "predict": _cmd_predict, "evaluate": _cmd_evaluate,
             "record": _cmd_record, "recover": _cmd_recover, "reproduce": _cmd_reproduce, "emps": _cmd_emps,
             "demo": _cmd_demo}


def _one_line(exc: BaseException) -> str:
    """An error's text on one line: a library's message can span several (a YAML parser's points at the column)."""
    return " ".join(str(exc).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pgnn-ffw``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"pgnn-ffw: error: {_one_line(exc)}", file=sys.stderr)
        return USAGE_ERROR_STATUS
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    reuse_freed_memory()  # a training's steps, like a node's messages, reuse the memory the last one freed
    if args.command not in TORCH_FREE_COMMANDS:
        one_torch_thread()  # as in a node: the same model as trainer_node's, whatever the core count
    try:
        status = _COMMANDS[args.command](args)
        sys.stdout.flush()  # here, where a reader that went away is caught, not at the interpreter's exit
        return status
    except PGNNError as exc:
        print(f"pgnn-ffw: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("pgnn-ffw: interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS
    except BrokenPipeError:
        # The output's reader went away (`| head`): stop quietly, as a tool that SIGPIPE ends does, and send
        # what is still buffered for stdout nowhere, so that the interpreter's exit does not fail on it.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return BROKEN_PIPE_STATUS
    except Exception as exc:  # a dependency this install lacks, or a bug: one line, and the status that says which
        status = failure_status(exc)
        kind = "" if status == INTERNAL_ERROR_STATUS else "error: "
        print(f"pgnn-ffw: {kind}{_one_line(failure_text(exc))}", file=sys.stderr)
        return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
