"""Child processes that die with their parent.

A worker whose parent was killed (``kill -9``, an OOM kill, a scheduler's preemption) must not
go on rendering: a rerun of the same shard would race it for the same files.
"""
from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys

log = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent exits (Linux), and exit now if the
    parent is already gone (it may have died before the request was made)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
                log.warning("prctl(PR_SET_PDEATHSIG) failed (errno %d); relying on polling", ctypes.get_errno())
        except (OSError, AttributeError) as exc:
            log.warning("prctl unavailable (%s); relying on polling", exc)
    exit_if_orphaned(parent_pid)


def exit_if_orphaned(parent_pid: int) -> None:
    """Exit at once (no cleanup: the parent's rerun owns the files now) if ``parent_pid`` is no
    longer this process's parent. Polled between samples where prctl is not available."""
    if os.getppid() != parent_pid:
        os._exit(3)
