"""The loader's exception types."""
from __future__ import annotations

import os

from obman_gen.errors import UserError


class ObManSampleError(RuntimeError):
    """A sample's file is missing, unreadable or inconsistent.

    The message always names the sample index and the file. ``index`` and ``path``
    are also attributes. The message is the first positional argument because a
    DataLoader worker re-raises exceptions in the main process as ``type(exc)(message)``.
    """

    def __init__(self, message: str, index: int | None = None, path: str | os.PathLike | None = None):
        super().__init__(message)
        self.index = index
        self.path = None if path is None else str(path)

    @classmethod
    def at(cls, index: int, path: str | os.PathLike, problem: str) -> "ObManSampleError":
        return cls(f"sample {index:08d}: {path}: {problem}", index=index, path=path)


class DatasetNotFoundError(UserError, FileNotFoundError):
    """The dataset root or split folder is not there (a user's path, reported as one line)."""
