"""Simulate into a folder: the scenarios of a configuration side by side, their summaries,
trajectories, figures, configuration and report written into an output folder it owns.

The use-case behind ``solardeploy simulate`` and the Python API alike: a typed
:class:`SimulateRequest` in, a typed :class:`SimulateResult` out; nothing is printed but the
progress bars (stderr) and the notices a user must see (a scenario left out, files moved aside).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from solardeploy.modeling.config import Config
from solardeploy.modeling.results import RunSummary
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.integrate import IntegrationError, IntegratorOptions
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.request_fields import check_fields
from solardeploy.runtime.side_by_side import DEFAULT_MAX_WALL


@dataclass(frozen=True)
class SimulateRequest:
    """What to simulate and where to write it (``out``: a str or a path-like)."""

    config: Config
    out: Path
    scenarios: tuple[str, ...] = ()  #: names; () the default ones (those the configuration can run)
    options: IntegratorOptions = field(default_factory=IntegratorOptions)
    max_wall: float = DEFAULT_MAX_WALL  #: s, wall-clock budget of each scenario
    plots: bool = True  #: the figures as SVG (the report's), drawn without a plotting library
    command_line: Sequence[str] = ()  #: recorded in the provenance
    #: finds (or generates) the configuration's model; the command line passes the generator's
    model_provider: Callable[[Config], GeneratedModel] = find_model
    #: flexible panels: run every scenario again at twice the flexible joints and compare the
    #: outputs (runtime/discretisation.py), accepting this relative change [%]; None: no check
    check_discretisation: float | None = None
    #: called with (name, title, summary) as soon as each scenario is integrated, while the others
    #: still run (the command line prints it at once); None: nothing is called
    on_summary: Callable[[str, str, RunSummary], None] | None = None
    #: called with (done, total) as the figures and trajectory files are written; None: nothing
    on_output: Callable[[int, int], None] | None = None
    #: a clamped bus: also run the flight configuration's scenarios (bus free, no rig, no air) and
    #: record their summaries for the report, side by side with the ground test's
    #: (runtime/flight_prediction.py); None: for a ground test (gravity or air), not otherwise
    flight_prediction: bool | None = None
    png: bool = False  #: the figures as PNG files too (matplotlib; for slides), beside the SVGs

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types


@dataclass(frozen=True)
class ScenarioFailure:
    """A scenario that failed or met its budget: when, why, and what the hinges were doing."""

    reason: str
    t: float  #: s
    diagnosis: str


@dataclass(frozen=True)
class SimulateResult:
    """What a simulation into a folder made."""

    folder: Path
    model: str
    structure: Structure
    titles: dict[str, str]  #: scenario name -> its title, in the order run
    summaries: dict[str, RunSummary]  #: scenario name -> its summary (summary.json holds their to_json)
    failures: dict[str, ScenarioFailure]
    written: tuple[Path, ...]  #: every file of the run (run.json and report.html aside)
    figures: int
    trajectories: int
    integration_wall_s: float
    wall_s: float
    left_out: dict[str, str]  #: the configuration's scenarios the default run leaves out, and why
    verdict: str = ""  #: the report's verdict line (runtime/report/requirements.py verdict_line)
    passed: bool = False  #: every requirement (yours and the standard's) met, every scenario run
    discretisation: dict | None = None  #: the discretisation check's record (summary.json's), if asked
    #: the flight prediction's record (summary.json's ``flight_prediction``), if made
    flight_prediction: dict | None = None

    @property
    def complete(self) -> bool:
        return not self.failures


def check_request(request: SimulateRequest) -> list:
    """The request's scenarios, refused (ValueError naming what is wrong) before anything is
    written: unknown or unrunnable scenarios, integrator options, the wall budget, the folder."""
    from solardeploy.runtime.discretisation import refined_joints
    from solardeploy.runtime.run_folder import check_output_folder
    from solardeploy.runtime.scenarios import default_scenarios, scenario

    cfg = request.config
    if not isinstance(cfg, Config):
        raise TypeError(f"SimulateRequest.config = {cfg!r}: must be a Config (load_config, load_config_for)")
    if not isinstance(request.out, Path):
        raise TypeError(f"SimulateRequest.out = {request.out!r}: must be a str or a path-like")
    names = list(request.scenarios) or default_scenarios(cfg)
    scenarios = [scenario(n, cfg) for n in names]
    for sc in scenarios:
        sc.check(cfg)
        sc.check_friction(cfg)
    request.options.check()
    if not (request.max_wall > 0 and request.max_wall < float("inf")):
        raise ValueError(f"--max-wall = {request.max_wall!r}: must be a positive number of seconds")
    tolerance = request.check_discretisation
    if tolerance is not None:
        if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"--check-discretisation = {tolerance!r}: the relative change you accept, a "
                             "percentage > 0")
        if cfg.panel_flex.joints:
            refined_joints(cfg.panel_flex.joints)
    from solardeploy.runtime.flight_prediction import check_flight_prediction

    check_flight_prediction(cfg, request.flight_prediction)
    check_output_folder(request.out)
    return scenarios


def simulate_into_folder(request: SimulateRequest) -> SimulateResult:
    """Run the request's scenarios and write everything into ``request.out`` (the folder is claimed
    first and its record written last; see runtime/run_folder.py)."""
    from solardeploy.runtime.native.simulation_library import simulation_library
    from solardeploy.runtime.run_folder import claim
    from solardeploy.runtime.scenarios import left_out_scenarios

    t_start = time.perf_counter()
    scenarios = check_request(request)
    left_out = {} if request.scenarios else left_out_scenarios(request.config)
    for name, why in left_out.items():  # never a silent omission
        print(f"solardeploy: the configuration's scenario {name!r} is left out of the default run: {why}",
              file=sys.stderr)
    run = claim(request.out, "simulate")  # refused at once when another command owns the folder
    try:
        model = request.model_provider(request.config)
        simulation_library(model)  # build (first use) or load once, before the worker threads
        return _simulate(run, request, model, scenarios, left_out, t_start)
    finally:
        run.release()


def _simulate(run, request: SimulateRequest, model: GeneratedModel, scenarios: list, left_out: dict[str, str],
              t_start: float) -> SimulateResult:
    from solardeploy.runtime.flight_prediction import check_flight_prediction, flight_prediction
    from solardeploy.runtime.forked import run_forked
    from solardeploy.runtime.integrate import Trajectory
    from solardeploy.runtime.metrics import Series, derived_series, summary
    from solardeploy.runtime.provenance import provenance, write_config
    from solardeploy.runtime.report.html import build_report
    from solardeploy.runtime.report.requirements import (
        requirement_rows,
        verdict_line,
        verdict_passed,
    )
    from solardeploy.runtime.report.run_outputs import write_events, write_summary, write_trajectory
    from solardeploy.runtime.run_folder import add_to_record, finish_run
    from solardeploy.runtime.side_by_side import run_side_by_side

    cfg, out = request.config, run.folder
    run.start()  # the previous run's files go first: nothing old can pass for this run's
    origin = provenance(model, list(request.command_line))
    t_integration = time.perf_counter()
    by_name = {sc.name: sc for sc in scenarios}
    finished: dict[str, tuple[Series, RunSummary]] = {}

    def summarise(name: str, tr: Trajectory | IntegrationError) -> None:
        """A scenario's series and summary as soon as it is integrated (the others still running)."""
        if isinstance(tr, IntegrationError):
            return
        sc = by_name[name]
        p = sc.setup(cfg, model).p
        series = derived_series(model, p, tr)
        finished[name] = (series, summary(model, p, tr, series, cfg.margins))
        if request.on_summary is not None:
            request.on_summary(name, sc.title, finished[name][1])

    results = run_side_by_side(cfg, scenarios, request.options, request.max_wall, on_finished=summarise)
    integration_wall = time.perf_counter() - t_integration
    runs, summaries, failures, outputs = {}, {}, {}, []
    for sc in scenarios:  # in the order asked, whatever the order they ended in
        tr = results[sc.name]
        if isinstance(tr, IntegrationError):
            failures[sc.name] = ScenarioFailure(tr.reason, tr.t, tr.diagnosis)
            continue
        series, summaries[sc.name] = finished[sc.name]
        runs[sc.title] = (tr, series)
        outputs.append(partial(write_trajectory, run.files, f"trajectory_{sc.name}", model, tr))
    discretisation = (_discretisation_check(request, scenarios, summaries)
                      if request.check_discretisation is not None else None)
    prediction = None
    if check_flight_prediction(cfg, request.flight_prediction):
        prediction = flight_prediction(cfg, request.options, request.max_wall, request.model_provider,
                                       request.on_summary)
    plots = []
    if request.plots and runs:  # SVG without a plotting library; matplotlib only for --png
        from solardeploy.runtime.report.figures import figure_jobs

        formats = ("svg", "png") if request.png else ("svg",)
        plots = figure_jobs(runs, run.files, cfg.margins, cfg.bus.fixed, formats)
    written = [p for job in run_forked(plots + outputs, progress=request.on_output)
               for p in (job if isinstance(job, list) else [job])]
    written.append(write_config(run.files, cfg, origin))
    written.append(write_events(run.files, summaries))
    written.append(write_summary(run.files, summaries, {
        "model": model.name, "rtol": request.options.rtol, "method": request.options.method,
        "simulation_wall_time_s": integration_wall, "provenance": origin,
        "failed": {n: {"reason": f.reason, "t_s": f.t, "diagnosis": f.diagnosis} for n, f in failures.items()},
        "status": "partial" if failures else "complete",
        **({"discretisation": discretisation} if discretisation is not None else {}),
        **({"flight_prediction": prediction} if prediction is not None else {})}))
    finish_run(run, written, {n: f"{f.reason}; {f.diagnosis}" for n, f in failures.items()},
               {"model": model.name, "scenarios": [sc.name for sc in scenarios], "provenance": origin})
    add_to_record(out, [build_report(out)])
    failed = {n: f.reason for n, f in failures.items()}
    rows = requirement_rows(summaries, {sc.name: sc.control != "none" for sc in scenarios}, cfg,
                            {sc.name: sc.friction for sc in scenarios})
    return SimulateResult(out, model.name, model.structure, {sc.name: sc.title for sc in scenarios}, summaries,
                          failures, tuple(written), len(plots), len(outputs), integration_wall,
                          time.perf_counter() - t_start, left_out, verdict_line(rows, failed),
                          verdict_passed(rows, failed), discretisation, prediction)


def _discretisation_check(request: SimulateRequest, scenarios: list, summaries: dict[str, RunSummary]) -> dict:
    """Every scenario that ran, again at 2M flexible joints per panel, compared output by output
    (runtime/discretisation.py); a rigid model has nothing to check."""
    from solardeploy.modeling.config import apply_sets, config_from_dict
    from solardeploy.runtime.discretisation import (
        NOTHING_TO_CHECK,
        discretisation_record,
        discretisation_rows,
        refined_joints,
    )
    from solardeploy.runtime.metrics import derived_series, summary
    from solardeploy.runtime.native.simulation_library import simulation_library
    from solardeploy.runtime.side_by_side import run_side_by_side

    cfg, joints = request.config, request.config.panel_flex.joints
    if not joints:
        return {"joints": 0, "converged": None, "verdict": NOTHING_TO_CHECK, "rows": []}
    refined = config_from_dict(apply_sets(cfg.to_dict(), [f"panel.flex.joints={refined_joints(joints)}"]))
    print(f"solardeploy: the discretisation check: every scenario again at panel.flex.joints = "
          f"{refined.panel_flex.joints} ({refined.model_name})", file=sys.stderr, flush=True)
    model = request.model_provider(refined)
    simulation_library(model)
    ran = [sc for sc in scenarios if sc.name in summaries]
    results = run_side_by_side(refined, ran, request.options, request.max_wall)
    refined_summaries, failed = {}, {}
    for sc in ran:
        tr = results[sc.name]
        if isinstance(tr, IntegrationError):  # the check is then incomplete, and says so
            failed[sc.name] = f"at t = {tr.t:.3f} s: {tr.reason}"
            continue
        p = sc.setup(refined, model).p
        refined_summaries[sc.name] = summary(model, p, tr, derived_series(model, p, tr), refined.margins)
    rows = discretisation_rows(summaries, refined_summaries)
    return discretisation_record(rows, float(request.check_discretisation), joints, failed)
