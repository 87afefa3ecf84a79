"""Blender's task scheduler is sized to the worker's Cycles threads (render/scheduler.py), and no
thread stays pinned. Each case runs in a fresh interpreter: bpy sizes its scheduler once per process."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("bpy")

# TBB's own answer (oneTBB r1::max_concurrency of the default arena), read through ctypes from the
# libtbb bpy loaded, and the CPU affinity of every thread of the process after the import.
_PROBE = r"""
import ctypes, json, os, sys
from render.scheduler import import_bpy
import_bpy(int(sys.argv[1]))
path = next((l.split()[-1] for l in open("/proc/self/maps") if "libtbb.so" in l), None)
f = getattr(ctypes.CDLL(path), "_ZN3tbb6detail2r115max_concurrencyEPKNS0_2d115task_arena_baseE", None) if path else None
if f is None:
    print("PROBE_SKIP no oneTBB max_concurrency in this bpy (" + str(path) + ")")
    sys.exit(0)
f.restype, f.argtypes = ctypes.c_int, [ctypes.c_void_p]
masks = [sorted(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")]
print("PROBE " + json.dumps({"concurrency": f(None), "masks": masks}))
"""


def _probe(threads: int) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE, str(threads)], capture_output=True, text=True, timeout=120,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    skip = next((x for x in out.stdout.splitlines() if x.startswith("PROBE_SKIP ")), None)
    if skip is not None:
        pytest.skip(skip[len("PROBE_SKIP "):])
    line = next((x for x in out.stdout.splitlines() if x.startswith("PROBE ")), None)
    assert line is not None, out.stderr[-3000:]
    return json.loads(line[len("PROBE "):])


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs CPU affinity and at least 2 CPUs")
def test_bpy_scheduler_takes_the_worker_threads_and_no_thread_stays_pinned():
    full = sorted(os.sched_getaffinity(0))
    one = _probe(1)
    assert one["concurrency"] == 1  # no spare TBB workers to spin beside a 1-thread Cycles render
    assert one["masks"] and all(m == full for m in one["masks"]), one["masks"]
    every = _probe(0)  # render.threads = 0: all cores, the import untouched
    assert every["concurrency"] == len(full)
    assert all(m == full for m in every["masks"])
