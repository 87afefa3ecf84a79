"""Reading a dataset with its shard records' checksums (``SampleReader(..., checksums=True)``).

A completed shard's record (``shards/shard_NNNN.json``) holds the sha256 of every file of its
samples. A flipped bit in a JPEG's entropy-coded data still decodes; compared with the record, it
makes that sample raise :class:`ObManSampleError` instead of handing on a wrong image. Samples of a
shard with no record (still rendering) or an unreadable one (named in a warning; ``verify`` names
it too) are read unchecked. Records are parsed once for their ranges and then on demand, a few at
a time, so memory does not grow with the dataset.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from collections import OrderedDict
from pathlib import Path

from obman_gen.checksums import seal_problem
from obman_gen.confined import DEFAULT_MAX_BYTES, Confined
from obman_gen.dataset.decode import MAX_BYTES

log = logging.getLogger(__name__)
_RECORD = re.compile(r"^shard_\d+\.json$")
_SAMPLE_FILE = re.compile(r"^(\d{8})\.[a-z]+$")


class ChangedFileError(OSError):
    """A file's bytes differ from the checksum its shard record holds."""

    def __init__(self, path: Path, problem: str):
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


class RecordedFiles(Confined):
    """A :class:`Confined` view of a dataset whose reads of split ``split``'s sample files are
    compared with the shard records' sha256 (raising ChangedFileError)."""

    def __init__(self, root: str | os.PathLike, split: str, follow_links: bool = False, roots: tuple = (),
                 cache: int = 4):
        super().__init__(root, follow_links, roots)
        self.split, self.split_dir = split, self.root / split
        self._cache: OrderedDict[Path, dict] = OrderedDict()
        self._size = cache
        self.ranges: list[tuple[int, int, Path]] = []  # (start, stop, record) of this split's records
        shards = self.root / "shards"
        for p in sorted(shards.iterdir()) if shards.is_dir() else []:
            if not _RECORD.match(p.name):
                continue
            rec = self._load(p)
            if rec is not None and rec.get("split") == split:
                self.ranges.append((int(rec["start"]), int(rec["stop"]), p))

    def _load(self, path: Path) -> dict | None:
        try:
            rec = json.loads(Confined.read(self, path, MAX_BYTES["json"]))
            int(rec["start"]), int(rec["stop"]), str(rec["split"])
            if seal_problem(rec):
                raise ValueError(seal_problem(rec))
            if not isinstance(rec.get("meta_sha256"), dict):
                raise ValueError("no meta_sha256")
            return rec
        except (OSError, ValueError, KeyError, TypeError, RecursionError) as exc:
            log.warning("%s: unreadable shard record (%s); its samples are read without checksums", path, exc)
            return None

    def record_of(self, index: int) -> Path | None:
        """The record of the shard holding sample ``index`` (None: no completed shard holds it)."""
        return next((p for a, b, p in self.ranges if a <= index < b), None)

    def expected(self, index: int, key: str) -> str | None:
        """The recorded sha256 of sample ``index``'s file ``key`` ('meta', 'rgb', ...), None if unrecorded."""
        rec_path = self.record_of(index)
        if rec_path is None:
            return None
        rec = self._cache.get(rec_path)
        if rec is None:
            rec = self._load(rec_path) or {}
            self._cache[rec_path] = rec
            while len(self._cache) > self._size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(rec_path)
        if key == "meta":
            sha = (rec.get("meta_sha256") or {}).get(str(index))
        else:
            sha = ((rec.get("file_sha256") or {}).get(str(index)) or {}).get(key)
        return sha if isinstance(sha, str) else None

    def read(self, path: str | os.PathLike, max_bytes: int = DEFAULT_MAX_BYTES) -> bytes:
        data = super().read(path, max_bytes)
        path = Path(path)
        m = _SAMPLE_FILE.match(path.name)
        if m and path.parent.parent == self.split_dir:
            want = self.expected(int(m.group(1)), path.parent.name)
            if want is not None and hashlib.sha256(data).hexdigest() != want:
                rec = self.record_of(int(m.group(1)))
                raise ChangedFileError(path, f"changed since its shard completed (its sha256 is not the one "
                                             f"{rec.relative_to(self.root)} records): the file is damaged; render "
                                             f"the shard again or get the dataset again")
        return data

