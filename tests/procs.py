"""Finding the worker processes a test is about to kill (from /proc, no psutil): only processes
the test itself started (descendants of a pid it launched), never anyone else's."""
from __future__ import annotations

import os
from pathlib import Path


def _table() -> dict[int, tuple[int, bytes]]:
    """pid -> (ppid, command line) for every readable process."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        out[int(d.name)] = (ppid, cmd)
    return out


def descendants(root: int, table: dict[int, tuple[int, bytes]] | None = None) -> set[int]:
    """Every process below ``root`` in the parent tree (``root`` excluded)."""
    table = _table() if table is None else table
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = set(), [root]
    while todo:
        for c in children.get(todo.pop(), ()):
            if c not in found:
                found.add(c)
                todo.append(c)
    return found


def worker_pids(marker: bytes, parent: int, exclude: bytes = b"resource_tracker",
                direct: bool = True) -> list[int]:
    """Processes started by ``parent`` (its children; with ``direct=False`` any descendant) whose
    command line contains ``marker`` but not ``exclude``, this process excepted. ``parent`` is
    required: a test kills only what it launched."""
    table = _table()
    below = descendants(parent, table)
    return sorted(pid for pid in below
                  if pid != os.getpid() and marker in table[pid][1] and exclude not in table[pid][1]
                  and (not direct or table[pid][0] == parent))


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is neither a zombie nor dead."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")
