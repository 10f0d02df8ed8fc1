"""An output folder whose state a reader can trust: complete, partial or interrupted.

A run first removes the files an earlier run recorded in the folder's ``run.json`` (and that
record), so no older result can sit beside the new ones; files it did not write are never
touched (they are named in a warning). It writes its files, then, last, ``run.json``: the status
("complete" or "partial" when some scenario failed), the failures with their reasons, and every
file of the run with its SHA-256. A folder without ``run.json`` holds an interrupted run (or
none); :func:`read_run` checks a folder's files against its record.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

RECORD = "run.json"


class RunFolderError(RuntimeError):
    """The folder's record is missing, names files that are gone, or their bytes changed."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _recorded_files(folder: Path) -> list[str]:
    try:
        record = json.loads((folder / RECORD).read_text())
        files = record.get("files", {})
    except (OSError, ValueError, AttributeError):
        return []
    return [name for name in files if isinstance(name, str) and "/" not in name and name != RECORD]


def begin_run(folder: Path) -> None:
    """Make ``folder`` ready for a new run: remove the previous run's recorded files and record."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in _recorded_files(folder):
        (folder / name).unlink(missing_ok=True)
    (folder / RECORD).unlink(missing_ok=True)
    foreign = sorted(p.name for p in folder.iterdir() if p.is_file())
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        print(f"solardeploy: {folder} holds {len(foreign)} file(s) no solardeploy run recorded ({shown}); "
              f"they are left alone and are not part of this run (see {RECORD})", file=sys.stderr)


def finish_run(folder: Path, files: Iterable[Path], failures: Mapping[str, str],
               details: Mapping[str, object]) -> Path:
    """Write the record last (atomically): status, failures, and the hash of every file of the run."""
    entries = {p.name: _sha256(p) for p in sorted(set(files))}
    record = {"status": "partial" if failures else "complete", "failures": dict(failures),
              "files": entries, **details}
    tmp = folder / f".{RECORD}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    tmp.replace(folder / RECORD)
    return folder / RECORD


def read_run(folder: Path) -> dict:
    """The record of a finished run, after checking every file it lists; RunFolderError if the
    folder holds no finished run or its files do not match."""
    try:
        record = json.loads((folder / RECORD).read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{folder}: no {RECORD}: the run there was interrupted or never ran") from None
    except ValueError as exc:
        raise RunFolderError(f"{folder / RECORD}: unreadable ({exc})") from None
    for name, digest in record.get("files", {}).items():
        path = folder / name
        if not path.is_file():
            raise RunFolderError(f"{folder}: {name} of the recorded run is missing")
        if _sha256(path) != digest:
            raise RunFolderError(f"{folder}: {name} differs from the recorded run")
    return record
