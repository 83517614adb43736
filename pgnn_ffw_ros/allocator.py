# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The C library's allocator, set for a process of this package (a node, ``pgnn-ffw``).

A setting for the whole process, so the library's functions never apply it:
the process entry points do (:func:`~pgnn_ffw_ros.nodes.common.run_node`,
:func:`~pgnn_ffw_ros.cli.main`).
"""

from __future__ import annotations

import ctypes
import os
import sys

__all__ = ["reuse_freed_memory", "release_freed_memory"]

#: glibc ``mallopt`` settings of :func:`reuse_freed_memory`: no block gets a mapping of its own, so every
#: block comes from the heap, and up to 256 MB of freed heap is kept rather than returned to the system.
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
_TRIM_THRESHOLD_BYTES = 256 << 20


def reuse_freed_memory() -> bool:
    """Have glibc reuse freed large blocks instead of mapping fresh pages for every message.

    By default glibc gives every block of more than 128 kB (of more than 32 MB
    once its threshold has adapted) its own mapping and unmaps it when freed,
    so each large message (a 1e5-sample reference is 0.8 MB, its
    JointTrajectory answer 7 MB) and each temporary array of the filter pays a
    page fault per 4 kB, on every message: at N = 1e5 that was most of the
    JointTrajectory encoder's time.  Training is the same: one J_P training on
    the paper's dataset took 50,000 page faults in 400 L-BFGS iterations, and
    7 with this; at 1e6 samples, whose activations (40 MB each) pass any
    threshold, 15 iterations took 1.15–1.27 M faults and 5.6–6.1 s of system
    time, against 0.10–0.18 M and 0.75–0.88 s.  So no block is mapped on its own: kept on
    the heap, the same memory serves the next message or step.  The resident
    set then stays at its high water mark, which a node serving references of
    a bounded size reaches after the first ones; beyond 256 MB, freed memory at
    the heap's top goes back to the system.  Nothing is changed where the C
    library is not glibc, or where a ``MALLOC_*`` variable or ``GLIBC_TUNABLES``
    already says how to allocate.  Returns whether it applied.
    """
    if "GLIBC_TUNABLES" in os.environ or any(name.startswith("MALLOC_") for name in os.environ):
        return False
    mallopt = _glibc("mallopt")
    return mallopt is not None and bool(mallopt(_M_MMAP_MAX, 0)) and bool(
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES))


def release_freed_memory() -> bool:
    """Give the memory that is free in the heap back to the system (glibc's ``malloc_trim``).

    With :func:`reuse_freed_memory` a process keeps what a large job freed: a
    training on 5e5 samples left the process at 630 MB, against 345 MB after
    this (434 MB under glibc's defaults).  A node calls it when such a job
    ends, not per message.  Returns whether memory was released; ``False``
    where the C library is not glibc.
    """
    malloc_trim = _glibc("malloc_trim")
    return malloc_trim is not None and bool(malloc_trim(0))


def _glibc(name: str):
    """The function ``name`` of glibc in this process, or ``None`` where the C library is another (musl has neither)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return getattr(ctypes.CDLL(None), name)
    except (OSError, AttributeError):
        return None
