"""Write the hand model files a dataset or an asset folder carries."""
from __future__ import annotations

from pathlib import Path

from obman_gen.atomic import write_bytes, write_text
from obman_gen.hand.model import HandModel


def export_hand_files(hands: dict[str, HandModel], out_dir: str | Path) -> dict[str, Path]:
    """The hand model files in use (by side) in MANO format under ``out_dir``, each written atomically.

    Embedded hands: the shipped files' content, byte for byte (plain MANO-format pickles named
    ``EMBEDDED_<SIDE>.pkl``). Real MANO: licensed files are referenced, not copied: a
    ``MANO_<SIDE>.pkl.source.txt`` names the file and its sha256. Returns the model file per side.
    """
    from obman_gen.assets import embedded_hand_bytes

    out_dir = Path(out_dir)
    written = {}
    for side, model in hands.items():
        name = f"{'MANO' if model.source == 'mano' else 'EMBEDDED'}_{side.upper()}.pkl"
        if model.source == "mano":
            write_text(out_dir / f"{name}.source.txt", f"{model.path}\nsha256 {model.sha256}\n")
            written[side] = Path(model.path)
        else:
            write_bytes(out_dir / name, embedded_hand_bytes(side))
            written[side] = out_dir / name
    return written
