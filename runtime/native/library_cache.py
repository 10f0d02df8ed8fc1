"""Building and caching the runtime's own compiled libraries (simulation, tuning): one home.

A library is built from C sources given as text. Its cache folder is named by the SHA-256 of
those sources, the flags and the host (compiler and CPU), so a change to any of them builds a new
entry and never loads an old one. The library is compiled under a temporary name and renamed
into place (concurrent first uses never load a half-written file), and its own SHA-256 is
recorded beside it; a library whose bytes no longer match (truncated, corrupted) is rebuilt
before it is loaded, never loaded.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from solardeploy.modeling.cache import (
    CacheFolderError,
    cache_dir,
    remove_stale_temporaries,
    writable_cache_dir,
)
from solardeploy.modeling.name_tables import RUNTIME_WARNING_FLAGS
from solardeploy.runtime.native.compiler import (
    compile_host_library,
    host_flags,
    host_signature,
)


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_atomic(path: Path, data: bytes) -> None:
    """``path`` written under a temporary name and renamed into place."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def verified(lib: Path, record: Path) -> bool:
    """Whether ``lib``'s SHA-256 equals the one ``record`` holds."""
    try:
        return record.read_text().strip() == _digest(lib.read_bytes())
    except OSError:
        return False


def host_library(kind: str, sources: Mapping[str, str], optimisation: str = "-O2",
                 compiled: Sequence[str] | None = None) -> Path:
    """Path of the shared library built from ``sources`` (file name -> C text) for this host.

    ``kind`` names the cache folder and the library (``lib<kind>.so``); ``compiled`` lists the
    files passed to the compiler (default: every ``.c`` file); the others are headers.
    Builds on first use (and whenever the recorded digest does not match), with progress on stderr.
    """
    key = hashlib.sha256()
    for name, text in sorted(sources.items()):
        key.update(name.encode() + b"\0" + text.encode() + b"\0")
    key.update(" ".join((*RUNTIME_WARNING_FLAGS, *host_flags(), optimisation)).encode())
    key.update(host_signature().encode())
    folder = cache_dir() / "lib" / f"{kind}-{key.hexdigest()[:20]}"
    lib, record = folder / f"lib{kind}.so", folder / f"lib{kind}.so.sha256"
    if cache_dir().is_dir() and os.access(cache_dir(), os.W_OK):
        remove_stale_temporaries(cache_dir())  # once per process: what killed builds left
    if verified(lib, record):
        return lib
    reason = "first use" if not lib.exists() else "the cached library failed its digest check"
    purpose = f"the {kind} library must be built there ({reason}: {lib})"
    writable_cache_dir(purpose)
    folder.mkdir(parents=True, exist_ok=True)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise CacheFolderError(f"the cache folder {folder} is not writable, and {purpose}; point "
                               "SOLARDEPLOY_CACHE at a writable folder")
    for name, text in sources.items():
        write_atomic(folder / name, text.encode())
    files = [folder / name for name in (compiled or [n for n in sorted(sources) if n.endswith(".c")])]
    print(f"solardeploy: compiling {kind} ({reason}, {optimisation}) ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    compile_host_library(files, lib, include_dirs=[folder], optimisation=optimisation)
    write_atomic(record, (_digest(lib.read_bytes()) + "\n").encode())
    print(f"solardeploy: compiled in {time.perf_counter() - t0:.1f} s -> {lib}", file=sys.stderr, flush=True)
    return lib
