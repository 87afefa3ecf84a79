"""Advisory file locks (``fcntl.flock``): the kernel drops a lock when its holder dies, so a
killed or requeued job never leaves a stale lock behind."""
from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import socket
import time
from pathlib import Path
from typing import Iterator


class LockBusy(RuntimeError):
    """Another live process holds the lock; ``holder`` says who (as it wrote it)."""

    def __init__(self, path: Path, holder: str):
        super().__init__(f"{path} is held by {holder or 'another process'}")
        self.path, self.holder = path, holder


@contextlib.contextmanager
def file_lock(path: str | os.PathLike, blocking: bool = True) -> Iterator[Path]:
    """Hold an exclusive lock on ``path`` (created if needed) for the ``with`` block.

    ``blocking=False`` raises :class:`LockBusy` at once when another process holds it.
    The holder writes its pid, host and start time into the file for that message.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise LockBusy(path, os.pread(fd, 512, 0).decode("utf-8", "replace").strip()) from None
        info = f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}"
        with contextlib.suppress(OSError):  # the lock holds even if the note cannot be written (disk full)
            os.ftruncate(fd, 0)
            os.pwrite(fd, info.encode() + b"\n", 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
