"""Run independent output jobs (figures, trajectory files) side by side in forked processes.

The jobs are closures over large in-memory results; forked workers inherit them instead of
receiving pickles. Elsewhere than Linux, or with one worker, they run in turn. A worker dies
with its parent whatever signal ends the parent (Linux's parent-death signal), and ignores the
terminal's Ctrl-C, which the parent handles: no worker outlives the command.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TypeVar

T = TypeVar("T")

_JOBS: Sequence[Callable[[], object]] = ()  # what forked workers run (inherited at fork, never pickled)
_PR_SET_PDEATHSIG = 1


def _worker_init(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def _run_job(index: int) -> object:
    return _JOBS[index]()


def run_forked(jobs: Sequence[Callable[[], T]], workers: int | None = None,
               progress: Callable[[int, int], None] | None = None) -> list[T]:
    """Results of ``jobs`` in order; ``workers`` processes (default: one per core);
    ``progress(done, total)`` after each job ends (in the calling process)."""
    global _JOBS
    total = len(jobs)
    workers = min(workers or os.cpu_count() or 1, total)
    # fork only where it is the platform's own model (Linux); macOS frameworks are not fork-safe
    if workers <= 1 or not sys.platform.startswith("linux"):
        results = []
        for job in jobs:
            results.append(job())
            if progress is not None:
                progress(len(results), total)
        return results
    _JOBS = jobs
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    try:
        futures = [pool.submit(_run_job, i) for i in range(total)]
        for done, _ in enumerate(as_completed(futures), start=1):
            if progress is not None:
                progress(done, total)
        results = [f.result() for f in futures]
    except BaseException:  # Ctrl-C or a failed job: stop the workers now, not after their jobs
        for process in list(getattr(pool, "_processes", {}).values()):
            process.kill()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        _JOBS = ()
    pool.shutdown(wait=True)
    return results
