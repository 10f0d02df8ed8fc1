"""A Monte Carlo sweep: runs in batches, serially or on Dask, written as they arrive, resumable.

``scheduler``: ``"serial"`` (in this process), ``"local"`` (a ``distributed.LocalCluster`` of
``workers`` processes on this machine, listening on the loopback interface only) or
``"tcp://HOST:PORT"`` (a running Dask scheduler whose workers have solardeploy installed): the
same code for the last two, with at most a few batches per worker in flight. Records go to
``runs.jsonl`` (one line per run, appended batch by batch and flushed); ``sweep.json`` holds what
defines the sweep, and every record carries that definition's digest, so ``resume`` continues
only a sweep of the same definition and skips the runs already recorded. Each run depends on
(seed, run index) alone, so the records are identical for any scheduler, worker count or batch
size (apart from their wall times).

Trust on resume: a line of ``runs.jsonl`` that is not a record of this sweep (not JSON, no run
index in range, another definition's digest, a torn last line) is moved to
``runs.rejected.jsonl`` and reported, and its run is computed again; a run recorded twice is
kept once when both records agree and refused otherwise. A run that met its wall-clock budget
(status ``incomplete``) is computed again on resume. The records are never held in memory
together: :class:`SweepRecords` reads them from the file through an index of byte offsets.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from solardeploy.modeling.config import ConfigError
from solardeploy.modeling.name_tables import REJECTED_RUNS_FILE, RUNS_FILE, SWEEP_FILE
from solardeploy.runtime import strict_json
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.montecarlo.cluster_security import TlsFiles, refusal_causes, scheduler_scheme
from solardeploy.runtime.montecarlo.runs import (
    HINGE_OUTCOMES,
    INCOMPLETE,
    SCALAR_OUTCOMES,
    SweepSpec,
    definition_body,
    definition_digest,
    run_batch,
)
from solardeploy.runtime.report.record_schemas import (
    SWEEP_DEFINITION,
    SWEEP_RECORD,
    RecordShapeError,
    parse_json,
    shape_problem,
)
from solardeploy.runtime.run_folder import RunFolder, claim

#: how long to wait for a remote Dask scheduler to answer, s
CONNECT_TIMEOUT_S = 10.0


class SweepInterruptedError(RuntimeError):
    """The scheduler or its workers went away mid-sweep; the finished records are kept."""


def sweep_definition(spec: SweepSpec, runs: int) -> dict[str, Any]:
    """sweep.json: what makes two sweeps the same (runs may only grow on resume)."""
    return {"definition_sha256": definition_digest(spec), "runs": runs, **definition_body(spec)}


def record_bytes(n_hinges: int, n_dispersed: int) -> int:
    """A generous estimate of one line of runs.jsonl [bytes] (measured: 7.1 KiB for the reference
    array's 4 hinges and 11 dispersed entries)."""
    from solardeploy.runtime.margins import CURVE_POINTS

    return 700 + 70 * n_dispersed + n_hinges * (24 * CURVE_POINTS + 400)


def memory_per_run(n_hinges: int, n_dispersed: int) -> int:
    """Bytes the statistics hold per run: the outcome and sample columns, the offset index."""
    return 8 * (len(SCALAR_OUTCOMES) + n_hinges * len(HINGE_OUTCOMES) + n_dispersed + 4)


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_feasible(runs: int, folder: Path, n_hinges: int, n_dispersed: int) -> None:
    """Refuse (ConfigError) a run count whose records cannot fit on the disk of ``folder`` or whose
    statistics cannot fit in memory, with the estimate."""
    disk = runs * record_bytes(n_hinges, n_dispersed) * 1.5  # runs.jsonl and runs.csv
    probe = folder
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if disk > free:
        raise ConfigError(f"--runs = {runs}: the records would need about {disk / 2**30:.3g} GiB on "
                          f"the disk of {probe}, which has {free / 2**30:.3g} GiB free; ask for fewer runs "
                          "or another --out")
    memory, available = runs * memory_per_run(n_hinges, n_dispersed), _available_memory()
    if available is not None and memory > 0.5 * available:
        raise ConfigError(f"--runs = {runs}: the statistics would hold about {memory / 2**30:.3g} GiB "
                          "in memory, "
                          f"more than half of the {available / 2**30:.3g} GiB available; ask for fewer runs")


class SweepRecords(Mapping[int, dict]):
    """The records of a sweep folder by run index, read from ``runs.jsonl`` on demand (in memory:
    one byte offset a run), through a handle of the folder of its own (a link is never followed)."""

    def __init__(self, folder: Folder, offsets: np.ndarray) -> None:
        self._folder = Folder(folder.path, os.dup(folder.fd))
        self.path, self._offsets = folder.path / RUNS_FILE, offsets

    def __del__(self) -> None:
        folder = getattr(self, "_folder", None)
        if folder is not None:
            folder.close()

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self._offsets.size or self._offsets[index] < 0:
            raise KeyError(index)
        with self._folder.reading(RUNS_FILE) as fh:
            fh.seek(int(self._offsets[index]))
            return strict_json.restore(json.loads(fh.readline()))

    def __iter__(self) -> Iterator[int]:
        return (int(i) for i in np.flatnonzero(self._offsets >= 0))

    def __len__(self) -> int:
        return int(np.count_nonzero(self._offsets >= 0))

    def in_order(self) -> Iterator[dict]:
        """Every record, by run index, with one open file."""
        if not np.any(self._offsets >= 0):
            return
        with self._folder.reading(RUNS_FILE) as fh:
            for offset in self._offsets[self._offsets >= 0]:
                fh.seek(int(offset))
                yield strict_json.restore(json.loads(fh.readline()))


def _record_problem(line: bytes, digest: str, limit: int) -> tuple[str | None, dict | None]:
    """(why the line is not a record of the sweep, or None; the record)."""
    if not line.endswith(b"\n"):
        return "a torn last line (the run was killed while writing)", None
    try:
        record = json.loads(line)
    except ValueError:
        return "not JSON", None
    except RecursionError:
        return "nested deeper than a record ever is", None
    if not isinstance(record, dict):
        return f"a JSON {type(record).__name__}, not a record", None
    run = record.get("run")
    if isinstance(run, bool) or not isinstance(run, int):
        return f"run = {run!r} is not a run index", None
    if not 0 <= run < limit:
        return f"run = {run} is outside 0..{limit - 1}", None
    if record.get("sweep") != digest:
        return "it belongs to another sweep definition (or none)", None
    if not isinstance(record.get("status"), str) or not isinstance(record.get("samples"), dict):
        return "it lacks a status or samples", None
    problem = shape_problem(record, SWEEP_RECORD)
    if problem:
        return f"not of a record's shape ({problem})", None
    return None, record


def _content_key(line: bytes) -> str:
    record = json.loads(line)
    record.pop("wall_time_s", None)
    return json.dumps(record, sort_keys=True)


def scan_records(folder: Folder, digest: str, runs: int, limit: int) -> SweepRecords:
    """Index ``runs.jsonl`` (see the module docstring): bad lines are moved to runs.rejected.jsonl
    and reported, identical duplicates kept once, conflicting ones refused (ConfigError)."""
    path = folder.path / RUNS_FILE
    offsets = np.full(runs, -1, dtype=np.int64)
    if folder.mode(RUNS_FILE) is None:
        return SweepRecords(folder, offsets)
    first_line: dict[int, int] = {}
    first_offset: dict[int, int] = {}  # byte offset of each run's first record line
    complete: dict[int, bool] = {}
    keep_lines: dict[int, int] = {}  # line number -> run of the kept line
    rejected: list[tuple[int, str]] = []
    dropped, offset = 0, 0
    with folder.reading(RUNS_FILE) as fh:
        for number, line in enumerate(fh, start=1):
            here, offset = offset, offset + len(line)
            problem, record = _record_problem(line, digest, limit)
            if problem:
                rejected.append((number, problem))
                continue
            assert record is not None
            run, done = record["run"], record["status"] != INCOMPLETE
            if run not in first_line:
                first_line[run], complete[run], keep_lines[number] = number, done, run
                first_offset[run] = here
            elif not done:
                dropped += 1  # a budget stop after a record of the run: nothing to add
                continue
            elif not complete[run]:  # a finished record replaces a budget stop
                del keep_lines[first_line[run]]
                first_line[run], complete[run], keep_lines[number] = number, True, run
                first_offset[run] = here
                dropped += 1
            else:
                dropped += 1
                first = first_line[run]
                if _content_key(_line_from(folder, first_offset[run])) != _content_key(line):
                    raise ConfigError(f"{path}: run {run} is recorded twice with different outcomes (lines "
                                      f"{first} and {number}); the records cannot be trusted: move the file "
                                      "away or start the sweep in another folder")
                continue
            if run < runs:
                offsets[run] = here
    if rejected or dropped:
        _rewrite(folder, keep_lines, {n for n, _ in rejected})
        if rejected:
            shown = "; ".join(f"line {n}: {why}" for n, why in rejected[:5])
            print(f"solardeploy: {path}: {len(rejected)} line(s) that are not records of this sweep were moved "
                  f"to {folder.path / REJECTED_RUNS_FILE}; runs without a valid record are computed again "
                  f"({shown}"
                  f"{'; ...' if len(rejected) > 5 else ''})", file=sys.stderr)
        if dropped:
            print(f"solardeploy: {path}: {dropped} repeated record(s) of a run kept once", file=sys.stderr)
        offsets[:] = -1
        offset = 0
        with folder.reading(RUNS_FILE) as fh:
            for line in fh:
                run = json.loads(line)["run"]
                if run < runs:
                    offsets[run] = offset
                offset += len(line)
    return SweepRecords(folder, offsets)


def _line_from(folder: Folder, offset: int) -> bytes:
    with folder.reading(RUNS_FILE) as fh:
        fh.seek(offset)
        return fh.readline()


def _rewrite(folder: Folder, keep: Mapping[int, int], rejected: set[int]) -> None:
    """runs.jsonl with only the kept lines (atomically); the rejected ones appended to their file."""
    def fill(good) -> None:
        with folder.reading(RUNS_FILE) as src, folder.appending(REJECTED_RUNS_FILE) as bad:
            for number, line in enumerate(src, start=1):
                if number in keep:
                    good.write(line)
                elif number in rejected:
                    bad.write(line if line.endswith(b"\n") else line + b"\n")
            bad.flush()
            os.fsync(bad.fileno())
        good.flush()
        os.fsync(good.fileno())

    folder.write(RUNS_FILE, fill)


def _read_definition(folder: Folder) -> dict | None:
    path = folder.path / SWEEP_FILE
    try:
        data = folder.read_bytes(SWEEP_FILE, "the sweep definition")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc}); start the sweep in another folder") from None
    try:
        return parse_json(path, data, SWEEP_DEFINITION)
    except RecordShapeError as exc:
        raise ConfigError(f"{exc}: not a readable sweep definition, so the records beside it cannot be "
                          "matched to a sweep; start the sweep in another folder (the files are left as "
                          "they are)") from None


def check_folder(folder: Folder, spec: SweepSpec, runs: int, resume: bool) -> int:
    """Check, without writing, that the folder can take the sweep; returns the largest run count
    of the sweep's definitions (the range of valid run indices)."""
    existing = _read_definition(folder)
    has_records = folder.mode(RUNS_FILE) is not None
    if resume:
        if existing is None:
            what = f"{RUNS_FILE} without a {SWEEP_FILE}" if has_records else f"no sweep ({SWEEP_FILE} missing)"
            raise ConfigError(f"--resume: {folder.path} holds {what}; nothing can be resumed there: start the "
                              "sweep in another folder")
        if existing["definition_sha256"] != definition_digest(spec):
            raise ConfigError(f"--resume: the sweep in {folder.path} has another configuration, "
                              "dispersions, scenario, options or seed; start a new one with another --out")
        old_runs = existing["runs"]
        if existing != json.loads(json.dumps(sweep_definition(spec, old_runs))):
            raise ConfigError(f"--resume: {folder.path / SWEEP_FILE} differs from the definition its records "
                              f"carry (sha256 {existing['definition_sha256'][:12]}...): it was edited since "
                              "the sweep wrote it; it is left as it is: restore it, or start the sweep in "
                              "another folder")
        return max(runs, old_runs)
    if has_records and existing is None:
        raise ConfigError(f"--out = {str(folder.path)!r} holds {RUNS_FILE} without a {SWEEP_FILE}, so its "
                          "records cannot be matched to a sweep; start the sweep in another folder (the files "
                          "are left as they are)")
    if existing is not None:
        raise ConfigError(f"--out = {str(folder.path)!r} holds a sweep already: continue it with --resume "
                          "or choose another folder")
    return runs


def _batches(pending: Iterable[int], size: int) -> Iterator[list[int]]:
    batch: list[int] = []
    for i in pending:
        batch.append(i)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def default_batch_size(pending: int, workers: int) -> int:
    """About four batches per worker, at most 50 runs each: small task overhead, even load."""
    return max(1, min(50, math.ceil(pending / max(1, 4 * workers))))


def check_options(runs: int, scheduler: str, workers: int | None, batch_size: int | None,
                  seed: int | None = None) -> None:
    """Refuse (ConfigError, naming the option) a sweep option out of range: before anything is written."""
    for option, value in (("--runs", runs), ("--workers", workers), ("--batch-size", batch_size)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(f"{option} = {value!r}: must be an integer >= 1")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63):
        raise ConfigError(f"--seed = {seed!r}: must be an integer in 0 .. 2**63 - 1")
    scheduler_scheme(scheduler)


def run_sweep(spec: SweepSpec, runs: int, folder: Path, scheduler: str = "local", workers: int | None = None,
              batch_size: int | None = None, resume: bool = False,
              on_records: Callable[[list[dict]], None] | None = None,
              run: RunFolder | None = None, security: Any | None = None) -> SweepRecords:
    """Every run's record, by index (finished earlier ones included when resuming).

    ``run``: the claimed output folder (the CLI's); by default the folder is claimed here and
    released on return. ``security``: the Dask client's ``distributed.security.Security`` for a
    ``tls://`` scheduler (:func:`..cluster_security.client_security` makes it from the files)."""
    if scheduler_scheme(scheduler) == "tls" and security is None:
        raise ConfigError(f"--scheduler = {scheduler!r}: a TLS scheduler needs the client's certificates "
                          "(--tls-ca-file, --tls-cert, --tls-key)")
    check_options(runs, scheduler, workers, batch_size, spec.seed)
    workers = workers or os.cpu_count() or 1
    own = run is None
    if run is None:
        run = claim(folder, "montecarlo")
    try:
        files = run.files
        run.check_names(keep=(RUNS_FILE, SWEEP_FILE, REJECTED_RUNS_FILE))
        limit = check_folder(files, spec, runs, resume)
        with contextlib.ExitStack() as stack:
            client = (None if scheduler == "serial" else
                      stack.enter_context(_dask_client(scheduler, workers, security)))
            records = scan_records(files, definition_digest(spec), runs, limit)  # may refuse: nothing written
            run.start(keep=(RUNS_FILE, SWEEP_FILE, REJECTED_RUNS_FILE) if resume else ())
            files.write_text(SWEEP_FILE, json.dumps(sweep_definition(spec, limit), indent=1, sort_keys=True,
                                                    allow_nan=False) + "\n")
            done = set(records)
            pending_count = runs - len(done)
            if resume:
                print(f"montecarlo --resume: {len(done)} of {runs} runs reused from {RUNS_FILE}, "
                      f"{pending_count} to run", file=sys.stderr, flush=True)
            pending = (i for i in range(runs) if i not in done)
            batches = _batches(pending, batch_size or default_batch_size(pending_count, workers))
            finished = len(done)
            bar = tqdm(total=runs, initial=finished, desc="runs", unit="run", disable=None, file=sys.stderr)
            stack.callback(bar.close)
            out = stack.enter_context(files.appending(RUNS_FILE))

            def take(batch_records: Iterable[dict]) -> None:
                nonlocal finished
                batch_records = list(batch_records)
                for r in batch_records:
                    out.write((strict_json.dumps(r, sort_keys=True) + "\n").encode("utf-8"))
                out.flush()
                os.fsync(out.fileno())
                finished += len(batch_records)
                bar.update(len(batch_records))
                if on_records:
                    on_records(batch_records)

            if client is None:
                for batch in batches:
                    take(run_batch(spec, batch))
            else:
                _run_on_dask(client, spec, batches, workers, take, scheduler, lambda: (finished, runs))
        return scan_records(files, definition_digest(spec), runs, limit)
    finally:
        if own:
            run.release()


def _files_of(security: Any | None) -> TlsFiles:
    """The TLS files a distributed Security was made of."""
    return TlsFiles(*(getattr(security, k, None) for k in ("tls_ca_file", "tls_client_cert", "tls_client_key")))


@contextlib.contextmanager
def _dask_client(scheduler: str, workers: int, security: Any | None = None) -> Iterator[Any]:
    """A Dask client: of a new loopback LocalCluster (``local``) or of a running scheduler, whose
    failure to answer (or to accept the client's TLS certificate) is a ConfigError naming the
    address (before anything is written)."""
    from distributed import Client, LocalCluster

    # the sweep reports a lost or unreachable scheduler itself, in one line; Dask's own log
    # records (tracebacks of its reconnection attempts) would bury that line
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.split(".")[0] == "distributed":
            logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler == "local":
        # loopback only, the scheduler's HTTP routes on a free port (dashboard_address=None would still
        # try port 8787, and warn when it is taken)
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, security=security)
    except (OSError, TimeoutError, ValueError) as exc:
        if scheduler.startswith("tls://"):
            raise ConfigError(f"--scheduler = {scheduler!r}: no Dask scheduler accepted a TLS connection "
                              f"within {CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {str(exc)[:300]}); "
                              f"{refusal_causes(_files_of(security))} (nothing was written)") from None
        raise ConfigError(f"--scheduler = {scheduler!r}: no Dask scheduler answered within "
                          f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {str(exc)[:200]}); start one with "
                          "`dask scheduler` or check the address (nothing was written)") from None
    with client:
        yield client


def _run_on_dask(client: Any, spec: SweepSpec, batches: Iterator[list[int]], workers: int,
                 take: Callable[[Iterable[dict]], None], scheduler: str,
                 progress: Callable[[], tuple[int, int]]) -> None:
    """Batches to the cluster, at most four per worker in flight; a lost scheduler or worker
    pool becomes :class:`SweepInterruptedError` (the records so far are written)."""
    from distributed import as_completed

    window = 4 * workers
    futures = [client.submit(run_batch, spec, b, pure=False) for b in _take(batches, window)]
    queue = as_completed(futures)
    try:
        for future in queue:
            try:
                result = future.result()
            except (OSError, TimeoutError) as exc:
                raise _lost(scheduler, progress(), exc) from None
            except Exception as exc:
                if type(exc).__name__ in ("FutureCancelledError", "CancelledError", "CommClosedError",
                                          "KilledWorker"):
                    raise _lost(scheduler, progress(), exc) from None
                raise
            take(result)
            for b in _take(batches, 1):
                futures.append(client.submit(run_batch, spec, b, pure=False))
                queue.add(futures[-1])
    finally:
        for f in futures:
            f.cancel()


def _take(batches: Iterator[list[int]], n: int) -> list[list[int]]:
    out = []
    for b in batches:
        out.append(b)
        if len(out) == n:
            break
    return out


def _lost(scheduler: str, progress: tuple[int, int], exc: BaseException) -> SweepInterruptedError:
    done, runs = progress
    return SweepInterruptedError(
        f"the Dask scheduler {scheduler} or its workers went away after {done} of {runs} runs "
        f"({type(exc).__name__}: {str(exc)[:200]}); the {done} finished records are kept in {RUNS_FILE}: "
        "continue with --resume")
