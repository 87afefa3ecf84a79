"""The ``obman-gen`` command line: one entry point for every stage.

    obman-gen [-v|-q] [--config FILE] [--set section.key=value ...] COMMAND [--json]

Building the parser imports nothing heavy (``--help`` is fast); each command imports its
stage when it runs and first checks that the stage's pip extra is installed.
Messages go through :mod:`logging` (stdout; stderr with ``--json``, whose summary is stdout).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from obman_gen import __version__
from obman_gen.errors import UserError
from obman_gen.extras import require

if TYPE_CHECKING:  # pydantic is imported when a command runs, not for --help
    from obman_gen.config import Config

log = logging.getLogger(__name__)


def _hand(cfg: Config, side: str | None = None):
    from obman_gen.hand import load_hand_model

    return load_hand_model(side or cfg.hand.sides[0], mano_dir=cfg.paths.mano_dir or None)


def _print_json(doc: Any) -> None:
    """A command's machine-readable summary: one JSON document on stdout."""
    sys.stdout.write(json.dumps(doc, indent=2, default=str) + "\n")


def _write_resolved_config(cfg: Config, out: Path) -> None:
    from obman_gen.config import write_resolved_config

    write_resolved_config(cfg, out)


def cmd_config(cfg: Config, args: argparse.Namespace) -> int:
    from obman_gen.config import config_toml

    sys.stdout.write(config_toml(cfg))
    return 0


def cmd_hand(cfg: Config, args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if args.rebuild:  # maintainers: regenerate the shipped embedded hand and body
        require("grasps", "hand --rebuild")
        from obman_gen.assets.rebuild import rebuild_assets

        manifest = rebuild_assets(args.out) if args.out else rebuild_assets()
        log.info(f"embedded assets {manifest['version']}: " + ", ".join(
            f"{name} ({e['vertices']} vertices, sha256 {e['sha256'][:12]})" for name, e in manifest["files"].items()))
        return 0
    from obman_gen.dataset.card import hand_models
    from obman_gen.hand.export import export_hand_files

    out = Path(args.out or Path(cfg.paths.assets_dir) / "hand_model")
    written = export_hand_files(hand_models(cfg), out)
    model = _hand(cfg)
    log.info(f"hand: {model.source} ({', '.join(str(p) for p in written.values())}); "
             f"{model.n_verts} vertices, {len(model.faces)} faces; {time.perf_counter() - t0:.1f} s")
    return 0


def build_assets(cfg: Config, manifests_dir: Path, assets_dir: Path, per_category: int | None = None):
    require("grasps", "assets")
    from obman_gen.objects.manifest import build_object_manifest
    from obman_gen.objects.sources import parse_source

    from obman_gen.dataset.card import hand_models
    from obman_gen.hand.export import export_hand_files

    export_hand_files(hand_models(cfg), assets_dir / "hand_model")
    summary = build_object_manifest(
        out_dir=manifests_dir,
        mesh_dir=assets_dir / "objects",
        base_seed=cfg.seed,
        per_category=cfg.objects.per_category if per_category is None else per_category,
        categories=tuple(cfg.objects.categories),
        shapenet_root=cfg.paths.shapenet_root or None,
        include_mug=cfg.objects.include_mug,
        split_fractions=tuple(cfg.objects.split_fractions),
        max_per_category=cfg.objects.max_per_category or None,
        mesh_sources=[parse_source(t, i) for i, t in enumerate(cfg.objects.sources)],
    )
    _write_resolved_config(cfg, manifests_dir)
    return summary


def cmd_assets(cfg: Config, args: argparse.Namespace) -> int:
    build_assets(cfg, Path(cfg.paths.manifests_dir), Path(cfg.paths.assets_dir))
    return 0


def write_sheets(cfg: Config, manifests_dir: Path, out_dir: Path, per_category: int = 4) -> list[Path]:
    require("grasps", "sheets")
    from obman_gen.objects.library import ObjectLibrary
    from obman_gen.viz.sheets import hand_sheet, objects_sheet

    paths = [hand_sheet(_hand(cfg), out_dir / "hand_sheet.png", seed=cfg.seed)]
    lib = ObjectLibrary(manifests_dir / "objects.jsonl")
    paths.append(objects_sheet(lib.records, lambda r: lib.load(r["id"]), out_dir / "objects_sheet.png", per_category))
    return paths


def cmd_sheets(cfg: Config, args: argparse.Namespace) -> int:
    out = Path(args.out or cfg.paths.out_dir)
    for p in write_sheets(cfg, Path(cfg.paths.manifests_dir), out):
        log.info(f"wrote {p}")
    return 0


def cmd_demo(cfg: Config, args: argparse.Namespace) -> int:
    """The main job on embedded defaults, small: hand, objects, contact sheets."""
    for extra in ("grasps", "render"):  # before any work: the demo runs every stage
        require(extra, "demo")
    t0 = time.perf_counter()
    root = Path(args.out or cfg.demo.out_dir)
    manifests = root / "manifests"
    build_assets(cfg, manifests, root / "assets", per_category=cfg.demo.per_category)
    for p in write_sheets(cfg, manifests, root, per_category=cfg.demo.per_category):
        log.info(f"wrote {p}")
    # Grasps for the first few objects of each category, then their picture and contact zones.
    from grasp_planner.planner import planner_params
    from obman_gen.viz.grasps import write_grasps_sheet
    from grasp_planner.run import plan_manifest
    from obman_gen.objects.library import ObjectLibrary

    lib = ObjectLibrary(manifests / "objects.jsonl")
    # Train objects only: the demo renders the train split.
    ids = [i for c in cfg.objects.categories
           for i in lib.ids(split="train", category=c)[: cfg.demo.grasp_objects_per_category]]
    from grasp_planner.grasp_file import side_grasps_dir

    for side in cfg.hand.sides:
        plan_manifest(manifests / "objects.jsonl", side_grasps_dir(manifests, side, cfg.hand.sides), cfg.seed,
                      side=side, mano_dir=cfg.paths.mano_dir or None, ids=ids, jobs=cfg.demo.jobs,
                      params=planner_params(cfg))
    log.info(f"wrote {write_grasps_sheet(_hand(cfg), manifests, root / 'grasps_sheet.png')}")
    _contact_zones(cfg, manifests, root)
    # A small dataset of the train split, then its picture and a verification pass.
    import copy

    from obman_gen.dataset.verify import verify_dataset
    from obman_gen.viz.sheets import realism_sheet, samples_sheet
    from render.shard import render_shard

    rcfg = copy.deepcopy(cfg)
    rcfg.paths.manifests_dir, rcfg.paths.out_dir = str(manifests), str(root / "obman")
    r = rcfg.render
    r.n_train, r.n_val, r.n_test, r.shard_size = cfg.demo.render_samples, 0, 0, cfg.demo.render_samples
    render_shard(rcfg, 0)
    log.info(f"wrote {samples_sheet(root / 'obman', root / 'samples_sheet.png')}")
    log.info(f"wrote {realism_sheet(root / 'obman', root / 'realism_sheet.png')}")
    rep = verify_dataset(root / "obman", hand=_hand(cfg))
    log.info(f"verify: {sum(rep.samples.values())} samples, {len(rep.problems)} problems")
    from obman_gen.viz.report import write_report

    log.info(f"wrote {write_report(root / 'obman', root / 'report')}")
    if getattr(args, "clips", False):
        _demo_clips(cfg, manifests, root)
    _write_resolved_config(cfg, root)
    log.info(f"demo: done in {time.perf_counter() - t0:.1f} s; outputs under {root}")
    return 0


def _demo_clips(cfg: Config, manifests: Path, root: Path) -> None:
    """The demo's clips: ``demo.clips`` clips of the demo's grasps (docs/sequences.md) rendered into
    ``<root>/clips`` by ``demo.jobs`` workers, verified, with their filmstrips and report."""
    import copy

    from obman_gen.dataset.verify import verify_dataset
    from obman_gen.launch import launch
    from obman_gen.viz.report import write_report

    d = cfg.demo
    ccfg = copy.deepcopy(cfg)
    ccfg.paths.manifests_dir, ccfg.paths.out_dir = str(manifests), str(root / "clips")
    q, r = ccfg.sequence, ccfg.render
    q.frames, q.cameras, q.fps = d.clip_frames, d.clip_cameras, d.clip_fps
    n = d.clips * q.clip_size
    per_job = -(-d.clips // d.jobs) * q.clip_size  # whole clips per shard, one shard per worker
    r.n_train, r.n_val, r.n_test, r.shard_size = n, 0, 0, per_job
    ccfg = type(cfg).model_validate(ccfg.model_dump())  # the clip settings checked as a user's would be
    s = launch(ccfg, "render", "local", jobs=d.jobs)
    if not s.ok:
        raise RuntimeError(f"demo clips: {s.failed_units} frames and {len(s.failed_tasks)} shards failed "
                           f"(see {root / 'clips' / 'shards'})")
    rep = verify_dataset(root / "clips", hand=_hand(cfg))
    log.info(f"verify (clips): {sum(rep.samples.values())} frames, {len(rep.problems)} problems")
    log.info(f"wrote {write_report(root / 'clips', root / 'clips_report')}")


def cmd_grasps(cfg: Config, args: argparse.Namespace) -> int:
    require("grasps")
    from grasp_planner.planner import planner_params
    from grasp_planner.run import plan_manifest

    from grasp_planner.grasp_file import side_grasps_dir

    manifests = Path(cfg.paths.manifests_dir)
    failed, rows = 0, {}
    for side in cfg.hand.sides:  # "both": each side planned on its own model, into its own folder
        summary = plan_manifest(
            manifests / "objects.jsonl", side_grasps_dir(manifests, side, cfg.hand.sides), cfg.seed, side=side,
            mano_dir=cfg.paths.mano_dir or None,
            split=args.split, category=args.category, ids=args.objects, limit=args.limit,
            jobs=args.jobs or cfg.grasps.jobs, params=planner_params(cfg), force=args.force,
        )
        failed += summary.failed
        rows[side] = {**dataclasses.asdict(summary), "seconds_per_object": summary.seconds / max(summary.planned, 1)}
    _write_resolved_config(cfg, manifests / "grasps")
    if args.json:
        _print_json(rows[cfg.hand.sides[0]] if len(rows) == 1 else rows)
    return 0 if failed == 0 else 1  # the summary line says how many failed; why is in failed.jsonl


def _contact_zones(cfg: Config, manifests: Path, picture_dir: Path) -> None:
    """``contact_zones.json`` over the kept grasps, and its picture in ``picture_dir``."""
    from grasp_planner.zones_run import compute_contact_zones
    from obman_gen.viz.sheets import contact_zones_sheet

    _, share, zones = compute_contact_zones(cfg, manifests)
    log.info(f"wrote {contact_zones_sheet(_hand(cfg), share, zones, picture_dir / 'contact_zones.png')}")


def cmd_contact_zones(cfg: Config, args: argparse.Namespace) -> int:
    require("grasps", "contact-zones")
    manifests = Path(cfg.paths.manifests_dir)
    _contact_zones(cfg, manifests, Path(args.out) if args.out else manifests)
    return 0


def cmd_render(cfg: Config, args: argparse.Namespace) -> int:
    require("render")
    from render.inputs import check_render_inputs
    from obman_gen.dataset.card import load_or_create_plan
    from obman_gen.dataset.plan import plan_from_config, shards_of
    from render.shard import record_path, render_shard

    if not args.plan:  # inputs checked before the plan, the dataset card or any sample is written
        shards = shards_of(plan_from_config(cfg))
        chosen = [s for s in shards if args.shard is None or s.shard == args.shard]
        out = Path(cfg.paths.out_dir)
        check_render_inputs(cfg, sorted({s.split for s in chosen if not record_path(out, s.shard).is_file()}))
    plan = load_or_create_plan(cfg)
    if args.plan:  # for cluster scripts: the shard count, without rendering
        n = len(shards_of(plan))
        if args.json:
            _print_json({"shards": n, "plan": str(Path(cfg.paths.manifests_dir) / "render_plan.json")})
        log.info(f"{n} shards (0..{n - 1}) in {Path(cfg.paths.manifests_dir) / 'render_plan.json'}")
        return 0
    ids = [args.shard] if args.shard is not None else [s.shard for s in shards_of(plan)]
    summaries = [render_shard(cfg, k, in_process=args.in_process) for k in ids]
    failed = sum(len(s.failed) + len(s.record_errors) for s in summaries)  # a record not written fails too
    if args.json:
        rendered, secs = sum(s.rendered for s in summaries), sum(s.seconds for s in summaries)
        _print_json({"shards": [dataclasses.asdict(s) for s in summaries], "rendered": rendered,
                     "resumed": sum(s.resumed for s in summaries), "failed": failed,
                     "rejected_attempts": sum(s.rejected_attempts for s in summaries),
                     "seconds": secs, "samples_per_second": rendered / secs if secs else 0.0})
    return 1 if failed else 0


def cmd_verify(cfg: Config, args: argparse.Namespace) -> int:
    from obman_gen.dataset.verify import verify_dataset

    rep = verify_dataset(args.dataset or cfg.paths.out_dir, hand=_hand(cfg), check_every=args.every,
                         follow_links=args.follow_links)
    total = sum(rep.samples.values())
    if args.json:
        _print_json({"ok": rep.ok and bool(total), "samples": rep.samples, "total": total,
                     "problems": len(rep.problems), "problem_list": rep.problems})
    for p in rep.problems[:200]:
        log.info(f"  {p}")
    log.info(f"verify: {total} samples ({', '.join(f'{k} {v}' for k, v in rep.samples.items())}); "
          f"{len(rep.problems)} problems")
    return 0 if rep.ok and total else 1


def cmd_export(cfg: Config, args: argparse.Namespace) -> int:
    splits = tuple(args.split) if args.split else None
    if args.format == "webdataset":
        from obman_gen.export.webdataset import write_webdataset
        from obman_gen.loader.errors import ObManSampleError

        try:
            summary = write_webdataset(args.dataset, args.out, splits=splits, samples_per_shard=args.shard_size,
                                       overwrite=args.overwrite)
        except ObManSampleError as exc:  # one line: a shard holds whole samples, so a bad one stops its shard
            raise UserError(f"{exc}; mend or remove that sample and rerun (the shards already written are kept)") from None
        failed = 0
    elif args.format in ("dexycb", "ho3d"):
        from obman_gen.export.run import export_sequence_dataset

        summary = export_sequence_dataset(args.dataset, args.out, args.format, jobs=args.jobs or 1, splits=splits,
                                          dexycb_setup=args.dexycb_setup)
        failed = len(summary.failed)
    else:
        from obman_gen.export.run import export_sdf_dataset

        summary = export_sdf_dataset(args.dataset, args.out, args.format, jobs=args.jobs or 1, n_points=args.points,
                                     meshes=args.meshes, tag=args.tag, splits=splits)
        failed = len(summary.failed)
    if args.json:
        _print_json(summary.as_dict())
    return 1 if failed else 0


def cmd_train(cfg: Config, args: argparse.Namespace) -> int:
    require("train")
    from obman_gen.reference.train import train_main

    ns = {k: v for k, v in vars(args).items() if k not in _GLOBAL_ARGS}
    return train_main(ns)


def cmd_eval(cfg: Config, args: argparse.Namespace) -> int:
    require("train", "eval")
    from obman_gen.reference.evaluate import eval_main

    ns = {k: v for k, v in vars(args).items() if k not in _GLOBAL_ARGS}
    return eval_main(ns)


def cmd_experiment(cfg: Config, args: argparse.Namespace) -> int:
    require("train", "experiment")
    from obman_gen.reference.experiment import experiment_main

    ns = {k: v for k, v in vars(args).items() if k not in _GLOBAL_ARGS}
    return experiment_main(ns)


def cmd_launch(cfg: Config, args: argparse.Namespace) -> int:
    require("grasps" if args.stage == "grasps" else "render", f"launch {args.stage}")
    if args.engine == "ray":
        require("ray", "launch --engine ray")
    from obman_gen.launch import LaunchError, launch

    shards = None
    if args.shards:
        try:
            shards = _int_ranges(args.shards)
        except ValueError:
            print(f"obman-gen launch: --shards wants ids and ranges like 0,3,5-9, got {args.shards!r}", file=sys.stderr)
            return 2
    try:
        s = launch(cfg, args.stage, args.engine, address=args.address, jobs=args.jobs, retries=args.retries,
                   recycle=args.recycle, batch=args.batch, cpus_per_task=args.cpus_per_task, split=args.split,
                   category=args.category, limit=args.limit, shards=shards)
    except (LaunchError, RuntimeError, OSError, ValueError) as exc:  # missing inputs, bad settings
        print(f"obman-gen launch: {exc}", file=sys.stderr)
        return 2
    if args.json:
        _print_json({**dataclasses.asdict(s), "ok": s.ok,
                     "units_per_second": s.units_done / s.seconds if s.seconds else 0.0})
    return 0 if s.ok else 1


def cmd_report(cfg: Config, args: argparse.Namespace) -> int:
    from obman_gen.viz.report import write_report

    page = write_report(args.dataset, Path(args.out) if args.out else None, n_samples=args.samples)
    log.info(f"wrote {page}")
    if args.json:
        _print_json({"page": str(page)})
    return 0


def cmd_view(cfg: Config, args: argparse.Namespace) -> int:
    require("view")
    from obman_gen.viz.rerun_view import write_recording

    path = write_recording(args.dataset, args.index, split=args.split, out=args.out)
    log.info(f"wrote {path} (open it with: rerun {path})")
    return 0


def _int_ranges(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


COMMANDS = {
    "config": (cmd_config, "print the resolved configuration as TOML"),
    "hand": (cmd_hand, "write the hand model files in use (embedded or MANO); --rebuild regenerates the shipped ones"),
    "assets": (cmd_assets, "hand model files + the object manifest (manifests/objects.jsonl)"),
    "grasps": (cmd_grasps, "plan grasps for the objects of the manifest (manifests/grasps/)"),
    "contact-zones": (cmd_contact_zones, "hand contact zones over the kept grasps (manifests/contact_zones.json)"),
    "render": (cmd_render, "render shard n of the plan (all shards without --shard)"),
    "launch": (cmd_launch, "run grasps or render over a local process pool or a Ray cluster (resumable)"),
    "verify": (cmd_verify, "check a rendered dataset against the ObMan contract"),
    "export": (cmd_export, "a dataset in another code base's layout: gsdf, alignsdf, ihoi (SDF samples, posed meshes), "
                           "webdataset (tar shards), or a sequence dataset's clips as dexycb or ho3d"),
    "train": (cmd_train, "train the reference model on a rendered dataset (CPU works)"),
    "eval": (cmd_eval, "evaluate a checkpoint: the paper's metrics beside a mean-pose/mean-object baseline"),
    "experiment": (cmd_experiment, "train in two stages (contact loss) and evaluate: the dataset's validation table"),
    "sheets": (cmd_sheets, "contact sheets of the hand and the object library"),
    "report": (cmd_report, "an HTML page of a dataset: counts, distributions, annotated samples, the card"),
    "view": (cmd_view, "one sample (images, segmentation, depth, hand and object meshes) as a Rerun .rrd file"),
    "demo": (cmd_demo, "the main job on embedded defaults, small, with contact sheets"),
}

#: Namespace entries of the CLI itself, not of a command's options.
_GLOBAL_ARGS = ("command", "config", "overrides", "verbose", "quiet", "json")


def _config_arguments(p: argparse.ArgumentParser, suffix: str = "") -> None:
    """--config, --set, -v and -q, on the main parser and (``suffix``: their own destinations, merged
    in :func:`parse_args`) on each command, so they may come before or after the command name."""
    p.add_argument("-v", "--verbose", dest="verbose" + suffix, action="count", default=0,
                   help="more messages (-vv: debug)")
    p.add_argument("-q", "--quiet", dest="quiet" + suffix, action="count", default=0,
                   help="warnings and errors only")
    p.add_argument("--config", dest="config" + suffix, default=None, metavar="FILE",
                   help="TOML configuration file (every key optional)")
    p.add_argument("--set", dest="overrides" + suffix, action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a config value, e.g. --set seed=3 --set paths.mano_dir=/data/mano "
                        "--set objects.split_fractions=0.7,0.15,0.15")


_SUB = "_after_command"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="obman-gen", description="Synthetic hand-object datasets in the style of ObMan.")
    p.add_argument("--version", action="version", version=f"obman-gen {__version__}")
    _config_arguments(p)
    sub = p.add_subparsers(dest="command", required=True)
    for name, (_, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text)
        _config_arguments(sp, _SUB)
        if name in ("verify", "grasps", "render", "launch", "report", "export"):
            sp.add_argument("--json", action="store_true",
                            help="print a summary as JSON on stdout (messages go to stderr)")
        if name in ("hand", "sheets", "demo", "contact-zones"):
            sp.add_argument("--out", help="output folder (default from the config)")
        if name == "demo":
            sp.add_argument("--clips", action="store_true",
                            help="then clips too: demo.clips approach-grasp-lift clips (docs/sequences.md) in <out>/clips")
        if name == "hand":
            sp.add_argument("--rebuild", action="store_true",
                            help="maintainers: regenerate the embedded hand and body into obman_gen/assets "
                                 "(or --out) with the procedural generators, and their ASSETS.json")
        if name == "render":
            sp.add_argument("--shard", type=int, help="shard id (default: every shard in turn)")
            sp.add_argument("--in-process", action="store_true", help="render in this process (no worker recycling)")
            sp.add_argument("--plan", action="store_true", help="write manifests/render_plan.json, print the shard count, render nothing")
        if name == "launch":
            sp.add_argument("stage", choices=("grasps", "render"))
            sp.add_argument("--engine", choices=("local", "ray"), default="local",
                            help="local: a process pool here; ray: one task per object batch / shard on Ray")
            sp.add_argument("--address", help="Ray cluster address (e.g. auto or ray://head:10001); "
                                              "default: start a local Ray instance")
            sp.add_argument("--jobs", type=int, default=0, help="local workers / local Ray CPUs (default: all cores)")
            sp.add_argument("--retries", type=int, default=2, help="retries per task after a crash or error")
            sp.add_argument("--recycle", type=int, default=None,
                            help="tasks per worker process before it is replaced (render default: "
                                 "render.recycle_every / render.shard_size)")
            sp.add_argument("--batch", type=int, default=1, help="grasps: objects per task")
            sp.add_argument("--cpus-per-task", dest="cpus_per_task", type=float, default=1.0,
                            help="ray: CPUs reserved per task (Cycles threads follow)")
            sp.add_argument("--shards", help="render: shard ids, e.g. 0,3,5-9 (default: all)")
            sp.add_argument("--split", choices=("train", "val", "test"), help="grasps: only this split")
            sp.add_argument("--category", help="grasps: only this category")
            sp.add_argument("--limit", type=int, help="grasps: at most this many objects")
        if name == "report":
            sp.add_argument("dataset", help="dataset folder")
            sp.add_argument("--out", help="output folder (default DATASET/report)")
            sp.add_argument("--samples", type=int, default=12, help="samples in the picture grid")
        if name == "view":
            sp.add_argument("dataset", help="dataset folder")
            sp.add_argument("index", type=int, help="sample number (the file name's)")
            sp.add_argument("--split", default="train", choices=("train", "val", "test"))
            sp.add_argument("--out", help="the .rrd file (default DATASET/view_<split>_<index>.rrd)")
        if name == "export":
            sp.add_argument("dataset", help="dataset folder")
            sp.add_argument("--format", required=True, choices=("gsdf", "alignsdf", "ihoi", "webdataset", "dexycb", "ho3d"),
                            help="dexycb, ho3d: a sequence dataset's clips ([sequence] frames > 0) in DexYCB's or "
                                 "HO-3D v3's layout, images on a 640x480 canvas")
            sp.add_argument("--out", required=True, help="output folder (a rerun with the same options resumes)")
            sp.add_argument("--split", action="append", choices=("train", "val", "test"),
                            help="only this split (repeatable; default: every split present)")
            sp.add_argument("--jobs", type=int, default=1, help="worker processes")
            sp.add_argument("--points", type=int, default=20000, help="SDF samples per mesh (gsdf, alignsdf) or per object model (ihoi)")
            sp.add_argument("--meshes", choices=("test", "all", "none"), default="test",
                            help="write mesh_hand/mesh_obj OBJs for the test split (default), every split, or none")
            sp.add_argument("--tag", default="all", help="gsdf: the split files' name, splits/<stage>_<tag>.json")
            sp.add_argument("--shard-size", dest="shard_size", type=int, default=1000,
                            help="webdataset: samples per tar shard")
            sp.add_argument("--overwrite", action="store_true",
                            help="webdataset: replace shards written with another shard plan")
            sp.add_argument("--dexycb-setup", dest="dexycb_setup", choices=("s0", "s1", "s2", "s3"), default="s0",
                            help="dexycb: the DexYCB setup whose train/val/test sequences our splits fill (s0, s1, "
                                 "s3 read 8 cameras per clip; s2 one split per folder: 6 cameras for train, 1 for "
                                 "val or test)")
        if name == "verify":
            sp.add_argument("dataset", nargs="?", help="dataset folder (default paths.out_dir)")
            sp.add_argument("--every", type=int, default=1, help="check every k-th sample in depth")
            sp.add_argument("--follow-links", action="store_true",
                            help="read through symbolic links inside the dataset (default: a link is a problem)")
        if name in ("train", "eval", "experiment"):
            from obman_gen.reference import cli_args

            getattr(cli_args, f"add_{name}_arguments")(sp)
        if name == "grasps":
            sp.add_argument("--jobs", type=int, default=0, help="worker processes (default grasps.jobs)")
            sp.add_argument("--split", choices=("train", "val", "test"))
            sp.add_argument("--category")
            sp.add_argument("--limit", type=int, help="plan at most this many objects")
            sp.add_argument("--object", dest="objects", action="append", metavar="ID",
                            help="plan only this object id (repeatable), e.g. to re-plan one damaged grasp file")
            sp.add_argument("--force", action="store_true", help="re-plan objects that already have a grasp file")
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, with --config/--set given after the command merged into ``config`` and
    ``overrides`` (in command-line order; a --config after the command wins)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    late_config, late = getattr(args, "config" + _SUB), getattr(args, "overrides" + _SUB)
    for key in ("verbose", "quiet"):
        setattr(args, key, getattr(args, key) + getattr(args, key + _SUB))
    for key in ("config", "overrides", "verbose", "quiet"):
        delattr(args, key + _SUB)
    args.json = getattr(args, "json", False)
    if late_config and args.config and late_config != args.config:
        parser.error(f"--config given twice ({args.config}, {late_config})")
    args.config = late_config or args.config
    args.overrides = list(args.overrides) + list(late)
    return args


def main(argv: list[str] | None = None) -> int:
    """Run one command. A user error (a bad setting, a missing or damaged input file: any
    :class:`~obman_gen.errors.UserError`) is one line on stderr and exit status 2; anything
    else is a bug and keeps its traceback."""
    args = parse_args(argv)
    handler, restore = _log_handler(args)
    try:
        from obman_gen.config import load_config

        cfg = load_config(args.config, args.overrides)
        return COMMANDS[args.command][0](cfg, args)
    except UserError as exc:
        log.debug("user error", exc_info=True)  # the traceback, for whoever enables debug logging
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    finally:  # main() may run many times in one process (tests, notebooks): leave logging as found
        logging.getLogger().removeHandler(handler)
        for name, level in restore.items():
            logging.getLogger(name).setLevel(level)


class _Formatter(logging.Formatter):
    """Plain messages, as the output they replace; warnings and worse say what they are."""

    def format(self, record: logging.LogRecord) -> str:
        msg = super().format(record)
        return msg if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {msg}"


def _log_handler(args: argparse.Namespace) -> tuple[logging.Handler, dict[str, int]]:
    """Route every logger (obman_gen, grasp_planner, render) to stdout, or stderr under --json,
    at INFO; -v: DEBUG for our packages, -q: warnings only. Removed again when the command ends."""
    loudness = args.verbose - args.quiet
    level = logging.WARNING if loudness < 0 else logging.DEBUG if loudness > 0 else logging.INFO
    handler = logging.StreamHandler(sys.stderr if args.json else sys.stdout)
    handler.setFormatter(_Formatter("%(message)s"))
    handler.setLevel(level)
    root = logging.getLogger()
    root.addHandler(handler)
    restore = {name: logging.getLogger(name).level for name in ("", "obman_gen", "grasp_planner", "render")}
    root.setLevel(min(root.level or logging.WARNING, max(level, logging.INFO)))
    for name in ("obman_gen", "grasp_planner", "render"):  # debug only for ours, not for every library
        logging.getLogger(name).setLevel(level)
    return handler, restore


if __name__ == "__main__":
    sys.exit(main())
