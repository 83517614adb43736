# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The pacing of streamed samples on an absolute grid (``nodes/pacing.py``), without ROS."""

import os
import sys
import threading
import time

import pytest

from pgnn_ffw_ros.core.errors import OptionError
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


def _stream(pacer_kwargs, n=20, rate=1000.0):
    """Items through a Pacer at 1 kHz; each emit records the thread's scheduling policy and priority."""
    seen, done = [], threading.Event()

    def emit(item):
        seen.append((item, os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
        if item == n - 1:
            done.set()

    p = pacing.Pacer(emit, rate, max_queued=100, **pacer_kwargs)
    try:
        assert p.extend(range(n))
        assert done.wait(10)
    finally:
        p.stop()
    return p, seen


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no SCHED_FIFO on this platform")
def test_a_priority_runs_the_stream_thread_under_sched_fifo_or_says_why_not():
    main_policy = os.sched_getscheduler(0)
    p, seen = _stream({"priority": 7})
    assert [item for item, _, _ in seen] == list(range(20))
    if p.priority_error is None:  # permitted here (root, CAP_SYS_NICE or an rtprio limit)
        assert {(policy, prio) for _, policy, prio in seen} == {(os.SCHED_FIFO, 7)}
    else:
        assert "rtprio" in p.priority_error and all(policy == main_policy for _, policy, _ in seen)
    assert os.sched_getscheduler(0) == main_policy  # the thread's own, not the process's
    _, seen = _stream({})
    assert {policy for _, policy, _ in seen} == {main_policy}


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no SCHED_FIFO on this platform")
def test_a_refused_priority_still_plays_every_sample_and_names_the_remedy(monkeypatch):
    def refuse(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(pacing.os, "sched_setscheduler", refuse)
    p, seen = _stream({"priority": 40})
    assert [item for item, _, _ in seen] == list(range(20))
    assert p.priority_error.startswith("SCHED_FIFO at priority 40 was refused (Operation not permitted)")
    assert "rtprio limit of at least 40" in p.priority_error


@pytest.mark.parametrize("kwargs, match", [({"priority": 100}, "1–99, got 100"), ({"priority": -1}, "got -1")])
def test_a_pacing_that_cannot_work_is_refused(kwargs, match):
    with pytest.raises(OptionError, match=match) as err:
        pacing.Pacer(lambda item: None, 1000.0, max_queued=10, **kwargs)
    assert err.value.option == "stream_thread_priority"


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no SCHED_FIFO on this platform")
def test_a_thread_that_never_sleeps_stays_at_normal_priority_whatever_the_priority():
    main_policy = os.sched_getscheduler(0)
    p, seen = _stream({"priority": pacing.DEFAULT_PRIORITY, "busy_wait": True})
    assert p.priority == 0 and p.priority_error is None
    assert [item for item, _, _ in seen] == list(range(20))
    assert {policy for _, policy, _ in seen} == {main_policy}
    p, seen = _stream({"priority": pacing.DEFAULT_PRIORITY}, rate=0.0)  # as fast as possible: never sleeps either
    assert p.priority == 0 and {policy for _, policy, _ in seen} == {main_policy}


@pytest.mark.parametrize("rate, spin", [(100.0, 3e-4), (1000.0, 3e-4), (2000.0, 1.5e-4), (10_000.0, 3e-5)])
def test_the_spin_before_a_deadline_is_at_most_a_share_of_the_period(rate, spin, monkeypatch):
    """A real-time thread spinning most of each period would starve the threads that deliver its samples."""
    assert pacing.spin_time(1.0 / rate) == pytest.approx(spin, rel=1e-12)
    spins, real = [], pacing.sleep_until

    def recording(deadline, *, busy_wait=False, spin=pacing._SPIN):
        spins.append(spin)
        real(deadline, busy_wait=busy_wait, spin=spin)

    monkeypatch.setattr(pacing, "sleep_until", recording)
    pacing.paced(3, rate, lambda k: None)
    done = threading.Event()
    p = pacing.Pacer(lambda item: item == 2 and done.set(), rate, max_queued=10)
    try:
        assert p.extend(range(3)) and done.wait(5)
    finally:
        p.stop()
    assert len(spins) == 6 and spins == pytest.approx([spin] * 6, rel=1e-12)  # both wait so, paced and the Pacer


@pytest.mark.parametrize("kwargs", [{}, {"priority": pacing.DEFAULT_PRIORITY}, {"busy_wait": True}])
def test_a_paced_stream_shortens_the_gil_switch_interval_in_every_mode(kwargs):
    """A waking stream thread would otherwise wait up to 5 ms for the GIL behind another thread in Python."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(5e-3)
    try:
        pacing.Pacer(lambda item: None, 0.0, max_queued=10, **kwargs).stop()
        assert sys.getswitchinterval() == 5e-3  # as fast as possible: nothing to wake for
        pacing.Pacer(lambda item: None, 1000.0, max_queued=10, **kwargs).stop()
        assert sys.getswitchinterval() == pytest.approx(pacing._STREAM_SWITCH_INTERVAL)
    finally:
        sys.setswitchinterval(before)
