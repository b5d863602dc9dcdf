"""Files written whole: every file phaserkit writes goes to a temporary name beside its target and
is renamed over it once complete, so that an interrupted or failed write leaves the earlier file
(or none), never a part of one.

* :class:`replacing`: one file, ``with replacing(path) as fh: fh.write(...)``; :func:`write_text`
  in one call.
* :class:`Batch`: the files and folders of one command, each written to its own temporary name,
  put in place together by :meth:`Batch.commit` in one step that Ctrl-C does not cut.
* :class:`deferred_interrupts`: a block that Ctrl-C does not cut (SIGINT arriving meanwhile is
  delivered when the block ends, to the handler it was meant for).
* :func:`discard_pending`: remove every temporary of this process not yet put in place (the
  command line's last step on an interrupt or an error).

A folder (a report) is built under a temporary folder beside its target. At commit, a target that
does not exist is that folder renamed. An existing target holding only what a report writes (HTML
and PNG files) is swapped whole: renamed aside, the new folder renamed into place, then the earlier
one deleted. An existing target holding anything else, or holding another output of the same
batch, or holding the current folder, is kept: the report's files are moved into it (replacing
those of the same names) and nothing else in it is touched.

Temporaries are named ``.<target name>.<random>.tmp`` (``.old`` for an earlier folder swapped
aside); the renames never cross a file system because they stay in the target's folder. Crash
safety (power loss) is not promised between the two renames of a folder swap; each file is synced
to disk before its rename.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import stat
import threading
from pathlib import Path
from typing import IO, Any, Optional, Union

__all__ = ["Batch", "deferred_interrupts", "discard_pending", "replacing", "write_text"]

PathLike = Union[str, "os.PathLike[str]"]

# The files a report folder holds; an existing folder holding anything else is not swapped away.
REPORT_SUFFIXES = (".html", ".png")

# Temporaries of this process not yet in place or removed: path -> whether it is a folder. A path
# is entered in the same uncut step that creates it, so that discard_pending finds every one.
_PENDING: dict[str, bool] = {}


class deferred_interrupts:
    """A block that Ctrl-C does not cut: a SIGINT arriving inside it is held and delivered when
    the block ends (to the handler that was in place, as if it had just arrived).

    Only the main thread receives SIGINT's Python handler; elsewhere this does nothing. A handler
    not set from Python (:func:`signal.getsignal` gives None) is left alone.
    """

    def __init__(self) -> None:
        self._previous: Any = None
        self._caught = False

    def _record(self, signum: int, frame: Any) -> None:
        self._caught = True

    def __enter__(self) -> "deferred_interrupts":
        self._caught = False
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if previous is not None:
                signal.signal(signal.SIGINT, self._record)
                self._previous = previous
        return self

    def __exit__(self, *exc: Any) -> None:
        previous, self._previous = self._previous, None
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
            if self._caught:
                signal.raise_signal(signal.SIGINT)


def _target(path: Any) -> Path:
    """The path a write replaces: a symbolic link is followed (the file it points to is replaced
    and the link stays, as ``open(path, "w")`` does)."""
    p = Path(os.fspath(path))
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def _beside(target: Path, suffix: str) -> Path:
    # the name is cut so that the temporary's stays within the 255 bytes of a file name
    return target.with_name(f".{target.name[:150]}.{secrets.token_hex(4)}{suffix}")


def _exclusive(path: str, flags: int) -> int:
    return os.open(path, flags | os.O_EXCL, 0o666)


def _remove(path: str, folder: bool) -> None:
    try:
        if folder:
            shutil.rmtree(path)
        else:
            os.unlink(path)
    except FileNotFoundError:
        pass
    except OSError:
        return  # left registered: discard_pending tries again
    _PENDING.pop(path, None)


def discard_pending() -> None:
    """Remove every temporary file and folder of this process not yet put in place."""
    with deferred_interrupts():
        for path, folder in list(_PENDING.items()):
            _remove(path, folder)


class replacing:
    """Write one file whole: ``with replacing(path, "w", encoding="utf-8") as fh: ...``.

    The file object writes a temporary file beside `path`; when the block ends without an
    exception it is synced and renamed over `path` (keeping the mode of a file it replaces).
    On an exception, Ctrl-C included, the temporary is removed and `path` is untouched. With
    `batch`, the complete temporary waits for :meth:`Batch.commit` instead of being renamed.
    """

    def __init__(self, path: PathLike, mode: str = "w", *, encoding: Optional[str] = None,
                 newline: Optional[str] = None, batch: Optional["Batch"] = None) -> None:
        if mode not in ("w", "wb"):
            raise ValueError(f"mode: must be 'w' or 'wb', got {mode!r}")
        self._path, self._mode, self._batch = path, mode, batch
        self._encoding = encoding if mode == "w" else None
        self._newline = newline if mode == "w" else None
        self._tmp: Optional[str] = None
        self._fh: Any = None

    def __enter__(self) -> IO[Any]:
        target = _target(self._path)
        tmp = str(_beside(target, ".tmp"))
        self._target, self._tmp = target, tmp
        with deferred_interrupts():
            # created exclusively (never someone else's file), 0o666 less the umask as open() makes
            # a new file; the file object's name is the temporary's path
            self._fh = open(tmp, self._mode, encoding=self._encoding, newline=self._newline, opener=_exclusive)
            _PENDING[tmp] = False
        return self._fh

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        assert self._tmp is not None
        tmp, placed = self._tmp, False
        try:
            if exc_type is None:
                self._fh.flush()
                os.fsync(self._fh.fileno())
            self._fh.close()
            if exc_type is None:
                try:
                    os.chmod(tmp, stat.S_IMODE(os.stat(self._target).st_mode))
                except FileNotFoundError:
                    pass
                if self._batch is not None:
                    self._batch._files.append((tmp, str(self._target)))
                    placed = True
                else:
                    with deferred_interrupts():
                        os.replace(tmp, self._target)
                        _PENDING.pop(tmp, None)
                        placed = True
        finally:
            if not placed:
                with deferred_interrupts():
                    try:
                        self._fh.close()
                    except OSError:
                        pass
                    _remove(tmp, False)


def write_text(path: PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write `text` to `path` whole (see :class:`replacing`); returns `path`."""
    with replacing(path, "w", encoding=encoding) as fh:
        fh.write(text)
    return Path(path)


def _inside(path: str, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def _swappable(target: Path, others: list) -> bool:
    """Whether the existing folder `target` may be replaced whole: it holds report files only,
    no other output of the batch and not the current folder."""
    try:
        cwd = os.getcwd()
    except OSError:  # the current folder was deleted: it cannot be inside target
        cwd = None
    if (cwd is not None and _inside(cwd, target)) or any(_inside(o, target) for o in others):
        return False
    with os.scandir(target) as it:
        return all(e.is_file(follow_symlinks=False) and e.name.lower().endswith(REPORT_SUFFIXES) for e in it)


class Batch:
    """The outputs of one command, put in place together.

    ``with Batch() as out:`` then :meth:`open` / :meth:`write_text` for files and :meth:`folder`
    for folders; when the block ends without an exception every output is renamed into place in
    one step Ctrl-C does not cut (:meth:`commit`); on an exception every temporary is removed and
    the targets are as they were (:meth:`discard`). Folders are placed as the module says.
    """

    def __init__(self) -> None:
        self._files: list[tuple[str, str]] = []  # (temporary, target), complete
        self._folders: list[tuple[str, Path]] = []
        self._made: list[Path] = []  # parent folders made for a folder target, deepest last

    def open(self, path: PathLike, mode: str = "w", *, encoding: Optional[str] = "utf-8",
             newline: Optional[str] = None) -> replacing:
        """A file object (context manager) writing `path`, put in place at commit."""
        return replacing(path, mode, encoding=encoding, newline=newline, batch=self)

    def write_text(self, path: PathLike, text: str, *, encoding: str = "utf-8") -> None:
        """`text` as the content of `path`, put in place at commit."""
        with self.open(path, "w", encoding=encoding) as fh:
            fh.write(text)

    def folder(self, path: PathLike) -> Path:
        """An empty temporary folder beside `path` (its parents made if missing) that takes the
        place of `path` at commit."""
        target = _target(path)
        missing = [p for p in [target.parent, *target.parent.parents] if not p.exists()]
        for p in reversed(missing):
            with deferred_interrupts():
                p.mkdir()
                self._made.append(p)
        tmp = str(_beside(target, ".tmp"))
        with deferred_interrupts():
            os.mkdir(tmp)
            _PENDING[tmp] = True
            self._folders.append((tmp, target))
        return Path(tmp)

    def commit(self) -> None:
        """Put every output in place (folders first, then files), then delete the earlier
        folders swapped aside."""
        earlier: list[str] = []
        try:
            with deferred_interrupts():
                files = [target for _, target in self._files]
                for tmp, folder in self._folders:
                    old = self._place_folder(tmp, folder, files)
                    if old is not None:
                        earlier.append(old)
                self._folders.clear()
                for tmp, target in self._files:
                    os.replace(tmp, target)
                    _PENDING.pop(tmp, None)
                self._files.clear()
                self._made.clear()
        finally:
            for old in earlier:
                _remove(old, True)

    @staticmethod
    def _place_folder(tmp: str, target: Path, files: list) -> Optional[str]:
        if not os.path.lexists(target):
            os.rename(tmp, target)
            _PENDING.pop(tmp, None)
            return None
        if not target.is_dir():
            raise NotADirectoryError(f"{target}: is a file, not a folder")
        if _swappable(target, files):
            old = str(_beside(target, ".old"))
            _PENDING[old] = True
            os.rename(target, old)
            try:
                os.rename(tmp, target)
            except BaseException:
                os.rename(old, target)
                _PENDING.pop(old, None)
                raise
            _PENDING.pop(tmp, None)
            return old
        with os.scandir(tmp) as it:
            names = [e.name for e in it]
        for name in names:
            os.replace(os.path.join(tmp, name), target / name)
        os.rmdir(tmp)
        _PENDING.pop(tmp, None)
        return None

    def discard(self) -> None:
        """Remove every temporary of the batch (and the parent folders it made, when empty)."""
        with deferred_interrupts():
            for tmp, _ in self._files:
                _remove(tmp, False)
            for tmp, _ in self._folders:
                _remove(tmp, True)
            self._files.clear()
            self._folders.clear()
            for p in reversed(self._made):
                try:
                    p.rmdir()
                except OSError:
                    break
            self._made.clear()

    def __enter__(self) -> "Batch":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.discard()
                raise
        else:
            self.discard()
