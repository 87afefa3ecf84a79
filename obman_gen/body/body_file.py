"""The embedded body as a file: a compressed ``.npz`` that loads without pickle.

Arrays go into the archive as they are; the rest of the :class:`~.model.BodyModel` (tuples,
dicts, numbers, strings) is kept as a JSON tree whose array leaves name archive members.
``np.load(..., allow_pickle=False)`` reads it, so a body file cannot run code.
"""
from __future__ import annotations

import dataclasses
import functools
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import write_bytes
from .model import BodyModel

FORMAT = "obman_gen.body/1"


class BodyFileError(ValueError):
    """A body file is missing, damaged or not a body file; the message names it."""


def _encode(obj: Any, where: str, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError(f"{where}: object arrays cannot be stored without pickle")
        name = f"a{len(arrays):03d}"
        arrays[name] = obj
        return {"__array__": name}
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"{where}: dict keys must be strings")
        return {"__dict__": {k: _encode(v, f"{where}.{k}", arrays) for k, v in obj.items()}}
    if isinstance(obj, (tuple, list)):
        items = [_encode(v, f"{where}[{i}]", arrays) for i, v in enumerate(obj)]
        return {"__tuple__": items} if isinstance(obj, tuple) else items
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"{where}: {type(obj).__name__} cannot be stored in a body file")


def _decode(node: Any, arrays) -> Any:
    if isinstance(node, list):
        return [_decode(v, arrays) for v in node]
    if isinstance(node, dict):
        if "__array__" in node:
            return arrays[node["__array__"]]
        if "__tuple__" in node:
            return tuple(_decode(v, arrays) for v in node["__tuple__"])
        return {k: _decode(v, arrays) for k, v in node["__dict__"].items()}
    return node


def save_body(path: str | os.PathLike, body: BodyModel) -> None:
    """Write ``body`` to ``path`` (.npz), atomically."""
    arrays: dict[str, np.ndarray] = {}
    fields = {f.name: getattr(body, f.name) for f in dataclasses.fields(body)}
    tree = _encode(fields, "body", arrays)
    buf = io.BytesIO()
    np.savez_compressed(buf, __format__=np.array(FORMAT), __tree__=np.array(json.dumps(tree)), **arrays)
    write_bytes(path, buf.getvalue())


def load_body(path: str | os.PathLike) -> BodyModel:
    """Read a body file written by :func:`save_body` (no pickle is ever loaded)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["__format__"]) != FORMAT:
                raise BodyFileError(f"{path}: format {str(z['__format__'])!r}, expected {FORMAT!r}")
            arrays = {k: z[k] for k in z.files if not k.startswith("__")}
            fields = _decode(json.loads(str(z["__tree__"])), arrays)
        return BodyModel(**fields)
    except BodyFileError:
        raise
    except Exception as exc:  # zip, json, key and type errors all mean a damaged file
        raise BodyFileError(f"{path}: not a readable obman-gen body file ({type(exc).__name__}: {exc}); "
                            f"reinstall obman-gen, or rebuild the assets with `obman-gen hand --rebuild`") from exc


@functools.cache
def embedded_body() -> BodyModel:
    """The shipped embedded body, checked against the assets' manifest and loaded once per process."""
    from obman_gen.assets import ASSET_DIR, BODY_FILE, shipped_bytes

    shipped_bytes(BODY_FILE)  # checksum first
    return load_body(ASSET_DIR / BODY_FILE)
