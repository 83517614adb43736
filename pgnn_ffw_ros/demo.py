# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""``pgnn-ffw demo``: record → train → deploy on a closed-loop axis, each node its own process.

1. **Excite.** reference_node plays the excitation (the paper's 9-reference
   design) through plant_node in closed loop (feedback only, a 1 µm encoder),
   while recorder_node records ``joint_states`` to a bag.
2. **Train.** Three trainer_node processes train the model-only filter, J_LS
   and J_P from the bag (``r`` := measured position, ``f`` := applied effort,
   50 Hz zero-phase low-pass).
3. **Deploy.** feedforward_node serves each filter in turn; the similar and
   dissimilar test references run through the same closed loop, and once with
   feedback alone.
4. **Report.** ``tracking.md``/``tracking.json``: RMS and max |e| and the
   feedback's share of the effort, for feedback only, FB + M_θ, FB + J_LS and
   FB + J_P; ``tracking.png``: the tracking errors.

With ``open_loop`` it runs the comparison of the paper's setting instead: the
filters trained on the paper's dataset of optimal inputs, the plant open loop.
Everything runs under a private, random ``ROS_DOMAIN_ID``, and every process it
starts is ended.  The demo replaces its own files of an earlier run in the same
directory (:data:`DEMO_MARKER` says which directory is its own); a ``recording``
or ``paper_dataset.csv`` in another directory is refused, never deleted.
"""

from __future__ import annotations

import json
import os
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core.control import pd_gains
from .core.data import write_dataset
from .core.files import results_directory
from .core.plant import StribeckPlant
from .core.signals import discrete_derivatives
from .launcher import NodeProcess
from .scenario import DISSIMILAR, SIMILAR, paper_dataset, reference

__all__ = ["run_demo", "FILTERS", "DemoSettings"]

#: The filters compared, by cost, with their labels.
FILTERS = [("model", "FB + M_θ (model only)"), ("ls", "FB + J_LS"), ("p", "FB + J_P (λ=0.01)")]
#: What a run deletes or replaces in ``--out``.
REPLACED = ("recording", "paper_dataset.csv", "logs", "tracking.md", "tracking.json", "tracking.png",
            *(f"filter_{cost}.safetensors" for cost, _ in FILTERS))
FEEDBACK_ONLY = ("feedback", "feedback only")
REFERENCES = {"similar": SIMILAR, "dissimilar": DISSIMILAR}
#: The recorder stops after this long without a joint state.  A keep-all writer that runs ahead of its
#: reader's acknowledgements pauses until they come, up to Fast DDS's heartbeat period (3 s): a shorter idle
#: time can close the bag in such a pause (nodes/qos.py).
RECORDER_IDLE_SEC = 5.0


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs; ``quick`` makes a smoke run of the same workflow."""

    moves: int = 9
    # The excitation and the tracking are paced at this many times real time: the recorder keeps up with
    # the 4 kHz of joint states because it takes them in batches (recorder_node.TAKE_PER_WAKE).  The
    # simulation is the same at any pace: the demo's numbers do not change with it.
    realtime_factor: float = 4.0
    encoder_resolution: float = 1e-6
    lowpass_hz: float = 50.0  # 100 Hz leaves the twice-differentiated 1 µm steps in d2r (README)
    bandwidth_hz: float = 5.0
    training: tuple[str, ...] = ()
    timeouts: dict = field(default_factory=lambda: {"excite": 300, "train": 600, "deploy": 120})

    @classmethod
    def quick(cls) -> "DemoSettings":
        return cls(moves=4, training=("lbfgs_iterations:=120",))


#: How long the demo listens for other nodes in a domain it drew before it takes it [s]; discovery on one
#: host takes a fraction of this.
QUIET_CHECK_SEC = 1.0
#: Domains drawn before the demo gives up finding one that no other ROS program uses.
DOMAIN_TRIES = 5


def _private_domain(exclude=()) -> int:
    taken = {os.environ.get("ROS_DOMAIN_ID"), *map(str, exclude)}
    return random.SystemRandom().choice([d for d in range(1, 101) if str(d) not in taken])


def _quiet_domain() -> "tuple[int, _Client]":
    """A domain in which no other ROS node runs, and the demo's client in it.

    A node of another program in the demo's domain would take its references
    and answer them as well (a feedforward_node serving some other model makes
    every filter track alike), so a domain with any node in it is not used.
    """
    busy: dict[int, list[str]] = {}
    for _ in range(DOMAIN_TRIES):
        domain = _private_domain(exclude=busy)
        client = _Client(domain)
        others = client.other_nodes(QUIET_CHECK_SEC)
        if not others:
            return domain, client
        client.close()
        busy[domain] = others
    found = "; ".join(f"domain {d}: {', '.join(names[:4])}" for d, names in busy.items())
    raise RuntimeError(f"every ROS domain the demo drew has other nodes in it ({found}); stop them and run the "
                       "demo again")


class _Client:
    """The demo's own in-process node: publishes references and model paths, listens to results."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        from .nodes.qos import ANNOUNCE_QOS, ANNOUNCE_READER_QOS, OUTPUT_QOS

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("pgnn_demo_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.statuses: list = []
        self.announced: dict[str, list[str]] = {"model_updated": [], "model_loaded": [], "recording_done": []}
        self.responses: dict[int, bytes] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.statuses.extend(m.status), 100)
        for topic, got in self.announced.items():
            self.node.create_subscription(String, topic, lambda m, got=got: got.append(m.data), ANNOUNCE_READER_QOS)
        self.node.create_subscription(JointTrajectory, "response", self._on_response, OUTPUT_QOS, raw=True)
        self.pub_reference = self.node.create_publisher(JointTrajectory, "reference", OUTPUT_QOS)
        self.pub_command = self.node.create_publisher(JointTrajectory, "feedforward", OUTPUT_QOS)
        self.pub_model = self.node.create_publisher(String, "model_updated", ANNOUNCE_QOS)

    def other_nodes(self, wait: float) -> list[str]:
        """The other nodes in this domain (:func:`~pgnn_ffw_ros.nodes.common.other_nodes`)."""
        from .nodes.common import other_nodes

        return other_nodes(self.node, self.executor, wait)

    def _on_response(self, data: bytes) -> None:
        from .core.trajectory_codec import decode_joint_trajectory

        d = decode_joint_trajectory(data)
        self.responses[d.stamp_sec] = d.positions[:, 0]

    def spin_until(self, predicate, timeout: float, what: str, procs=()):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            for p in procs:
                if not p.alive():
                    raise RuntimeError(f"{p.executable.name} exited early (code {p.proc.returncode}); see {p.log_path}")
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}; {self.last_statuses()}")

    def last_statuses(self) -> str:
        """The newest status of every node, for an error message."""
        last = {s.name: s.message for s in self.statuses}
        return "last status: " + ("; ".join(f"{k}: {v}" for k, v in last.items()) or "none received")

    def report_of(self, stamp: int) -> dict | None:
        """The plant's tracking report of the trajectory stamped ``stamp`` seconds (its key-value pairs)."""
        from diagnostic_msgs.msg import DiagnosticStatus

        source = f"trajectory stamp {stamp}.000000000"
        for s in self.statuses:
            values = {kv.key: kv.value for kv in s.values}
            if s.level == DiagnosticStatus.OK and values.get("source") == source:
                return values
        return None

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


def _trajectory(r: np.ndarray, stamp: int, *, effort: bool) -> bytes:
    """A reference message: positions only (for feedforward_node), or with velocities and no effort (feedback only)."""
    from .core.trajectory_codec import encode_joint_trajectory

    n = r.size
    ns = np.arange(n, dtype=np.int64) * 1_000_000
    extra = {} if effort else {"velocities": discrete_derivatives(r, 1000.0, 1)[1][:, None]}
    return encode_joint_trajectory(stamp_sec=stamp, stamp_nanosec=0, frame_id="", joint_names=["joint"],
                                   sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000, positions=r[:, None], **extra)


class _Run:
    """The processes and the client of one demo run."""

    def __init__(self, out: Path, settings: DemoSettings, open_loop: bool):
        self.out, self.settings, self.open_loop = out, settings, open_loop
        self.domain, self.client = _quiet_domain()
        # Each node process computes in one torch thread by itself (threads.one_torch_thread): the trainers
        # share the two cores.
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain), PYTHONUNBUFFERED="1")
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.procs: list[NodeProcess] = []
        self.phases: dict[str, float] = {}

    def start(self, exe: str, *params: str, name: str | None = None) -> NodeProcess:
        args = [a for p in params for a in ("-p", p)]
        if name:
            args = ["-r", f"__node:={name}", *args]
        proc = NodeProcess(exe, *args, env=self.env, log_path=self.out / "logs" / f"{name or exe}.log", cwd=self.out)
        self.procs.append(proc)
        return proc

    def stop(self, procs) -> None:
        for p in procs:
            p.stop()
            self.procs.remove(p)

    def close(self) -> None:
        for p in list(self.procs):
            p.stop()
        self.client.close()

    def plant_parameters(self) -> list[str]:
        if self.open_loop:
            return ["realtime_factor:=0.0"]
        gains = pd_gains(StribeckPlant().mass, self.settings.bandwidth_hz)
        return [f"kp:={gains.kp!r}", f"kd:={gains.kd!r}", f"encoder_resolution:={self.settings.encoder_resolution!r}",
                f"realtime_factor:={self.settings.realtime_factor!r}"]


def _excite(run: _Run) -> Path:
    """Phase 1: the excitation through the closed loop, recorded; returns the bag."""
    c, t0 = run.client, time.monotonic()
    bag = run.out / "recording"
    recorder = run.start("recorder_node", f"out:={bag}", f"stop_after_idle_sec:={RECORDER_IDLE_SEC!r}")
    c.spin_until(lambda: c.node.count_publishers("recording_done") >= 1, 60, "the recorder", run.procs)
    reference = run.start("reference_node", "mode:=excitation", "wait_for_recorder:=true", "start_delay:=0.5",
                          f"excitation_moves:={run.settings.moves}")
    c.spin_until(lambda: c.announced["recording_done"], run.settings.timeouts["excite"], "the recording", run.procs)
    run.stop([recorder, reference])
    # The plant counts its joint states once it has published the whole excitation: wait for that count,
    # so that a bag closed early shows as fewer messages than were sent, not as a count of 0.
    seen = len(c.statuses)
    c.spin_until(lambda: (_plant_count(c, since=seen) or 0) > 0, 60, "the plant's count of joint states", run.procs)
    sent, got = _plant_count(c, since=seen), _recorded_count(bag)
    if got != sent:
        raise RuntimeError(f"the recording holds {got} of the {sent} joint states the plant published")
    run.phases["excite"] = time.monotonic() - t0
    return bag


def _plant_count(client: _Client, *, since: int = 0) -> int | None:
    """How many joint states the plant has published, from its latest status after ``since``."""
    for s in reversed(client.statuses[since:]):
        values = {kv.key: kv.value for kv in s.values}
        if s.name.endswith("plant_node") and "joint_states" in values:
            return int(values["joint_states"])
    return None


def _recorded_count(bag: Path) -> int:
    import yaml

    with open(bag / "metadata.yaml") as fh:
        return int(yaml.safe_load(fh)["rosbag2_bagfile_information"]["message_count"])


def _train(run: _Run, dataset: Path) -> dict[str, Path]:
    """Phase 2: one trainer_node process per filter, two at a time; returns the model files."""
    c, t0 = run.client, time.monotonic()
    paths = {cost: run.out / f"filter_{cost}.safetensors" for cost, _ in FILTERS}  # as REPLACED names them
    trainers = []
    for cost, _ in FILTERS:
        paths[cost].unlink(missing_ok=True)
        params = [f"dataset_path:={dataset}", f"model_path:={paths[cost]}", f"cost:={cost}", "train_on_start:=true",
                  *run.settings.training]
        if not run.open_loop:
            params.append(f"lowpass_hz:={run.settings.lowpass_hz!r}")
        trainers.append(run.start("trainer_node", *params, name=f"trainer_{cost}"))
    c.spin_until(lambda: all(str(p) in c.announced["model_updated"] for p in paths.values()),
                 run.settings.timeouts["train"], "three trained filters", trainers)
    run.stop(trainers)
    run.phases["train"] = time.monotonic() - t0
    return paths


def _track(run: _Run, stamp: int, r: np.ndarray, *, through_feedforward: bool) -> dict:
    c = run.client
    publisher = c.pub_reference if through_feedforward else c.pub_command
    publisher.publish(_trajectory(r, stamp, effort=through_feedforward))
    c.spin_until(lambda: c.report_of(stamp) is not None and stamp in c.responses,
                 run.settings.timeouts["deploy"] + r.size / 1000.0, f"the tracking of reference {stamp}", run.procs)
    values = c.report_of(stamp)
    return {"rms": float(values["rms"]), "max_abs": float(values["max_abs"]),
            "feedback_share": float(values["feedback_share"]), "saturated": int(values["saturated"]),
            "e": r - c.responses[stamp], "r": r}


def _handshake(run: _Run, r: np.ndarray, timeout: float = 60.0) -> None:
    """Send a short reference through feedforward_node until the plant reports it.

    Matching is not symmetric in DDS: the client can see both nodes before
    feedforward_node's writer has matched the plant's reader, and a setpoint
    sent in between reaches nobody.  One report proves the whole chain.
    """
    c, deadline, stamp = run.client, time.monotonic() + timeout, 0
    while time.monotonic() < deadline:
        stamp += 1
        c.pub_reference.publish(_trajectory(r[:500], stamp, effort=True))
        try:
            c.spin_until(lambda: any(c.report_of(k) is not None for k in range(1, stamp + 1)), 2.0,
                         "the handshake", run.procs)
            return
        except TimeoutError:
            continue
    raise TimeoutError(f"no setpoint went through feedforward_node to the plant within {timeout:.0f} s; "
                       f"{c.last_statuses()}")


def _deploy(run: _Run, paths: dict[str, Path]) -> dict:
    """Phase 3: every filter (and feedback alone) on the similar and dissimilar references, in closed loop."""
    c, t0 = run.client, time.monotonic()
    ff = run.start("feedforward_node", f"model_directory:={run.out}")
    c.spin_until(lambda: c.pub_reference.get_subscription_count() >= 1 and c.pub_command.get_subscription_count() >= 1,
                 60, "the feedforward and plant nodes", run.procs)
    refs = {name: reference(bounds)[1] for name, bounds in REFERENCES.items()}
    results, stamp, chain_checked = {}, 100, False
    configs = ([] if run.open_loop else [FEEDBACK_ONLY]) + FILTERS
    for key, _ in configs:
        if key != FEEDBACK_ONLY[0]:
            before = len(c.announced["model_loaded"])
            c.pub_model.publish(__import__("std_msgs.msg", fromlist=["String"]).String(data=str(paths[key])))
            c.spin_until(lambda: len(c.announced["model_loaded"]) > before and
                         c.announced["model_loaded"][-1] == str(paths[key]), 30, f"the {key} filter loaded", run.procs)
            if not chain_checked:
                _handshake(run, refs["similar"])
                chain_checked = True
        for name, r in refs.items():
            stamp += 1
            results.setdefault(key, {})[name] = _track(run, stamp, r, through_feedforward=key != FEEDBACK_ONLY[0])
    run.stop([ff])
    run.phases["deploy"] = time.monotonic() - t0
    return results


def _write_report(out: Path, results: dict, run: _Run, total: float) -> str:
    labels = dict(([] if run.open_loop else [FEEDBACK_ONLY]) + FILTERS)
    lines = ["| configuration | similar: RMS e [m] | similar: max abs e [m] | similar: feedback share "
             "| dissimilar: RMS e [m] | dissimilar: max abs e [m] | dissimilar: feedback share |",
             "|---|---|---|---|---|---|---|"]
    for key, label in labels.items():
        s, d = results[key]["similar"], results[key]["dissimilar"]
        lines.append(f"| {label} | {s['rms']:.3e} | {s['max_abs']:.3e} | {s['feedback_share']:.4f} "
                     f"| {d['rms']:.3e} | {d['max_abs']:.3e} | {d['feedback_share']:.4f} |")
    table = "\n".join(lines)
    (out / "tracking.md").write_text(table + "\n")
    summary = {key: {ref: {m: v[m] for m in ("rms", "max_abs", "feedback_share", "saturated")}
                     for ref, v in res.items()} for key, res in results.items()}
    (out / "tracking.json").write_text(json.dumps(
        {"closed_loop": not run.open_loop, "results": summary, "phases_sec": run.phases, "total_sec": total,
         "settings": {k: v for k, v in vars(run.settings).items() if k != "timeouts"}}, indent=2))
    _figure(out / "tracking.png", results, labels)
    return table


def run_demo(out_dir: "str | os.PathLike", *, quick: bool = False, open_loop: bool = False,
             settings: DemoSettings | None = None) -> int:
    """Run the demo; returns the exit status."""
    started = time.monotonic()
    settings = settings or (DemoSettings.quick() if quick else DemoSettings())
    out = results_directory(Path(out_dir).resolve(), replaces=REPLACED, what="the demo's results",
                            report=("tracking.json", ("closed_loop", "results", "settings")))
    (out / "logs").mkdir(parents=True, exist_ok=True)
    run = _Run(out, settings, open_loop)
    print(f"pgnn-ffw demo ({'open' if open_loop else 'closed'} loop): ROS_DOMAIN_ID={run.domain}, results in {out}")
    try:
        run.start("plant_node", *run.plant_parameters())
        if open_loop:
            dataset = out / "paper_dataset.csv"
            write_dataset(paper_dataset(), dataset)
        else:
            (out / "recording").exists() and _remove_tree(out / "recording")
            dataset = _excite(run)
            print(f"excited and recorded {dataset} in {run.phases['excite']:.0f} s")
        paths = _train(run, dataset)
        print(f"trained {len(paths)} filters through trainer_node in {run.phases['train']:.0f} s")
        results = _deploy(run, paths)
    finally:
        run.close()
    total = time.monotonic() - started
    print(_write_report(out, results, run, total))
    phases = ", ".join(f"{k} {v:.0f} s" for k, v in run.phases.items())
    print(f"wrote {out / 'tracking.png'}; the demo took {total:.0f} s ({phases})")
    return 0


def _remove_tree(path: Path) -> None:
    import shutil

    shutil.rmtree(path)


def _figure(path: Path, results: dict, labels: dict) -> None:
    from .plotting import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5))
    for row, ref_name in enumerate(REFERENCES):
        any_res = next(iter(results.values()))[ref_name]
        t = np.arange(any_res["r"].size) / 1000.0
        axes[row, 0].plot(t, any_res["r"], "k", lw=1.5)
        axes[row, 0].set_ylabel(f"{ref_name}\nr [m]")
        for i, (key, label) in enumerate(labels.items()):
            e = np.abs(results[key][ref_name]["e"])
            axes[row, 1].semilogy(t, np.maximum(e, 1e-12), color=f"C{i}", lw=0.8, label=label)
        axes[row, 1].set_ylabel("|e| = |r − y| [m]")
        for ax in axes[row]:
            ax.grid(True, which="both")
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=7)
    save_figure(fig, path)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_demo(sys.argv[1] if len(sys.argv) > 1 else "results"))
