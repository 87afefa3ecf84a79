"""The embedded hand and body, shipped as versioned data files.

They are generated once by the project's generators (``obman-gen hand --rebuild``, a
maintainer command) and only loaded at run time: floating-point paths differ between CPUs,
so a per-machine build gives a slightly different mesh on each machine, and datasets, grasp
files and cluster nodes must all use the same bytes. ``ASSETS.json`` records the version and
the sha256 of every file; a file that does not match is refused.
"""
from __future__ import annotations

import functools
import gzip
import json
from pathlib import Path
from typing import Any

from obman_gen.checksums import sha256_bytes

ASSET_DIR = Path(__file__).parent
MANIFEST_NAME = "ASSETS.json"
#: Shipped files, relative to ``ASSET_DIR``: the MANO-schema hands (gzipped pickles) and the body.
HAND_FILES = {"right": "hand/EMBEDDED_RIGHT.pkl.gz", "left": "hand/EMBEDDED_LEFT.pkl.gz"}
BODY_FILE = "body/EMBEDDED_BODY.npz"


class AssetError(RuntimeError):
    """A shipped asset file is missing or damaged: the installation is broken."""


@functools.cache
def asset_manifest(asset_dir: Path = ASSET_DIR) -> dict[str, Any]:
    """The shipped ``ASSETS.json``: ``version`` and, per file, ``sha256`` (and ``content_sha256``
    of a gzipped file's content)."""
    path = asset_dir / MANIFEST_NAME
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise AssetError(f"{path}: the embedded-asset manifest is unreadable ({exc}); reinstall obman-gen") from exc


def asset_version() -> str:
    """Version of the shipped embedded hand and body (recorded in grasp files and dataset cards)."""
    return str(asset_manifest()["version"])


@functools.cache
def shipped_bytes(name: str, asset_dir: Path = ASSET_DIR) -> bytes:
    """The content of shipped file ``name`` (decompressed if gzipped), checked against the manifest."""
    entry = asset_manifest(asset_dir)["files"].get(name)
    path = asset_dir / name
    if entry is None or not path.is_file():
        raise AssetError(f"{path}: embedded asset missing; reinstall obman-gen "
                         f"(maintainers: `obman-gen hand --rebuild` writes it)")
    raw = path.read_bytes()
    if sha256_bytes(raw) != entry["sha256"]:
        raise AssetError(f"{path}: sha256 does not match {MANIFEST_NAME} (damaged or edited); reinstall obman-gen")
    return gzip.decompress(raw) if name.endswith(".gz") else raw


def embedded_hand_file(side: str) -> Path:
    """Path of the shipped (gzipped) MANO-schema file of the embedded ``side`` hand."""
    return ASSET_DIR / HAND_FILES[side]


def embedded_hand_bytes(side: str) -> bytes:
    """The embedded hand's MANO-format pickle, byte for byte what datasets carry in ``hand_model/``."""
    return shipped_bytes(HAND_FILES[side])
