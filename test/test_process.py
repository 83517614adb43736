# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every node's ``main()`` does to its process before it spins (``run_node``)."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")

# A large message's worth of memory, allocated, copied and freed 20 times; prints the page faults per round.
PROBE = """
import resource, sys
from pgnn_ffw_ros.nodes.common import reuse_freed_memory
applied = reuse_freed_memory()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    bytes(bytearray(7_000_000))
before = faults()
for _ in range(20):
    buf = bytearray(7_000_000)
    out = bytes(buf)
    del buf, out
print(applied, (faults() - before) / 20)
"""


def _probe(**env):
    out = subprocess.run([sys.executable, "-c", PROBE], env=dict(os.environ, **env), capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    return out[0] == "True", float(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_message_memory_is_reused_instead_of_faulted_in_again():
    applied, faults = _probe()
    assert applied
    # 14 MB of fresh pages would be about 3,400 faults a round; reused heap memory needs none.
    assert faults < 100


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_malloc_setting_of_the_user_is_left_alone():
    applied, faults = _probe(MALLOC_MMAP_THRESHOLD_="131072")
    assert not applied
    assert faults > 1000  # glibc's own behaviour: every large block mapped afresh
    assert not _probe(MALLOC_ARENA_MAX="2")[0] and not _probe(GLIBC_TUNABLES="glibc.malloc.tcache_count=0")[0]
