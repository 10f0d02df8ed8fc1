"""Where solardeploy caches derived models, generated trees and compiled libraries, and the
digest of the package's own source that keys them (light: no SymPy, no CasADi)."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from collections.abc import Sequence
from functools import cache
from pathlib import Path

#: the installed package ``solardeploy`` (this file is solardeploy/modeling/cache.py)
PACKAGE_ROOT = Path(__file__).resolve().parents[1]


def cache_dir() -> Path:
    """$SOLARDEPLOY_CACHE or ~/.cache/solardeploy."""
    env = os.environ.get("SOLARDEPLOY_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "solardeploy"


class CacheFolderError(ValueError):
    """The cache folder cannot be used: it is a file, or it must be written and is not writable."""


def writable_cache_dir(purpose: str) -> Path:
    """:func:`cache_dir`, made if needed, after checking that it can be written; CacheFolderError
    naming the folder, the purpose and the fix otherwise. Stale temporaries of dead processes in
    it are removed first (once per process)."""
    folder = cache_dir()
    fix = "point SOLARDEPLOY_CACHE at a writable folder"
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise CacheFolderError(f"the cache folder {folder} cannot be used: {probe} is a file, not a folder "
                               f"({purpose}); {fix}")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise CacheFolderError(f"the cache folder {folder} is not writable, and {purpose}; {fix}")
    folder.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(folder)
    return folder


_TEMPORARY = re.compile(r"\.(?P<pid>[0-9]+)(\.tmp|\.[A-Za-z0-9_]{8})$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@cache
def remove_stale_temporaries(folder: Path) -> tuple[str, ...]:
    """Remove the temporaries solardeploy writes in the cache (``<name>.<pid>.tmp`` files and
    ``<name>.<pid>.<random>`` build folders) whose process is gone: a build killed or stopped by a
    full disk leaves them. Returns what was removed."""
    removed = []
    for path in sorted(folder.rglob("*")):
        m = _TEMPORARY.search(path.name)
        if m is None or _alive(int(m["pid"])):
            continue
        if path.is_dir() and not path.is_symlink():
            if m.group(2) == ".tmp":
                continue
            shutil.rmtree(path, ignore_errors=True)
        elif path.is_file() and m.group(2) == ".tmp":
            path.unlink(missing_ok=True)
        else:
            continue
        removed.append(str(path))
    return tuple(removed)


#: the files whose bytes key a cache entry
DIGESTED_SUFFIXES = (".py", ".c", ".h", ".j2")


def source_files_digest(subpackages: Sequence[str], extra: str = "") -> str:
    """16 hex digits of SHA-256 over the source files of ``solardeploy.<subpackage>`` (each with its
    path, in sorted order: the ``.py`` files and the C, headers and templates they emit, such as
    codegen/sim_core/*.c, which a generated tree copies) and ``extra``: what a cache entry derived
    by that code depends on."""
    h = hashlib.sha256(extra.encode())
    for sub in subpackages:
        folder = PACKAGE_ROOT / sub
        for path in sorted(p for suffix in DIGESTED_SUFFIXES for p in folder.rglob(f"*{suffix}")):
            if "__pycache__" in path.parts:
                continue
            h.update(path.relative_to(PACKAGE_ROOT).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]
