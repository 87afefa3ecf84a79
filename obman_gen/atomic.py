"""Atomic file writes: write to a temporary name in the same folder, then rename.

A reader (or a resumed run) never sees a half-written file: either the old
content or the complete new one. The file gets the mode a plain ``open()`` would
give it (0666 less the umask), not ``mkstemp``'s private 0600: datasets and grasp
files live on shared filesystems and must be readable by the rest of the lab.
The data is fsynced before the rename, so a crash cannot leave a complete-looking
name over empty blocks.
"""
from __future__ import annotations

import contextlib
import json
import os
import pickle
import tempfile
import threading
from pathlib import Path
from typing import Any, Iterator

_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process umask (read from /proc where possible: setting it to query it races other threads)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _umask_lock:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    """Make the rename itself durable (not every filesystem allows fsync on a folder)."""
    try:
        _fsync_path(path)
    except OSError:
        pass


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    ``suffix`` keeps the extension for writers that infer the format from it
    (default: the target's own suffix). ``fsync``: flush the data to disk before the
    rename (off only for files that are cheap to redo).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=(path.suffix if suffix is None else suffix) + ".tmp", dir=path.parent)
    tmp_path = Path(tmp)
    try:
        try:
            os.fchmod(fd, 0o666 & ~current_umask())
        finally:
            os.close(fd)
        yield tmp_path
        if fsync:
            _fsync_path(tmp_path)
        os.replace(tmp_path, path)
        if fsync:
            _fsync_dir(path.parent)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_bytes(path: str | os.PathLike, data: bytes, fsync: bool = True) -> None:
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str, fsync: bool = True) -> None:
    write_bytes(path, text.encode("utf-8"), fsync=fsync)


def write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2, fsync: bool = True) -> None:
    write_text(path, json.dumps(obj, indent=indent, sort_keys=False) + "\n", fsync=fsync)


def write_pickle(path: str | os.PathLike, obj: Any, protocol: int = 2, fsync: bool = True) -> None:
    """Pickle ``obj`` atomically (protocol 2 by default so Python 2 era tools read it)."""
    write_bytes(path, pickle.dumps(obj, protocol=protocol), fsync=fsync)
