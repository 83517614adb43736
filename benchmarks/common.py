# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every benchmark shares: targets, tables, percentiles, process memory."""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Target", "table", "percentiles", "rss_mb", "peak_rss_mb", "status_bytes",
           "reset_peak_rss", "MEASURED_MALLOC_ENV", "timed", "parser", "private_domain", "emit", "machine_speed",
           "SPEED_LOOP_ADDITIONS"]


@dataclass
class Target:
    """A performance target, the figure measured for it, and whether it is met."""

    name: str
    figure: str
    met: bool

    def row(self) -> list[str]:
        return [self.name, self.figure, "met" if self.met else "MISSED"]


def table(headers, rows) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


#: The fixed pure-Python workload of :func:`machine_speed`: this many additions.
SPEED_LOOP_ADDITIONS = 2_000_000


def machine_speed(repeat: int = 3) -> float:
    """Milliseconds (the best of ``repeat``) of :data:`SPEED_LOOP_ADDITIONS` additions in a Python loop.

    A figure of the machine alone, no package code: a virtual machine's speed
    comes and goes in phases, and this tells a reader which phase a run met.
    """
    best = float("inf")
    for _ in range(repeat):
        t, total = time.perf_counter(), 0
        for i in range(SPEED_LOOP_ADDITIONS):
            total += i
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def percentiles(samples) -> dict:
    a = np.asarray(samples, dtype=np.float64)
    return {"p1": float(np.percentile(a, 1)), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def rss_mb(pid: int | None = None) -> float:
    """The resident set size of a process (this one by default) [MB], from /proc."""
    with open(f"/proc/{pid or os.getpid()}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def status_bytes(field: str) -> int:
    """A memory field of this process's /proc/self/status (``VmRSS``, ``VmHWM``) [bytes]."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"no {field} in /proc/self/status")


def reset_peak_rss() -> int:
    """Reset this process's peak RSS (VmHWM) to its current RSS (Linux ≥ 4.0); returns that RSS [bytes].

    ``status_bytes("VmHWM")`` afterwards, less what this returns, is the peak
    that what runs in between added: what ran before (imports, building the
    input) no longer hides it under an earlier, higher peak.
    """
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    return status_bytes("VmRSS")


# A fixed mmap threshold turns off glibc's adaptive one, which would keep large freed blocks in the heap
# and so count memory that is free as held: set it in the environment of a process whose peak is measured.
MEASURED_MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": "65536"}


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed(fn, repeat: int = 1) -> float:
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--smoke", action="store_true", help="the smallest sizes: a check that the script runs")
    p.add_argument("--targets-json", metavar="PATH", help="also write the targets as JSON (for run_all)")
    return p


def emit(main, argv=None) -> int:
    """Run a benchmark's ``main``, print its targets as a table, and write them where ``--targets-json`` says."""
    import json
    import sys

    argv = sys.argv[1:] if argv is None else argv
    targets = main(argv)
    print()
    print(table(["target", "measured", ""], [t.row() for t in targets]))
    where = argparse.ArgumentParser(add_help=False)
    where.add_argument("--targets-json")
    path = where.parse_known_args(argv)[0].targets_json
    if path:
        with open(path, "w") as fh:
            json.dump([vars(t) for t in targets], fh)
    return 0


#: How long a domain must stay empty of other nodes before a benchmark takes it, and how many to draw.
QUIET_CHECK_SEC, DOMAIN_TRIES = 1.0, 5


def private_domain() -> int:
    """A ROS domain of this benchmark's own: ``PGNN_BENCH_DOMAIN`` (run_all sets it), else one drawn at random.

    A node of another program in it would answer the benchmark's references too and spoil its figures, so
    the domain must show no other node for :data:`QUIET_CHECK_SEC`: a drawn one is drawn again, up to
    :data:`DOMAIN_TRIES` times; run_all's is refused, naming the nodes.
    """
    import random

    from pgnn_ffw_ros.nodes.common import other_nodes

    given = os.environ.get("PGNN_BENCH_DOMAIN")
    busy = {}
    for _ in range(1 if given else DOMAIN_TRIES):
        domain = int(given) if given else random.SystemRandom().choice(
            [d for d in range(102, 201) if d not in busy])  # outside the tests' range (20-100)
        with ros_client("bench_domain_check", domain) as (node, ex):
            others = other_nodes(node, ex, QUIET_CHECK_SEC)
        if not others:
            return domain
        busy[domain] = others
    found = "; ".join(f"domain {d}: {', '.join(names[:4])}" for d, names in busy.items())
    raise RuntimeError(f"other ROS nodes run in the benchmark's domain ({found}); stop them first")


@contextlib.contextmanager
def ros_client(name: str, domain_id: int):
    """``(node, executor)`` of a client node on a private Context in ``domain_id``, shut down on exit.

    The client keeps freed memory for reuse, as the package's nodes do
    (:func:`~pgnn_ffw_ros.nodes.common.reuse_freed_memory`): otherwise glibc maps
    fresh pages for every large answer it takes, and the client's page faults,
    not the path under test, add 1.2 ms at the median to a 0.7 MB
    JointTrajectory (benchmarks/README.md).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from pgnn_ffw_ros.nodes.common import reuse_freed_memory

    reuse_freed_memory()

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(domain_id))
    node = rclpy.create_node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        yield node, ex
    finally:
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
