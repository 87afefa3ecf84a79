"""Ray engine: one Ray task per object batch / render shard, on a local instance or a cluster.

Ray does the scheduling, retries and worker recycling: tasks are declared with
``max_retries`` (a dead worker or a raised exception re-runs the task, which resumes) and
``max_calls`` (a worker process exits after that many tasks, freeing what Blender leaked).
Progress events travel through a ``ray.util.queue.Queue`` actor to the driver's one bar.

On a cluster every node needs obman-gen installed in the same Python and the paths of the
config (manifests, assets, output) on a shared filesystem.
"""
from __future__ import annotations

import time

from .progress import Progress
from .tasks import Task, TaskResult, run_task


def _ray_task(cfg_dict: dict, task: Task, threads: int, events) -> TaskResult:
    def report(kind: str, key: str, n: int) -> None:
        events.put_nowait((kind, key, n))

    return run_task(cfg_dict, task, report, threads=threads)


class RayEngine:
    name = "ray"

    def __init__(self, address: str | None = None, jobs: int = 0, retries: int = 2, recycle: int = 0,
                 cpus_per_task: float = 1.0, gpus_per_task: float = 0.0):
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise RuntimeError("--engine ray needs Ray: pip install 'obman-gen[ray]' (or pip install ray)") from exc
        self.address, self.jobs, self.retries, self.recycle = address, jobs, max(0, retries), max(0, recycle)
        self.cpus_per_task, self.gpus_per_task = cpus_per_task, gpus_per_task
        self._started_here = False

    def connect(self) -> None:
        import ray

        if ray.is_initialized():
            return
        kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if self.address:
            ray.init(address=self.address, **kw)
        else:  # a local instance sized to --jobs (all cores by default)
            ray.init(num_cpus=self.jobs or None, **kw)
        self._started_here = True

    def describe(self) -> str:
        import ray

        res = ray.cluster_resources()
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        return (f"ray {'cluster at ' + self.address if self.address else 'local instance'}: {nodes} node(s), "
                f"{res.get('CPU', 0):g} CPUs, {res.get('GPU', 0):g} GPUs")

    def check_gpus(self) -> None:
        import ray

        if self.gpus_per_task > 0 and ray.cluster_resources().get("GPU", 0) < self.gpus_per_task:
            raise RuntimeError(f"render.device asks for a GPU but the Ray cluster reports "
                               f"{ray.cluster_resources().get('GPU', 0):g} GPUs; start the workers with GPUs "
                               f"(ray start --num-gpus=N) or set render.device=CPU")

    def execute(self, cfg_dict: dict, tasks: list[Task], threads: int, progress: Progress) -> dict[str, TaskResult | str]:
        import ray
        from ray.util.queue import Queue

        self.connect()
        self.check_gpus()
        events = Queue(actor_options={"num_cpus": 0})
        opts = dict(num_cpus=self.cpus_per_task, num_gpus=self.gpus_per_task, max_retries=self.retries,
                    retry_exceptions=True)
        if self.recycle:
            opts["max_calls"] = self.recycle
        remote = ray.remote(**opts)(_ray_task)
        refs = {remote.remote(cfg_dict, t, threads, events): t.key for t in tasks}
        out: dict[str, TaskResult | str] = {}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
                self._drain(events, progress)
                for ref in ready:
                    key = refs.pop(ref)
                    try:
                        out[key] = ray.get(ref)
                        progress.finished(out[key])
                    except ray.exceptions.RayError as exc:  # retries exhausted
                        first = str(exc).strip().splitlines()
                        out[key] = f"{type(exc).__name__}: {first[-1] if first else ''} (after {self.retries + 1} attempts)"
            time.sleep(0.2)
            self._drain(events, progress)
        finally:
            ray.kill(events.actor)
        return out

    @staticmethod
    def _drain(events, progress: Progress) -> None:
        import ray

        try:
            n = events.qsize()
        except ray.exceptions.RayActorError:  # the progress queue's process died: the tasks go on unseen
            return
        if not n:
            return
        for kind, key, val in events.get_nowait_batch(n):
            if kind == "start":
                if progress.starts[key]:  # a second start of a task: Ray retried it
                    progress.retried(key, f"attempt {progress.starts[key] + 1} (worker pid {val})")
            progress.event(kind, key, val)

    def close(self) -> None:
        import ray

        if self._started_here and ray.is_initialized():
            ray.shutdown()
