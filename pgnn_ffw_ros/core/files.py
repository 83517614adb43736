# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
r"""Writing and reading files safely: outputs that lose nothing, atomic replacement, stale temporaries, bounded reads.

A reader never sees half a file: :func:`atomic_write` writes a temporary file
beside the target (``.NAME.tmpPID``), ``fsync``\ s it and renames it over the
target (the file a link names; a device or a FIFO is written into instead).
A process killed during the write leaves its temporary behind; the next write
to the same target removes the temporaries of processes that no longer exist.
Errors name the target, never the temporary.

What may be replaced is one rule, :func:`check_output`, which the adapters
apply before they compute: never one of the command's inputs, and an existing
file only where it is recognisably the kind of file being written (a model
over a model), so that a mistyped ``--out`` cannot destroy a recording.  A
command that writes files of fixed names into a directory (the study, the
EMPS report, the demo) claims it with :func:`results_directory`: it replaces
those files only in a directory that :data:`RESULTS_MARKER` marks as
pgnn-ffw's results, or that holds an earlier run's report.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Callable, Collection, Sequence

from .errors import PGNNError

__all__ = ["atomic_write", "check_output", "missing_directory", "output_directory", "results_directory",
           "RESULTS_MARKER", "remove_stale_temporaries", "read_bytes_limited"]

#: The file that marks a directory as pgnn-ffw's results: its commands replace their own files there.
RESULTS_MARKER = ".pgnn-ffw"


def _temporary(path: Path, pid: int) -> Path:
    return path.with_name(f".{path.name}.tmp{pid}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(path: "str | os.PathLike") -> list[Path]:
    """Delete ``.NAME.tmpPID`` files beside ``path`` whose process is gone; returns what was removed."""
    path = Path(path)
    prefix = f".{path.name}.tmp"
    removed = []
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        suffix = entry.name[len(prefix):]
        if not entry.name.startswith(prefix) or not suffix.isdigit():
            continue
        pid = int(suffix)
        if pid == os.getpid() or _pid_alive(pid):
            continue
        try:
            entry.unlink()
            removed.append(entry)
        except OSError:
            pass
    return removed


def missing_directory(path: Path) -> str:
    """Why ``path``'s directory cannot take it: it does not exist, or it is a file."""
    parent = path.parent
    return f"{path}: {parent} is not a directory" if parent.exists() else \
        f"{path}: directory {parent} does not exist"


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (or cannot be examined): not the same existing file
        return False


def check_output(path: "str | os.PathLike", *, what: str, replaceable: "bool | Callable[[Path], bool]",
                 inputs: "Sequence[str | os.PathLike | None]" = (), error: type[PGNNError] = PGNNError,
                 hint: str = "") -> Path:
    """Refuse an output path whose write would lose data or fail, before anything is computed.

    Refused, with a message naming ``path`` (and ``hint``, one more way out, where a file would be destroyed):

    * one of ``inputs`` (the same file, through links and other spellings);
    * a directory, or a path whose directory does not exist;
    * an existing, non-empty file, unless ``replaceable`` is ``True`` or a
      function that recognises it as a ``what`` (``replaceable(path)``).  An
      empty file holds nothing to lose.

    Returns ``path``.  The write itself is still :func:`atomic_write`'s.
    """
    path = Path(path)
    for given in inputs:
        if given is not None and (_same_file(path, Path(given)) or path.absolute() == Path(given).absolute()):
            raise error(f"{path}: is also an input of this command ({given}), and writing would destroy it: "
                        f"write the {what} to another path")
    if path.is_dir():
        raise error(f"{path}: is a directory; give the path of the {what} to write")
    if not path.parent.is_dir():
        raise error(missing_directory(path))
    try:
        existing = path.stat()
    except FileNotFoundError:
        return path
    except OSError as exc:
        raise error(f"{path}: cannot examine it ({exc.strerror or exc})") from None
    if not existing.st_size or replaceable is True or (callable(replaceable) and replaceable(path)):
        return path
    why = "exists" if replaceable is False else f"exists and is not a {what}"
    ways = ["write to another path", "remove the file first", *([hint] if hint else [])]
    advice = ", ".join(ways[:-1]) + ("," if len(ways) > 2 else "") + f" or {ways[-1]}"
    raise error(f"{path}: {why}, so writing would destroy it: {advice}")


def output_directory(path: "str | os.PathLike", *, what: str, error: type[PGNNError] = PGNNError) -> Path:
    """``path`` as a directory to write ``what`` into, made with its parents where missing.

    Refused with ``error`` naming ``path``: a file (or anything else that is not a directory) there, or a
    directory that cannot be made (no permission, a full disk).
    """
    path = Path(path)
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        raise error(f"{path}: is not a directory; give a directory for {what}")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"{path}: cannot make the directory for {what} ({exc.strerror or exc})") from None
    return path


def results_directory(path: "str | os.PathLike", *, replaces: Sequence[str], what: str,
                      report: tuple[str, Collection[str]] | None = None,
                      error: type[PGNNError] = PGNNError) -> Path:
    """``path`` as the directory a command writes its files ``replaces`` into, claimed for pgnn-ffw's results.

    Refused with ``error``, before anything is written, where one of those
    names exists in a directory that is neither marked (:data:`RESULTS_MARKER`)
    nor holds an earlier run's ``report`` (a JSON file's name, and keys its
    object has: the command's own report, from before the marker): it may be a
    user's file of the same name.  Otherwise the directory is made
    (:func:`output_directory`) and marked, so that the command's next run there
    replaces its files.
    """
    path = Path(path)
    if path.is_dir() and not (path / RESULTS_MARKER).is_file():
        found = [name for name in replaces if os.path.lexists(path / name)]
        if found and not (report and _holds_report(path / report[0], report[1])):
            raise error(f"{path / found[0]}: exists, and {path} is not a directory of pgnn-ffw's results (it has no "
                        f"{RESULTS_MARKER}), so {what} would replace it: give --out a new or empty directory")
    output_directory(path, what=what, error=error)
    marker = path / RESULTS_MARKER
    if not marker.is_file():
        try:
            marker.write_text("pgnn-ffw's results: its commands (demo, reproduce, emps) replace their own files "
                              "here\n")
        except OSError as exc:
            raise error(f"{marker}: cannot write ({exc.strerror or exc})") from None
    return path


def _holds_report(path: Path, keys: Collection[str]) -> bool:
    """Whether ``path`` is a JSON object with every one of ``keys``."""
    import json

    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(report, dict) and set(keys) <= set(report)


def atomic_write(path: "str | os.PathLike", write: Callable, *, binary: bool = False,
                 error: type[PGNNError] = PGNNError) -> Path:
    """Create or replace ``path`` with what ``write(file)`` writes, atomically.

    A symbolic link is written through: the file it names is replaced, and
    the link stays.  What cannot be replaced, a device or a FIFO
    (``/dev/null``, ``/dev/stdout`` on a terminal or a pipe), is written into
    as it is: replacing it would put a regular file in its place.

    Raises ``error`` naming ``path`` when the directory is missing or the
    write fails (a full disk, no permission); the old file is then intact.
    """
    path = Path(path)
    options = {} if binary else {"newline": "", "encoding": "utf-8"}
    try:
        info = path.stat()  # through links
    except FileNotFoundError:
        info = None
    except OSError as exc:  # a loop of links
        raise error(f"{path}: cannot examine it ({exc.strerror or exc})") from None
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise error(f"{path}: is a directory")
    if info is not None and not stat.S_ISREG(info.st_mode):
        try:
            with open(path, "wb" if binary else "w", **options) as fh:
                write(fh)
        except BrokenPipeError:
            raise  # a pipe's reader that stopped reading (``| head``) is not a failed write
        except OSError as exc:
            raise error(f"{path}: cannot write ({exc.strerror or exc})") from None
        return path
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    if not target.parent.is_dir():
        raise error(missing_directory(target) if target == path else f"{path}: {missing_directory(target)}")
    remove_stale_temporaries(target)
    tmp = _temporary(target, os.getpid())
    try:
        with open(tmp, "wb" if binary else "w", **options) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        raise error(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if tmp.exists():
            try:
                tmp.unlink()
            except OSError:
                pass
    return path


def read_bytes_limited(path: "str | os.PathLike", *, limit: int, what: str, error: type[PGNNError]) -> bytes:
    """The whole content of ``path`` read into memory (never memory-mapped), refusing files over ``limit`` bytes.

    Reading a copy means a file rewritten in place while it is read gives a
    parse error later, never a fault in a memory map (SIGBUS).
    """
    path = Path(path)
    try:
        # Non-blocking, so that opening a FIFO returns at once instead of waiting for a writer (a node would hang).
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as fh:
            info = os.fstat(fd)
            if stat.S_ISDIR(info.st_mode):
                raise IsADirectoryError
            if not stat.S_ISREG(info.st_mode):  # a FIFO or a device (/dev/zero never ends)
                raise error(f"{path}: not a regular file, so not a {what}")
            if info.st_size > limit:
                raise error(f"{path}: {info.st_size} bytes, larger than the {limit}-byte limit for a {what}")
            data = fh.read(limit + 1)
    except FileNotFoundError:
        why = "a symbolic link to no file (its target is missing)" if path.is_symlink() else f"no such {what}"
        raise error(f"{path}: {why}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(f"{path}: larger than the {limit}-byte limit for a {what}")
    return data
