"""Finding the worker processes a test is about to kill (from /proc, no psutil)."""
from __future__ import annotations

import os
from pathlib import Path


def worker_pids(marker: bytes, parent: int | None = None, exclude: bytes = b"resource_tracker") -> list[int]:
    """Processes whose command line contains ``marker`` but not ``exclude`` (and, if given, whose
    parent is ``parent``), this process excepted."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if marker in cmd and exclude not in cmd and (parent is None or ppid == parent):
            pids.append(int(d.name))
    return pids
