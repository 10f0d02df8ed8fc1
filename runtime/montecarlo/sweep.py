"""A Monte Carlo sweep: runs in batches, serially or on Dask, written as they arrive, resumable.

``scheduler``: ``"serial"`` (in this process), ``"local"`` (a ``distributed.LocalCluster`` of
``workers`` processes on this machine) or ``"tcp://HOST:PORT"`` (a running Dask scheduler whose
workers have solardeploy installed): the same ``client.map`` code for the last two. Records go to
``runs.jsonl`` (one line per run, appended batch by batch and flushed); ``sweep.json`` holds what
defines the sweep, so ``resume`` continues only a sweep of the same definition and skips the runs
already recorded. Each run depends on (seed, run index) alone, so the records are identical for
any scheduler, worker count or batch size (apart from their wall times).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from solardeploy.modeling.config import ConfigError
from solardeploy.runtime.montecarlo.runs import SweepSpec, run_batch

RECORDS = "runs.jsonl"
DEFINITION = "sweep.json"


def sweep_definition(spec: SweepSpec, runs: int) -> dict[str, Any]:
    """What makes two sweeps the same (runs may only grow on resume)."""
    body = {"config": spec.config, "dispersions": [dataclasses.asdict(d) for d in spec.dispersions],
            "scenario": spec.scenario, "options": dataclasses.asdict(spec.options), "seed": spec.seed}
    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()
    return {"definition_sha256": digest, "runs": runs, **body}


def read_records(folder: Path) -> dict[int, dict[str, Any]]:
    """The records already in ``runs.jsonl``; a torn last line (a kill mid-write) is dropped."""
    path = folder / RECORDS
    if not path.exists():
        return {}
    records: dict[int, dict[str, Any]] = {}
    good = 0
    with path.open("rb") as fh:
        for line in fh:
            try:
                record = json.loads(line)
            except ValueError:
                break
            records[int(record["run"])] = record
            good += len(line)
    if good != path.stat().st_size:
        with path.open("r+b") as fh:
            fh.truncate(good)
    return records


def prepare_folder(folder: Path, spec: SweepSpec, runs: int, resume: bool) -> dict[int, dict[str, Any]]:
    """Check the folder against the sweep and return the records to keep."""
    folder.mkdir(parents=True, exist_ok=True)
    definition = sweep_definition(spec, runs)
    existing = folder / DEFINITION
    if resume:
        if not existing.exists():
            raise ConfigError(f"--resume: {folder} holds no sweep ({DEFINITION} missing)")
        old = json.loads(existing.read_text())
        if old.get("definition_sha256") != definition["definition_sha256"]:
            raise ConfigError(f"--resume: the sweep in {folder} has another configuration, dispersions, "
                              "scenario, options or seed; start a new one with another --out")
        records = read_records(folder)
        records = {i: r for i, r in records.items() if i < runs}
    else:
        if (folder / RECORDS).exists() or existing.exists():
            raise ConfigError(f"--out = {str(folder)!r} holds a sweep already: continue it with --resume "
                              "or choose another folder")
        records = {}
    tmp = folder / f".{DEFINITION}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(definition, indent=1, sort_keys=True) + "\n")
    tmp.replace(existing)
    return records


def _batches(pending: list[int], size: int) -> list[list[int]]:
    return [pending[i:i + size] for i in range(0, len(pending), size)]


def default_batch_size(pending: int, workers: int) -> int:
    """About four batches per worker, at most 50 runs each: small task overhead, even load."""
    return max(1, min(50, math.ceil(pending / max(1, 4 * workers))))


def run_sweep(spec: SweepSpec, runs: int, folder: Path, scheduler: str = "local", workers: int | None = None,
              batch_size: int | None = None, resume: bool = False,
              on_records: Callable[[list[dict]], None] | None = None) -> dict[int, dict[str, Any]]:
    """Every run's record, by index (finished earlier ones included when resuming)."""
    if runs < 1:
        raise ConfigError(f"--runs = {runs!r}: must be >= 1")
    if scheduler not in ("serial", "local") and not scheduler.startswith("tcp://"):
        raise ConfigError(f"--scheduler = {scheduler!r}: allowed serial, local, tcp://HOST:PORT")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ConfigError(f"--workers = {workers!r}: must be >= 1")
    if batch_size is not None and batch_size < 1:
        raise ConfigError(f"--batch-size = {batch_size!r}: must be >= 1")
    records = prepare_folder(folder, spec, runs, resume)
    pending = [i for i in range(runs) if i not in records]
    batches = _batches(pending, batch_size or default_batch_size(len(pending), workers))
    bar = tqdm(total=runs, initial=runs - len(pending), desc="runs", unit="run", disable=None, file=sys.stderr)
    with (folder / RECORDS).open("a", encoding="utf-8") as out:
        def take(batch_records: Iterable[dict]) -> None:
            batch_records = list(batch_records)
            for r in batch_records:
                records[r["run"]] = r
                out.write(json.dumps(r, sort_keys=True) + "\n")
            out.flush()
            os.fsync(out.fileno())
            bar.update(len(batch_records))
            if on_records:
                on_records(batch_records)
        try:
            if scheduler == "serial":
                for batch in batches:
                    take(run_batch(spec, batch))
            else:
                _run_on_dask(spec, batches, scheduler, workers, take)
        finally:
            bar.close()
    return records


def _run_on_dask(spec: SweepSpec, batches: list[list[int]], scheduler: str, workers: int,
                 take: Callable[[Iterable[dict]], None]) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout=30)
    futures = []
    try:
        futures = client.map(run_batch, [spec] * len(batches), batches, pure=False)
        for future in as_completed(futures):
            take(future.result())
    finally:
        for f in futures:
            f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
