"""The render plan: sample index ranges per split cut into shards (``manifests/render_plan.json``).

The plan depends only on the sample counts and the shard size, and a sample's content
only on (seed, split, index), so any machine can render any shard and get the same
files. The dataset card records the plan a dataset was started with and refuses another
(:func:`obman_gen.dataset.card.load_or_create_plan`).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from obman_gen.errors import UserError

FORMAT = "obman-gen render plan v1"



@dataclass(frozen=True)
class Shard:
    shard: int
    split: str
    start: int
    stop: int

    def indices(self) -> range:
        return range(self.start, self.stop)


class PlanError(UserError, ValueError):
    pass


def make_plan(counts: dict[str, int], shard_size: int, base_seed: int, views_per_scene: int = 1) -> dict:
    """Shards of ``shard_size`` consecutive indices per split. With ``views_per_scene`` K > 1, index i is
    view i % K of scene i // K (the plan records K: it changes what every index holds); shards then
    hold whole scenes, so ``shard_size`` must be a multiple of K."""
    if shard_size % views_per_scene:
        raise PlanError(f"render.shard_size ({shard_size}) must be a multiple of render.views_per_scene "
                        f"({views_per_scene}): a shard renders whole scenes")
    shards, k = [], 0
    for split in ("train", "val", "test"):
        for start in range(0, counts.get(split, 0), shard_size):
            shards.append({"shard": k, "split": split, "start": start, "stop": min(start + shard_size, counts[split])})
            k += 1
    plan = {"format": FORMAT, "base_seed": base_seed, "counts": counts, "shard_size": shard_size, "shards": shards}
    if views_per_scene > 1:  # single-view plans (and their hashes) stay as they were
        plan["views_per_scene"] = views_per_scene
    return plan


def plan_from_config(cfg) -> dict:
    r = cfg.render
    return make_plan({"train": r.n_train, "val": r.n_val, "test": r.n_test}, r.shard_size, cfg.seed,
                     r.views_per_scene)


def plan_hash(plan: dict) -> str:
    return hashlib.sha256(json.dumps(plan, sort_keys=True).encode()).hexdigest()[:16]


def shards_of(plan: dict) -> list[Shard]:
    return [Shard(**s) for s in plan["shards"]]
