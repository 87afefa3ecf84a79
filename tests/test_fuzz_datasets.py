"""Seeded fuzzing of a small rendered dataset (issue 30): bit flips, truncations, zeroed blocks and
swapped files over its images, EXRs, metas, shard records and card, and over grasp files.

For every corruption: ``verify`` names every damaged file; the loader with ``checksums=True``
raises ObManSampleError for each damaged sample and only for those, and reads every other sample
exactly as before; without checksums it raises nothing but ObManSampleError; the grasp file reader
raises GraspFileError naming the file. No case may hang (a deadline per case, enforced from outside
the process) and the reading process stays under 1 GB. The cases run in a child
(tests/fuzz_worker.py) that the test restarts after a hang.
"""
from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

pytest.importorskip("bpy")

from tiny_pipeline import shard_cfg  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]

SEED = 30
CASES = int(os.environ.get("OBMAN_GEN_FUZZ_CASES", "520"))
DEADLINE_S = 60.0  # per case
MAX_RSS_MB = 1024
N = 3
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def rendered(planned, tmp_path_factory) -> Path:
    """3 real tiny renders in 2 shards (so records have a peer to be swapped with)."""
    from render.shard import render_shard

    out = tmp_path_factory.mktemp("fuzz") / "ds"
    cfg = shard_cfg(planned, out, n=N, extra=("render.shard_size=2",))
    for shard in (0, 1):
        assert not render_shard(cfg, shard, progress=False, in_process=True).failed
    from obman_gen.dataset.verify import verify_dataset

    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    return out


def _run(spec: dict, tmp: Path, cases: list[int]) -> tuple[list[dict], list[int], float]:
    """Run ``cases`` in children, restarting after a case passes its deadline: (results, hung, peak MB)."""
    results, hung, peak = [], [], 0.0
    todo = list(cases)
    while todo:
        spec_path = tmp / "spec.json"
        spec_path.write_text(json.dumps({**spec, "cases": todo}))
        proc = subprocess.Popen([sys.executable, str(HERE / "fuzz_worker.py"), str(spec_path)], cwd=HERE.parent,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + DEADLINE_S + 120  # the first case includes the imports
        done = False
        while True:
            ready, _, _ = select.select([proc.stdout], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:  # the current case hangs
                proc.kill()
                proc.wait()
                hung.append(todo.pop(0))
                break
            line = proc.stdout.readline()
            if not line:
                proc.wait()
                raise AssertionError(f"the fuzz worker died (exit {proc.returncode}) at case {todo[0]}:\n"
                                     f"{proc.stderr.read()[-3000:]}")
            if not line.startswith("{"):  # a library's banner (pybullet prints one on stdout)
                continue
            msg = json.loads(line)
            if msg.get("done"):
                peak = max(peak, msg["peak_rss_mb"])
                done = True
                break
            results.append(msg)
            todo.remove(msg["case"])
            deadline = time.monotonic() + DEADLINE_S
        if done:
            proc.wait()
            break
    return results, hung, peak


def test_seeded_corruptions_are_named_and_contained(rendered, planned, tmp_path):
    groot = planned / "manifests" / "grasps"
    grasps = sorted(str(p) for p in groot.rglob("*.json"))[:3]
    assert grasps
    spec = {"template": str(rendered), "work": str(tmp_path / "work"), "grasps": grasps, "grasps_root": str(groot),
            "seed": SEED}
    results, hung, peak = _run(spec, tmp_path, list(range(CASES)))
    kinds = Counter(r["kind"] for r in results)
    ops = Counter(r["op"] for r in results)
    unnamed = [r for r in results if not r["named"]]
    escaped = [r for r in results if r["escaped"]]
    spoiled = [r for r in results if not r["intact"]]
    print(f"fuzz: {len(results) + len(hung)} corruptions ({dict(ops)}) over {dict(kinds)}; named "
          f"{len(results) - len(unnamed)}, escaped {len(escaped)}, hung {len(hung)}, other samples changed "
          f"{len(spoiled)}; sample errors raised {sum(len(r['sample_errors']) for r in results)}; "
          f"reader peak RSS {peak:.0f} MB")
    assert len(results) + len(hung) >= min(CASES, 500) or CASES < 500
    assert not hung, f"cases {hung} hung"
    assert not escaped, escaped[:5]
    assert not unnamed, unnamed[:5]
    assert not spoiled, spoiled[:5]
    grew = [(r["case"], r["kind"], r["op"], round(r["peak_rss_mb"] - q["peak_rss_mb"]))
            for q, r in zip(results, results[1:]) if r["peak_rss_mb"] - q["peak_rss_mb"] > 50]
    assert peak < MAX_RSS_MB, f"the reader's peak RSS {peak:.0f} MB; cases that raised it by > 50 MB: {grew}"
    assert set(ops) == {"bitflip", "truncate", "zero", "swap"}
    assert {"rgb", "segm", "depth", "depth_exr", "meta", "record", "card", "grasps"} <= set(kinds)


def test_a_changed_number_that_still_parses_is_named(rendered, planned, tmp_path):
    """What the random damage rarely hits: a number changed in a field nothing else cross-checks (a
    record's timing, the card's Python version, a grasp's pose) still parses; each file's own
    checksum names it."""
    import shutil

    from grasp_planner.grasp_file import GraspFileDamaged, read_grasp_file
    from obman_gen.dataset.verify import verify_dataset

    ds = tmp_path / "ds"
    shutil.copytree(rendered, ds)
    rec_path, card_path = ds / "shards" / "shard_0000.json", ds / "dataset_card.json"
    rec = json.loads(rec_path.read_text())
    rec["last_run"]["seconds"] += 1.0
    rec_path.write_text(json.dumps(rec))
    card = json.loads(card_path.read_text())
    card["python"] = "2.7.18"
    card_path.write_text(json.dumps(card))
    problems = "\n".join(verify_dataset(ds).problems)
    assert "shards/shard_0000.json: unreadable completion record (ValueError: its content does not match" in problems
    assert f"{card_path}: its content does not match its content_sha256" in problems

    groot = planned / "manifests" / "grasps"
    src = sorted(groot.rglob("*.json"))[0]
    oid = str(src.relative_to(groot).with_suffix(""))
    dst = tmp_path / "grasps" / src.relative_to(groot)
    dst.parent.mkdir(parents=True)
    doc = json.loads(src.read_text())
    assert doc["grasps"], src
    doc["grasps"][0]["mano_pose"][5] += 1e-3
    dst.write_text(json.dumps(doc))
    with pytest.raises(GraspFileDamaged, match=f"{dst}.*content does not match its content_sha256"):
        read_grasp_file(dst, oid)
