"""Dataset-level files: the hand model, the resolved configuration and the dataset card.

The card describes what was rendered: the plan, the settings every sample of the dataset
shares (:func:`dataset_settings`) and the sha256 of every other dataset-level file. It is
written last, so its presence means the dataset-level files are complete; ``verify`` and
every later shard check the files against it.

While the dataset holds no sample yet, a run (re)writes all of them with its own settings
(a fixed rerun after a failed start must not inherit the failed run's card). Once samples
exist, a run whose settings disagree with the card is refused before it renders anything.
"""
from __future__ import annotations

import json
import logging
import platform
from pathlib import Path
from typing import Any

from obman_gen import __version__
from obman_gen.atomic import write_bytes, write_json
from obman_gen.checksums import seal, seal_problem, sha256_bytes, sha256_file
from obman_gen.confined import Confined, UnsafePathError
from obman_gen.errors import UserError
from obman_gen.hand.export import export_hand_files
from obman_gen.dataset.decode import MAX_BYTES
from obman_gen.dataset.layout import HAND_MODEL_DIR, SPLITS
from obman_gen.dataset.plan import PlanError, plan_from_config, plan_hash
from obman_gen.locks import file_lock

log = logging.getLogger(__name__)

CARD = "dataset_card.json"
RESOLVED_CONFIG = "config.resolved.toml"
BODY_DIR = "body_model"
#: Render settings that change how a run executes, not what it renders (nor are they in the plan's hash).
EXECUTION_ONLY = ("device", "threads", "recycle_every", "prepass", "n_train", "n_val", "n_test", "shard_size")


class DatasetError(UserError, RuntimeError):
    """The dataset folder disagrees with the configuration, or its dataset-level files are damaged."""


def hand_models(cfg) -> dict[str, Any]:
    """The hand models (both sides) the configuration selects."""
    from obman_gen.hand import load_hand_model

    return {side: load_hand_model(side, mano_dir=cfg.paths.mano_dir or None) for side in ("right", "left")}


def uses_embedded_body(cfg) -> bool:
    return bool(cfg.render.body) and not cfg.paths.smplh_dir


#: Render keys added after datasets existed, at the value that renders as before they were added.
AS_BEFORE = {"views_per_scene": 1, "denoise_quality": "high", "aux_samples": 0, "crop_views": False,
             "sampling_pattern": "tabulated_sobol"}


def dataset_settings(cfg, hands: dict[str, Any]) -> dict[str, Any]:
    """What every sample of one dataset shares: a shard rendered otherwise does not belong in it."""
    from obman_gen.assets import asset_version

    # A key at the value that renders as before it existed is left out, so older cards still match
    # (a dataset rendered before render.crop_views resumes with crop_views = false).
    render = {k: v for k, v in cfg.to_dict()["render"].items()
              if k not in EXECUTION_ONLY and not (k in AS_BEFORE and v == AS_BEFORE[k])}
    embedded = uses_embedded_body(cfg) or any(m.source == "embedded" for m in hands.values())
    settings = {"seed": cfg.seed, "hand_side": cfg.hand.side,
                "hand_model_sha256": {side: m.sha256 for side, m in hands.items()},
                "embedded_assets": asset_version() if embedded else None, "render": render}
    if cfg.hand.side == "both":  # the share of right hands is the dataset's too
        settings["hand_right_share"] = cfg.hand.right_share
    if cfg.sequence.frames:  # clips (docs/sequences.md); cards of still datasets stay as they were
        settings["sequence"] = cfg.to_dict()["sequence"]
    return settings


def settings_differences(recorded: dict[str, Any], wanted: dict[str, Any], prefix: str = "") -> list[str]:
    """'key: recorded -> wanted' for every setting that differs (nested keys dotted)."""
    out = []
    for key in sorted(set(recorded) | set(wanted)):
        a, b = recorded.get(key, "<unset>"), wanted.get(key, "<unset>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += settings_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out


def export_model_files(cfg, hands: dict[str, Any], out: Path) -> None:
    """``hand_model/`` and, when the embedded body is rendered, ``body_model/``: byte-identical
    to the shipped files (the hand's content), so every machine's dataset carries the same ones."""
    from obman_gen.assets import BODY_FILE, shipped_bytes

    export_hand_files(hands, out / HAND_MODEL_DIR)
    if uses_embedded_body(cfg):
        write_bytes(out / BODY_DIR / Path(BODY_FILE).name, shipped_bytes(BODY_FILE))


def _model_files(out: Path) -> dict[str, str]:
    """sha256 of every file under ``hand_model/`` and ``body_model/``, by path relative to ``out``."""
    return {str(p.relative_to(out)): sha256_file(p) for d in (HAND_MODEL_DIR, BODY_DIR) if (out / d).is_dir()
            for p in sorted((out / d).iterdir()) if p.is_file() and not p.name.startswith(".")}


def has_samples(out: Path) -> bool:
    """Whether any sample (or shard record) exists: the card then describes rendered data."""
    if any((out / "shards").glob("shard_*[0-9].json")):
        return True
    return any(next((out / s / "meta").glob("*.pkl"), None) is not None for s in SPLITS)


def read_card(out: Path, files: Confined | None = None) -> dict[str, Any]:
    """The card, or DatasetError naming it when it is missing or unreadable; read through ``files``
    (the dataset's :class:`Confined`; default: confined to ``out``)."""
    path = Path(out) / CARD
    try:
        card = json.loads((files or Confined(out)).read(path, MAX_BYTES["json"]))
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (the dataset-level files were never completed)") from None
    except UnsafePathError as exc:
        raise DatasetError(str(exc)) from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise DatasetError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(card, dict):
        raise DatasetError(f"{path}: not a dataset card (a JSON object)")
    problem = seal_problem(card)
    if problem:
        raise DatasetError(f"{path}: {problem}; delete it and run `obman-gen render` again to rewrite it")
    return card


def check_files(out: Path, card: dict[str, Any], reader: Confined | None = None) -> list[str]:
    """A problem for every dataset-level file that is missing or differs from the card's checksum
    (the card's names and files read through ``reader``, default confined to ``out``)."""
    files = card.get("files")
    if not isinstance(files, dict) or not files:
        return [f"{out / CARD}: records no dataset-level files (written by an older obman-gen?)"]
    reader = reader or Confined(out)
    probs = []
    for rel, sha in sorted(files.items(), key=lambda kv: str(kv[0])):
        try:
            p = reader.join(out, str(rel), source=out / CARD)
            got = sha256_bytes(reader.read(p))
        except FileNotFoundError:
            probs.append(f"{out / str(rel)}: missing (recorded in {CARD})")
            continue
        except OSError as exc:
            probs.append(str(exc) if isinstance(exc, UnsafePathError) else f"{out / str(rel)}: unreadable ({exc})")
            continue
        if got != sha:
            probs.append(f"{p}: incomplete or changed (sha256 {got[:12]}…, {CARD} records {str(sha)[:12]}…)")
    hand = out / HAND_MODEL_DIR
    if not any(str(rel).startswith(f"{HAND_MODEL_DIR}/") for rel in files):
        probs.append(f"{hand}: the card records no hand model file")
    return probs


def _write_fresh(cfg, out: Path, plan: dict, hands: dict[str, Any], settings: dict[str, Any]) -> dict[str, Any]:
    from importlib.metadata import version

    from obman_gen.config import write_resolved_config
    (out / CARD).unlink(missing_ok=True)  # until the card is rewritten, the folder reads as unfinished
    export_model_files(cfg, hands, out)
    write_resolved_config(cfg, out)
    files = _model_files(out)
    files[RESOLVED_CONFIG] = sha256_file(out / RESOLVED_CONFIG)
    card = {
        # bpy's version from its metadata: importing bpy here would put its script folders on
        # sys.path, which spawned workers inherit (and then cannot import bpy).
        "format": "ObMan layout (obman-gen)", "obman_gen_version": __version__, "bpy": version("bpy"),
        "python": platform.python_version(), "base_seed": cfg.seed,
        "plan": {k: plan[k] for k in ("counts", "shard_size")}, "plan_hash": plan_hash(plan), "hand": cfg.hand.side,
        "camera": {"width": cfg.render.width, "height": cfg.render.height, "focal_px": 480.0 * cfg.render.width / 256},
        "embedded_assets": settings["embedded_assets"], "settings": settings, "files": files,
        "documentation": "docs/dataset_format.md in the obman-gen repository",
    }
    card = seal(card)
    write_json(out / CARD, card)
    return card


def prepare_dataset(cfg, out: Path, plan: dict) -> dict[str, Any]:
    """Make the dataset-level files of ``out`` complete and in agreement with ``cfg``; return this
    run's :func:`dataset_settings` (what a shard record states it was rendered with).

    Raises DatasetError (before anything is rendered) when samples exist that were rendered with
    other settings, PlanError when they were planned otherwise. Serialised across processes.
    """
    out.mkdir(parents=True, exist_ok=True)
    hands = hand_models(cfg)
    settings = dataset_settings(cfg, hands)
    with file_lock(out / ".dataset.lock"):
        if not has_samples(out):
            if not _up_to_date(out, plan, settings):
                _write_fresh(cfg, out, plan, hands, settings)
            return settings
        try:
            card = read_card(out)
        except DatasetError as exc:
            # Samples but no card: the folder predates cards or lost it; record this run's settings.
            log.warning("%s; writing a new card with this configuration's settings", exc)
            _write_fresh(cfg, out, plan, hands, settings)
            return settings
        check_dataset_plan(card, plan, out / CARD)
        if "settings" in card:
            diff = settings_differences(card["settings"], settings)
            if diff:
                raise DatasetError(
                    f"{out}: this dataset was rendered with other settings than the configuration's "
                    f"({'; '.join(diff)}); restore them, or render into a new paths.out_dir")
        if check_files(out, card):
            _repair(cfg, out, card, hands)
        return settings


def _up_to_date(out: Path, plan: dict, settings: dict[str, Any]) -> bool:
    """Whether the card is this run's (plan and settings) and its files are intact: nothing to write."""
    try:
        card = read_card(out)
    except DatasetError:
        return False
    return (card.get("plan_hash") == plan_hash(plan) and card.get("settings") == settings
            and not check_files(out, card))


def _repair(cfg, out: Path, card: dict[str, Any], hands: dict[str, Any]) -> None:
    """Rewrite damaged dataset-level files (a run that stopped on a full disk, say); they must
    reproduce the card's checksums (the settings agree, so the hand files are the same)."""
    from obman_gen.config import write_resolved_config

    files = dict(card.get("files") or {})
    export_model_files(cfg, hands, out)
    cfg_path = out / RESOLVED_CONFIG
    if RESOLVED_CONFIG not in files or not cfg_path.is_file() or sha256_file(cfg_path) != files[RESOLVED_CONFIG]:
        write_resolved_config(cfg, out)  # same dataset settings; execution-only keys may differ
        files[RESOLVED_CONFIG] = sha256_file(cfg_path)
    for rel, sha in _model_files(out).items():
        files.setdefault(rel, sha)
    card = {**card, "files": files}
    left = check_files(out, card)
    if left:
        raise DatasetError(f"{out}: dataset-level files cannot be restored: {'; '.join(left)}")
    write_json(out / CARD, seal(card))
    log.warning("%s: restored damaged dataset-level files", out)


def load_or_create_plan(cfg, path: str | Path | None = None) -> dict:
    """The plan of the configuration, written to ``manifests/render_plan.json`` for people and
    cluster scripts. The dataset folder records the plan it was started with (its card); a
    configuration whose plan differs from that of a dataset with samples is refused here, before
    the plan file is rewritten (see :func:`check_dataset_plan`). A plan file that differs for any
    other reason (a dataset not started yet, another ``paths.out_dir``) is rewritten with a warning."""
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
