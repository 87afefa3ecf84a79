"""Restricted unpickling: the one way this project reads a pickle.

A pickle names the callables it wants run (``find_class``); an ordinary load imports
and calls whatever the file names, ``os.system`` included. Datasets, object models and
MANO/SMPL+H files are downloaded and shared between labs, so every pickle read here goes
through :class:`SafeUnpickler`, which resolves only what these formats need: numpy arrays,
dtypes and scalars, builtin containers, and (for model files, via ``extra_allowed``) the
chumpy stubs and scipy sparse classes of :mod:`obman_gen.hand.mano_pkl`. Anything else
raises :class:`UnsafePickleError` naming the file and the refused ``module.name``,
before the class is imported, so nothing from the file runs.
"""
from __future__ import annotations

import builtins
import codecs
import io
import os
import pickle
from typing import Any, BinaryIO, Callable, Mapping, Union

import numpy as np

#: Resolves a ``(module, name)`` the base allowlist refuses; returns the object or None (refuse).
Resolver = Callable[[str, str], Any]
ExtraAllowed = Union[Mapping[str, Any], Resolver, None]

# Pickles written under numpy 2 name ``numpy._core``, under numpy 1.x ``numpy.core``: both
# spellings resolve to the installed functions.
try:  # numpy >= 2 (numpy.core warns there)
    from numpy._core import multiarray as _np_multiarray, numeric as _np_numeric
except ImportError:  # numpy 1.x
    from numpy.core import multiarray as _np_multiarray, numeric as _np_numeric
_NUMPY: dict[str, Any] = {
    "numpy.ndarray": np.ndarray,
    "numpy.dtype": np.dtype,
}
for _core in ("numpy.core", "numpy._core"):
    _NUMPY[f"{_core}.multiarray._reconstruct"] = _np_multiarray._reconstruct
    _NUMPY[f"{_core}.multiarray.scalar"] = _np_multiarray.scalar
    _NUMPY[f"{_core}.numeric._frombuffer"] = _np_numeric._frombuffer  # protocol-5 arrays

# Builtin types that protocols < 5 pickle by reference (dict, list, tuple, str... have opcodes).
# Python 2 (and Python 3 at protocol < 3) spells the module ``__builtin__``.
_BUILTINS = {name: getattr(builtins, name) for name in ("set", "frozenset", "bytearray", "complex")}
_ALLOWED: dict[str, Any] = {**_NUMPY}
for _mod in ("builtins", "__builtin__"):
    _ALLOWED.update({f"{_mod}.{k}": v for k, v in _BUILTINS.items()})

_LATIN1 = {"latin1", "latin-1", "iso-8859-1", "iso8859-1", "l1"}


class UnsafePickleError(pickle.UnpicklingError):
    """A pickle asked for a class or function outside the allowlist; nothing from it ran."""

    def __init__(self, source: str, refused: str, detail: str = ""):
        self.source, self.refused = source, refused
        super().__init__(
            f"{source}: refused to load {refused} from this pickle{detail}: not something this file format "
            f"holds (numpy arrays, plain containers), so the file may have been crafted to run code; nothing "
            f"from it ran. Get the file again from a source you trust"
        )


class SafeUnpickler(pickle.Unpickler):
    """``pickle.Unpickler`` whose ``find_class`` resolves only allowlisted names."""

    def __init__(self, file: BinaryIO, *, source: str, extra_allowed: ExtraAllowed = None,
                 encoding: str = "latin1"):
        super().__init__(file, encoding=encoding)
        self.source = source
        self._extra = extra_allowed

    def find_class(self, module: str, name: str) -> Any:
        key = f"{module}.{name}"
        if key in _ALLOWED:
            return _ALLOWED[key]
        if key in ("_codecs.encode", "codecs.encode"):  # how Python 3 pickles bytes at protocol <= 2
            return self._latin1_encode
        found = None
        if callable(self._extra):
            found = self._extra(module, name)
        elif self._extra is not None:
            found = self._extra.get(key)
        if found is None:
            raise UnsafePickleError(self.source, key)
        return found

    def _latin1_encode(self, obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
        # Only the latin1 round trip pickle itself writes; other codecs (zlib, base64, ...) are refused.
        if not isinstance(obj, str) or str(encoding).lower() not in _LATIN1:
            raise UnsafePickleError(self.source, "_codecs.encode", f" with codec {encoding!r}")
        return codecs.encode(obj, "latin1", errors)


def _source_name(fh: Any) -> str:
    name = getattr(fh, "name", None)
    return os.fspath(name) if isinstance(name, (str, bytes, os.PathLike)) else "<stream>"


def safe_load(source: str | os.PathLike | BinaryIO, *, extra_allowed: ExtraAllowed = None,
              encoding: str = "latin1") -> Any:
    """Unpickle a file (path or binary file object) through :class:`SafeUnpickler`.

    ``encoding='latin1'`` reads Python 2 pickles (byte strings, numpy buffers).
    ``extra_allowed``: more names a format needs, as ``{"module.name": obj}`` or a resolver
    ``(module, name) -> obj | None``.

    Raises:
        UnsafePickleError: naming the file and the refused ``module.name``.
    """
    if isinstance(source, (str, os.PathLike)):
        with open(source, "rb") as fh:
            return SafeUnpickler(fh, source=os.fspath(source), extra_allowed=extra_allowed,
                                 encoding=encoding).load()
    return SafeUnpickler(source, source=_source_name(source), extra_allowed=extra_allowed, encoding=encoding).load()


def safe_loads(data: bytes, *, extra_allowed: ExtraAllowed = None, encoding: str = "latin1",
               source: str = "<bytes>") -> Any:
    """:func:`safe_load` of bytes in memory; ``source`` names them in errors."""
    return SafeUnpickler(io.BytesIO(data), source=source, extra_allowed=extra_allowed, encoding=encoding).load()
