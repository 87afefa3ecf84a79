"""The atomic-write helper: the mode a plain open() gives (0666 less the umask), data on disk
before the rename."""
from __future__ import annotations

import os
import stat

import pytest

from obman_gen import atomic


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_mode_honours_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        atomic.write_bytes(tmp_path / "a.bin", b"x")
        atomic.write_json(tmp_path / "b.json", {"k": 1})
        with atomic.atomic_path(tmp_path / "c.png") as tmp:
            tmp.write_bytes(b"png")
        with open(tmp_path / "plain", "wb"):
            pass
    finally:
        os.umask(old)
    want = 0o666 & ~mask
    assert stat.S_IMODE((tmp_path / "plain").stat().st_mode) == want
    for name in ("a.bin", "b.json", "c.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == want, name  # was 0600 whatever the umask


def test_data_is_fsynced_before_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}"))),
                                                 real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append(("replace", str(a))), real_replace(a, b))[1])
    atomic.write_pickle(tmp_path / "m.pkl", {"a": 1})
    kinds = [k for k, _ in events]
    assert "replace" in kinds and "fsync" in kinds[: kinds.index("replace")]
    tmp_name = events[kinds.index("replace")][1]
    assert ("fsync", tmp_name) in events[: kinds.index("replace")]


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(tmp_path / "x.json") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []
