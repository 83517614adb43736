"""``pgnn-ffw demo``: the paper's scenario end to end on ROS 2.

1. writes the paper's dataset;
2. trains the model-only, ``J_LS`` and ``J_P`` filters through ``trainer_node``
   processes (the installed executables);
3. starts ``feedforward_node`` and ``plant_node`` as separate processes;
4. for each filter: hot-reloads it into the feedforward node via
   ``model_updated``, publishes the similar and the dissimilar reference and
   collects the plant's tracking error;
5. prints a table of RMS and max |e| and writes ``tracking.png`` (r, y, e).

Everything runs under a private, random ``ROS_DOMAIN_ID`` so it never
disturbs other ROS traffic, and every process it starts is ended.
"""

from __future__ import annotations

import json
import os
import random
import sys
import time
from pathlib import Path

import numpy as np

from .core.datasets import write_dataset
from .launcher import NodeProcess
from .scenario import DISSIMILAR, SIMILAR, paper_dataset, reference

__all__ = ["run_demo", "FILTERS"]

FILTERS = [("model", "M_θ (model only)"), ("ls", "F with J_LS"), ("p", "F with J_P (λ=0.01)")]


def _private_domain() -> int:
    taken = os.environ.get("ROS_DOMAIN_ID")
    choices = [d for d in range(1, 101) if str(d) != taken]
    return random.SystemRandom().choice(choices)


class _Client:
    """The demo's own in-process node: publishes references and listens to results."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        from .nodes.feedforward_node import MODEL_UPDATED_QOS

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("pgnn_demo_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diags: list = []
        self.models: list[str] = []
        self.responses: dict[int, object] = {}
        self.errors: list = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(m.status), 50)
        self.node.create_subscription(String, "model_updated", lambda m: self.models.append(m.data), MODEL_UPDATED_QOS)
        self.node.create_subscription(JointTrajectory, "response", lambda m: self.responses.__setitem__(m.header.stamp.sec, m), 10)
        self.pub_ref = self.node.create_publisher(JointTrajectory, "reference", 10)
        self.pub_model = self.node.create_publisher(String, "model_updated", MODEL_UPDATED_QOS)

    def spin_until(self, predicate, timeout: float, what: str, procs=()):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            for p in procs:
                if not p.alive():
                    raise RuntimeError(f"{p.executable.name} exited early (code {p.proc.returncode}); see {p.log_path}")
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


def _diag_values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def run_demo(out_dir: "str | os.PathLike", *, quick: bool = False) -> int:
    """Run the demo; returns the exit status."""
    from std_msgs.msg import Header, String

    from .nodes.conversions import array_to_trajectory, trajectory_to_array

    started = time.monotonic()
    out = Path(out_dir).resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    domain = _private_domain()
    # One torch thread per process: the two trainers share the two cores.
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"pgnn-ffw demo: ROS_DOMAIN_ID={domain}, results in {out}")

    data_path = out / "paper_dataset.csv"
    write_dataset(paper_dataset(), data_path)
    procs: list[NodeProcess] = []
    client = _Client(domain)
    try:
        # 1. train the three filters through trainer_node processes (two at a time on two cores)
        paths = {key: out / f"filter_{key}.safetensors" for key, _ in FILTERS}
        for p in paths.values():
            p.unlink(missing_ok=True)
        max_it = ["-p", "max_iterations:=300"] if quick else []
        for key, _ in FILTERS:
            procs.append(NodeProcess(
                "trainer_node", "-r", f"__node:=trainer_{key}", "-p", f"dataset_path:={data_path}",
                "-p", f"model_path:={paths[key]}", "-p", f"cost:={key}", "-p", "train_on_start:=true",
                "-p", "lam:=0.01", *max_it, env=env, log_path=out / "logs" / f"trainer_{key}.log"))
        client.spin_until(lambda: all(str(p) in client.models for p in paths.values()), 600, "three trained filters",
                          procs=procs)
        for p in procs:
            p.stop()
        procs.clear()
        t_train = time.monotonic() - started
        print(f"trained {len(paths)} filters through trainer_node in {t_train:.0f} s")

        # 2. the pipeline: feedforward and plant as separate processes
        ff = NodeProcess("feedforward_node", "-p", f"model_path:={paths['model']}",
                         env=env, log_path=out / "logs" / "feedforward_node.log")
        plant = NodeProcess("plant_node", env=env, log_path=out / "logs" / "plant_node.log")
        procs += [ff, plant]
        client.spin_until(lambda: client.pub_ref.get_subscription_count() >= 2, 30, "feedforward and plant nodes",
                          procs=procs)

        refs = {"similar": reference(SIMILAR)[1], "dissimilar": reference(DISSIMILAR)[1]}
        results: dict = {}
        stamp = 0
        for key, label in FILTERS:
            n_before = len(client.diags)
            client.pub_model.publish(String(data=str(paths[key])))
            client.spin_until(lambda: any(s.name == "feedforward_node" and s.level == b"\x00"
                                          and str(paths[key]) in _diag_values(s).values()
                                          for s in client.diags[n_before:]), 30, f"{key} filter loaded", procs=procs)
            for ref_name, r in refs.items():
                stamp += 1
                header = Header()
                header.stamp.sec = stamp
                client.pub_ref.publish(array_to_trajectory(header, ["joint"], np.arange(r.size) / 1000.0, positions=r[:, None]))
                source = f"reference stamp {stamp}.000000000"
                found = []

                def done():
                    found[:] = [s for s in client.diags if s.name == "plant_node" and _diag_values(s).get("source") == source]
                    return bool(found) and stamp in client.responses

                client.spin_until(done, 60, f"tracking error of {key} on the {ref_name} reference", procs=procs)
                v = _diag_values(found[0])
                _, y, _ = trajectory_to_array(client.responses[stamp], field="positions")
                results.setdefault(key, {})[ref_name] = {"rms": float(v["rms"]), "max_abs": float(v["max_abs"]),
                                                          "y": y[:, 0], "r": r}
    finally:
        for p in procs:
            p.stop()
        client.close()

    lines = ["| filter | similar: RMS e [m] | similar: max abs e [m] | dissimilar: RMS e [m] | dissimilar: max abs e [m] |",
             "|---|---|---|---|---|"]
    for key, label in FILTERS:
        s, d = results[key]["similar"], results[key]["dissimilar"]
        lines.append(f"| {label} | {s['rms']:.3e} | {s['max_abs']:.3e} | {d['rms']:.3e} | {d['max_abs']:.3e} |")
    table = "\n".join(lines)
    print(table)
    (out / "tracking.md").write_text(table + "\n")
    (out / "tracking.json").write_text(json.dumps(
        {k: {ref: {m: v[m] for m in ("rms", "max_abs")} for ref, v in res.items()} for k, res in results.items()}, indent=2))
    _figure(out / "tracking.png", results)
    print(f"wrote {out / 'tracking.png'}; demo took {time.monotonic() - started:.0f} s")
    return 0


def _figure(path: Path, results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6))
    for row, ref_name in enumerate(("similar", "dissimilar")):
        any_res = next(iter(results.values()))[ref_name]
        t = np.arange(any_res["r"].size) / 1000.0
        axes[row, 0].plot(t, any_res["r"], "k", lw=2, label="r")
        for i, (key, label) in enumerate(FILTERS):
            res = results[key][ref_name]
            axes[row, 0].plot(t, res["y"], color=f"C{i}", lw=1, ls="--", label=f"y, {label}")
            axes[row, 1].plot(t, res["r"] - res["y"], color=f"C{i}", lw=1, label=label)
        axes[row, 0].set_ylabel(f"{ref_name}\nposition [m]")
        axes[row, 1].set_ylabel("e = r − y [m]")
        for ax in axes[row]:
            ax.grid(True)
    axes[1, 0].set_xlabel("time [s]")
    axes[1, 1].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_demo(sys.argv[1] if len(sys.argv) > 1 else "results"))
