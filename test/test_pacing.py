# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The pacing of streamed samples on an absolute grid (``nodes/pacing.py``), without ROS."""

import threading
import time

import pytest

from pgnn_ffw_ros.nodes import pacing


@pytest.mark.parametrize("busy_wait", [False, True])
def test_every_tick_is_emitted_in_order_and_none_before_its_slot(busy_wait):
    stamps = []
    start = time.perf_counter()
    missed = pacing.paced(30, 1000.0, lambda k: stamps.append((k, time.perf_counter())), busy_wait=busy_wait)
    assert [k for k, _ in stamps] == list(range(30))
    # the grid starts when paced does: no tick may go out before t_0 + k / rate
    assert all(t >= start + k * 1e-3 for k, t in stamps)
    assert isinstance(missed, int) and 0 <= missed <= 30


def test_busy_waiting_never_gives_the_cpu_away(monkeypatch):
    def no_sleep(seconds):
        raise AssertionError("slept while busy-waiting")

    monkeypatch.setattr(pacing.time, "sleep", no_sleep)
    assert pacing.paced(5, 1000.0, lambda k: None, busy_wait=True) >= 0
    with pytest.raises(AssertionError, match="slept"):
        pacing.paced(5, 1000.0, lambda k: None)  # sleeping is the default


def test_a_stop_ends_the_stream_early():
    stop, emitted = threading.Event(), []

    def emit(k):
        emitted.append(k)
        if k == 3:
            stop.set()

    pacing.paced(100, 1000.0, emit, stop=stop)
    assert emitted == [0, 1, 2, 3]
