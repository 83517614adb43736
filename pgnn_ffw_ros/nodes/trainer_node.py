"""trainer_node: trains a filter from a recorded dataset and announces the model.

Parameters mirror ``pgnn-ffw train``: ``dataset_path`` (CSV or rosbag2),
``model_path``, ``cost``, ``lam``, ``basis``, ``hidden_layers``,
``activation``, ``seed``, ``lbfgs_iterations``, ``max_iterations``,
``tolerance``, ``window``, ``adam_lr``, ``lowpass_hz`` (0: off), ``decimate``,
``region`` ('' off), ``outside_weight``, ``outside_samples``, ``theta_init``,
``output_layer_solve``, ``fixed_theta`` ('': θ is trained) and
``train_on_start``.

The service ``~/train`` (std_srvs/Trigger) starts a training in a worker
thread and answers at once, so the node keeps spinning; progress goes to the
log.  When done, the model is written atomically and its path published on
``model_updated`` (transient_local), and a status goes to ``/diagnostics``.
"""

from __future__ import annotations

import sys

import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.datasets import read_dataset
from ..core.errors import PGNNError
from ..core.model_file import save_model
from ..core.signals import Basis
from ..core.training import TrainingOptions, check_options_for_basis, parse_fixed_theta, train
from .common import report, run_node
from .feedforward_node import MODEL_UPDATED_QOS

__all__ = ["TrainerNode", "main"]


class TrainerNode(Node):
    default_name = "trainer_node"

    def __init__(self, node_name: str = "trainer_node", **kwargs):
        super().__init__(node_name, **kwargs)
        d = TrainingOptions()
        nonneg = [FloatingPointRange(from_value=0.0, to_value=1e12)]
        pos_int = [IntegerRange(from_value=1, to_value=10**9)]
        self.declare_parameter("dataset_path", "", ParameterDescriptor(description="CSV file or rosbag2 directory"))
        self.declare_parameter("model_path", "model.safetensors")
        self.declare_parameter("cost", d.cost, ParameterDescriptor(description="model | ls | p | pinf"))
        self.declare_parameter("lam", d.lam, ParameterDescriptor(floating_point_range=nonneg))
        self.declare_parameter("basis", "r,dr,d2r")
        self.declare_parameter("hidden_layers", list(d.hidden))
        self.declare_parameter("activation", d.activation, ParameterDescriptor(description="tanh | relu | sigmoid"))
        self.declare_parameter("seed", d.seed)
        self.declare_parameter("lbfgs_iterations", d.lbfgs_iterations,
                               ParameterDescriptor(integer_range=[IntegerRange(from_value=0, to_value=10**9)]))
        self.declare_parameter("max_iterations", d.max_iterations,
                               ParameterDescriptor(integer_range=[IntegerRange(from_value=0, to_value=10**9)]))
        self.declare_parameter("tolerance", d.tolerance, ParameterDescriptor(floating_point_range=nonneg))
        self.declare_parameter("window", d.window, ParameterDescriptor(integer_range=pos_int))
        self.declare_parameter("adam_lr", d.adam_lr, ParameterDescriptor(floating_point_range=nonneg))
        self.declare_parameter("lowpass_hz", 0.0, ParameterDescriptor(description="0: off", floating_point_range=nonneg))
        self.declare_parameter("decimate", 1, ParameterDescriptor(integer_range=pos_int))
        self.declare_parameter("region", "", ParameterDescriptor(description="'' (off), auto, or SIGNAL=LO:HI[,...]"))
        self.declare_parameter("outside_weight", d.outside_weight, ParameterDescriptor(floating_point_range=nonneg))
        self.declare_parameter("outside_samples", d.outside_samples, ParameterDescriptor(integer_range=pos_int))
        self.declare_parameter("theta_init", d.theta_init,
                               ParameterDescriptor(description="least_squares | zero: where θ starts"))
        self.declare_parameter("output_layer_solve", d.output_layer_solve,
                               ParameterDescriptor(description="final closed-form solve of θ and the output layer"))
        self.declare_parameter("fixed_theta", "", ParameterDescriptor(
            description="'' (θ is trained), or one comma-separated value per basis function to hold θ at"))
        self.declare_parameter("train_on_start", False)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_updated = self.create_publisher(String, "model_updated", MODEL_UPDATED_QOS)
        self.create_service(Trigger, "~/train", self._on_train, callback_group=MutuallyExclusiveCallbackGroup())
        self._worker: threading.Thread | None = None
        self.last_result: dict | None = None
        self.options()  # refuse bad launch parameters at once
        if self.get_parameter("train_on_start").value:
            self.start_training()

    def options(self, overrides: dict | None = None) -> tuple[TrainingOptions, Basis]:
        v = {n: self.get_parameter(n).value for n in (
            "cost", "lam", "basis", "hidden_layers", "activation", "seed", "lbfgs_iterations", "max_iterations",
            "tolerance", "window", "adam_lr", "lowpass_hz", "decimate", "region", "outside_weight", "outside_samples",
            "theta_init", "output_layer_solve", "fixed_theta")}
        v.update(overrides or {})
        opts = TrainingOptions(cost=v["cost"], lam=float(v["lam"]), hidden=tuple(v["hidden_layers"]),
                               activation=v["activation"], seed=int(v["seed"]),
                               lbfgs_iterations=int(v["lbfgs_iterations"]), max_iterations=int(v["max_iterations"]),
                               tolerance=float(v["tolerance"]), window=int(v["window"]), adam_lr=float(v["adam_lr"]),
                               lowpass_hz=float(v["lowpass_hz"]) or None, decimate=int(v["decimate"]),
                               region=v["region"] or None, outside_weight=float(v["outside_weight"]),
                               outside_samples=int(v["outside_samples"]), theta_init=v["theta_init"],
                               output_layer_solve=bool(v["output_layer_solve"]),
                               fixed_theta=parse_fixed_theta(v["fixed_theta"]))
        basis = Basis.parse(v["basis"])
        check_options_for_basis(opts, basis)
        return opts, basis

    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            self.options({p.name: p.value for p in params})
        except PGNNError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def busy(self) -> bool:
        return self._worker is not None and self._worker.is_alive()

    def start_training(self) -> tuple[bool, str]:
        if self.busy():
            return False, "a training is already running"
        try:
            opts, basis = self.options()
        except PGNNError as exc:
            return False, str(exc)
        dataset_path = self.get_parameter("dataset_path").value
        model_path = self.get_parameter("model_path").value
        if not dataset_path:
            return False, "dataset_path is not set"
        self._worker = threading.Thread(target=self._run, args=(dataset_path, model_path, opts, basis), daemon=True)
        self._worker.start()
        return True, f"training {opts.cost} on {dataset_path} started"

    def _on_train(self, request, response):
        response.success, response.message = self.start_training()
        return response

    def _run(self, dataset_path: str, model_path: str, opts: TrainingOptions, basis: Basis):
        log = self.get_logger()

        def progress(phase, it, loss):
            log.info(f"{phase} iteration {it}: loss {loss:.6e}")

        try:
            log.info(f"training {opts.cost} (λ={opts.lam}) on {dataset_path}")
            model = train(read_dataset(dataset_path), basis=basis, options=opts, progress=progress)
            save_model(model, model_path)
        except (PGNNError, OSError) as exc:
            self.last_result = {"success": False, "message": str(exc)}
            report(self, self._diag, DiagnosticStatus.ERROR, f"training failed: {exc}")
            return
        st = model.metadata["training"]
        msg = (f"trained {opts.cost} in {st['seconds']:.1f} s, final loss {st['final_loss']:.6g}, "
               f"θ = {model.theta_by_name}; wrote {model_path}")
        self.last_result = {"success": True, "message": msg, "theta": model.theta_by_name, "model_path": model_path}
        report(self, self._diag, DiagnosticStatus.OK, msg)
        self._pub_updated.publish(String(data=model_path))


def main(args=None):
    return run_node(TrainerNode, args, threads=2)


if __name__ == "__main__":
    sys.exit(main())
