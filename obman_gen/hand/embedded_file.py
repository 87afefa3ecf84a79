"""Generate, cache and locate the embedded hand's MANO-schema files."""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

from obman_gen.hand.mano_pkl import save_mano_pkl

EMBEDDED_SEED = 0


def default_cache_dir() -> Path:
    return Path(os.environ.get("OBMAN_GEN_CACHE", Path.home() / ".cache" / "obman-gen"))


def generator_fingerprint() -> str:
    """Hash of the generator's source, so a code change regenerates the cached hand."""
    from obman_gen.hand import embedded, mirror

    h = hashlib.sha256()
    roots = [Path(embedded.__file__).parent, Path(mirror.__file__)]
    files = sorted(p for r in roots for p in ([r] if r.is_file() else r.rglob("*.py")))
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def embedded_hand_path(side: str = "right", cache_dir: str | os.PathLike | None = None) -> Path:
    """Path of the embedded hand file for ``side``, generating it on first use."""
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    path = cache / "hand" / f"EMBEDDED_{side.upper()}_{generator_fingerprint()}.pkl"
    if not path.is_file():
        write_embedded_hand(path.parent, fingerprint=generator_fingerprint())
    return path


def write_embedded_hand(out_dir: str | os.PathLike, fingerprint: str | None = None) -> dict[str, Path]:
    """Build the embedded right hand, mirror it, and write both MANO-schema files.

    Returns the written paths by side.
    """
    from obman_gen.hand.embedded import build_embedded_hand
    from obman_gen.hand.mirror import mirror_model

    right = build_embedded_hand(seed=EMBEDDED_SEED)
    left = mirror_model(right)
    suffix = f"_{fingerprint}" if fingerprint else ""
    out = Path(out_dir)
    paths = {"right": out / f"EMBEDDED_RIGHT{suffix}.pkl", "left": out / f"EMBEDDED_LEFT{suffix}.pkl"}
    save_mano_pkl(paths["right"], right)
    save_mano_pkl(paths["left"], left)
    return paths
