"""Atomic output: write beside the destination, then rename into place.

`atomic_path` and `write_text_atomic` do it for one file, `atomic_dir` for a command's output
folder (checked first by `check_output_dir`). `output_lock` keeps a second run from writing into
the same folder at once: an advisory `flock` on ``.<name>.lock`` beside it, which the system
releases when its process ends, however it ends, so a killed run's lock never blocks.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

from bestview_drake.errors import BestviewError


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yields a temporary path beside `path`; renames it onto `path` if the block succeeds.

    On an exception the temporary file is removed and `path` is left as it was, so a crash
    never leaves a lost or half-written output. The file gets the usual permissions (0666 less
    the umask), not mkstemp's 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=suffix or path.suffix, prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Writes text to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


class OutputError(BestviewError):
    """An output path cannot be written: it is a file where a folder is expected, or read-only."""


def check_output_dir(path: str | Path, flag: str = "--out") -> Path:
    """Checks, before any work, that `path` can become an output folder written by `atomic_dir`.

    It must be a folder or not exist yet, and the folder that holds it (or the nearest existing
    folder above, where it will be created) must be writable: the outputs are written beside it
    first, then renamed into place. Raises OutputError naming `flag`, the path and what was expected.
    """
    path = Path(path)
    what = f"{flag} {path}"
    if path.resolve() in (Path.cwd(), *Path.cwd().parents):
        raise OutputError(f"{what}: is the current folder or holds it; expected a folder of its own for the outputs")
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what}: is a file; expected a folder (an existing one, or one to create)")
    parent = path.resolve().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{what}: {parent} is a file; expected a folder to create {path.name} in")
    for folder in (parent, *([path] if path.is_dir() else [])):
        if not _writable(folder):
            raise OutputError(f"{what}: {'it' if folder == path else f'the folder {folder}'} is read-only; "
                              "expected a folder this user can write")
    return path


def _writable(folder: Path) -> bool:
    """Whether a file can be created in `folder` (tried: os.access says yes to root on a read-only mount)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".bestview-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.remove(probe)
    return True


class OutputBusy(OutputError):
    """The output folder is being written by another run (it holds the folder's lock)."""


#: The output folders whose locks this process holds: resolved path -> [lock file descriptor, depth].
_held: dict[Path, list] = {}


@contextlib.contextmanager
def output_lock(path: str | Path, flag: str = "--out") -> Iterator[None]:
    """Holds the lock of the output folder `path` for the block; re-entrant in one process.

    Raises OutputBusy naming `flag`, the path and the process writing it when another process holds
    the lock. The lock file ``.<name>.lock`` (beside `path`) holds that process's id and command.
    """
    path = Path(path).resolve()
    if path in _held:
        _held[path][1] += 1
        try:
            yield
        finally:
            _held[path][1] -= 1
        return
    lock = path.parent / f".{path.name}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise OutputBusy(f"{flag} {path}: is being written by {holder}; wait for it to end or choose "
                             "another folder") from None
        try:  # the file may have been removed by the run that held it before: lock the one at the path
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    command = " ".join(Path(a).name for a in sys.argv[:2])
    os.pwrite(fd, f"process {os.getpid()} ({command}, since {time.strftime('%H:%M:%S')})\n".encode(), 0)
    _held[path] = [fd, 1]
    try:
        yield
    finally:
        del _held[path]
        with contextlib.suppress(OSError):
            os.remove(lock)  # before the unlock: a run waiting on this file then takes a new one
        os.close(fd)


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yields a temporary folder beside `path` to write the outputs into; renames it onto `path`
    if the block succeeds.

    The temporary folder is named ``.<name>.incomplete-<random>``. On an exception (Ctrl-C
    included) it is removed and `path` is left as it was, so an interrupted run never leaves a
    complete-looking output folder; a run killed outright leaves only the hidden ``.incomplete``
    folder. When `path` already exists, the new folder replaces it, and the entries of the old one
    that the run did not write again (other runs' files) are moved into the new one.
    """
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    with output_lock(path, "output folder"), _temporary_dir(path) as tmp:
        yield tmp


@contextlib.contextmanager
def _temporary_dir(path: Path) -> Iterator[Path]:
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.incomplete-", dir=path.parent))
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's is 0700
        _replace_dir(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _replace_dir(new: Path, path: Path) -> None:
    """Renames `new` onto `path`; an existing `path`'s entries that `new` lacks are kept."""
    if not path.exists():
        os.rename(new, path)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
    os.rename(path, old / path.name)
    os.rename(new, path)
    for entry in (old / path.name).iterdir():
        if not os.path.lexists(path / entry.name):
            os.rename(entry, path / entry.name)
    shutil.rmtree(old, ignore_errors=True)
