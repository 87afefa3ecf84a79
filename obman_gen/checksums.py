"""sha256 checksums of bytes and files: what grasp files, dataset cards, shard records and the
shipped assets' manifest record to tell one input from another."""
from __future__ import annotations

import gzip
import hashlib
import json
import os
from pathlib import Path
from typing import Any


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike, decompress_gz: bool = False) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB blocks; with ``decompress_gz`` a ``.gz`` file's
    content (so a gzipped file and its plain copy have one checksum)."""
    h = hashlib.sha256()
    opener = gzip.open if decompress_gz and Path(path).suffix == ".gz" else open
    with opener(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: The key of a JSON document's own checksum (grasp files, dataset cards, shard records).
SEAL_KEY = "content_sha256"


def _canonical(doc: dict) -> bytes:
    return json.dumps({k: v for k, v in doc.items() if k != SEAL_KEY}, sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True).encode()


def seal(doc: dict) -> dict:
    """``doc`` with :data:`SEAL_KEY` set to the sha256 of its other keys (canonical JSON), so that a
    reader tells any change of it (a flipped digit in a number still parses) from the file as written."""
    out = {k: v for k, v in doc.items() if k != SEAL_KEY}
    out[SEAL_KEY] = sha256_bytes(_canonical(out))
    return out


def seal_problem(doc: Any) -> str | None:
    """Why a parsed JSON document does not match its own :data:`SEAL_KEY` (None when it does, or when
    it has none: a file written before seals)."""
    if not isinstance(doc, dict) or SEAL_KEY not in doc:
        return None
    try:
        ok = doc[SEAL_KEY] == sha256_bytes(_canonical(doc))
    except (TypeError, ValueError, RecursionError) as exc:
        return f"cannot be checked against its {SEAL_KEY} ({type(exc).__name__})"
    return None if ok else f"its content does not match its {SEAL_KEY}: the file is damaged or was edited"
