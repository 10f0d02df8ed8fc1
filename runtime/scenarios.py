"""The deployment scenarios (the registry: runtime/scenario_table.py) and what a run of each needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.runtime.integrate import IntegratorOptions, RunMonitor, Trajectory, simulate
from solardeploy.runtime.metrics import Series, derived_series, summary
from solardeploy.runtime.model_store import GeneratedModel, find_model, parameter_vector
from solardeploy.runtime.scenario_table import DEFAULT_SCENARIOS, SCENARIO_TABLE  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class RunSetup:
    """What one run of a scenario needs: p, the initial state, the duration [s], the control mode
    (a name of the model's control_modes) and the control law's sample time [s] (0: continuous)."""

    p: np.ndarray
    x0: np.ndarray
    duration: float
    control: str
    sample_time: float


@dataclass(frozen=True)
class Scenario:
    """A named combination of hinge friction on/off and a controller: one registry entry, whose
    :meth:`setup` is all a run needs (simulate, Monte Carlo, tuning and the CLI call it alike)."""

    name: str
    title: str
    friction: bool
    control: str  #: a control mode of the model: 'none', 'pd', 'fuzzy' or 'fuzzy_smooth'

    def setup(self, config: Config, model: GeneratedModel) -> RunSetup:
        """p with the friction switched off when the scenario says so, the configuration's initial
        state, duration and sample time, and this scenario's control mode."""
        return RunSetup(scenario_parameters(config, model, self), initial_state(config, model),
                        config.scenario.duration, self.control, config.control.sample_time)


#: every scenario by name (the rows of runtime/scenario_table.py)
SCENARIOS: dict[str, Scenario] = {row[0]: Scenario(*row) for row in SCENARIO_TABLE}


def scenario(name: str) -> Scenario:
    """The scenario called ``name``; a clear error naming the allowed ones otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario = {name!r}: allowed {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def scenario_parameters(config: Config, model: GeneratedModel, sc: Scenario) -> np.ndarray:
    """p of the configuration, with the friction switched off when the scenario says so."""
    p = parameter_vector(config, model).copy()
    if not sc.friction:
        # the law's own list of entries that, all zero, make its friction torque vanish
        for name in friction_law(config.friction.law).zero_friction:
            for entry in model.parameter_names:  # a name, or an array's name: each of its entries
                if entry == name or entry.startswith(f"{name}["):
                    p[model.parameter_position(entry)] = 0.0
    return p


def initial_state(config: Config, model: GeneratedModel) -> np.ndarray:
    """Bus at rest at the origin with identity attitude, hinges at the scenario's initial angles."""
    x0 = np.zeros(model.n_x)
    x0[model.state_slice("quat").start] = 1.0  # w: identity attitude
    x0[model.state_slice("theta")] = config.scenario.initial_angles
    return x0


def simulate_setup(model: GeneratedModel, setup: RunSetup, options: IntegratorOptions | None = None,
                   monitor: RunMonitor | None = None) -> Trajectory:
    """Simulate one :class:`RunSetup` (``monitor``: progress and cancellation, see :class:`RunMonitor`)."""
    return simulate(model, setup.p, setup.x0, setup.duration, setup.control, setup.sample_time, options,
                    monitor)


def run_scenario(config: Config, sc: Scenario, options: IntegratorOptions | None = None,
                 monitor: RunMonitor | None = None) -> Trajectory:
    """Simulate one scenario of the configuration over scenario.duration."""
    model = find_model(config)
    return simulate_setup(model, sc.setup(config, model), options, monitor)


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario run with what the summaries need: its model, setup, trajectory, the derived
    series at every sample and the printed/JSON summary."""

    model: GeneratedModel
    setup: RunSetup
    trajectory: Trajectory
    series: Series
    summary: dict


def evaluate_scenario(config: Config, sc: Scenario, options: IntegratorOptions | None = None,
                      with_margins: bool = True) -> ScenarioResult:
    """Run ``sc`` and summarise it (the motorization margin of the configuration's [margins] when
    ``with_margins``): the one body behind the CLI's, tuning's and the comparisons' runs."""
    model = find_model(config)
    setup = sc.setup(config, model)
    tr = simulate_setup(model, setup, options or IntegratorOptions())
    series = derived_series(model, setup.p, tr)
    margins = config.margins if with_margins else None
    return ScenarioResult(model, setup, tr, series, summary(model, setup.p, tr, series, margins))
