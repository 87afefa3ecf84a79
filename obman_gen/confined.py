"""Reading files of a tree someone else made (a downloaded dataset, a shared grasp folder).

A dataset names files inside itself (``meta["obj_path"]``, ``class_id``/``sample_id``) and its
folders may be links. Read naively, an absolute or ``..`` path, or a link in ``rgb/`` or
``meta/``, makes a training job read any file its user can, and a FIFO or device file there
blocks or floods the reader. Every read of such a tree goes through :class:`Confined`:

- a relative name from a data file must stay relative: no absolute path, no ``..``, no drive
  (:meth:`Confined.join`);
- no component below the root may be a symbolic link, unless the user passed
  ``follow_links`` (the ``--follow-links`` flag, ``follow_links=True``);
- only regular files are opened, with ``O_NONBLOCK`` so a FIFO never blocks the open, and the
  size is checked against the caller's budget before anything is read (:meth:`Confined.read`).

The root itself is the user's choice and may be a link. Every refusal is an
:class:`UnsafePathError` whose message names the file and says what to do.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path, PurePosixPath, PureWindowsPath

#: What a reader takes when it names no budget: far above any file of these formats.
DEFAULT_MAX_BYTES = 256 << 20
_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a folder"))


class UnsafePathError(OSError):
    """A path read from a data file leaves its root, passes through a link, or is not a regular file."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


_LINK = ("{what}; links are not followed in a dataset (pass --follow-links, or follow_links=True, to read "
         "through links)")


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


class Confined:
    """Reads below ``root`` (and below the extra ``roots``, e.g. a ShapeNet root the user passed).

    Args:
        root: the tree's root (a dataset root, a grasp folder).
        follow_links: follow symbolic links below the roots (off: a link is refused, naming it).
        roots: more trees the user configured that paths may lie in.
    """

    def __init__(self, root: str | os.PathLike, follow_links: bool = False, roots: tuple = ()):
        self.root = Path(root)
        self.roots = (self.root, *(Path(r) for r in roots if r is not None))
        self.follow_links = bool(follow_links)
        self._folders: set[str] = set()  # folders below a root found to be no link, as their paths

    def __repr__(self) -> str:
        return f"Confined({str(self.root)!r}, follow_links={self.follow_links})"

    # -- names from data files ------------------------------------------------------------
    def join(self, base: str | os.PathLike, *names: str, source: str | os.PathLike = "") -> Path:
        """``base / names...`` where each name came from a data file (``source`` names it in errors):
        refused when a name is absolute, empty, has a drive, or has a ``..`` (or NUL) component."""
        out = Path(base)
        for name in names:
            text = name.decode("latin1") if isinstance(name, bytes) else str(name)
            parts = PurePosixPath(text.replace("\\", "/")).parts
            bad = (not text or "\x00" in text or text.startswith(("/", "\\")) or PureWindowsPath(text).drive
                   or any(p in ("..", "") for p in parts))
            if bad:
                where = f"{source}: " if source else ""
                raise UnsafePathError(out / text if text and "\x00" not in text else out,
                                      f"{where}the name {text!r} leaves the folder it must lie in (an absolute path "
                                      f"or '..'); the file was made elsewhere or crafted: get the dataset again")
            out = out.joinpath(*parts)
        return out

    # -- the file system ------------------------------------------------------------------
    def _base(self, path: Path) -> Path:
        for r in self.roots:
            try:
                path.relative_to(r)
                return r
            except ValueError:
                continue
        raise UnsafePathError(path, f"lies outside {self.root}; a dataset reads only its own files")

    def check(self, path: str | os.PathLike) -> os.stat_result:
        """Refuse ``path`` unless it is a regular file below a root with no link on the way (unless
        links are followed); its ``stat``. Raises FileNotFoundError when it does not exist. Folders
        found link-free are remembered (a dataset's files are checked once per folder, not per read)."""
        name = os.fspath(path)
        if self.follow_links:
            self._base(Path(name))
            st = os.stat(name)
        elif os.path.dirname(name) in self._folders:  # the folder was walked: only the file is left
            st = os.lstat(name)
            if stat.S_ISLNK(st.st_mode):
                raise UnsafePathError(name, _LINK.format(what="is a symbolic link"))
        else:
            st = self._walk(Path(name))
        if not stat.S_ISREG(st.st_mode):
            raise UnsafePathError(name, f"is {_kind(st.st_mode)}, not a regular file; remove it from the dataset")
        return st

    def _walk(self, path: Path) -> os.stat_result:
        """``lstat`` of every component of ``path`` below its root, refusing a link; the last one's."""
        base = self._base(path)
        cur, st = base, None
        parts = path.relative_to(base).parts
        for i, part in enumerate(parts):
            cur = cur / part
            last = i == len(parts) - 1
            if not last and str(cur) in self._folders:
                continue
            st = os.lstat(cur)  # FileNotFoundError propagates: a missing file is not unsafe
            if stat.S_ISLNK(st.st_mode):
                what = "is a symbolic link" if cur == path else f"passes through the symbolic link {cur}"
                raise UnsafePathError(path, _LINK.format(what=what))
            if not last and stat.S_ISDIR(st.st_mode):
                self._folders.add(str(cur))
        return st if st is not None else os.stat(path)

    def is_file(self, path: str | os.PathLike) -> bool:
        """True for a file :meth:`read` would open; False when missing; UnsafePathError when unsafe."""
        try:
            self.check(path)
        except (FileNotFoundError, NotADirectoryError):
            return False
        return True

    def read(self, path: str | os.PathLike, max_bytes: int = DEFAULT_MAX_BYTES) -> bytes:
        """The bytes of ``path`` (see :meth:`check`), refused before reading when larger than ``max_bytes``."""
        path = os.fspath(path)
        self.check(path)
        flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) * (not self.follow_links)
        try:
            fd = os.open(path, flags)
        except FileNotFoundError:
            raise
        except OSError as exc:  # ELOOP: a link put in place since the check
            raise UnsafePathError(path, f"cannot be opened safely ({exc.strerror})") from None
        try:
            st = os.fstat(fd)  # what was opened, not what the name pointed at a moment ago
            if not stat.S_ISREG(st.st_mode):
                raise UnsafePathError(path, f"is {_kind(st.st_mode)}, not a regular file; remove it from the dataset")
            if st.st_size > max_bytes:
                raise UnsafePathError(path, f"is {st.st_size} bytes, more than the {max_bytes} this kind of file "
                                            f"may have; the file is damaged or not what its name says")
            chunks, left = [], st.st_size + 1  # one byte more tells a file that grows while read
            while left > 0:
                block = os.read(fd, min(left, 1 << 20))
                if not block:
                    break
                chunks.append(block)
                left -= len(block)
            data = b"".join(chunks)
        finally:
            os.close(fd)
        if len(data) > max_bytes:
            raise UnsafePathError(path, f"grew past {max_bytes} bytes while read")
        return data
