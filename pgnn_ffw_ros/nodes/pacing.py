# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Playing samples out at a fixed rate from a dedicated thread, with absolute deadlines.

An rclpy timer fires from the executor, between callbacks and behind the GIL,
and its period drifts with the time each tick takes (benchmarks/bench_stream.py
measures it).  :class:`Pacer` instead computes every deadline from the start,
``t_k = t_0 + k / rate``, sleeps until shortly before it and spins the last
stretch, so a late tick never delays the next ones.  A tick that falls more than
a whole period behind is counted as missed; the samples are still sent, in
order, none skipped.

Sleeping gives the CPU away, and on a virtual machine a sleeping thread can
wake several milliseconds late (benchmarks/bench_stream.py measured 0.2–0.4%
of 1 kHz intervals longer than 1.5 ms on the 2-core CI machine).  There,
almost none of a sleeping loop's late intervals had waited for a CPU (Linux's
schedstat): the wake-up itself came late, which no scheduling policy in the
guest removes.  With ``busy_wait`` the thread spins the whole period instead:
no wake-up latency, at the price of one core while samples are queued; what a
spinning thread's late intervals had waited for was a CPU, held by the
machine's other threads.

Every paced stream shortens the interpreter's GIL switch interval
(process-wide) to 0.1 ms, so that another thread busy in Python gives the GIL
back to the waking or spinning one within that time rather than the default
5 ms.  At normal priority, sleeping, 1 kHz streams out of feedforward_node had
16, 16, 13 and 19 intervals over 1.5 ms in 10,000 with the default interval,
and 5, 11, 3 and 4 with the short one (alternating, on the 2-core machine).

With ``priority`` (1–99) the sleeping thread runs under Linux's ``SCHED_FIFO``
at that priority, as ros2_control's controller_manager runs its loop: a waking
real-time thread takes its core from every normal thread at once, where a
normal one may queue behind them.  On the 2-core CI machine it left a sixth
to a half as many late 1 kHz intervals, and none in its latest runs
(benchmarks/README.md), so it is the node's default (:data:`DEFAULT_PRIORITY`),
tried as controller_manager tries its own: refused, the thread runs at normal
priority and :attr:`Pacer.priority_error` says why.  It needs permission (root,
CAP_SYS_NICE or an ``rtprio`` limit).  The spin before each
deadline takes at most :data:`_SPIN_SHARE` of a period, so that a real-time
thread leaves its core to the others most of the time at any rate.  A
busy-waiting thread stays at normal priority whatever ``priority`` says: a
thread spinning at real-time priority starves the DDS threads that deliver
its samples (50 ms gaps, measured there).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from typing import Callable

from ..core.errors import OptionError

__all__ = ["Pacer", "sleep_until", "spin_time", "paced", "check_pacing", "set_realtime_priority", "MAX_PRIORITY",
           "DEFAULT_PRIORITY"]

# Sleep until this long before a deadline, then spin: sleep overshoots by ~0.1 ms.
_SPIN = 3e-4
# ...but spin for at most this share of a period.
_SPIN_SHARE = 0.3
# The GIL switch interval while a stream is paced [s].
_STREAM_SWITCH_INTERVAL = 1e-4
# SCHED_FIFO's highest priority on Linux.
MAX_PRIORITY = 99
# The stream thread's priority unless told otherwise: below controller_manager's 50, so that the
# controllers it feeds are never held up by it.
DEFAULT_PRIORITY = 40


def check_pacing(*, priority: int) -> None:
    """Refuse a priority outside 0 (normal scheduling) and 1–99 (``SCHED_FIFO``).

    Raises
    ------
    OptionError
        Naming ``priority`` (the node's ``stream_thread_priority``).
    """
    if not 0 <= priority <= MAX_PRIORITY:
        raise OptionError(f"the stream thread's priority must be 0 (normal scheduling) or 1–{MAX_PRIORITY}, got "
                          f"{priority}", option="stream_thread_priority")


def set_realtime_priority(priority: int) -> str | None:
    """Run the calling thread under ``SCHED_FIFO`` at ``priority``; returns why not, or None.

    On Linux, ``sched_setscheduler`` with pid 0 applies to the calling thread
    only.  The refusal is returned, not raised: a stream that is not real time
    still plays every sample.
    """
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no SCHED_FIFO"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except OSError as exc:
        return (f"SCHED_FIFO at priority {priority} was refused ({exc.strerror or exc}): give the user an rtprio "
                f"limit of at least {priority} (/etc/security/limits.conf, as for ros2_control) or CAP_SYS_NICE, "
                f"or set stream_thread_priority to 0 for normal scheduling")
    return None


def spin_time(period: float) -> float:
    """How long before a deadline :func:`sleep_until` stops sleeping: ``min(_SPIN, _SPIN_SHARE · period)``."""
    return min(_SPIN, _SPIN_SHARE * period)


def sleep_until(deadline: float, *, busy_wait: bool = False, spin: float = _SPIN) -> None:
    """Wait until ``time.perf_counter()`` reaches ``deadline``: a coarse sleep, then a spin of ``spin`` seconds.

    ``busy_wait`` spins all the way, never giving the CPU away.
    """
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > spin and not busy_wait:
            time.sleep(left - spin)


def paced(n: int, rate: float, emit: Callable[[int], None], *, stop: threading.Event | None = None,
          busy_wait: bool = False) -> int:
    """Call ``emit(k)`` for ``k = 0 … n−1`` on the grid ``t_0 + k / rate`` (``rate`` 0: at once).

    Returns the number of ticks that started more than a period late.  Stops
    early when ``stop`` is set.  ``busy_wait``: spin between ticks (:func:`sleep_until`).
    """
    period = 1.0 / rate if rate > 0 else 0.0
    start, missed, spin = time.perf_counter(), 0, spin_time(period)
    for k in range(n):
        if stop is not None and stop.is_set():
            break
        if period:
            deadline = start + k * period
            if time.perf_counter() - deadline > period:
                missed += 1
            sleep_until(deadline, busy_wait=busy_wait, spin=spin)
        emit(k)
    return missed


class Pacer:
    """Calls ``emit(item)`` for each queued item at ``rate`` Hz (``rate`` 0: as fast as possible).

    Items are queued with :meth:`extend`; the thread starts on the first one and
    keeps the grid while the queue is not empty.  ``max_queued`` bounds the
    queue: :meth:`extend` refuses what does not fit (returns False).
    ``busy_wait``: spin between ticks instead of sleeping; ``priority`` (1–99):
    run the sleeping thread under ``SCHED_FIFO`` (see the module; a busy-waiting
    thread, or one at ``rate`` 0, never sleeps: it stays at normal priority, and
    :attr:`priority` is then 0).
    :attr:`priority_error` is None once the priority holds, or says why it
    does not; the constructor returns after the thread has tried.
    """

    def __init__(self, emit: Callable, rate: float, *, max_queued: int, name: str = "pacer",
                 busy_wait: bool = False, priority: int = 0):
        check_pacing(priority=priority)
        self._emit = emit
        self.rate = float(rate)
        self.busy_wait = bool(busy_wait)
        self.priority = 0 if self.busy_wait or self.rate <= 0 else int(priority)  # these never sleep
        self.priority_error: str | None = None
        if self.rate > 0 and sys.getswitchinterval() > _STREAM_SWITCH_INTERVAL:
            sys.setswitchinterval(_STREAM_SWITCH_INTERVAL)
        self.max_queued = int(max_queued)
        self._queue: deque = deque()
        self._cond = threading.Condition()
        self._stop = False
        self.missed = 0
        self.sent = 0
        started = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(started,), name=name, daemon=True)
        self._thread.start()
        started.wait()

    def extend(self, items) -> bool:
        items = list(items)
        with self._cond:
            if len(self._queue) + len(items) > self.max_queued:
                return False
            self._queue.extend(items)
            self._cond.notify()
        return True

    @property
    def queued(self) -> int:
        with self._cond:
            return len(self._queue)

    def stop(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout)

    def _next(self):
        with self._cond:
            while not self._queue and not self._stop:
                self._cond.wait()
            return None if self._stop else self._queue.popleft()

    def _run(self, started: threading.Event) -> None:
        if self.priority:
            self.priority_error = set_realtime_priority(self.priority)
        started.set()
        period = 1.0 / self.rate if self.rate > 0 else 0.0
        start, k, spin = None, 0, spin_time(period)
        while True:
            item = self._next()
            if item is None:
                return
            now = time.perf_counter()
            if start is None or (period and now - (start + k * period) > period):
                if start is not None:
                    self.missed += int((now - (start + k * period)) / period)
                start, k = now, 0  # a fresh grid after an idle queue or a missed tick
            if period:
                sleep_until(start + k * period, busy_wait=self.busy_wait, spin=spin)
            try:
                self._emit(item)
            except Exception:  # the context is shutting down
                return
            self.sent += 1
            k += 1
            with self._cond:
                if not self._queue:
                    start = None  # idle: the next item starts a new grid
