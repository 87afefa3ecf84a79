"""Read and write MANO-format model files (``MANO_RIGHT.pkl``) without chumpy.

The real release pickles some arrays as chumpy objects (``shapedirs`` is a
``chumpy.reordering.Select``) and the joint regressor as an old-style
``scipy.sparse.csc.csc_matrix``. chumpy does not import on numpy >= 1.24, so the
restricted unpickler (:mod:`obman_gen.safe_pickle`) is given :func:`model_classes`, which
maps every ``chumpy*`` class to a stub that only records its pickled state (later turned
into numpy arrays) and old sparse paths to scipy's classes; every other class is refused.
"""
from __future__ import annotations

import gzip
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

from obman_gen.atomic import write_bytes
from obman_gen.errors import UserError
from obman_gen.hand.schema import N_JOINTS, REQUIRED_KEYS
from obman_gen.safe_pickle import safe_load


class MANOFileError(UserError, ValueError):
    """A MANO-format file is missing, unreadable or does not match the schema."""


class _ChumpyStub:
    """Stand-in for any chumpy class: keeps the pickled state for later conversion."""

    _chumpy_name = "Ch"

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:  # (dict state, slot state)
            merged = dict(state[0] or {})
            merged.update(state[1] or {})
            state = merged
        self.__dict__["_state"] = state if isinstance(state, dict) else {"x": state}


_STUBS: dict[str, type] = {}


def _stub_class(module: str, name: str) -> type:
    key = f"{module}.{name}"
    if key not in _STUBS:
        _STUBS[key] = type(name, (_ChumpyStub,), {"_chumpy_name": name, "__module__": "obman_gen._chumpy_stub"})
    return _STUBS[key]


_SPARSE = {name: getattr(scipy.sparse, name) for name in ("csc_matrix", "csr_matrix", "coo_matrix")}


def model_classes(module: str, name: str) -> Any:
    """The classes a model pickle (MANO, SMPL+H) may name beyond numpy and containers:
    chumpy classes (as stubs; chumpy itself is never imported) and scipy's sparse matrices
    under any of their module spellings. Anything else: None (refused)."""
    if module == "chumpy" or module.startswith("chumpy."):
        return _stub_class(module, name)
    if (module == "scipy.sparse" or module.startswith("scipy.sparse.")) and name in _SPARSE:
        return _SPARSE[name]
    return None


def load_model_pickle(path: str | os.PathLike) -> Any:
    """Unpickle a MANO / SMPL+H model file through the restricted unpickler (chumpy objects as stubs).

    Raises:
        UnsafePickleError: naming the file and the refused class (a crafted file).
    """
    # The embedded hand ships gzipped; MANO's release and datasets' copies are plain pickles.
    with (gzip.open if Path(path).suffix == ".gz" else open)(path, "rb") as fh:
        return safe_load(fh, extra_allowed=model_classes, encoding="latin1")


def chumpy_to_numpy(obj: Any, where: str) -> Any:
    """Resolve chumpy stubs (recursively) into numpy arrays."""
    if isinstance(obj, _ChumpyStub):
        st = obj._state
        if "a" in st and "idxs" in st:  # reordering.Select: a.ravel()[idxs] reshaped
            a = np.asarray(chumpy_to_numpy(st["a"], where))
            out = a.ravel()[np.asarray(st["idxs"]).ravel()]
            shape = st.get("preferred_shape")
            return out.reshape(shape) if shape is not None else out
        if "x" in st:  # ch.Ch: the value itself
            return np.asarray(chumpy_to_numpy(st["x"], where))
        raise MANOFileError(
            f"{where}: chumpy object {type(obj).__name__} has no value this loader understands "
            f"(state keys {sorted(st)}); re-export the model with plain numpy arrays"
        )
    if isinstance(obj, scipy.sparse.spmatrix) or scipy.sparse.issparse(obj):
        try:
            return scipy.sparse.csc_matrix(obj)
        except Exception:  # an old pickle whose internals predate the current class
            d = obj.__dict__
            return scipy.sparse.csc_matrix((d["data"], d["indices"], d["indptr"]), shape=d.get("_shape", d.get("shape")))
    return obj


def read_mano_pkl(path: str | os.PathLike) -> dict[str, Any]:
    """Load a MANO-schema pickle into a dict of numpy arrays (J_regressor stays sparse).

    Raises:
        MANOFileError: naming the file and the offending key when the file is
            missing, unreadable, or a required key is absent or mis-shaped.
    """
    path = Path(path)
    if not path.is_file():
        raise MANOFileError(
            f"{path}: MANO model file not found. Download MANO from https://mano.is.tue.mpg.de "
            f"and point paths.mano_dir at the folder holding MANO_RIGHT.pkl / MANO_LEFT.pkl, "
            f"or leave it empty to use the embedded hand."
        )
    try:
        raw = load_model_pickle(path)
    except Exception as exc:  # pickle raises many types; name the file in every case
        raise MANOFileError(f"{path}: not a readable MANO pickle ({type(exc).__name__}: {exc})") from exc
    if not isinstance(raw, dict):
        raise MANOFileError(f"{path}: expected a dict of model arrays, got {type(raw).__name__}")
    data = {str(k): chumpy_to_numpy(v, f"{path}[{k!r}]") for k, v in raw.items()}
    validate_mano_dict(data, path)
    return data


def validate_mano_dict(data: dict[str, Any], path: str | os.PathLike = "<memory>") -> None:
    """Check required keys and shapes; raise :class:`MANOFileError` naming key and file."""
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise MANOFileError(f"{path}: missing required MANO key(s) {missing}; is this a MANO model file?")
    n_verts = np.shape(data["v_template"])[0]
    for key, spec in REQUIRED_KEYS.items():
        shape = data[key].shape if scipy.sparse.issparse(data[key]) else np.shape(data[key])
        expected = tuple(n_verts if s == "V" else s for s in spec)
        ok = len(shape) == len(expected) and all(e is None or e == s for e, s in zip(expected, shape))
        if not ok:
            raise MANOFileError(f"{path}: key {key!r} has shape {tuple(shape)}, expected {expected} (None = any)")
    if np.asarray(data["f"]).max() >= n_verts:
        raise MANOFileError(f"{path}: key 'f' indexes vertex {int(np.asarray(data['f']).max())} of {n_verts}")


def parents_from_kintree(kintree_table: np.ndarray) -> np.ndarray:
    """(16,) parent indices from MANO's kintree (root stored as 2**32-1 in the release)."""
    kt = np.asarray(kintree_table).astype(np.int64)
    id_to_col = {int(kt[1, i]): i for i in range(kt.shape[1])}
    parents = np.full(kt.shape[1], -1, dtype=np.int64)
    for i in range(kt.shape[1]):
        p = int(kt[0, i])
        parents[i] = id_to_col.get(p, -1) if 0 <= p < 2**31 else -1
    return parents


def save_mano_pkl(path: str | os.PathLike, data: dict[str, Any]) -> None:
    """Write a model dict in the MANO release's layout (see :func:`mano_pkl_bytes`), atomically."""
    write_bytes(path, mano_pkl_bytes(data, path))


def mano_pkl_bytes(data: dict[str, Any], path: str | os.PathLike = "<memory>") -> bytes:
    """A model dict pickled in the MANO release's layout (plain numpy, sparse regressor).

    Extra keys (UVs, joint axes, ...) are kept; MANO consumers ignore them.
    Pickle protocol 2, so Python-2-era tools can read it.
    """
    validate_mano_dict(data, path)
    out: dict[str, Any] = {}
    for k, v in data.items():
        if k == "J_regressor":
            out[k] = scipy.sparse.csc_matrix(v)
        elif k == "kintree_table":
            kt = np.asarray(v).astype(np.int64)
            kt = np.where(kt < 0, 2**32 - 1, kt).astype(np.uint32)  # as the release stores the root
            out[k] = kt
        elif k == "f":
            out[k] = np.asarray(v, dtype=np.uint32)
        elif isinstance(v, np.ndarray):
            out[k] = np.ascontiguousarray(v)
        else:
            out[k] = v
    assert out["kintree_table"].shape == (2, N_JOINTS)
    return pickle.dumps(out, protocol=2)
