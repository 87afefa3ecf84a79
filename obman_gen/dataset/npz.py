"""``.npz`` files as the exports, the SDF samples and the shard decoder write and read them:
deterministic bytes out, and a reader that trusts nothing it reads.

``npz_bytes`` fixes every zip member's timestamp and attributes, so the same arrays give the same
file on every machine and run (``numpy.savez`` stamps the current time). ``read_npz`` never
unpickles, and checks each member's ``.npy`` header (plain dtype, a shape that needs exactly the
member's byte count, under a cap) before it reads or allocates anything, so a file whose header
claims a huge array is refused instead of allocated.
"""
from __future__ import annotations

import io
import math
import os
import re
import zipfile
from pathlib import Path

import numpy as np

ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the zip format's earliest date
#: dtype kinds an array may have (no object, void or structured dtypes).
ARRAY_KINDS = frozenset("biufcSU")
#: Caps on what one untrusted file may make the reader allocate.
MAX_ARRAY_BYTES = 64 << 20
MAX_MEMBERS = 512
_NPY_NAME = re.compile(r"^([A-Za-z0-9_]{1,128})\.npy$")


class NpzError(ValueError):
    """An ``.npz`` that is not what it claims; the message names the member and the problem."""


def npz_bytes(arrays: dict[str, np.ndarray], compress: bool = False) -> bytes:
    """An ``.npz`` (what ``np.load`` reads, ``allow_pickle=False``) with fixed zip headers, arrays in
    the given order, C order: the same bytes for the same arrays. ``compress``: deflate each member
    (level 1; ``numpy.savez_compressed``'s format), the same bytes for the same arrays and zlib."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method, compresslevel=1 if compress else None) as zf:
        for name, value in arrays.items():
            a = np.asarray(value, order="C")  # (ascontiguousarray would make a 0-d array 1-d)
            npy = io.BytesIO()
            np.lib.format.write_array(npy, a, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.compress_type, info.create_system, info.external_attr = method, 3, 0o644 << 16
            zf.writestr(info, npy.getvalue())
    return buf.getvalue()


def read_npz(source: bytes | str | os.PathLike, keys: frozenset[str] | None = None,
             max_array_bytes: int = MAX_ARRAY_BYTES, max_members: int = MAX_MEMBERS) -> dict[str, np.ndarray]:
    """The arrays of an npz (its bytes, or a path), each checked before it is read: a ``<name>.npy``
    member, stored or deflated, ``.npy`` format 1.0/2.0, a plain dtype (:data:`ARRAY_KINDS`) whose
    declared shape needs exactly the member's byte count and at most ``max_array_bytes``. Never
    unpickles. ``keys``: read only these arrays (the others' names are still checked). Raises
    :class:`NpzError` (a path's message names the file)."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return _read(bytes(source), keys, max_array_bytes, max_members)
    try:
        data = Path(source).read_bytes()
    except OSError as exc:
        raise NpzError(f"{source}: unreadable ({exc})") from None
    try:
        return _read(data, keys, max_array_bytes, max_members)
    except NpzError as exc:
        raise NpzError(f"{source}: {exc}") from None


def _read(data: bytes, keys: frozenset[str] | None, max_array_bytes: int, max_members: int) -> dict[str, np.ndarray]:
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise NpzError(f"not an npz ({exc})") from None
    infos = zf.infolist()
    if len(infos) > max_members:
        raise NpzError(f"{len(infos)} arrays (limit {max_members})")
    out: dict[str, np.ndarray | None] = {}
    for info in infos:
        m = _NPY_NAME.match(info.filename)
        if not m or m.group(1) in out:
            raise NpzError(f"unexpected npz member {info.filename!r}")
        name = m.group(1)
        if keys is not None and name not in keys:
            out[name] = None  # seen (duplicates are refused), not read
            continue
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise NpzError(f"array {name!r}: unsupported compression {info.compress_type}")
        if info.file_size > max_array_bytes + 65536:
            raise NpzError(f"array {name!r}: {info.file_size} bytes (limit {max_array_bytes})")
        try:
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                else:
                    raise ValueError(f"npy format {version}")
                header_len = fh.tell()
                if dtype.hasobject or dtype.names is not None or dtype.subdtype is not None \
                        or dtype.kind not in ARRAY_KINDS or dtype.itemsize == 0:
                    raise ValueError(f"dtype {dtype} not allowed")
                if any(not isinstance(d, int) or d < 0 for d in shape):
                    raise ValueError(f"bad shape {shape}")
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes > max_array_bytes or nbytes != info.file_size - header_len:
                    raise ValueError(f"shape {shape} of {dtype} needs {nbytes} bytes; the member holds "
                                     f"{info.file_size - header_len} (limit {max_array_bytes})")
                buf = fh.read(nbytes)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise NpzError(f"array {name!r}: {exc}") from None
        if len(buf) != nbytes:
            raise NpzError(f"array {name!r}: truncated")
        out[name] = np.frombuffer(buf, dtype=dtype).reshape(shape, order="F" if fortran else "C").copy(
            order="K")  # writable, owns its memory
    return {k: v for k, v in out.items() if v is not None}
