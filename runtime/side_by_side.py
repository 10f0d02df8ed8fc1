"""Several scenarios of one configuration at once, watched: progress, a wall-clock budget, Ctrl-C.

The C integrator releases the GIL, so the scenarios run in threads on the machine's cores. The
calling thread watches them through their :class:`RunMonitor`: it shows each run's simulated
time (a progress bar per scenario on a terminal, refreshed a few times a second), stops a run
that exceeds its wall-clock budget, and on Ctrl-C stops every run within a fraction of a second
before re-raising KeyboardInterrupt. A run that fails or is stopped is a result (its
IntegrationError), never the end of the others.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import TextIO

from tqdm import tqdm

from solardeploy.modeling.config import Config
from solardeploy.runtime.integrate import IntegrationError, IntegratorOptions, RunMonitor, Trajectory
from solardeploy.runtime.scenarios import Scenario, run_scenario

#: s, the default wall-clock budget of one scenario (nominal runs take well under a second)
DEFAULT_MAX_WALL = 120.0
_POLL = 0.2  # s


def _next_poll(started: dict[str, float], futures: dict[str, Future], max_wall: float) -> float:
    """How long to wait before the next look [s]: the refresh interval, or less where a run's
    budget ends sooner (a budget of 0.01 s stops its run after 0.01 s, not at the next refresh)."""
    now = time.perf_counter()
    left = [started[n] + max_wall - now for n in list(started) if not futures[n].done()]
    if len(left) < len(futures):  # a run about to start: its budget is all before it
        left.append(max_wall)
    return max(1e-3, min(_POLL, *left)) if left else _POLL


def _outcome(future: Future) -> Trajectory | IntegrationError:
    try:
        return future.result()
    except IntegrationError as exc:
        return exc


def run_side_by_side(config: Config, scenarios: list[Scenario], options: IntegratorOptions,
                     max_wall: float = DEFAULT_MAX_WALL, stream: TextIO | None = None,
                     on_finished: Callable[[str, Trajectory | IntegrationError], None] | None = None
                     ) -> dict[str, Trajectory | IntegrationError]:
    """Trajectory or the IntegrationError of every scenario, by name (costliest started first).
    ``on_finished(name, outcome)`` is called in the calling thread as each scenario ends, while
    the others still run (a summary printed at once; the progress bars are cleared around it)."""
    if not (max_wall > 0):
        raise ValueError(f"--max-wall = {max_wall!r}: must be a positive number of seconds")
    stream = stream or sys.stderr
    monitors = {sc.name: RunMonitor() for sc in scenarios}
    started: dict[str, float] = {}

    def run(sc: Scenario) -> Trajectory:
        started[sc.name] = time.perf_counter()
        return run_scenario(config, sc, options, monitors[sc.name])

    duration = config.scenario.duration
    bars = {sc.name: tqdm(total=duration, desc=f"{sc.name:<22s}", unit="s sim", position=i, leave=True,
                          disable=None, file=stream, mininterval=0.25,
                          bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:g} s [{elapsed}]")
            for i, sc in enumerate(scenarios)}
    workers = max(1, min(len(scenarios), os.cpu_count() or 1))
    pool = ThreadPoolExecutor(max_workers=workers)
    futures: dict[str, Future] = {sc.name: pool.submit(run, sc) for sc in reversed(scenarios)}
    reported: set[str] = set()
    try:
        pending = set(futures.values())
        while pending:
            timeout = _next_poll(started, futures, max_wall)
            _, pending = wait(pending, timeout=timeout, return_when=FIRST_COMPLETED)
            if on_finished is not None:
                for sc in scenarios:
                    if sc.name not in reported and futures[sc.name].done():
                        reported.add(sc.name)
                        outcome = _outcome(futures[sc.name])  # a bug's exception propagates from here
                        with tqdm.external_write_mode(file=stream):
                            on_finished(sc.name, outcome)
            now = time.perf_counter()
            for name, monitor in monitors.items():
                finished = futures[name].done() and futures[name].exception() is None
                bars[name].n = duration if finished else min(monitor.t, duration)
                bars[name].refresh()
                if name in started and not futures[name].done() and now - started[name] > max_wall:
                    monitor.cancel(f"wall-clock budget of {max_wall:g} s exceeded (--max-wall)")
    except BaseException:
        for monitor in monitors.values():
            monitor.cancel("interrupted")
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        for bar in bars.values():
            bar.close()
    pool.shutdown(wait=True)
    return {sc.name: _outcome(futures[sc.name]) for sc in scenarios}
