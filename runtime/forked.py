"""Run independent output jobs (figures, trajectory files) side by side in forked processes.

The jobs are closures over large in-memory results; forked workers inherit them instead of
receiving pickles. Elsewhere than Linux, or with one worker, they run in turn.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

T = TypeVar("T")

_JOBS: Sequence[Callable[[], object]] = ()  # what forked workers run (inherited at fork, never pickled)


def _run_job(index: int) -> object:
    return _JOBS[index]()


def run_forked(jobs: Sequence[Callable[[], T]], workers: int | None = None) -> list[T]:
    """Results of ``jobs`` in order; ``workers`` processes (default: one per core)."""
    global _JOBS
    workers = min(workers or os.cpu_count() or 1, len(jobs))
    # fork only where it is the platform's own model (Linux); macOS frameworks are not fork-safe
    if workers <= 1 or not sys.platform.startswith("linux"):
        return [job() for job in jobs]
    _JOBS = jobs
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_run_job, range(len(jobs))))
    finally:
        _JOBS = ()
