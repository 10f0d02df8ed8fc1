"""Where solardeploy caches derived models, generated trees and compiled libraries."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """$SOLARDEPLOY_CACHE or ~/.cache/solardeploy."""
    env = os.environ.get("SOLARDEPLOY_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "solardeploy"
