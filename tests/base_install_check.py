"""Run inside a fresh base-install venv (no torch) by tests/test_base_install.py.

Reads every sample of a dataset with ``obman_gen.data.read_sample`` for each case of the reference
(an .npz written by the main environment from ``ObManDataset``), compares keys, types, dtypes,
shapes and values, runs ``obman-gen verify --json``, ``obman-gen report`` and the gsdf and
webdataset exports (the sha256 of every file they write), and prints one JSON summary on stdout. Standalone on purpose: it imports nothing from tests/.

usage: python base_install_check.py DATASET REFERENCE.npz WORKDIR
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ATOL = 1e-6
MAX_MISMATCHES = 50  # listed in the summary; the count is always complete


def _compare(where: str, got: Any, kind: str, want: np.ndarray) -> str | None:
    """None when ``got`` matches the reference value ``want`` of ``kind`` ('str' | 'int' | 'array')."""
    if kind == "str":
        ok = isinstance(got, str) and got == str(want)
        return None if ok else f"{where}: {type(got).__name__} {got!r}, want str {str(want)!r}"
    if kind == "int":
        ok = isinstance(got, int) and not isinstance(got, bool) and got == int(want)
        return None if ok else f"{where}: {type(got).__name__} {got!r}, want int {int(want)}"
    if not isinstance(got, np.ndarray):
        return f"{where}: {type(got).__name__}, want a numpy array"
    if got.dtype != want.dtype or got.shape != want.shape:
        return f"{where}: {got.dtype}{list(got.shape)}, want {want.dtype}{list(want.shape)}"
    if got.dtype.kind == "f":
        same_nan = np.array_equal(np.isnan(got), np.isnan(want))
        diff = np.abs(np.where(np.isnan(want), 0, got.astype(np.float64) - want.astype(np.float64)))
        err = float(diff.max()) if diff.size else 0.0
        return None if same_nan and err <= ATOL else f"{where}: max |diff| {err:.3g}, NaNs equal: {same_nan}"
    return None if np.array_equal(got, want) else f"{where}: {int((got != want).sum())} values differ"


def check_samples(dataset: Path, ref_path: Path) -> dict[str, Any]:
    from obman_gen.data import read_sample

    with np.load(ref_path, allow_pickle=False) as z:
        ref = {k: z[k] for k in z.files}
    manifest = json.loads(str(ref.pop("__manifest__")))
    mismatches: list[str] = []
    n_samples = n_values = 0
    t0 = time.perf_counter()
    for case in manifest["cases"]:
        split, mode, k, opts = case["split"], case["mode"], case["k"], case["options"]
        prefix = case["prefix"]
        got = read_sample(dataset, split, k, fields=tuple(manifest["fields"]), mode=mode, **opts)
        n_samples += 1
        where = f"{split}[{k}] mode={mode} {opts}"
        if set(got) != set(case["kinds"]):
            mismatches.append(f"{where}: keys only here {sorted(set(got) - set(case['kinds']))}, "
                              f"only in the reference {sorted(set(case['kinds']) - set(got))}")
        for key, kind in case["kinds"].items():
            if key in got:
                n_values += 1
                bad = _compare(f"{where} {key}", got[key], kind, ref[prefix + key])
                if bad:
                    mismatches.append(bad)
    return {"samples_compared": n_samples, "values_compared": n_values, "mismatches": len(mismatches),
            "mismatch_list": mismatches[:MAX_MISMATCHES], "read_seconds": round(time.perf_counter() - t0, 2)}


def run_cli(args: list[str]) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / "obman-gen"  # the venv's console script, as a user runs it
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)


def main(argv: list[str]) -> int:
    dataset, ref_path, work = Path(argv[0]), Path(argv[1]), Path(argv[2])
    import obman_gen

    out: dict[str, Any] = {
        "python": sys.version.split()[0],
        "versions": {m: __import__(m).__version__ for m in ("numpy", "scipy", "cv2", "PIL", "pydantic")},
        "obman_gen_file": obman_gen.__file__,
        "torch_findable": importlib.util.find_spec("torch") is not None,
    }
    out.update(check_samples(dataset, ref_path))
    out["torch_imported"] = "torch" in sys.modules

    res = run_cli(["verify", "--json", str(dataset)])
    try:
        doc = json.loads(res.stdout)
        out["verify"] = {"rc": res.returncode, "ok": doc["ok"], "samples": doc["samples"],
                         "problems": doc["problems"], "problem_list": doc["problem_list"][:MAX_MISMATCHES]}
    except (json.JSONDecodeError, KeyError):
        out["verify"] = {"rc": res.returncode, "stdout": res.stdout[-2000:]}
    out["verify"]["stderr_tail"] = res.stderr[-2000:]

    report_dir = work / "report"
    res = run_cli(["report", str(dataset), "--out", str(report_dir)])
    out["report"] = {"rc": res.returncode, "stderr_tail": res.stderr[-2000:],
                     "files": sorted(p.name for p in report_dir.iterdir()) if report_dir.is_dir() else []}
    # the exports: every file's sha256, for the test to hold against the main environment's
    out["exports"] = {}
    for fmt in ("gsdf", "webdataset"):
        dst = work / f"export_{fmt}"
        res = run_cli(["export", str(dataset), "--format", fmt, "--out", str(dst), *EXPORT_ARGS[fmt]])
        out["exports"][fmt] = {"rc": res.returncode, "stderr_tail": res.stderr[-2000:], "sha256": file_hashes(dst)}
    print(json.dumps(out))
    return 0


#: The export options both environments use (tests/test_base_install.py).
EXPORT_ARGS = {"gsdf": ["--points", "2000", "--meshes", "all"], "webdataset": ["--shard-size", "2"]}


def file_hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` but the export's own state folder, by relative path."""
    import hashlib

    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file() and ".export" not in p.parts and not p.name.startswith(".")}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
