"""A fit study: entries of p fitted to a ground test's measured hinge angles (runtime/fitting/),
written into a folder as ``fitted.toml`` (the whole configuration with the fitted values, which
``solardeploy simulate --config`` reads), ``fit.json`` (values, standard errors, correlations,
identifiability, residuals per signal, evaluations), ``fit_residuals.csv``, ``fit.png`` and
``report.html``; the folder is claimed first and recorded last (runtime/run_folder.py).

The use-case behind ``solardeploy fit`` and the Python API alike: a typed :class:`FitRequest` in,
a typed :class:`FitResult` out.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solardeploy.modeling.config import MIN_DURATION, Config, ConfigError, config_toml
from solardeploy.modeling.name_tables import COMMAND_OUTPUTS, REPORT_FILE
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.request_fields import check_fields

OUTPUT_FILES = COMMAND_OUTPUTS["fit"]
FITTED_FILE, FIT_FILE, RESIDUALS_FILE, FIGURE_FILE = OUTPUT_FILES[:4]


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class FitRequest:
    """Fit ``params`` (dotted p entries) of ``config`` to the measured CSV ``data`` through the
    scenario ``scenario`` (default: the configuration's first scenario with friction and no
    attitude control); ``bounds``: "name=lower:upper" items over the schema's; ``drop_nan``: drop
    (and count) rows with a missing value instead of refusing the file."""

    config: Config
    data: Path
    params: tuple[str, ...]
    out: Path
    bounds: tuple[str, ...] = ()
    scenario: str | None = None
    drop_nan: bool = False
    workers: int = 0  #: parallel runs for the Jacobian (0: one per core)
    max_iterations: int = 50
    command_line: Sequence[str] = ()
    progress: Callable[[str], None] = _stderr
    model_provider: Callable[[Config], GeneratedModel] = find_model
    #: "name=value" items: a measured signal's standard deviation in its column's unit (every signal's
    #: when latch times or peaks are fitted; otherwise 1 in SI unless given)
    sigma: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types
        if self.workers < 0:
            raise ValueError(f"--workers = {self.workers}: must be >= 0 (0: one per core)")
        if self.max_iterations < 1:
            raise ValueError(f"--max-iter = {self.max_iterations}: must be >= 1")


@dataclass(frozen=True)
class FitResult:
    folder: Path
    model: str
    outcome: object  #: runtime.fitting.least_squares.FitOutcome
    measured: object  #: runtime.fitting.measured.MeasuredData
    fitted_config: Config
    written: tuple[Path, ...]


def parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """"name=lower:upper" items (either side may be empty: no bound); ValueError naming the item."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, sep, rest = item.partition("=")
        low, colon, high = rest.partition(":")
        try:
            bounds = (float(low) if low.strip() else -math.inf, float(high) if high.strip() else math.inf)
        except ValueError:
            bounds = None
        if not sep or not colon or bounds is None or any(math.isnan(b) for b in bounds):
            raise ValueError(f"--bounds {item!r}: must be NAME=LOWER:UPPER, e.g. friction.mu_static=0.05:0.5")
        out[name.strip()] = bounds
    return out


def parse_sigma(items: Sequence[str], measured) -> dict[str, float]:
    """"name=value" items, each a measured column's standard deviation in that column's unit, as SI
    values by name; ValueError naming an item that does not parse, is not a measured column or is not
    a positive finite number."""
    from solardeploy.runtime.fitting.least_squares import check_sigma
    from solardeploy.runtime.fitting.measured import SCALAR_UNITS, UNITS

    columns = [*measured.names, *measured.scalars]
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not sep or not (math.isfinite(value) and value > 0):
            raise ValueError(f"--sigma {item!r}: must be NAME=VALUE with VALUE > 0 in the column's unit, e.g. "
                             f"theta[0]=0.05 (deg, as its header says)")
        if name not in columns:
            raise ValueError(f"--sigma {item!r}: {name!r} is not a measured column; allowed: "
                             f"{', '.join(columns)}")
        if name in out:
            raise ValueError(f"--sigma {item!r}: {name!r} given twice")
        signal = name.partition("[")[0]
        out[name] = value * {**UNITS, **SCALAR_UNITS}[signal][measured.units[name]]
    check_sigma(measured, out)
    return out


def fit_scenario(config: Config, name: str | None) -> str:
    """The scenario the fit runs: ``name``, or the first runnable one with friction and no control."""
    from solardeploy.runtime.scenarios import scenario, scenarios_of, uncontrolled_scenarios

    if name is not None:
        sc = scenario(name, config)
        sc.check(config)
        if sc.control != "none":
            raise ValueError(f"--scenario {name}: a fit runs a ground test without attitude control; allowed: "
                             f"{', '.join(uncontrolled_scenarios(config))}")
        return name
    table = scenarios_of(config)
    for candidate in uncontrolled_scenarios(config):
        if table[candidate].friction:
            return candidate
    raise ValueError("no scenario of the configuration has friction and no attitude control; give --scenario")


def fitted_configuration(config: Config, names: Sequence[str], values: Sequence[float]) -> Config:
    """``config`` with the fitted entries set (validated as a file is)."""
    from solardeploy.runtime.fitting.synthetic import with_values

    return with_values(config, dict(zip(names, values, strict=True)))


def fit_into_folder(request: FitRequest) -> FitResult:
    """Read and check the data, fit, write the folder (module docstring)."""
    from solardeploy.runtime.fitting.least_squares import DeploymentResiduals, fit, fit_parameters
    from solardeploy.runtime.fitting.measured import read_measured
    from solardeploy.runtime.provenance import provenance, write_config
    from solardeploy.runtime.run_folder import check_output_folder, claim, finish_run
    from solardeploy.runtime.scenarios import scenario

    config = request.config
    travel = [(float(a), float(b)) for a, b in zip(config.hinges.stowed_angle, config.hinges.deployed_angle,
                                                   strict=True)]
    measured = read_measured(request.data, config.hinge_count, travel, request.drop_nan)
    bounds = parse_bounds(request.bounds)
    sigma = parse_sigma(request.sigma, measured)
    name = fit_scenario(config, request.scenario)
    if measured.t[-1] < MIN_DURATION:
        raise ConfigError(f"--data = {str(request.data)!r}: the samples end at t = {measured.t[-1]!r} s; a "
                          f"run lasts at least {MIN_DURATION:g} s")
    check_output_folder(request.out)
    model = request.model_provider(config)
    setup = scenario(name, config).setup(config, model)
    parameters = fit_parameters(model, setup.p, list(request.params), bounds)
    residuals = DeploymentResiduals(model, setup, measured, parameters, sigma,
                                    workers=request.workers or None)
    if measured.dropped_rows:
        request.progress(f"{request.data}: dropped {measured.dropped_rows} row(s) with a missing value "
                         "(--drop-nan)")
    request.progress(f"fitting {', '.join(request.params)} of {model.name} to {len(measured.t)} samples of "
                     f"{', '.join(measured.names)}"
                     f"{' and ' + ', '.join(measured.scalars) if measured.scalars else ''} ({residuals.size} "
                     f"residuals), scenario {name}, "
                     f"{residuals.workers} parallel runs")
    run = claim(request.out, "fit")
    try:
        try:
            outcome = fit(residuals, request.progress, request.max_iterations)
        except KeyboardInterrupt:
            residuals.cancel("interrupted")
            raise
        values = outcome.values.tolist()
        fitted = fitted_configuration(config, request.params, values)
        run.start()
        origin = provenance(model, list(request.command_line))
        document = fit_document(outcome, measured, name, model.name, str(request.data), sigma)
        from solardeploy.runtime.report.fit_page import fit_figure, fit_page

        figure = fit_figure(outcome, measured)
        written = [
            run.files.write_text(FITTED_FILE, config_toml(fitted, _fitted_header(outcome, origin))),
            run.files.write_text(FIT_FILE, json.dumps(document, indent=1, sort_keys=True, allow_nan=False)
                                 + "\n"),
            run.files.write_text(RESIDUALS_FILE, residuals_csv(outcome, measured)),
            run.files.write_bytes(FIGURE_FILE, figure),
            write_config(run.files, config, origin),
        ]
        written.append(run.files.write_text(REPORT_FILE, fit_page(document, origin, figure)))
        finish_run(run, written, {}, {"model": model.name, "provenance": origin, "scenario": name})
    finally:
        run.release()
    return FitResult(request.out, model.name, outcome, measured, fitted, tuple(written))


def _fitted_header(outcome, origin: dict) -> str:
    lines = [f"fitted by solardeploy {origin['solardeploy_version']}: {origin['command_line']}"]
    for par, v, e in zip(outcome.parameters, outcome.values, outcome.statistics.standard_errors, strict=True):
        lines.append(f"  {par.name} = {v:.10g} {par.unit} (standard error {e:.3g}; start {par.start:.10g})")
    for weak in outcome.statistics.weak_directions:
        lines.append(f"  not identifiable from these data: a combination of {', '.join(weak['parameters'])}")
    return "\n".join(lines)


def signal_residuals(outcome, measured) -> dict[str, dict[str, float]]:
    """Per signal: the RMS and largest residual (model - measured) in SI units, at the start and fitted."""
    out = {}
    for j, name in enumerate(measured.names):
        data = measured.signals[name]
        fitted, start = outcome.predicted.series[:, j] - data, outcome.start_predicted.series[:, j] - data
        out[name] = {"rms": float(np.sqrt(np.mean(fitted**2))), "max_abs": float(np.max(np.abs(fitted))),
                     "rms_start": float(np.sqrt(np.mean(start**2))), "unit": "rad" if name.startswith("theta[")
                     else "rad/s"}
    return out


def scalar_residuals(outcome, measured, sigma: dict[str, float]) -> dict[str, dict[str, float]]:
    """Per measured event or peak: measured, start and fitted model values, the fitted residual and
    its sigma, SI units."""
    from solardeploy.runtime.fitting.measured import SI_UNIT

    out = {}
    for j, name in enumerate(measured.scalars):
        value, fitted = measured.scalars[name], float(outcome.predicted.scalars[j])
        out[name] = {"measured": value, "start": float(outcome.start_predicted.scalars[j]), "fitted": fitted,
                     "residual": fitted - value, "sigma": sigma[name], "unit": SI_UNIT[name.partition("[")[0]]}
    return out


def fit_document(outcome, measured, scenario_name: str, model: str, data: str,
                 sigma: dict[str, float] | None = None) -> dict:
    """fit.json's content (strict JSON: an unbounded standard error is null)."""
    stats = outcome.statistics

    def finite(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    return {
        "model": model, "scenario": scenario_name, "data": data, "samples": len(measured.t),
        "signals": measured.names, "dropped_rows": measured.dropped_rows,
        "parameters": [{"name": p.name, "unit": p.unit, "start": p.start, "value": float(v),
                        "standard_error": finite(e), "lower": finite(p.lower), "upper": finite(p.upper)}
                       for p, v, e in zip(outcome.parameters, outcome.values, stats.standard_errors,
                                          strict=True)],
        "correlation": [[finite(v) for v in row] for row in stats.correlation],
        "singular_values": stats.singular_values.tolist(),
        "identifiability": {"threshold_ratio": _threshold(), "weak_directions": stats.weak_directions},
        "residual_rms": stats.residual_rms, "degrees_of_freedom": stats.degrees_of_freedom,
        "cost_start": outcome.cost_start, "cost": outcome.cost, "function_evaluations": outcome.iterations,
        "status": outcome.status, "rejected_trials": list(outcome.rejected),
        "runs": outcome.evaluations.runs, "jacobian_runs": outcome.evaluations.jacobian_runs,
        "jacobians": outcome.evaluations.jacobians, "wall_time_s": outcome.wall_time,
        "residuals": signal_residuals(outcome, measured),
        "events_and_peaks": scalar_residuals(outcome, measured, sigma or {}),
        "sigma": dict(sigma or {}),
        "method": "scipy.optimize.least_squares (trf), Jacobian by central differences of the C core in "
                  "parallel runs (runtime/fitting/least_squares.py)",
    }


def _threshold() -> float:
    from solardeploy.runtime.fitting.least_squares import IDENTIFIABLE_RATIO

    return IDENTIFIABLE_RATIO


def residuals_csv(outcome, measured) -> str:
    """t, then for each signal the measured, fitted and residual values in the data's own unit."""
    factors = {"rad": 1.0, "deg": 180.0 / math.pi, "rad/s": 1.0, "deg/s": 180.0 / math.pi}
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    header = ["t [s]"]
    for name in measured.names:
        unit = measured.units[name]
        header += [f"{name} measured [{unit}]", f"{name} fitted [{unit}]", f"{name} residual [{unit}]"]
    writer.writerow(header)
    for i, t in enumerate(measured.t):
        row = [repr(float(t))]
        for j, name in enumerate(measured.names):
            f = factors[measured.units[name]]
            data, model = measured.signals[name][i] * f, outcome.predicted.series[i, j] * f
            row += [repr(float(data)), repr(float(model)), repr(float(model - data))]
        writer.writerow(row)
    return out.getvalue()
