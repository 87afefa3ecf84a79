"""The render plan: sample index ranges per split cut into shards (``manifests/render_plan.json``).

The plan depends only on the sample counts and the shard size, and a sample's content
only on (seed, split, index), so any machine can render any shard and get the same
files. A config whose plan disagrees with the plan of a dataset that has samples is an
error (shards already rendered would no longer line up), raised before the plan file is
touched; otherwise a differing plan file is rewritten, with a warning that says so.
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from obman_gen.atomic import write_json
from obman_gen.errors import UserError

FORMAT = "obman-gen render plan v1"
log = logging.getLogger(__name__)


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


def load_or_create_plan(cfg, path: str | Path | None = None) -> dict:
    """The plan of the configuration, written to ``manifests/render_plan.json`` for people and
    cluster scripts. The dataset folder records the plan it was started with (its card); a
    configuration whose plan differs from that of a dataset with samples is refused here, before
    the plan file is rewritten (see :func:`check_dataset_plan`). A plan file that differs for any
    other reason (a dataset not started yet, another ``paths.out_dir``) is rewritten with a warning."""
    from obman_gen.dataset.card import CARD, DatasetError, has_samples, read_card

    path = Path(path or Path(cfg.paths.manifests_dir) / "render_plan.json")
    wanted = plan_from_config(cfg)
    try:
        old = json.loads(path.read_text()) if path.is_file() else None
    except (OSError, ValueError):
        old = {}
    if old == wanted:
        return wanted
    out = Path(cfg.paths.out_dir)
    if has_samples(out):
        try:
            card = read_card(out)
        except DatasetError:
            card = None  # the shard runner reports and repairs a missing card
        if card is not None:
            check_dataset_plan(card, wanted, out / CARD)
    if old is not None:
        log.warning("%s: rewritten with this configuration's plan (counts %s, shard size %s; it held counts %s, "
                    "shard size %s)", path, wanted["counts"], wanted["shard_size"],
                    (old or {}).get("counts"), (old or {}).get("shard_size"))
    write_json(path, wanted)
    return wanted


def check_dataset_plan(card: dict, plan: dict, card_path: str | Path) -> None:
    if card.get("plan_hash") != plan_hash(plan):
        raise PlanError(
            f"{card_path}: this dataset was started with another render plan (counts {card.get('plan', {}).get('counts')}, "
            f"shard size {card.get('plan', {}).get('shard_size')}, seed {card.get('base_seed')}) than the configuration's "
            f"(counts {plan['counts']}, shard size {plan['shard_size']}, seed {plan['base_seed']}); restore the settings, "
            f"or render into a new paths.out_dir")


def shards_of(plan: dict) -> list[Shard]:
    return [Shard(**s) for s in plan["shards"]]
