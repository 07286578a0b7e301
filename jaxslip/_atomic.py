"""Atomic file writes: a temporary file in the target's folder, fsync, then `os.replace`.

A reader (or a process started after a kill) sees either the old file or the complete new one,
never a torn one; a kill mid-write leaves at most a temporary file whose name starts with "." and
ends with ".tmp", which `remove_temporaries` clears.

A write that runs out of space (ENOSPC, or EDQUOT: a full disk or quota) deletes its temporary
file, leaves the target as it was and raises `DiskFullError`, an `OSError` whose message names the
file, the folder and the space left there; callers add what is kept and how to go on.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

TEMPORARY_SUFFIX = ".tmp"


_FULL = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}


class DiskFullError(OSError):
    """A write found no space left (ENOSPC/EDQUOT); the file it was replacing is unchanged."""

    def __str__(self) -> str:
        return self.strerror or super().__str__()


def _is_full(error: BaseException) -> bool:
    # h5py and some libraries re-raise the C library's failure with errno unset, its text kept.
    return isinstance(error, OSError) and (
        error.errno in _FULL
        or "No space left on device" in str(error)
        or "Disk quota exceeded" in str(error)
    )


def _free_space(folder: Path) -> str:
    try:
        free = float(shutil.disk_usage(folder).free)
    except OSError:
        return "unknown space"
    if free < 1024:
        return f"{free:.0f} bytes"
    for unit in ("KiB", "MiB", "GiB"):
        free /= 1024
        if free < 1024 or unit == "GiB":
            break
    return f"{free:.1f} {unit}"


def disk_full(path: Path, error: OSError) -> DiskFullError:
    """The `DiskFullError` of a write to `path` that ran out of space."""
    path = Path(path)
    return DiskFullError(
        errno.ENOSPC,
        f"no space left on the device of {path.parent} to write {path.name} "
        f"({_free_space(path.parent)} free there; {type(error).__name__}: "
        f"{error.strerror or error}); {path} was left as it was",
    )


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
    and move it to `path` in one step (on an exception the temporary file is deleted; running out
    of space raises `DiskFullError`)."""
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
    except DiskFullError:
        raise
    except OSError as error:
        if _is_full(error):
            raise disk_full(path, error) from error
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


def write_atomically(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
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
