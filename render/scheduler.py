"""Size Blender's task scheduler to the Cycles threads a worker is given.

Blender sizes its TBB task scheduler once, when bpy is first imported, from the CPUs the process
may run on. A worker told to render with fewer threads than that (``render.threads`` = 1 on a
2-core machine, or one of several ``launch`` workers) then keeps spare TBB workers that spin
(``sched_yield``) while the Cycles threads render: measured on 2 cores, 5 samples at 1 thread
took 25 CPU-s with them and 15 without, in the same wall time.

:func:`import_bpy` therefore imports bpy under a CPU affinity of ``threads`` CPUs and restores the
original affinity of every thread of the process right after, so nothing stays pinned: the
scheduler keeps its size and the operating system places the threads as before.
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
from types import ModuleType

log = logging.getLogger(__name__)


def import_bpy(threads: int = 0) -> ModuleType:
    """``import bpy`` with Blender's scheduler sized for ``threads`` CPUs (0: every CPU the process
    may use). A no-op beyond the import when bpy is imported already (its scheduler has its size)
    or the platform has no CPU affinity."""
    full = os.sched_getaffinity(0) if hasattr(os, "sched_setaffinity") else set()
    if "bpy" in sys.modules or not 0 < threads < len(full):
        import bpy

        return bpy
    os.sched_setaffinity(0, set(sorted(full)[:threads]))
    try:
        import bpy
    finally:
        # Threads started during the import inherited the narrow mask: give every one the full mask.
        for tid in os.listdir("/proc/self/task") if os.path.isdir("/proc/self/task") else [0]:
            with contextlib.suppress(OSError, ValueError):
                os.sched_setaffinity(int(tid), full)
    log.debug("bpy imported with its scheduler sized for %d of %d CPUs", threads, len(full))
    return bpy
