"""The deployment scenarios of ``solardeploy simulate`` and how each one sets p and the controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.runtime.integrate import IntegratorOptions, RunMonitor, Trajectory, simulate
from solardeploy.runtime.model_store import GeneratedModel, find_model, parameter_vector


@dataclass(frozen=True)
class Scenario:
    """A named combination of hinge friction on/off and a controller."""

    name: str
    title: str
    friction: bool
    control: str  #: 'none', 'pd' or 'fuzzy'


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("free", "(1) no friction, no control", friction=False, control="none"),
    Scenario("friction", "(2) friction, no control", friction=True, control="none"),
    Scenario("friction_pd", "(3) friction + PD", friction=True, control="pd"),
    Scenario("friction_fuzzy", "(4) friction + fuzzy adaptive PD", friction=True, control="fuzzy"),
    Scenario("friction_fuzzy_smooth", "(4s) friction + smooth fuzzy PD (the tuning variant)",
             friction=True, control="fuzzy_smooth"),
)}
DEFAULT_SCENARIOS = ("free", "friction", "friction_pd", "friction_fuzzy")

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
            p[model.parameter_position(name)] = 0.0
    return p


def initial_state(config: Config, model: GeneratedModel) -> np.ndarray:
    """Bus at rest at the origin with identity attitude, hinges at the scenario's initial angles."""
    x0 = np.zeros(model.n_x)
    x0[model.state_slice("quat").start] = 1.0  # w: identity attitude
    x0[model.state_slice("theta")] = config.scenario.initial_angles
    return x0


def run_scenario(config: Config, sc: Scenario, options: IntegratorOptions | None = None,
                 monitor: RunMonitor | None = None) -> Trajectory:
    """Simulate one scenario of the configuration over scenario.duration (``monitor``: progress
    and cancellation, see :class:`RunMonitor`)."""
    model = find_model(config)
    p = scenario_parameters(config, model, sc)
    return simulate(model, p, initial_state(config, model), config.scenario.duration, sc.control,
                    config.control.sample_time, options, monitor)
