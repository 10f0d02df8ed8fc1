"""An output folder whose state a reader can trust: owned by one command, complete, partial or
interrupted, and never a place where a user's file is lost.

A folder belongs to the command that made it: :func:`claim` takes it and :meth:`RunFolder.start`
writes ``run.json`` first with
``"status": "running"`` and the command's name, so a second command (``simulate`` into a
``montecarlo`` folder, or the reverse) is refused with :class:`RunFolderBusyError` (the CLI's
exit 2) even while the first run is still going or after it was killed. A rerun of the same
command removes the previous run's files only where their bytes still equal the SHA-256 its
record holds; a recorded file that was edited since, and an unrecorded file with the name of an
output of this command, are moved to ``superseded/<n>/`` (said on stderr), never deleted. Other
files are left where they are (named in a warning). A record naming a path outside the folder is
refused. While a run works, it holds an exclusive ``flock`` on the folder itself (no lock file is
written): a second run on the same folder is refused while the first process lives; the kernel
drops the lock of a dead one, so a stale lock is taken over without a word.

The run writes its files, then, last, ``run.json`` again (:func:`finish_run`): the status
("complete", or "partial" when some scenario or run failed or did not finish), the failures with
their reasons, and every file of the run with its SHA-256. :func:`read_run` checks a folder's
files against its record.
"""

from __future__ import annotations

import errno
import fcntl
import fnmatch
import hashlib
import json
import os
import stat
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path, PurePosixPath

from solardeploy.modeling.name_tables import COMMAND_OUTPUTS, RUN_RECORD_FILE, RUNS_FILE, SWEEP_FILE
from solardeploy.runtime.folder_files import Folder, UnsafeFileError
from solardeploy.runtime.report.record_schemas import RUN_RECORD, RecordShapeError, parse_json

SUPERSEDED = "superseded"
RUNNING = "running"



class RunFolderError(RuntimeError):
    """The folder's record is missing, names files that are gone, or their bytes changed."""


class RunFolderBusyError(ValueError):
    """The folder cannot take this run: another command owns it, another run holds it, its record
    is damaged or unsafe, or it is not a writable folder (bad input: exit 2)."""


def safe_name(folder: Path, name: object) -> str:
    """``name`` if it is a plain file name inside ``folder`` (no separator, no ``..``, not absolute),
    else RunFolderBusyError naming the record."""
    if (not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name
            or "\0" in name or PurePosixPath(name).is_absolute()):
        raise RunFolderBusyError(f"{folder / RUN_RECORD_FILE}: lists the path {name!r}, which is not a file "
                                 "of the folder; the record is refused (move it away to reuse the folder)")
    return name


def _read_record(folder: Folder) -> dict | None:
    """The folder's run.json, validated (:data:`RUN_RECORD`), or None when there is none."""
    path = folder.path / RUN_RECORD_FILE
    try:
        data = folder.read_bytes(RUN_RECORD_FILE, "the run record")
    except FileNotFoundError:
        return None
    except UnsafeFileError:
        raise
    except OSError as exc:
        raise RunFolderBusyError(f"{path}: cannot be read ({exc}); move it away to reuse the folder") from None
    try:
        return parse_json(path, data, RUN_RECORD)
    except RecordShapeError as exc:
        raise RunFolderBusyError(f"{exc}: not a solardeploy run record; move it away (or choose another "
                                 "--out) so that nothing it may describe is lost") from None


def owner_of(folder: Folder) -> str | None:
    """The command that owns ``folder`` (from its record; a Monte Carlo folder from before records
    were kept first is known by its sweep.json), or None for a folder no run has claimed."""
    record = _read_record(folder)
    if record is not None:
        command = record.get("command")
        return command if isinstance(command, str) else "an unknown command"
    if folder.mode(SWEEP_FILE) is not None or folder.mode(RUNS_FILE) is not None:
        return "montecarlo"
    return None


def check_path_names(path: Path, option: str = "--out") -> None:
    """Refuse (RunFolderBusyError) an output path the file system cannot hold: a name longer than
    its NAME_MAX bytes (255 on Linux) or a path longer than PATH_MAX; and a link to nothing."""
    def limits(folder: str) -> tuple[int, int]:
        try:
            return os.pathconf(folder, "PC_NAME_MAX"), os.pathconf(folder, "PC_PATH_MAX")
        except (OSError, ValueError):
            return 255, 4096

    name_max, path_max = limits(".")
    for part in Path(path).parts:  # first: stat itself fails on a name too long
        if len(os.fsencode(part)) > name_max:
            raise RunFolderBusyError(f"{option} = {str(path)[:60]!r}...: the name {part[:20]!r}... has "
                                     f"{len(os.fsencode(part))} bytes; a name holds at most {name_max} here")
    existing = Path(path)
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    name_max, path_max = limits(str(existing))
    for part in Path(path).parts:
        if len(os.fsencode(part)) > name_max:
            raise RunFolderBusyError(f"{option} = {str(path)[:60]!r}...: the name {part[:20]!r}... has "
                                     f"{len(os.fsencode(part))} bytes; a name holds at most {name_max} here")
    if len(os.fsencode(os.path.abspath(path))) >= path_max:
        raise RunFolderBusyError(f"{option} = {str(path)[:60]!r}...: a path of {len(str(path))} characters; "
                                 f"a path holds fewer than {path_max} bytes here")
    if Path(path).is_symlink() and not Path(path).exists():
        raise RunFolderBusyError(f"{option} = {str(path)!r}: is a link to {os.readlink(path)!r}, which does "
                                 "not exist; give a folder or a new name (the link is left as it is)")


def check_output_folder(folder: Path, option: str = "--out") -> None:
    """Refuse (RunFolderBusyError) an output path that is a file or a folder this process cannot
    create or write, a name the file system cannot hold or a dangling link: before any work is done."""
    check_path_names(folder, option)
    if folder.exists() and not folder.is_dir():
        raise RunFolderBusyError(f"{option} = {str(folder)!r}: is an existing file, not a folder; "
                                 "choose a folder")
    parent = folder
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise RunFolderBusyError(f"{option} = {str(folder)!r}: {parent} is a file, so the folder cannot "
                                 "be made")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunFolderBusyError(f"{option} = {str(folder)!r}: {parent} is not writable; choose a "
                                 "writable folder")


def check_output_file(path: Path, option: str = "--out", written_by: str | None = None) -> None:
    """Refuse (RunFolderBusyError) an output file path that is a folder or cannot be written, or an
    existing file solardeploy did not write: one whose first line does not name ``written_by``
    (e.g. "solardeploy tune", the header of the files it writes; None: every existing file)."""
    check_path_names(path, option)
    if path.is_dir():
        raise RunFolderBusyError(f"{option} = {str(path)!r}: is a folder; give a file name (e.g. "
                                 f"{str(path / 'tuned.toml')!r})")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise RunFolderBusyError(f"{option} = {str(path)!r}: the folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise RunFolderBusyError(f"{option} = {str(path)!r}: cannot be written here; choose a writable place")
    if path.is_file() and not path.is_symlink() and not _written_by(path, written_by):
        raise RunFolderBusyError(f"{option} = {str(path)!r}: exists, and solardeploy did not write it; it is "
                                 "not replaced: give another name, or remove it yourself")


def _written_by(path: Path, marker: str | None) -> bool:
    """Whether the file's first line (a TOML comment) names ``marker``."""
    if marker is None:
        return False
    try:
        with path.open("rb") as fh:
            first = fh.readline(400)
    except OSError:
        return False
    return first.startswith(b"# ") and marker.encode() in first


class RunFolder:
    """A claimed output folder: the lock is held until :meth:`release` (or process exit); every
    file of the run is written and read through :attr:`files` (the folder's open handle)."""

    def __init__(self, folder: Path, command: str, files: Folder, created: bool = False) -> None:
        self.folder, self.command, self.files = folder, command, files
        self.created = created  #: the claim made the folder
        self.started = False  #: :meth:`start` has run (the folder holds this run's record)
        self.superseded: list[str] = []

    def release(self) -> None:
        """Drop the lock; a folder the claim made and no run started in (a refused scheduler,
        say) is removed again while it is empty, so that a refused run leaves nothing behind."""
        if self.files.fd >= 0 and self.created and not self.started and not self.files.names():
            try:
                self.folder.rmdir()
            except OSError:
                pass
        self.files.close()  # closing the descriptor drops the flock

    def check_names(self, keep: Sequence[str] = ()) -> None:
        """UnsafeFileError naming the first entry named like an output of this command (or like
        ``keep``, the record, ``superseded``) that is not a regular file (a real folder for
        ``superseded``): nothing is followed, replaced or moved through it."""
        patterns = COMMAND_OUTPUTS.get(self.command, ())
        for name in self.files.names():
            mode = self.files.mode(name)
            if mode is None:
                continue
            if name == SUPERSEDED:
                if not stat.S_ISDIR(mode):
                    self.files.subfolder(SUPERSEDED, create=False)  # names what it is
            elif (name in keep or _matches(name, patterns)) and not stat.S_ISREG(mode):
                self.files.require_regular_or_absent(name)

    def start(self, keep: Sequence[str] = ()) -> None:
        """Clear the way for the run and write the "running" record: the previous run's files go
        where their bytes are unchanged, to ``superseded/`` where edited, as do unrecorded files
        named like this command's outputs; ``keep``: recorded files the run continues (a resumed
        sweep's records), which stay whatever their state."""
        files, folder = self.files, self.folder
        self.check_names(keep)
        record = _read_record(files) or {}
        recorded = {safe_name(folder, name): digest for name, digest in record.get("files", {}).items()}
        patterns = COMMAND_OUTPUTS.get(self.command, ())
        foreign = sorted(n for n in recorded if n not in keep and not _matches(n, patterns))
        if foreign:  # a planted record: nothing it names outside this command's outputs is removed
            shown = ", ".join(repr(n) for n in foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise RunFolderBusyError(f"{folder / RUN_RECORD_FILE}: records {shown}, which {self.command} never "
                                     "writes; the record is not a run of solardeploy's and is refused (nothing "
                                     "was moved or removed; move it away to reuse the folder)")
        self.started = True
        unchanged, edited = [], []
        for name, digest in sorted(recorded.items()):
            if name in keep or name == RUN_RECORD_FILE or not files.is_file(name):
                continue
            (unchanged if files.sha256(name) == digest else edited).append(name)
        for name in unchanged:
            files.unlink(name)
        present = [n for n in files.names() if files.is_file(n) and not n.startswith(".")]
        colliding = [n for n in present if n not in recorded and n not in keep and n != RUN_RECORD_FILE
                     and _matches(n, patterns)]
        moved = edited + colliding
        if moved:
            target = _supersede(files, moved)
            self.superseded = moved
            print(f"solardeploy: {folder}: {len(moved)} file(s) were edited since the earlier run recorded "
                  f"them, or were not written by it ({', '.join(moved[:5])}"
                  f"{', ...' if len(moved) > 5 else ''}); "
                  f"moved to {target}/ rather than replaced", file=sys.stderr)
        others = [n for n in present if n not in moved and n not in unchanged and n not in keep
                  and n != RUN_RECORD_FILE and n not in recorded]
        if others:
            shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
            print(f"solardeploy: {folder} holds {len(others)} file(s) no solardeploy run recorded ({shown}); "
                  f"they are left alone and are not part of this run (see {RUN_RECORD_FILE})", file=sys.stderr)
        write_record(files, {"command": self.command, "status": RUNNING, "pid": os.getpid(),
                             "files": {n: recorded[n] for n in keep if n in recorded}})


def _take_lock(folder: Folder) -> None:
    """An exclusive flock on the folder's own descriptor; RunFolderBusyError while another process
    holds it (the pid it recorded in run.json is named)."""
    try:
        fcntl.flock(folder.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise
        try:
            pid = json.loads(folder.read_bytes(RUN_RECORD_FILE)).get("pid")
        except (OSError, ValueError, AttributeError):
            pid = None
        holder = f"pid {pid}" if isinstance(pid, int) else "another process"
        raise RunFolderBusyError(f"--out = {str(folder.path)!r}: another solardeploy run ({holder}) is working "
                                 "in this folder; wait for it to finish or choose another folder") from None


def _matches(name: str, patterns: Sequence[str]) -> bool:
    return name == RUN_RECORD_FILE or any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _supersede(folder: Folder, names: Sequence[str]) -> Path:
    """Move ``names`` into a new ``superseded/<n>/`` folder (real folders of this one, never a
    link); return it."""
    with folder.subfolder(SUPERSEDED) as base:
        n = 1
        while base.mode(str(n)) is not None:
            n += 1
        with base.subfolder(str(n)) as target:
            for name in names:
                folder.move_into(name, target)
            return target.path


def write_record(folder: Folder, record: Mapping[str, object]) -> Path:
    """``run.json`` written atomically (a new temporary, then rename), strict JSON."""
    text = json.dumps(record, indent=1, sort_keys=True, allow_nan=False) + "\n"
    return folder.write_text(RUN_RECORD_FILE, text)


def claim(folder: Path, command: str) -> RunFolder:
    """Take ``folder`` for a run of ``command``: refuse a folder that is not one, that another
    command owns or another run holds (RunFolderBusyError), or that holds a link, FIFO or folder
    where an output of the command belongs (UnsafeFileError); nothing is written but the lock."""
    check_output_folder(folder)
    created = not os.path.lexists(folder)
    files = Folder.open(folder, create=True)
    try:
        owner = owner_of(files)
        if owner is not None and owner != command:
            raise RunFolderBusyError(f"--out = {str(folder)!r}: holds the output of `solardeploy {owner}` "
                                     f"(see {RUN_RECORD_FILE}); `solardeploy {command}` does not write there, "
                                     "so nothing of it is lost: choose another folder")
        _take_lock(files)
        run = RunFolder(folder, command, files, created)
        owner = owner_of(files)  # again under the lock: a run that started meanwhile
        if owner is not None and owner != command:
            raise RunFolderBusyError(f"--out = {str(folder)!r}: holds the output of `solardeploy {owner}`; "
                                     "choose another folder")
        run.check_names()
    except BaseException:
        files.close()
        raise
    return run


def finish_run(run: RunFolder, files: Iterable[Path], failures: Mapping[str, str],
               details: Mapping[str, object], status: str | None = None) -> Path:
    """Write the record last (atomically): status, failures, and the hash of every file of the
    run; then release the folder. ``status`` defaults to "partial" with failures, else "complete"."""
    try:
        entries = {safe_name(run.folder, p.name): run.files.sha256(p.name) for p in sorted(set(files))}
        record = {**details, "command": run.command,
                  "status": status or ("partial" if failures else "complete"),
                  "failures": dict(failures), "files": entries}
        if run.superseded:
            record["superseded"] = list(run.superseded)
        return write_record(run.files, record)
    finally:
        run.release()


def add_to_record(folder: Path, files: Iterable[Path]) -> Path:
    """Add files made from a finished run (its report) to its record, with their SHA-256."""
    with Folder.open(folder) as handle:
        record = _read_record(handle)
        if record is None or record.get("status") == RUNNING:
            raise RunFolderError(f"{folder}: holds no finished run to add files to")
        record["files"] = {**record["files"],
                           **{safe_name(folder, p.name): handle.sha256(p.name) for p in files}}
        return write_record(handle, record)


class RecordedRun:
    """A finished run's folder, open: its record, and its files read only as recorded (listed in
    run.json, a regular file of the folder, bytes matching the recorded SHA-256)."""

    def __init__(self, folder: Folder, record: dict) -> None:
        self.files, self.record = folder, record

    @property
    def folder(self) -> Path:
        return self.files.path

    def read(self, name: str) -> bytes:
        """The bytes of the recorded file ``name``; RunFolderError when it is not recorded, not a
        regular file of the folder or differs from the record."""
        if name not in self.record["files"]:
            raise RunFolderError(f"{self.folder}: {name} is not a file of the recorded run (run.json does not "
                                 "list it); it is not read")
        data = self._checked(name, lambda: self.files.read_bytes(name), lambda d: hashlib.sha256(d).hexdigest())
        return data

    def verify(self, name: str) -> None:
        """RunFolderError unless the recorded file ``name`` is a regular file matching its hash."""
        self._checked(name, lambda: self.files.sha256(name), lambda digest: digest)

    def _checked(self, name: str, read, digest_of):
        """``read()``, its value's digest compared with the record's; a missing, unsafe or changed
        file is RunFolderError."""
        try:
            value = read()
        except FileNotFoundError:
            raise RunFolderError(f"{self.folder}: {name} of the recorded run is missing") from None
        except UnsafeFileError as exc:
            raise RunFolderError(str(exc)) from None
        if digest_of(value) != self.record["files"][name]:
            raise RunFolderError(f"{self.folder}: {name} differs from the recorded run")
        return value

    def close(self) -> None:
        self.files.close()

    def __enter__(self) -> RecordedRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_run(folder: Path) -> RecordedRun:
    """The finished run in ``folder``, every recorded file checked against its hash;
    RunFolderError if the folder holds no finished run or its files do not match."""
    try:
        handle = Folder.open(folder)
    except (FileNotFoundError, UnsafeFileError) as exc:
        raise RunFolderError(f"{folder}: not a folder ({exc})") from None
    try:
        try:
            record = _read_record(handle)
        except (RunFolderBusyError, UnsafeFileError) as exc:
            raise RunFolderError(str(exc)) from None
        if record is None:
            raise RunFolderError(f"{folder}: no {RUN_RECORD_FILE}: no run finished there")
        if record.get("status") == RUNNING:
            raise RunFolderError(f"{folder}: the run there was interrupted or is still running "
                                 f"({RUN_RECORD_FILE} says {RUNNING!r})")
        run = RecordedRun(handle, record)
        for name in record.get("files", {}):
            try:
                safe_name(folder, name)
            except RunFolderBusyError as exc:
                raise RunFolderError(str(exc)) from None
            run.verify(name)
    except BaseException:
        handle.close()
        raise
    return run


def read_run(folder: Path) -> dict:
    """The record of a finished run, after checking every file it lists; RunFolderError if the
    folder holds no finished run or its files do not match."""
    with open_run(folder) as run:
        return run.record
