"""The resumable store of a scan: one small file per finished task, beside the output file.

`scan.nc` is built from the folder `scan.nc.partial/`:

- `manifest.json`: the scan's settings, their hash and the task layout (which points each task
  runs), written once, when the scan starts.
- `task-00012.npz`: the results of task 12 (plain arrays, no pickles), written atomically as soon as
  the task is finished.

Every file is written to a temporary file and moved into place (`_atomic.py`), so a kill at any
moment (SIGINT, SIGKILL, power loss after the fsync) leaves only complete files and perhaps a
`.tmp` file, which the next start deletes. A full disk stops the scan with `DiskFullError`: the
task being written leaves no file, the earlier ones are untouched. Started again with the same
settings, a scan loads the finished tasks and runs the others with the stored layout, so the final
dataset is the one an uninterrupted scan writes. Settings that differ from the manifest's are
refused with a message that names them. Two scans must not share a store at the same time.
"""

from __future__ import annotations

import io
import json
import shutil
import warnings
from pathlib import Path

import numpy as np

from .._atomic import (
    DiskFullError,
    remove_temporaries,
    write_atomically,
    write_bytes_atomically,
)

FORMAT = "jaxslip.scan-store"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
_EVENTS_PREFIX = "events."


class ScanConfigurationError(ValueError):
    """A store (or checkpoint) belongs to a run with other settings: refuse to mix them."""


def store_path(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".partial")


def _task_file(folder: Path, index: int) -> Path:
    return folder / f"task-{index:05d}.npz"


def _differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    keys = sorted(set(old) | set(new))
    out = []
    for key in keys:
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key} ({json.dumps(a)} there, {json.dumps(b)} now)")
    return out


def encode_result(result: dict) -> dict[str, np.ndarray]:
    """A task result as flat arrays (events concatenated over points, with per-point counts)."""
    arrays = {name: np.asarray(value) for name, value in result.items() if name != "events"}
    if "events" in result:
        per_point = result["events"]
        arrays[_EVENTS_PREFIX + "count"] = np.array([len(e["moment"]) for e in per_point], np.int64)
        for name in per_point[0] if per_point else ():
            arrays[_EVENTS_PREFIX + name] = np.concatenate([e[name] for e in per_point])
    return arrays


def decode_result(arrays: dict[str, np.ndarray]) -> dict:
    result = {}
    for name, value in arrays.items():
        if name.startswith(_EVENTS_PREFIX):
            continue
        result[name] = value.item() if value.ndim == 0 else value
    if _EVENTS_PREFIX + "count" in arrays:
        counts = arrays[_EVENTS_PREFIX + "count"]
        bounds = np.concatenate([[0], np.cumsum(counts)])
        fields = [
            n[len(_EVENTS_PREFIX) :]
            for n in arrays
            if n.startswith(_EVENTS_PREFIX) and n != _EVENTS_PREFIX + "count"
        ]
        result["events"] = [
            {f: arrays[_EVENTS_PREFIX + f][bounds[p] : bounds[p + 1]] for f in fields}
            for p in range(counts.size)
        ]
    return result


class ScanStore:
    """The folder of finished tasks of one scan (see the module docstring).

    **Arguments:** `folder`; `config_hash` and `settings` of the scan being started; `layout`,
    the task layout to use if the store is new (a resumed store keeps its own).
    """

    def __init__(self, folder: Path, config_hash: str, settings: dict, layout: list[list[int]]):
        self.folder = Path(folder)
        self.config_hash = config_hash
        manifest = self._read_manifest()
        if manifest is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            stray = sorted(self.folder.glob("task-*.npz"))
            if stray:
                raise ScanConfigurationError(
                    f"{self.folder} holds {len(stray)} task file(s) but no readable manifest, so "
                    "they cannot be matched to a configuration; delete the folder to start over"
                )
            manifest = {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "config_hash": config_hash,
                "settings": settings,
                "layout": layout,
            }
            try:
                write_bytes_atomically(
                    self.folder / MANIFEST, json.dumps(manifest, indent=1, allow_nan=False).encode()
                )
            except DiskFullError as error:
                raise DiskFullError(
                    error.errno,
                    f"{error.strerror}; nothing has run yet: free "
                    "some space and start the scan again",
                ) from error
        elif manifest.get("config_hash") != config_hash:
            changed = _differences(manifest.get("settings", {}), settings)
            raise ScanConfigurationError(
                f"{self.folder} holds a partial scan with a different configuration "
                f"(differs in: {'; '.join(changed) or 'the settings hash'}); run the original "
                "command to finish it, or delete that folder (or choose another output) to start "
                "this scan"
            )
        remove_temporaries(self.folder)
        self.layout = [list(map(int, task)) for task in manifest["layout"]]

    def _read_manifest(self) -> dict | None:
        path = self.folder / MANIFEST
        if not path.is_file():
            return None
        try:
            manifest = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            return None
        if manifest.get("format_version", 0) > FORMAT_VERSION:
            raise ScanConfigurationError(
                f"{self.folder} was written by a newer jaxslip; finish "
                "it with that version or delete the folder"
            )
        return manifest

    def finished(self) -> dict[int, dict]:
        """Results of the finished tasks, by task index (unreadable files are dropped, warned
        about, and their tasks run again)."""
        done = {}
        for index in range(len(self.layout)):
            path = _task_file(self.folder, index)
            if not path.is_file():
                continue
            try:
                with np.load(path, allow_pickle=False) as data:
                    arrays = {name: np.array(data[name]) for name in data.files}
                result = decode_result(arrays)
                if result.get("config_hash") != self.config_hash or result["index"] != index:
                    raise ValueError("it belongs to another scan")
                if list(result["points"]) != self.layout[index]:
                    raise ValueError("its points differ from the manifest's")
            except Exception as error:  # noqa: BLE001 - a torn or foreign file: run the task again
                warnings.warn(
                    f"ignoring {path} ({type(error).__name__}: {error}); its task runs again",
                    stacklevel=2,
                )
                path.unlink(missing_ok=True)
                continue
            done[index] = result
        return done

    def write(self, result: dict) -> Path:
        """Store one finished task's result, atomically."""
        arrays = encode_result({**result, "config_hash": self.config_hash})
        buffer = io.BytesIO()
        # named, so that no key of `arrays` can be taken for it; `finished` reads no pickles
        np.savez(buffer, allow_pickle=False, **arrays)
        return write_atomically(
            _task_file(self.folder, int(result["index"])),
            lambda file: file.write(buffer.getvalue()),
        )

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
