"""The child process of tests/test_fuzz_datasets.py: applies seeded corruptions to a copy of a small
rendered dataset, one at a time, and reports for each what ``verify`` and the readers did.

    python tests/fuzz_worker.py SPEC.json

SPEC: {"template": dataset dir, "work": scratch dir, "grasps": [grasp files],
"grasps_root": their grasps/ folder, "seed": int,
"cases": [case numbers]}. Prints one JSON line per case as soon as it is done (the parent holds a
deadline per line, so a case that hangs is seen and the child killed), then {"done": true,
"peak_rss_mb": ...}.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

import numpy as np

OPS = ("bitflip", "truncate", "zero", "swap")
#: (mode, use_exr_depth, checksums) of the reader passes: between them every sample file is read
READS = (("all", True, True), ("hand", False, True), ("obj", True, True), ("all", True, False))
MODE_IMAGE = {"all": "rgb", "hand": "rgb_hand", "obj": "rgb_obj"}


def sample_digest(sample: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(sample):
        v = sample[k]
        h.update(k.encode())
        h.update(np.ascontiguousarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v).encode())
    return h.hexdigest()


def targets(root: Path, grasps: list[str]) -> list[tuple[str, Path]]:
    """(kind, file) of everything the fuzzer damages: every sample file, the shard records, the card,
    the grasp files."""
    out = []
    for folder in ("rgb", "rgb_hand", "rgb_obj", "segm", "depth", "depth_exr", "meta"):
        out += [(folder, p) for p in sorted((root / "train" / folder).iterdir())]
    out += [("record", p) for p in sorted((root / "shards").glob("shard_*.json"))]
    out += [("card", root / "dataset_card.json")]
    out += [("grasps", Path(g)) for g in grasps]
    return out


def corrupt(rng: np.random.Generator, path: Path, peers: list[Path]) -> tuple[str, list[Path]]:
    """Damage ``path`` in place (its bytes always change); the operation and every file it changed."""
    data = bytearray(path.read_bytes())
    ops = [o for o in OPS if o != "swap" or any(p.read_bytes() != data for p in peers)]
    op = str(rng.choice(ops))
    if op == "swap":
        unlike = [p for p in peers if p.read_bytes() != data]
        other = unlike[int(rng.integers(0, len(unlike)))]
        a, b = path.read_bytes(), other.read_bytes()
        path.write_bytes(b)
        other.write_bytes(a)
        return op, [path, other]
    if op == "bitflip":
        for _ in range(int(rng.integers(1, 9))):
            i = int(rng.integers(0, len(data)))
            data[i] ^= 1 << int(rng.integers(0, 8))
    elif op == "truncate":
        data = data[:int(rng.integers(0, len(data)))]
    else:
        n = int(rng.integers(1, 4097))
        i = int(rng.integers(0, max(1, len(data) - 1)))
        block = data[i:i + n]
        if not any(block):  # already zero: damage it the other way
            data[i:i + n] = b"\xff" * len(block)
        else:
            data[i:i + n] = bytes(len(block))
    if bytes(data) == path.read_bytes():  # a flip pair that cancelled out
        data = data[:-1]
    path.write_bytes(bytes(data))
    return op, [path]


def run_case(case: int, spec: dict, work: Path, pristine: dict, grasp_files: list[Path]) -> dict:
    from grasp_planner.grasp_file import GraspFileError, read_grasp_file
    from obman_gen.dataset.verify import verify_dataset
    from obman_gen.loader.errors import ObManSampleError
    from obman_gen.loader.read import SampleReader

    rng = np.random.default_rng([spec["seed"], case])
    all_targets = targets(work, [str(g) for g in grasp_files])
    kind, path = all_targets[int(rng.integers(0, len(all_targets)))]
    peers = [p for k, p in all_targets if k == kind and p != path]
    saved = {p: p.read_bytes() for p in [path, *peers]}
    op, changed = corrupt(rng, path, peers)
    res = {"case": case, "kind": kind, "op": op, "files": [str(p.relative_to(work)) if p.is_relative_to(work)
                                                           else str(p) for p in changed],
           "escaped": [], "named": False, "sample_errors": [], "intact": True}
    try:
        if kind == "grasps":
            for p in changed:
                try:
                    read_grasp_file(p, str(p.relative_to(work.parent / "grasps" / "grasps").with_suffix("")))
                except GraspFileError as exc:
                    res["named"] = res["named"] or str(p) in str(exc)
                    continue
                res["named"] = False
                break
            return res
        try:
            problems = verify_dataset(work).problems
        except Exception as exc:  # noqa: BLE001 - that is what the test counts
            res["escaped"].append(f"verify: {type(exc).__name__}: {exc}")
            problems = []
        text = "\n".join(problems)
        res["named"] = all(rel in text for rel in res["files"])
        damaged = {int(Path(f).stem): Path(f).parent.name for f in res["files"] if f.startswith("train/")}
        for mode, exr, checksums in READS:
            reads = {MODE_IMAGE[mode], "segm", "meta", "depth_exr" if exr else "depth"}
            try:
                reader = SampleReader(work, "train", mode=mode, use_exr_depth=exr, checksums=checksums)
            except Exception as exc:  # noqa: BLE001
                res["escaped"].append(f"reader: {type(exc).__name__}: {exc}")
                continue
            for k in range(len(reader)):
                sid = int(reader.ids[k])
                hit = damaged.get(sid) in reads
                try:
                    got = sample_digest(reader[k])
                except ObManSampleError as exc:
                    res["sample_errors"].append(sid)
                    if not hit or f"{sid:08d}" not in str(exc):
                        res["escaped"].append(f"{mode}: sample {sid} (not damaged) raised: {exc}")
                    continue
                except Exception as exc:  # noqa: BLE001
                    res["escaped"].append(f"{mode}: sample {sid}: {type(exc).__name__}: {exc}")
                    continue
                if not hit and got != pristine[(mode, exr, sid)]:
                    res["intact"] = False
                if checksums and hit:
                    res["escaped"].append(f"{mode}: sample {sid} (damaged) read without error with checksums")
        return res
    finally:
        for p, b in saved.items():
            p.write_bytes(b)


def peak_rss_mb() -> float:
    """This process's peak resident memory since it started (VmHWM). Not ``ru_maxrss``: Linux carries
    that over from the parent through fork and exec, so a child of a large pytest starts "large"."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    from obman_gen.loader.read import SampleReader

    spec = json.loads(Path(sys.argv[1]).read_text())
    work = Path(spec["work"])
    if work.exists():
        shutil.rmtree(work)
    shutil.copytree(spec["template"], work / "ds")
    gdir = work / "grasps"
    gdir.mkdir()
    grasp_files = []
    for g in spec["grasps"]:
        rel = Path(g).relative_to(spec["grasps_root"])  # <object_id>.json, as the readers find them
        dst = gdir / "grasps" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(g, dst)
        grasp_files.append(dst)
    ds = work / "ds"
    pristine = {}
    for mode, exr, checksums in READS:
        reader = SampleReader(ds, "train", mode=mode, use_exr_depth=exr, checksums=checksums)
        pristine.update({(mode, exr, int(reader.ids[k])): sample_digest(reader[k]) for k in range(len(reader))})
    for case in spec["cases"]:
        res = run_case(case, spec, ds, pristine, grasp_files)
        res["peak_rss_mb"] = peak_rss_mb()
        print(json.dumps(res), flush=True)
    print(json.dumps({"done": True, "peak_rss_mb": peak_rss_mb()}), flush=True)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    main()
