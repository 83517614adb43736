# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Whole commands of a user, run in the background of the test session while the other tests run.

A test module lists its commands in ``BACKGROUND_COMMANDS`` (the name of the module's fixture that waits for
the command → a function of the output directory that gives the argv).  conftest starts every command that
a selected test needs as soon as the session has collected, one at a time, and the fixture of that name
waits for its result (:func:`command_result` makes it; ``background_commands.result(name)`` is the wait).  These
commands (the demo, an example, the benchmarks' smoke run) spend most of their time in imports and in
waiting on nodes, and their tests only read what they printed and wrote.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

#: Below the tests beside them (0), above the claims' trainings (10): the tests keep their timing, and
#: the commands take the second core before the trainings do.
NICENESS = 5
#: A command that has not ended by then is interrupted (SIGINT, as Ctrl-C: it stops the nodes it started).
TIMEOUT_SEC = 400.0
#: After SIGINT, how long a command has to stop its nodes before its process group is killed.
STOP_GRACE_SEC = 20.0


@dataclass
class CommandRun:
    """One command: its argv, its output directory, and once it has ended, its status and output."""

    name: str
    argv: list[str]
    out: Path
    ended: threading.Event = field(default_factory=threading.Event)
    returncode: int | None = None
    stdout: str = ""
    stderr: str = ""
    seconds: float = 0.0
    error: BaseException | None = None

    def output(self) -> str:
        """The last of its stdout and stderr, for an assertion's message."""
        return f"{self.name}: {self.argv}\n--- stdout\n{self.stdout[-5000:]}\n--- stderr\n{self.stderr[-3000:]}"


class BackgroundCommands:
    """Runs the commands added before :meth:`start` one after another, in a thread of its own."""

    def __init__(self):
        self._runs: dict[str, CommandRun] = {}
        self._thread = threading.Thread(target=self._run_all, name="background commands", daemon=True)
        self._proc: subprocess.Popen | None = None
        self._lock = threading.Lock()
        self._stopping = False
        self._root: Path | None = None  # made by the first add (the claims' workers import conftest, and add none)

    def add(self, name: str, argv_of: Callable[[Path], list]) -> None:
        """Queue a command (once; the first module to name it gives its argv)."""
        if name not in self._runs:
            if self._root is None:
                self._root = Path(tempfile.mkdtemp(prefix="pgnn-background-"))
            out = self._root / name
            out.mkdir()
            self._runs[name] = CommandRun(name, [str(a) for a in argv_of(out)], out)

    def start(self) -> None:
        if self._runs and not self._thread.is_alive():
            self._thread.start()

    def result(self, name: str) -> CommandRun:
        """Wait for a command to end, and give its run (a command that no selected test's fixture names raises)."""
        run = self._runs.get(name)
        if run is None:
            raise LookupError(f"no background command {name!r} was started: the fixture that waits for it must "
                              "have its name, and its module must list it in BACKGROUND_COMMANDS")
        run.ended.wait()
        if run.error is not None:
            raise run.error
        return run

    def stop(self, *, keep_outputs: bool = False) -> Path | None:
        """Interrupt the running command, cancel the others and wait for the thread.

        The outputs are removed, or with ``keep_outputs`` (a session that failed) kept, and their directory
        returned, so that a failed command's logs can be read.
        """
        with self._lock:
            self._stopping = True
            proc = self._proc
        if proc is not None:
            _interrupt(proc)
        if self._thread.is_alive():
            self._thread.join(STOP_GRACE_SEC + 10.0)
        if self._root is None or keep_outputs:
            return self._root
        shutil.rmtree(self._root, ignore_errors=True)
        return None

    def _run_all(self) -> None:
        nice_program = shutil.which("nice")
        nice = [nice_program, "-n", str(NICENESS)] if nice_program else []
        for run in self._runs.values():
            try:
                with self._lock:
                    if self._stopping:
                        raise RuntimeError("the test session ended before this command started")
                    # A session of its own: on a timeout its whole group, and only it, is interrupted.
                    self._proc = subprocess.Popen(nice + run.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                  text=True, cwd=run.out, start_new_session=True)
                started = time.monotonic()
                try:
                    run.stdout, run.stderr = self._proc.communicate(timeout=TIMEOUT_SEC)
                except subprocess.TimeoutExpired:
                    _interrupt(self._proc)
                    run.stdout, run.stderr = self._proc.communicate()
                    run.stderr += f"\n[background] interrupted after {TIMEOUT_SEC:.0f} s"
                run.returncode, run.seconds = self._proc.returncode, time.monotonic() - started
            except BaseException as exc:  # handed to the test that waits for it
                run.error = exc
            finally:
                with self._lock:
                    self._proc = None
                run.ended.set()


def command_result(name: str):
    """A module fixture named ``name`` that waits for the background command of that name and gives its run.

    A module lists the command in ``BACKGROUND_COMMANDS`` and binds this to the same name, e.g.
    ``demo_run = command_result("demo_run")``.
    """
    @pytest.fixture(scope="module", name=name)
    def wait(background_commands) -> CommandRun:
        return background_commands.result(name)

    return wait


def _interrupt(proc: subprocess.Popen) -> None:
    """SIGINT to the command's process group (its nodes stop), then SIGKILL if it has not ended."""
    for sig, wait in ((signal.SIGINT, STOP_GRACE_SEC), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue
