"""Atomic file writes: a temporary file in the target's folder, fsync, then `os.replace`.

A reader (or a process started after a kill) sees either the old file or the complete new one,
never a torn one; a kill mid-write leaves at most a temporary file whose name starts with "." and
ends with ".tmp", which `remove_temporaries` clears.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

TEMPORARY_SUFFIX = ".tmp"


def temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}{TEMPORARY_SUFFIX}")


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a folder be opened
        descriptor = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


@contextlib.contextmanager
def replacing(path: str | os.PathLike):
    """Yield a temporary path beside `path`; once the block has written it completely, fsync it
    and move it to `path` in one step (on an exception the temporary file is deleted)."""
    path = Path(path)
    temporary = temporary_name(path)
    try:
        yield temporary
        descriptor = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.replace(temporary, path)
        _fsync_folder(path.parent)
    finally:
        if temporary.exists():
            temporary.unlink()


def write_atomically(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Call `write(file)` on a temporary file, then move it to `path` in one step."""
    with replacing(path) as temporary, open(temporary, "xb") as file:
        write(file)
    return Path(path)


def write_bytes_atomically(path: str | os.PathLike, data: bytes) -> Path:
    return write_atomically(path, lambda file: file.write(data))


def remove_temporaries(folder: Path, stem: str = "") -> int:
    """Delete the temporary files a killed writer left in `folder` (names `.{stem}*.tmp`)."""
    removed = 0
    for leftover in folder.glob(f".{stem}*{TEMPORARY_SUFFIX}"):
        with contextlib.suppress(FileNotFoundError):
            leftover.unlink()
            removed += 1
    return removed
