"""Where solardeploy caches derived models, generated trees and compiled libraries, and the
digest of the package's own source that keys them (light: no SymPy, no CasADi)."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

#: the installed package ``solardeploy`` (this file is solardeploy/modeling/cache.py)
PACKAGE_ROOT = Path(__file__).resolve().parents[1]


def cache_dir() -> Path:
    """$SOLARDEPLOY_CACHE or ~/.cache/solardeploy."""
    env = os.environ.get("SOLARDEPLOY_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "solardeploy"


def source_files_digest(subpackages: Sequence[str], extra: str = "") -> str:
    """16 hex digits of SHA-256 over the ``.py`` files of ``solardeploy.<subpackage>`` (each with
    its path, in sorted order) and ``extra``: what a cache entry derived by that code depends on."""
    h = hashlib.sha256(extra.encode())
    for sub in subpackages:
        folder = PACKAGE_ROOT / sub
        for path in sorted(folder.rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            h.update(path.relative_to(PACKAGE_ROOT).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]
