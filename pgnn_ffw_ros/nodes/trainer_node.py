# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""trainer_node: trains a filter from a recorded dataset and announces the model.

Its parameters are the training options of ``pgnn-ffw train``
(:class:`~pgnn_ffw_ros.core.training_options.TrainingOptions`, same names), the
dataset options (:class:`~pgnn_ffw_ros.core.data.DatasetOptions`, prefixed
``dataset_``), and ``dataset_path``, ``model_path``, ``train_on_start`` and
``train_on_recording``.

* service ``~/train`` (std_srvs/Trigger) starts a training in a worker thread
  and answers at once, so the node keeps spinning; progress goes to the log;
* service ``~/status`` (std_srvs/Trigger) answers with the state of the last
  training: ``success`` is whether it succeeded, ``message`` a JSON object
  (``state``: idle, running, succeeded or failed; ``message``; ``theta``);
* with ``train_on_recording``, a bag path announced on ``recording_done`` (the
  recorder's) becomes the dataset and is trained on at once.

A ``model_path`` that is the dataset, or an existing file other than a model
file, fails the training before it starts (nothing is lost).  When a training
succeeds, the model is written atomically, its path published
on ``model_updated`` and a status goes to ``/diagnostics``.  When it fails, for
whatever reason, the failure goes to ``/diagnostics`` as an ERROR, to the log,
and to ``~/status``; nothing is written.
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import dataclass

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..allocator import release_freed_memory
from ..core.data import DatasetOptions, read_dataset
from ..core.errors import ModelFileError, OptionError, PGNNError, failure_text
from ..core.files import check_output
from ..core.options import option, validate_fields
from ..core.training_options import TrainingOptions
from .common import advertise, listen, run_node
from .parameters import check_update, declare_options, read_options
from .qos import ANNOUNCE_QOS, ANNOUNCE_READER_QOS
from .status import ERROR, OK, WARN, StatusReporter

__all__ = ["TrainerNode", "TrainerParameters", "main"]


@dataclass(frozen=True)
class TrainerParameters:
    """The parameters of trainer_node beyond the training and dataset options."""

    dataset_path: str | None = option(None, "the dataset: a CSV file or a rosbag2 directory (opened read-only)",
                                      "text", off="")
    model_path: str = option("model.safetensors", "where the trained model is written (atomically); a file already "
                             "there is replaced only if it is a model file", "text")
    train_on_start: bool = option(False, "train once at start-up", "bool")
    train_on_recording: bool = option(False, "train on each bag announced on recording_done", "bool")

    def __post_init__(self) -> None:
        validate_fields(self, OptionError)


class TrainerNode(Node):
    default_name = "trainer_node"
    #: It trains with torch: the process sets torch's threads (:func:`~.common.run_node`).
    uses_torch = True

    def __init__(self, node_name: str = "trainer_node", **kwargs):
        super().__init__(node_name, **kwargs)
        for cls in (TrainingOptions, DatasetOptions, TrainerParameters):
            declare_options(self, cls)
        self.configuration()  # refuse bad launch parameters at once
        self.add_on_set_parameters_callback(lambda ps: check_update(ps, self.configuration))
        self.status = StatusReporter(self, self._summary)
        self._pub_updated = advertise(self, String, "model_updated", ANNOUNCE_QOS)
        group = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, "~/train", self._on_train, callback_group=group)
        self.create_service(Trigger, "~/status", self._on_status, callback_group=group)
        self._lock = threading.Lock()
        self._worker: threading.Thread | None = None
        self.last_result: dict = {"state": "idle", "message": "no training has run"}
        params = self.configuration()[2]
        if params.train_on_recording:
            listen(self, String, "recording_done", self._on_recording, ANNOUNCE_READER_QOS)
        if params.train_on_start:
            self.start_training()
        else:  # said once in the log: what starts a training here
            data = f"dataset_path {params.dataset_path}" if params.dataset_path else "no dataset_path set yet"
            if params.train_on_recording:
                waiting = f"idle until a bag is announced on recording_done (or ~/train is called, for {data})"
            else:
                waiting = f"idle until ~/train is called ({data})"
            self.status.event(OK, waiting)

    def configuration(self, overrides: dict | None = None
                      ) -> "tuple[TrainingOptions, DatasetOptions, TrainerParameters]":
        """The training options, dataset options and node parameters, validated by the core."""
        return (read_options(self, TrainingOptions, overrides), read_options(self, DatasetOptions, overrides),
                read_options(self, TrainerParameters, overrides))

    def _summary(self):
        state = self.last_result["state"]
        level = ERROR if state == "failed" else WARN if state == "idle" and not self._dataset_path() else OK
        return level, f"training {state}: {self.last_result['message'][:300]}", {"state": state}

    def _dataset_path(self) -> str | None:
        return self.configuration()[2].dataset_path

    def busy(self) -> bool:
        """Whether a training runs: started, and its result not yet final (the worker may still be returning)."""
        return self.last_result["state"] == "running"

    def start_training(self, dataset_path: str | None = None) -> tuple[bool, str]:
        """Start a training in the worker thread; ``(started, reason)``."""
        with self._lock:
            if self.busy():
                return False, "a training is already running"
            try:
                opts, data_opts, params = self.configuration()
            except PGNNError as exc:
                return False, str(exc)
            path = dataset_path or params.dataset_path
            if not path:
                return False, "dataset_path is not set"
            self.last_result = {"state": "running", "message": f"training {opts.cost} on {path}"}
            self._worker = threading.Thread(target=self._run, args=(path, params.model_path, opts, data_opts),
                                            name="training", daemon=True)
            self._worker.start()
        return True, f"training {opts.cost} on {path} started"

    def _on_train(self, request, response):
        response.success, response.message = self.start_training()
        return response

    def _on_status(self, request, response):
        response.success = self.last_result["state"] == "succeeded"
        response.message = json.dumps(self.last_result)
        return response

    def _on_recording(self, msg: String):
        started, reason = self.start_training(msg.data)
        self.status.event(OK if started else WARN, f"recording_done {msg.data!r}: {reason}")

    def _train_and_save(self, dataset_path: str, model_path: str, opts: TrainingOptions, data_opts: DatasetOptions,
                        progress):
        # torch loads with the first training: a bad parameter is refused without the seconds it takes.
        from ..core.model_file import is_model_file, save_model
        from ..core.training import train

        # Before the training's seconds: a model_path that would overwrite the dataset or another file is refused.
        check_output(model_path, what="model file", replaceable=is_model_file, inputs=[dataset_path],
                     error=ModelFileError)
        log = self.get_logger()
        log.info(f"training {opts.cost} (λ={opts.lam}) on {dataset_path}")
        dataset = read_dataset(dataset_path, options=data_opts)
        for note in dataset.preprocessing.get("notes", []):
            log.info(f"{dataset_path}: {note}")
        model = train(dataset, options=opts, progress=progress)
        save_model(model, model_path)
        return model

    def _run(self, dataset_path: str, model_path: str, opts: TrainingOptions, data_opts: DatasetOptions):
        log = self.get_logger()

        def progress(phase, it, loss):
            log.info(f"{phase} iteration {it}: loss {loss:.6e}")

        try:
            model = self._train_and_save(dataset_path, model_path, opts, data_opts, progress)
        except Exception as exc:  # every failure is reported, whatever its type
            message = failure_text(exc)
            with self._lock:
                self.last_result = {"state": "failed", "message": message, "dataset": dataset_path}
                self.status.event(ERROR, f"training failed: {message}")
            return
        finally:  # the dataset and the training's temporaries are freed: the idle node gives their memory back
            release_freed_memory()
        from ..core.selection import choices_made, what_was_trained

        for line in choices_made(model):
            log.info(line)
        for warning in model.metadata.get("warnings", []):
            self.status.event(WARN, f"{dataset_path}: {warning}")
        st = model.metadata["training"]
        msg = (f"trained {what_was_trained(model)} in {st['seconds']:.1f} s, final loss {st['final_loss']:.6g}, "
               f"θ = {model.theta_by_name}; wrote {model_path}")
        # Under the lock: no next training starts before this one's result and announcement are out.
        with self._lock:
            self.last_result = {"state": "succeeded", "message": msg, "theta": model.theta_by_name,
                                "model_path": model_path, "dataset": dataset_path}
            self.status.event(OK, msg)
            try:
                self._pub_updated.publish(String(data=model_path))
            except Exception as exc:  # the node was destroyed while it trained (shut down): no one to announce to
                log.warning(f"model_updated not announced for {model_path}: {type(exc).__name__}: {exc}")


def main(args=None):
    return run_node(TrainerNode, args)


if __name__ == "__main__":
    sys.exit(main())
