"""One Monte Carlo run, and a batch of them as one task for a worker (serial or Dask).

Everything a task needs travels in a :class:`SweepSpec` (plain data: the configuration as a
TOML-layout dict, the dispersions, the scenario name, integrator options, the seed, the wall
budget and a function that finds the model): nothing unpicklable crosses to a worker. A worker
process finds (or, through ``model_provider``, generates) the model and builds its compiled
library once, then keeps both for every later task. A run that fails is a record with its reason.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from solardeploy.modeling.config import Config, ConfigError, config_from_dict
from solardeploy.modeling.results import OUTCOMES, outcomes_of
from solardeploy.runtime.integrate import (
    IntegrationCancelledError,
    IntegrationError,
    IntegratorOptions,
    RunMonitor,
)
from solardeploy.runtime.margins import CURVE_POINTS
from solardeploy.runtime.metrics import derived_series, hinge_margins_of, summary
from solardeploy.runtime.model_store import GeneratedModel, find_model, parameter_vector
from solardeploy.runtime.montecarlo.dispersions import Dispersion, run_sample, sampled_config
from solardeploy.runtime.native.simulation_library import simulation_library
from solardeploy.runtime.scenarios import scenario, simulate_setup


@dataclass(frozen=True)
class SweepSpec:
    """What every run of a sweep shares (picklable)."""

    config: dict  #: TOML layout (Config.to_dict())
    dispersions: tuple[Dispersion, ...]
    scenario: str
    options: IntegratorOptions
    seed: int
    max_wall: float  #: s, wall-clock budget of one run
    model_provider: Callable[[Config], GeneratedModel] | None = None  #: default: find_model


#: status of a run stopped by its wall-clock budget: no outcome, excluded from the probabilities
INCOMPLETE = "incomplete"


def definition_body(spec: SweepSpec) -> dict[str, Any]:
    """What makes two sweeps the same sweep (the run count aside)."""
    return {"config": spec.config, "dispersions": [dataclasses.asdict(d) for d in spec.dispersions],
            "scenario": spec.scenario, "options": dataclasses.asdict(spec.options), "seed": spec.seed}


def definition_digest(spec: SweepSpec) -> str:
    """SHA-256 of :func:`definition_body`: sweep.json holds it and so does every run record."""
    return _digest_of(json.dumps(definition_body(spec), sort_keys=True))


@cache
def _digest_of(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


#: outcome columns of runs.csv besides the per-hinge ones: (name, unit), the results table's
SCALAR_OUTCOMES = tuple((o.name, o.unit) for o in OUTCOMES if not o.per_hinge)
#: per-hinge outcome columns: (name, unit)
HINGE_OUTCOMES = tuple((o.name, o.unit) for o in OUTCOMES if o.per_hinge)


def _config(spec: SweepSpec) -> Config:
    return _config_from(json.dumps(spec.config, sort_keys=True))


@cache
def _config_from(text: str) -> Config:
    return config_from_dict(json.loads(text))


def _model(spec: SweepSpec, cfg: Config) -> GeneratedModel:
    return (spec.model_provider or find_model)(cfg)


def nominal_values(spec: SweepSpec) -> dict[str, float]:
    """The nominal value of every dispersed entry (from the configuration's p)."""
    cfg = _config(spec)
    model = _model(spec, cfg)
    p = parameter_vector(cfg, model)
    return {d.name: float(p[model.parameter_position(d.name)]) for d in spec.dispersions}


class WallBudgetExceededError(Exception):
    """A run that ended after its wall-clock budget although the budget's stop did not reach it (the
    timer thread woke late): incomplete like one the stop cut, so the budget does not depend on
    when a thread is scheduled."""

    def __init__(self, reason: str, t: float) -> None:
        super().__init__(reason)
        self.reason, self.t = reason, t


def _simulate_within_budget(spec: SweepSpec, model: GeneratedModel, cfg: Config):
    setup = scenario(spec.scenario, cfg).setup(cfg, model)
    simulation_library(model)  # built or loaded before the clock starts: not charged to the run
    monitor = RunMonitor()
    reason = f"wall-clock budget of {spec.max_wall:g} s exceeded"
    timer = threading.Timer(spec.max_wall, monitor.cancel, (reason,))
    timer.daemon = True
    started = time.perf_counter()
    timer.start()
    try:
        tr = simulate_setup(model, setup, spec.options, monitor)
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - started
    if elapsed > spec.max_wall:
        raise WallBudgetExceededError(f"{reason} (the run took {elapsed:.3g} s)", float(tr.t[-1]))
    return setup.p, tr


def run_one(spec: SweepSpec, index: int, nominal: dict[str, float],
            model: GeneratedModel | None = None) -> dict[str, Any]:
    """The record of run ``index``: its sampled values, outcomes, margin curves and status.

    ``model``: the generated model of the batch's structure, looked up (and its files verified)
    once per batch; the run looks it up itself when none is given or its structure differs."""
    t0 = time.perf_counter()
    values = run_sample(spec.seed, index, spec.dispersions, nominal)
    record: dict[str, Any] = {"run": index, "sweep": definition_digest(spec), "status": "ok", "reason": "",
                              "samples": values}
    try:
        cfg = sampled_config(_config(spec), values)
    except ConfigError as exc:
        record.update(status="invalid sample", reason=str(exc))
        return record
    if model is None or model.name != cfg.model_name:
        model = _model(spec, cfg)
    try:
        p, tr = _simulate_within_budget(spec, model, cfg)
    except IntegrationCancelledError as exc:
        record.update(status=INCOMPLETE, reason=f"{exc.reason} at t = {exc.t:.3f} s; {exc.diagnosis}")
        return record
    except WallBudgetExceededError as exc:
        record.update(status=INCOMPLETE, reason=f"{exc.reason}, ending at t = {exc.t:.3f} s")
        return record
    except IntegrationError as exc:
        record.update(status="failed", reason=f"{exc.reason} at t = {exc.t:.3f} s; {exc.diagnosis}")
        return record
    series = derived_series(model, p, tr)
    s = summary(model, p, tr, series, cfg.margins)
    margins = hinge_margins_of(tr, series, cfg.margins)
    outcomes = outcomes_of(s)
    record["outcomes"] = outcomes
    record["margin_curves"] = [[float(v) for v in m.curve] for m in margins]
    if not s.all_latched_and_stay_latched:
        record.update(status="not latched", reason=s.latch_failure)
    record["wall_time_s"] = time.perf_counter() - t0
    return record


def run_batch(spec: SweepSpec, indices: Sequence[int]) -> list[dict[str, Any]]:
    """Records of the runs ``indices`` (one task of a sweep)."""
    nominal = nominal_values(spec)
    model = _model(spec, _config(spec))  # dispersions change parameters, never the structure
    simulation_library(model)  # the first task of a process loads it here, outside any run's budget
    return [run_one(spec, i, nominal, model) for i in indices]


def csv_columns(n_hinges: int, dispersions: Sequence[Dispersion],
                units: Mapping[str, str] | None = None) -> list[str]:
    """Header of runs.csv: ``name [unit]``; ``units``: each parameter's unit by its dotted name (the
    model's manifest), for the sampled columns."""
    units = units or {}
    heads = ["run [1]", "status [-]"] + [f"sample:{d.name} [{units.get(d.name, '-')}]" for d in dispersions]
    heads += [f"{key} [{unit}]" for key, unit in SCALAR_OUTCOMES]
    heads += [f"{key}[{k}] [{unit}]" for key, unit in HINGE_OUTCOMES for k in range(n_hinges)]
    return [*heads, "reason [-]"]


def csv_row(record: dict[str, Any], n_hinges: int, dispersions: Sequence[Dispersion]) -> list[str]:
    out = record.get("outcomes")
    row = [str(record["run"]), record["status"]] + [repr(record["samples"][d.name]) for d in dispersions]
    if out is None:
        row += [""] * (len(SCALAR_OUTCOMES) + n_hinges * len(HINGE_OUTCOMES))
    else:
        row += [repr(float(out[key])) for key, _ in SCALAR_OUTCOMES]
        row += [repr(float(out[key][k])) for key, _ in HINGE_OUTCOMES for k in range(n_hinges)]
    return [*row, record["reason"]]


CURVE_FRACTIONS = np.linspace(0.0, 1.0, CURVE_POINTS)
