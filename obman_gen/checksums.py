"""sha256 checksums of bytes and files: what grasp files, dataset cards, shard records and the
shipped assets' manifest record to tell one input from another."""
from __future__ import annotations

import gzip
import hashlib
import os
from pathlib import Path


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
