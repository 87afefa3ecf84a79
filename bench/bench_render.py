"""Render throughput and memory.

1. s/sample for a 20-sample shard at 256² with default quality (8 samples + fast OIDN), HO+H+O
   views with every pass written (the real ``render_shard`` pipeline, one spawned worker), body
   off and on; the ratio of total pipeline time to the time inside Cycles' render calls, and of
   the time inside the samples (steady state: no worker start) to it; the worker's start; the
   share of attempts rejected per filter reason and by stage (sampler, raster pre-pass, Cycles);
   the worker's peak RSS.
2. RSS of one worker over BENCH_RENDER_RSS_SAMPLES (default 200) samples (should stay flat).
Grasps for a few procedural objects are planned first with a reduced search.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _benchutil import ChildPeakRSS, bench_config, rss_mb, steady_figures  # noqa: E402


def plan_reduced(root: Path) -> Path:
    """One procedural object per category, all train, grasps from a reduced search; returns the manifests dir."""
    from grasp_planner.planner import PlannerParams
    from grasp_planner.run import plan_manifest
    from obman_gen.objects.manifest import build_object_manifest

    man = root / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=root / "meshes", base_seed=0, per_category=1,
                          split_fractions=(1.0, 0.0, 0.0), verbose=False)
    p = PlannerParams(simulate=False)
    p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = 8, 80, 8
    plan_manifest(man / "objects.jsonl", man / "grasps", 0, params=p, jobs=2)
    return man


def render_config(man: Path, out: Path, n: int, size: int = 256, body: bool = True, extra=()):
    return bench_config(man, out, [f"render.n_train={n}", "render.n_val=0", "render.n_test=0",
                                   f"render.shard_size={n}", f"render.width={size}", f"render.height={size}",
                                   f"render.body={str(body).lower()}", *extra])


def measure(n_samples: int = 20, size: int = 256, bodies=(False, True), manifests: str | os.PathLike | None = None,
            root: str | os.PathLike | None = None) -> dict:
    """Render one ``n_samples`` shard per body setting with ``render_shard`` (one spawned worker).

    Returns {"body_off"/"body_on": {s_per_sample, cycles_s_per_sample, ...}}. ``manifests``: a
    manifests folder with planned train grasps (else one is built with a reduced search)."""
    from render.shard import record_path, render_shard

    out: dict = {"n_samples": n_samples, "size": size}
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        root = Path(root or tmp)
        man = Path(manifests) if manifests else plan_reduced(root)
        for body in bodies:
            ds = root / f"ds{n_samples}_body{int(body)}"
            cfg = render_config(man, ds, n_samples, size, body)
            with ChildPeakRSS() as rss:
                s = render_shard(cfg, 0, progress=False)
            rec_path = record_path(ds, 0)
            rec = json.loads(rec_path.read_text()) if rec_path.is_file() else {"n_attempts": 0, "rejections": {}}
            out[f"body_{'on' if body else 'off'}"] = {
                "samples": s.samples, "rendered": s.rendered, "failed": len(s.failed), "seconds": s.seconds,
                "s_per_sample": s.seconds / max(s.rendered, 1),
                "cycles_s_per_sample": s.render_seconds / max(s.rendered, 1),
                "pipeline_over_render": s.seconds / s.render_seconds if s.render_seconds else float("nan"),
                **steady_figures(s),
                "worker_start_s": s.worker_starts[0][0] if s.worker_starts else float("nan"),
                "rejected_by": dict(s.rejected_by), "prepass_s_per_sample": s.prepass_seconds / max(s.rendered, 1),
                "rejected_attempts": s.rejected_attempts, "n_attempts": rec["n_attempts"],
                "rejections": dict(sorted(rec["rejections"].items())), "worker_peak_rss_mb": rss.peak_mb(),
                "samples_per_quality": cfg.render.cycles_samples, "denoise": cfg.render.denoise,
            }
    return out


def measure_rss(n: int = 200, manifests: str | os.PathLike | None = None, root=None) -> dict:
    """RSS of this process while one SampleRenderer renders ``n`` samples (MB, every 20 samples)."""
    from obman_gen.dataset.card import load_or_create_plan
    from render.sample import SampleRenderer
    from render.shard import prepare_dataset_dir

    with tempfile.TemporaryDirectory(prefix="bench_render_rss_") as tmp:
        root = Path(root or tmp)
        man = Path(manifests) if manifests else plan_reduced(root)
        c = render_config(man, root / "ds_rss", n)
        prepare_dataset_dir(c, root / "ds_rss", load_or_create_plan(c))
        r = SampleRenderer(c, "train")
        marks = []
        t0 = time.perf_counter()
        for i in range(n):
            r.render_index(i)
            if i % 20 == 0 or i == n - 1:
                marks.append((i, rss_mb()))
        r.close()
        wall = time.perf_counter() - t0
    return {"n": n, "marks": marks, "peak_mb": max(m for _, m in marks), "s_per_sample": wall / n}


def main() -> None:
    n_rss = int(os.environ.get("BENCH_RENDER_RSS_SAMPLES", "200"))
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        man = plan_reduced(Path(tmp))
        r = measure(20, manifests=man, root=tmp)
        for key in ("body_off", "body_on"):
            b = r[key]
            print(f"render ({key.replace('_', ' ')}): {b['s_per_sample']:.2f} s/sample over a {b['samples']}-sample "
                  f"shard at {r['size']}² (HO+H+O with passes, {b['samples_per_quality']} samples + "
                  f"{'fast OIDN' if b['denoise'] else 'no denoise'}, worker start included); "
                  f"{b['cycles_s_per_sample']:.2f} s/sample inside Cycles' render calls; pipeline/render-call time "
                  f"{b['pipeline_over_render']:.2f} (inside samples: {b['in_samples_over_render']:.2f}; steady state, "
                  f"after the worker's first sample: {b['steady_over_render']:.2f}, the first taking "
                  f"{b['first_sample_extra_s']:.1f} s more; "
                  f"worker start {b['worker_start_s']:.1f} s); {b['rejected_attempts']} rejected attempts "
                  f"{b['rejected_by']}; "
                  f"worker peak RSS {b['worker_peak_rss_mb']:.0f} MB")
            shares = {k: f"{100 * v / max(b['n_attempts'], 1):.0f}%" for k, v in b["rejections"].items()}
            print(f"  attempts {b['n_attempts']} for {b['samples']} samples; rejected by filter: {shares}")
        m = measure_rss(n_rss, manifests=man, root=tmp)
        print(f"worker RSS over {n_rss} samples (MB at sample index): "
              + ", ".join(f"{i}:{v:.0f}" for i, v in m["marks"]))
        print(f"peak RSS {m['peak_mb']:.0f} MB; {m['s_per_sample']:.2f} s/sample in one process")


if __name__ == "__main__":
    main()
