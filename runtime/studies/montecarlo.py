"""A Monte Carlo study: runs of one scenario with dispersed parameters, serially or on Dask, into
an output folder it owns (records, statistics, figures, configuration, report).

The use-case behind ``solardeploy montecarlo`` and the Python API alike: a typed
:class:`MonteCarloRequest` in, a typed :class:`MonteCarloResult` out. Every option is checked
before anything is written, generated or started.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from solardeploy.modeling.config import Config
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.montecarlo.cluster_security import TlsFiles
from solardeploy.runtime.request_fields import check_fields


@dataclass(frozen=True)
class MonteCarloRequest:
    """What to sweep, how and where to write it."""

    config: Config  #: the nominal
    out: Path
    runs: int = 200
    seed: int = 0
    scenario: str = "friction"
    dispersions: Path | None = None  #: TOML of [dispersions."name"] tables; None: the shipped defaults
    scheduler: str = "local"  #: serial, local, tls://HOST:PORT or tcp://HOST:PORT
    tls: TlsFiles = field(default_factory=TlsFiles)
    workers: int | None = None
    batch_size: int | None = None
    options: IntegratorOptions = field(default_factory=IntegratorOptions)
    max_wall: float = 120.0  #: s, wall-clock budget of one run
    resume: bool = False
    plots: bool = True
    command_line: Sequence[str] = ()
    model_provider: Callable[[Config], GeneratedModel] = find_model

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types


@dataclass(frozen=True)
class MonteCarloResult:
    """What a study made: its statistics (as statistics.json holds them) and where."""

    folder: Path
    model: str
    structure: Structure
    runs: int
    statistics: dict[str, Any]
    wall_s: float

    @property
    def incomplete(self) -> int:
        """Runs stopped by their wall-clock budget (left out of the probabilities)."""
        return int(self.statistics["incomplete_runs"])


def run_study(request: MonteCarloRequest) -> MonteCarloResult:
    """Check the request, run the sweep (resuming when asked), write the records, runs.csv,
    statistics.json, the figures, config.toml and the report into ``request.out``."""
    from solardeploy.runtime.montecarlo.cluster_security import client_security
    from solardeploy.runtime.montecarlo.dispersions import check_support, load_dispersions
    from solardeploy.runtime.montecarlo.runs import SweepSpec, nominal_values
    from solardeploy.runtime.montecarlo.sweep import check_feasible, check_options, run_sweep
    from solardeploy.runtime.run_folder import check_output_folder, claim
    from solardeploy.runtime.scenarios import scenario

    t0 = time.perf_counter()
    cfg = request.config
    # every option first: nothing is written, generated or started for a request that is refused
    check_options(request.runs, request.scheduler, request.workers, request.batch_size, request.seed)
    if request.max_wall is not None and not (0 < request.max_wall < float("inf")):
        raise ValueError(f"--max-wall = {request.max_wall!r}: must be a positive number of seconds")
    request.options.check()
    security = client_security(request.scheduler, request.tls)
    check_output_folder(request.out)
    scenario(request.scenario, cfg).check(cfg)  # a name the configuration knows (built in or its own)
    model = request.model_provider(cfg)  # generated here if needed, before any worker starts
    scenario(request.scenario, cfg).setup(cfg, model)  # refused here (e.g. control on a clamped bus)
    dispersions = load_dispersions(request.dispersions, model.parameter_names)
    check_feasible(request.runs, request.out, model.n_hinges, len(dispersions))
    spec = SweepSpec(cfg.to_dict(), tuple(dispersions), request.scenario, request.options, request.seed,
                     request.max_wall, request.model_provider)
    check_support(cfg, dispersions, nominal_values(spec))
    run = claim(request.out, "montecarlo")
    try:
        print(f"montecarlo: {request.runs} runs of {request.scenario} ({model.name}), {len(dispersions)} "
              f"dispersed entries, seed {request.seed}, scheduler {request.scheduler}", file=sys.stderr)
        records = run_sweep(spec, request.runs, request.out, request.scheduler, request.workers,
                            request.batch_size, request.resume, run=run, security=security)
        stats = _write_results(run, request, model, records, dispersions)
    finally:
        run.release()
    return MonteCarloResult(request.out, model.name, model.structure, request.runs, stats,
                            time.perf_counter() - t0)


def _write_results(run, request: MonteCarloRequest, model: GeneratedModel, records, dispersions) -> dict:
    from solardeploy.runtime.montecarlo.statistics import (
        SweepColumns,
        figures,
        statistics,
        write_runs_csv,
        write_statistics,
    )
    from solardeploy.runtime.montecarlo.sweep import REJECTED_RUNS_FILE, RUNS_FILE, SWEEP_FILE
    from solardeploy.runtime.montecarlo.verdict import latch_requirement, requirement_rates, verdict_line
    from solardeploy.runtime.provenance import provenance, write_config
    from solardeploy.runtime.report.html import build_report
    from solardeploy.runtime.run_folder import add_to_record, finish_run
    from solardeploy.runtime.scenarios import scenario

    cfg, out = request.config, request.out
    origin = provenance(model, list(request.command_line))
    columns = SweepColumns(records.in_order(), dispersions, model.n_hinges, request.runs)
    stats = statistics(columns, dispersions, model.n_hinges, cfg.margins.required_ratio)
    controlled = scenario(request.scenario, cfg).control != "none"
    stats["requirements"] = requirement_rates(columns, cfg, model.n_hinges, controlled)
    stats["latch_requirement"] = latch_requirement(stats, cfg)
    stats["verdict"] = verdict_line(stats)
    units = {entry["name"]: entry["unit"] for entry in model.entry["parameters"]}
    written = [write_runs_csv(run.files, records.in_order(), dispersions, model.n_hinges, units),
               write_statistics(run.files, stats), out / RUNS_FILE, out / SWEEP_FILE,
               write_config(run.files, cfg, origin)]
    if run.files.is_file(REJECTED_RUNS_FILE):
        written.append(out / REJECTED_RUNS_FILE)
    if request.plots:
        written += figures(run.files, columns, dispersions, model.structure, cfg.margins.required_ratio, stats)
    failed = {reason: f"{count} run(s)" for reason, count in stats["failures_by_reason"].items()}
    finish_run(run, written, failed, {"model": model.name, "runs": request.runs, "provenance": origin,
                                      "incomplete_runs": stats["incomplete_runs"]})
    add_to_record(out, [build_report(out)])
    return stats
