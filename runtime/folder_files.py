"""Files inside an output folder, reached only through the folder's open directory handle.

An output folder is often shared, so a name inside it may have been planted: a symbolic link
to a file elsewhere, a FIFO that blocks a writer forever, a directory. :class:`Folder` opens
the folder once and does every create, read, rename and removal relative to that descriptor
(``dir_fd``), never following a link:

- a write goes to a new temporary (``O_CREAT | O_EXCL | O_NOFOLLOW``, a random name) renamed
  over the output; the output's name must be absent or a regular file, else
  :class:`UnsafeFileError` (bad input, exit 2) names it and what it is;
- a read opens ``O_NOFOLLOW | O_NONBLOCK`` and checks the opened file is regular (a FIFO does
  not block, a link is refused);
- a subfolder (``superseded/``) must be a real directory of the folder (opened ``O_NOFOLLOW``);
- an error of the device (a full disk, a file-size limit) during a write is
  :class:`FileWriteError`: one line naming the file and the errno; the temporary is removed.
"""

from __future__ import annotations

import errno
import hashlib
import os
import secrets
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


class UnsafeFileError(ValueError):
    """A name of the folder is not a regular file (a link, FIFO, socket, device or directory)
    where one belongs, or a subfolder is not a real directory: refused (exit 2)."""


class FileWriteError(RuntimeError):
    """The device refused a write (full, over a size limit, read-only): the file and the errno."""


def kind_of(mode: int) -> str:
    """What a ``st_mode`` is, in words."""
    for test, word in ((stat.S_ISREG, "a regular file"), (stat.S_ISLNK, "a symbolic link"),
                       (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return word
    return "not a regular file"


def write_failure(path: Path, exc: OSError) -> FileWriteError:
    """The one-line message of a refused write."""
    name = errno.errorcode.get(exc.errno or 0, "error")
    return FileWriteError(f"{path}: cannot be written ({name}: {exc.strerror or exc}); the run is not "
                          "complete (its run.json says so)")


class Folder:
    """An open directory: every file operation relative to its descriptor, links never followed.

    ``path`` is only for messages and for the paths returned to callers."""

    def __init__(self, path: Path, fd: int) -> None:
        self.path, self.fd = Path(path), fd

    @classmethod
    def open(cls, path: Path, create: bool = False) -> Folder:
        """The folder ``path`` (made, with its parents, when ``create``); UnsafeFileError when it is
        not a directory."""
        path = Path(path)
        if create:
            path.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_RDONLY | _DIRECTORY | _CLOEXEC)
        except NotADirectoryError:
            raise UnsafeFileError(f"{path}: is not a folder") from None
        return cls(path, fd)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> Folder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what is there ------------------------------------------------------------------------
    def names(self) -> list[str]:
        """The entries of the folder, sorted."""
        return sorted(os.listdir(self.fd))

    def mode(self, name: str) -> int | None:
        """``st_mode`` of ``name`` itself (a link is not followed), None when absent."""
        try:
            return os.stat(name, dir_fd=self.fd, follow_symlinks=False).st_mode
        except FileNotFoundError:
            return None

    def is_file(self, name: str) -> bool:
        """``name`` is a regular file (not a link to one)."""
        mode = self.mode(name)
        return mode is not None and stat.S_ISREG(mode)

    def require_regular_or_absent(self, name: str, role: str = "an output file") -> None:
        """UnsafeFileError when ``name`` is there and is not a regular file."""
        mode = self.mode(name)
        if mode is not None and not stat.S_ISREG(mode):
            raise UnsafeFileError(
                f"{self.path / name}: is {kind_of(mode)}, where {role} of solardeploy belongs; it is not "
                "followed or replaced: remove it, or choose another folder")

    # -- writing ------------------------------------------------------------------------------
    def _temporary(self, name: str) -> tuple[str, int]:
        for _ in range(100):
            tmp = f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644,
                             dir_fd=self.fd)
            except FileExistsError:
                continue
            return tmp, fd
        raise FileWriteError(f"{self.path}: no free temporary name for {name}")

    def write(self, name: str, fill: Callable[[BinaryIO], object]) -> Path:
        """Write ``name`` atomically: ``fill`` writes the bytes into a new temporary, which then
        replaces ``name`` (absent or a regular file, else UnsafeFileError). Returns the path."""
        self.require_regular_or_absent(name)
        tmp, fd = self._temporary(name)
        try:
            with os.fdopen(fd, "wb") as fh:
                fill(fh)
                fh.flush()
            self.require_regular_or_absent(name)  # again: planted while the bytes were written
            os.rename(tmp, name, src_dir_fd=self.fd, dst_dir_fd=self.fd)
        except BaseException as exc:
            try:
                os.unlink(tmp, dir_fd=self.fd)
            except OSError:
                pass
            if isinstance(exc, OSError) and not isinstance(exc, (FileNotFoundError, PermissionError)):
                raise write_failure(self.path / name, exc) from None
            raise
        return self.path / name

    def write_bytes(self, name: str, data: bytes) -> Path:
        return self.write(name, lambda fh: fh.write(data))

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode("utf-8"))

    @contextmanager
    def appending(self, name: str) -> Iterator[BinaryIO]:
        """``name`` opened to append (made when absent), a regular file or UnsafeFileError; a
        refused write is FileWriteError."""
        self.require_regular_or_absent(name)
        try:
            fd = os.open(name, os.O_WRONLY | os.O_APPEND | os.O_CREAT | _NOFOLLOW | _NONBLOCK | _CLOEXEC,
                         0o644, dir_fd=self.fd)
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.ENXIO, errno.EISDIR):
                self.require_regular_or_absent(name)
            raise
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            self.require_regular_or_absent(name)
        os.set_blocking(fd, True)
        try:
            with os.fdopen(fd, "ab") as fh:
                yield fh
        except OSError as exc:
            if isinstance(exc, (FileNotFoundError, PermissionError)):
                raise
            raise write_failure(self.path / name, exc) from None

    def unlink(self, name: str) -> None:
        """Remove the regular file ``name`` (a link or anything else is refused)."""
        self.require_regular_or_absent(name)
        os.unlink(name, dir_fd=self.fd)

    # -- reading ------------------------------------------------------------------------------
    @contextmanager
    def reading(self, name: str, role: str = "a file") -> Iterator[BinaryIO]:
        """``name`` opened to read: a regular file of the folder, or UnsafeFileError (a link, a
        FIFO, a directory are refused; a FIFO does not block); FileNotFoundError when absent."""
        try:
            fd = os.open(name, os.O_RDONLY | _NOFOLLOW | _NONBLOCK | _CLOEXEC, dir_fd=self.fd)
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.ENXIO, errno.EISDIR):
                self.require_regular_or_absent(name, role)
            raise
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            self.require_regular_or_absent(name, role)
            raise UnsafeFileError(f"{self.path / name}: is not a regular file")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as fh:
            yield fh

    def read_bytes(self, name: str, role: str = "a file") -> bytes:
        with self.reading(name, role) as fh:
            return fh.read()

    def sha256(self, name: str) -> str:
        h = hashlib.sha256()
        with self.reading(name) as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()

    # -- subfolders ---------------------------------------------------------------------------
    def subfolder(self, name: str, create: bool = True) -> Folder:
        """The real directory ``name`` of this folder (made when absent and ``create``); a link or
        a file of that name is UnsafeFileError."""
        if create:
            try:
                os.mkdir(name, 0o755, dir_fd=self.fd)
            except FileExistsError:
                pass
        try:
            fd = os.open(name, os.O_RDONLY | _DIRECTORY | _NOFOLLOW | _CLOEXEC, dir_fd=self.fd)
        except OSError as exc:
            if exc.errno not in (errno.ELOOP, errno.ENOTDIR):
                raise
            mode = self.mode(name)
            raise UnsafeFileError(
                f"{self.path / name}: is {kind_of(mode or 0)}, not a folder of {self.path}; solardeploy moves "
                "nothing through it: remove it, or choose another folder") from None
        return Folder(self.path / name, fd)

    def move_into(self, name: str, target: Folder) -> None:
        """Move the regular file ``name`` into ``target`` (a subfolder), keeping its name."""
        self.require_regular_or_absent(name)
        os.rename(name, name, src_dir_fd=self.fd, dst_dir_fd=target.fd)
