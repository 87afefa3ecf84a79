"""Plan grasps for every object of a manifest: process pool, progress, resume, skip records."""
from __future__ import annotations

import json
import logging
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from grasp_planner.grasp_file import GraspFileError, check_compatible, grasp_path, hand_record, read_grasp_file, write_grasp_file
from grasp_planner.object_mesh import check_size, clean_for_planning, hand_span, no_grasp_reason
from grasp_planner.planner import GraspCandidate, PlannerParams, plan_object
from obman_gen.atomic import write_text
from obman_gen.hand.model import HandModel, load_hand_model
from obman_gen.objects.library import ObjectLibrary
from obman_gen.seeding import derive_rng, derive_seed

log = logging.getLogger(__name__)


@dataclass
class GraspRunSummary:
    objects: int
    planned: int
    resumed: int
    failed: int
    kept: int
    objects_with_2: int
    share_eps_positive: float
    seconds: float
    #: objects whose grasp file holds no grasp (planned, nothing passed the checks)
    objects_without_grasp: int = 0

    def __str__(self) -> str:
        per = self.seconds / max(self.planned, 1)
        failed = f"{self.failed} failed (see failed.jsonl)" if self.failed else "0 failed"
        return (f"grasps: {self.objects} objects ({self.planned} planned, {self.resumed} already done, "
                f"{failed}); {self.kept} grasps kept, {self.objects_with_2} objects with 2, "
                f"{self.objects_without_grasp} with none; "
                f"{100 * self.share_eps_positive:.0f}% of kept grasps with epsilon > 0; "
                f"{per:.1f} s/object ({self.seconds:.0f} s wall)")


def failure_record(object_id: str, exc: BaseException, with_traceback: bool = True) -> dict[str, Any]:
    """One ``failed.jsonl`` row: the object, the exception (``error``), the reason a user reads
    (``reason``: the message alone, e.g. "too large: ...") and a short traceback."""
    row = {"object_id": object_id, "error": f"{type(exc).__name__}: {exc}", "reason": str(exc) or type(exc).__name__}
    if with_traceback:
        row["traceback"] = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=3))
    return row


def grasp_record(c: GraspCandidate, model: HandModel, seed: int) -> dict[str, Any]:
    from obman_gen.dataset.meta import flat_pca

    pca = flat_pca(model, c.finger_pose[None])  # ObMan's convention: no hands_mean subtracted
    names = model.joint_names
    return {
        "mano_pose": [float(x) for x in c.mano_pose],
        "mano_trans": [float(x) for x in c.trans],
        "pca_pose": [float(x) for x in pca[0]],
        "epsilon": c.epsilon,
        "volume": c.volume,
        "quality": c.score,
        "links_in_contact": [names[j] for j in c.parts_in_contact],
        # closest skinned-hand vertex of each credited part to the object surface (mm, < 0 inside)
        "contact_distances_mm": [round(1e3 * d, 3) for d in c.contact_distances],
        "palm_contact": c.palm_contact,
        # N_p as upstream counts it: distinct hand parts in contact, palm included.
        "n_phalanges": len(c.parts_in_contact),
        "penetration_mm": 1e3 * c.penetration,
        "sim_displacement_mm": None if c.sim_displacement is None else 1e3 * c.sim_displacement,
        "execution": c.execution,
        "energy": c.energy,
        "seed": seed,
    }


# Worker-process state: the hand and library are loaded once per process.
_WORKER: dict[str, Any] = {}


def _init_worker(side: str, mano_dir: str | None, manifest: str) -> None:
    _WORKER["model"] = load_hand_model(side, mano_dir=mano_dir)
    _WORKER["lib"] = ObjectLibrary(manifest)


def _plan_one(object_id: str, base_seed: int, out_path: str, params: PlannerParams) -> dict[str, Any]:
    model: HandModel = _WORKER["model"]
    lib: ObjectLibrary = _WORKER["lib"]
    rec = lib.record(object_id)
    seed = derive_seed(base_seed, "grasps", object_id)
    t0 = time.perf_counter()
    mesh = lib.load(object_id)
    if not mesh.is_watertight:
        raise ValueError(f"{lib.mesh_path(object_id)}: mesh is not watertight; rebuild the manifest with `obman-gen assets`")
    mesh, notes = clean_for_planning(mesh)
    span = hand_span(model)
    check_size(mesh, span if params.max_object_width is None else params.max_object_width,
               configured=params.max_object_width is not None)
    # One core per object: a BLAS thread pool only burns the other cores here (its matrices are
    # 3x3 to 6-D): 14.8 CPU-s against 8.8 on a bottle, the same wall time.
    with threadpool_limits(limits=1):
        kept, stats = plan_object(model, mesh, derive_rng(base_seed, "grasps", object_id), params)
    stats["mesh_cleaning"] = notes
    if not kept:
        stats["no_grasp_reason"] = no_grasp_reason(mesh, span, stats)
    doc = {
        "object_id": object_id, "object_cat": rec["category"], "object_scale": rec["scale"],
        "object_mesh": {"path": rec["mesh"], "sha256": rec["mesh_sha256"]},
        "hand": hand_record(model), "base_seed": base_seed, "seed": seed,
        "planner": _params_dict(params), "stats": stats,
        "grasps": [grasp_record(c, model, seed) for c in kept],
    }
    write_grasp_file(out_path, doc)
    return {"object_id": object_id, "kept": len(kept), "eps_pos": sum(c.epsilon > 0 for c in kept),
            "seconds": time.perf_counter() - t0}


def _params_dict(params: PlannerParams) -> dict[str, Any]:
    return json.loads(json.dumps(asdict(params), default=str))


def _is_done(path: Path, model: HandModel, mesh_sha: str) -> bool:
    try:
        check_compatible(read_grasp_file(path), model, mesh_sha, path)
        return True
    except GraspFileError:
        return False


def count_kept(grasps_dir: str | os.PathLike, ids: list[str], without: list | None = None) -> tuple[int, int, int]:
    """Over the grasp files of ``ids`` that exist: (grasps kept, objects with >= 2, grasps with epsilon > 0).

    ``without``, when given, receives the ids whose file holds no grasp."""
    kept = with2 = eps_pos = 0
    for oid in ids:
        p = grasp_path(grasps_dir, oid)
        if p.is_file():
            try:
                g = read_grasp_file(p, object_id=oid)["grasps"]
            except GraspFileError:  # a damaged file whose re-plan failed: counted among the failures
                continue
            kept += len(g)
            with2 += len(g) >= 2
            eps_pos += sum(x["epsilon"] > 0 for x in g)
            if not g and without is not None:
                without.append(oid)
    return kept, with2, eps_pos


def plan_manifest(manifest: str | os.PathLike, grasps_dir: str | os.PathLike, base_seed: int, side: str = "right",
                  mano_dir: str | None = None, split: str | None = None,
                  category: str | None = None, ids: list[str] | None = None, limit: int | None = None,
                  jobs: int = 1, params: PlannerParams | None = None, force: bool = False) -> GraspRunSummary:
    """Plan every selected object; objects with a finished, compatible grasp file are skipped.

    A failing object is recorded in ``<grasps_dir>/failed.jsonl`` with its error and the run goes on.
    """
    params = params or PlannerParams()
    grasps_dir = Path(grasps_dir)
    if params.vhacd_cache_dir is None:
        params.vhacd_cache_dir = str(grasps_dir / ".vhacd_cache")
    lib = ObjectLibrary(manifest)
    model = load_hand_model(side, mano_dir=mano_dir)
    if ids:
        for oid in ids:
            lib.record(oid)  # an unknown id: one clear error naming the manifest
    todo_ids = ids or lib.ids(split=split, category=category)
    if limit:
        todo_ids = todo_ids[:limit]
    t0 = time.perf_counter()
    todo, resumed = [], 0
    for oid in todo_ids:
        path = grasp_path(grasps_dir, oid)
        if not force and _is_done(path, model, lib.record(oid)["mesh_sha256"]):
            resumed += 1
        else:
            todo.append(oid)
    results, failures = [], []
    init = (side, mano_dir, str(manifest))
    bar = tqdm(total=len(todo), desc="grasps", unit="obj", disable=None)
    if jobs <= 1:
        _init_worker(*init)
        for oid in todo:
            try:
                results.append(_plan_one(oid, base_seed, str(grasp_path(grasps_dir, oid)), params))
            except Exception as exc:  # a broken object is recorded, the run goes on
                failures.append(failure_record(oid, exc))
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=init) as pool:
            futs = {pool.submit(_plan_one, oid, base_seed, str(grasp_path(grasps_dir, oid)), params): oid for oid in todo}
            for fut in as_completed(futs):
                try:
                    results.append(fut.result())
                except Exception as exc:
                    failures.append(failure_record(futs[fut], exc, with_traceback=False))
                bar.update(1)
    bar.close()
    for f in failures[:10]:
        log.warning(f"grasps: {f['object_id']} failed: {f['error']}")
    if failures:
        fail_path = grasps_dir / "failed.jsonl"
        old = fail_path.read_text() if fail_path.is_file() else ""
        write_text(fail_path, old + "".join(json.dumps(f) + "\n" for f in failures))
    none: list[str] = []
    kept, with2, eps_pos = count_kept(grasps_dir, todo_ids, none)
    for oid in none[:10]:
        why = read_grasp_file(grasp_path(grasps_dir, oid))["stats"].get("no_grasp_reason", "no grasp kept")
        log.warning(f"grasps: {oid}: {why}")
    summary = GraspRunSummary(objects=len(todo_ids), planned=len(results), resumed=resumed, failed=len(failures),
                              kept=kept, objects_with_2=with2, share_eps_positive=eps_pos / max(kept, 1),
                              seconds=time.perf_counter() - t0, objects_without_grasp=len(none))
    log.info("%s", summary)
    return summary
