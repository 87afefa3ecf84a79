"""Render throughput and memory.

1. s/sample for a 20-sample shard at 256² with default quality (8 samples + fast OIDN),
   and the ratio of total pipeline time to the time inside Cycles' render calls.
2. RSS of one worker over BENCH_RENDER_RSS_SAMPLES (default 200) samples (should stay flat).
Grasps for a few procedural objects are planned first with a reduced search.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from grasp_planner.planner import PlannerParams
from grasp_planner.run import plan_manifest
from obman_gen.config import load_config
from obman_gen.objects.manifest import build_object_manifest


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    n_rss = int(os.environ.get("BENCH_RENDER_RSS_SAMPLES", "200"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        man = tmp / "manifests"
        build_object_manifest(out_dir=man, mesh_dir=tmp / "meshes", base_seed=0, per_category=1,
                              split_fractions=(1.0, 0.0, 0.0), verbose=False)
        p = PlannerParams(simulate=False)
        p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = 8, 80, 8
        plan_manifest(man / "objects.jsonl", man / "grasps", 0, params=p, jobs=2)

        def cfg(out: Path, n: int):
            return load_config(None, [f"paths.manifests_dir={json.dumps(str(man))}",
                                      f"paths.out_dir={json.dumps(str(out))}", f"render.n_train={n}",
                                      "render.n_val=0", "render.n_test=0", f"render.shard_size={n}"])

        from render.shard import render_shard

        for body in (False, True):
            c20 = cfg(tmp / f"ds20_body{int(body)}", 20)
            c20.render.body = body
            s = render_shard(c20, 0, progress=False)
            print(f"render (body {'on' if body else 'off'}): {s.seconds / max(s.rendered, 1):.2f} s/sample over a "
                  f"{s.samples}-sample shard at 256² (HO+H+O with passes, 8 samples + fast OIDN, worker start "
                  f"included); {s.render_seconds / max(s.rendered, 1):.2f} s/sample inside Cycles' render calls; "
                  f"pipeline/render-call time {s.seconds / s.render_seconds:.2f}; {s.rejected_attempts} rejected attempts")
            rec = json.loads((tmp / f"ds20_body{int(body)}" / "shards" / "shard_0000.json").read_text())
            shares = {k: f"{100 * v / rec['n_attempts']:.0f}%" for k, v in sorted(rec["rejections"].items())}
            print(f"  attempts {rec['n_attempts']} for {rec['n_samples']} samples; rejected by filter: {shares}")

        from render.sample import SampleRenderer

        c = cfg(tmp / "ds_rss", n_rss)
        from render.plan import load_or_create_plan
        from render.shard import _prepare_dataset_dir

        _prepare_dataset_dir(c, tmp / "ds_rss", load_or_create_plan(c))
        r = SampleRenderer(c, "train")
        marks = []
        t0 = time.perf_counter()
        for i in range(n_rss):
            r.render_index(i)
            if i % 20 == 0 or i == n_rss - 1:
                marks.append((i, rss_mb()))
        r.close()
        wall = time.perf_counter() - t0
        print(f"worker RSS over {n_rss} samples (MB at sample index): "
              + ", ".join(f"{i}:{m:.0f}" for i, m in marks))
        print(f"peak RSS {max(m for _, m in marks):.0f} MB; {wall / n_rss:.2f} s/sample in one process")


if __name__ == "__main__":
    main()
