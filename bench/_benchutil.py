"""Small helpers shared by the bench scripts: machine context, child-process peak RSS, config."""
from __future__ import annotations

import json
import os
import threading
from pathlib import Path


def load_average() -> tuple[float, float, float]:
    try:
        return os.getloadavg()
    except OSError:
        return (float("nan"),) * 3


def rss_mb() -> float:
    """Resident memory of this process now (MB)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tasks:
            try:
                kids = [int(x) for x in Path(f"/proc/{p}/task/{t}/children").read_text().split()]
            except (OSError, ValueError):
                continue
            out += kids
            todo += kids
    return out


def _hwm_mb(pid: int) -> tuple[str, float] | None:
    """(command line, peak resident memory VmHWM in MB) of a live process, None when gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return None
    for line in status.splitlines():
        if line.startswith("VmHWM:"):
            return cmd, int(line.split()[1]) / 1024
    return None


class ChildPeakRSS:
    """Polls the peak resident memory (VmHWM) of every descendant process while active.

    ``with ChildPeakRSS() as p: ...`` then ``p.peak_mb()``: the largest VmHWM seen among the
    descendants whose command line contains ``match`` (default: multiprocessing's spawned
    workers). VmHWM is monotone, so the last reading before a worker exits is its peak up to
    at most ``interval`` seconds before the end.
    """

    def __init__(self, match: str = "multiprocessing", interval: float = 0.25):
        self.match, self.interval = match, interval
        self.peaks: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _poll(self) -> None:
        for pid in _descendants(os.getpid()):
            got = _hwm_mb(pid)
            if got and self.match in got[0] and "resource_tracker" not in got[0]:
                self.peaks[pid] = max(self.peaks.get(pid, 0.0), got[1])

    def _run(self) -> None:
        while not self._stop.is_set():
            self._poll()
            self._stop.wait(self.interval)

    def __enter__(self) -> "ChildPeakRSS":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def peak_mb(self) -> float:
        return max(self.peaks.values(), default=float("nan"))


def bench_config(manifests: Path, out: Path, extra: list[str] | tuple[str, ...] = ()):
    """The default configuration with every path in a bench folder (nothing written to the repo)."""
    from obman_gen.config import load_config

    return load_config(None, [f"paths.manifests_dir={json.dumps(str(manifests))}",
                              f"paths.out_dir={json.dumps(str(out))}",
                              f"paths.assets_dir={json.dumps(str(out.parent / 'assets'))}", *extra])


def steady_figures(s) -> dict[str, float]:
    """A render ``ShardSummary`` ``s``'s steady-state figures (the samples after each worker's first,
    whose caches are filled), next to the ones with that first sample:

    * ``steady_over_render`` / ``in_samples_over_render``: wall inside the samples over wall inside
      their Cycles render calls, without / with the first sample;
    * ``warm_cpu_s_per_sample``, ``warm_wall_s_per_sample``: CPU and wall seconds per warm sample
      (all samples' figures when none is warm);
    * ``first_sample_extra_s``, ``first_sample_extra_cpu_s``: the seconds a first sample took beyond
      a warm one, a start-up cost like the worker's start (nan without both kinds).
    """
    nan = float("nan")
    k, n_warm, n_first = max(s.rendered, 1), s.warm_samples, s.rendered - s.warm_samples

    def extra(total: float, warm: float) -> float:
        return (total - warm) / n_first - warm / n_warm if n_warm and n_first > 0 else nan

    return {
        "in_samples_over_render": s.sample_seconds / s.render_seconds if s.render_seconds else nan,
        "steady_over_render": s.warm_sample_seconds / s.warm_render_seconds if s.warm_render_seconds else nan,
        "warm_cpu_s_per_sample": s.warm_cpu_seconds / n_warm if n_warm else s.cpu_seconds / k,
        "warm_wall_s_per_sample": s.warm_sample_seconds / n_warm if n_warm else s.sample_seconds / k,
        "first_sample_extra_s": extra(s.sample_seconds, s.warm_sample_seconds),
        "first_sample_extra_cpu_s": extra(s.cpu_seconds, s.warm_cpu_seconds),
    }
