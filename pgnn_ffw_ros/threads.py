# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""torch's thread pool, set for a process of this package (a node, ``pgnn-ffw``).

A setting for the whole process, so the library's functions never apply it:
the process entry points do (:func:`~pgnn_ffw_ros.nodes.common.run_node`,
:func:`~pgnn_ffw_ros.cli.main`).
"""

from __future__ import annotations

import os
import sys

__all__ = ["one_torch_thread", "THREAD_VARIABLES"]

#: Variables by which a user sets torch's thread count for a process; where one is set, it is left alone.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_torch_thread(environ: "dict | None" = None, *, before_import: bool = False) -> bool:
    """Have torch compute in one thread in this process, unless a variable of :data:`THREAD_VARIABLES` is set.

    By default torch's own pool takes every core for each operation on more
    than 32,768 values, one hidden layer of a 1e4-sample reference.  On the
    2-core machine its pool had two threads, and the network at 1e5 samples
    took 3.2–5.3 ms in them against 4.7–8.0 ms in one (medians of 100 calls in
    turns, three runs): a feedforward_node with ``compute_threads: 1`` computed on both
    cores, and with ``compute_threads: 2`` its two blocks each split again.  A node
    process keeps to the threads its parameters give it (feedforward_node's
    ``compute_threads``), since the machine's other nodes need their cores.
    A training's result then does not depend on the machine's core count
    either, and ``pgnn-ffw train`` gives trainer_node's model: J_P on the
    paper's dataset (100 L-BFGS iterations) ended 6e-4 apart in θ with one
    thread and with two.

    With ``before_import`` and torch not imported yet, torch is not imported
    here: ``OMP_NUM_THREADS=1`` goes into ``environ``, which torch reads at its
    import, whenever the process first needs it.  A node refusing its
    parameters then never pays torch's import (2 s and 185 MB of
    feedforward_node's start on the 2-core machine).  The variable is only
    for a process that starts no other process of the package.  OpenBLAS
    reads it too, at its load: numpy's, loaded by then, keeps its threads,
    and scipy's own, which feedforward_node loads with its model, takes one
    (no difference in the filter's time at 1e5 samples showed through the
    noise of three runs each).
    Returns whether it applied.
    """
    environ = os.environ if environ is None else environ
    if any(name in environ for name in THREAD_VARIABLES):
        return False
    if before_import and "torch" not in sys.modules:
        environ["OMP_NUM_THREADS"] = "1"
        return True
    import torch  # the callers are processes that compute with it (see run_node)

    torch.set_num_threads(1)
    return True
