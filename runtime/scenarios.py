"""The deployment scenarios (the registry: modeling/name_tables.py BUILT_IN_SCENARIOS) and what a run of each
needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.checks import ConfigError
from solardeploy.modeling.config import Config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.modeling.name_tables import BUILT_IN_SCENARIOS, DEFAULT_SCENARIOS, TWO_WING_SCENARIOS
from solardeploy.modeling.results import RunSummary
from solardeploy.runtime.integrate import IntegratorOptions, RunMonitor, Trajectory, simulate
from solardeploy.runtime.metrics import Series, derived_series, summary
from solardeploy.runtime.model_store import GeneratedModel, find_model, parameter_vector


@dataclass(frozen=True)
class RunSetup:
    """What one run of a scenario needs: p, the initial state, the duration [s], the control mode
    (a name of the model's control_modes) and the control law's sample time [s] (0: continuous)."""

    p: np.ndarray
    x0: np.ndarray
    duration: float
    control: str
    sample_time: float
    #: (until t [s], p before t), in time order: the run starts with the first p and takes each next one
    #: at the earlier's time, ``p`` after the last (a stuck root hinge released, wings.release_delay)
    schedule: tuple[tuple[float, np.ndarray], ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A named combination of hinge friction on/off and a controller: one registry entry, whose
    :meth:`setup` is all a run needs (simulate, Monte Carlo, tuning and the CLI call it alike)."""

    name: str
    title: str
    friction: bool
    control: str  #: a control mode of the model: 'none', 'pd', 'fuzzy' or 'fuzzy_smooth'
    lagging_wing: bool = False  #: two wings: the last one's friction times scenario.lagging_friction_factor
    initial_angles: tuple[float, ...] | None = None  #: rad; None: the configuration's scenario.initial_angles
    duration: float | None = None  #: s; None: the configuration's scenario.duration

    def check(self, config: Config) -> None:
        """ValueError naming the scenario when the configuration cannot run it: attitude control on a
        clamped bus (``bus.fixed``), a lagging wing with one wing."""
        if config.bus.fixed and self.control != "none":
            raise ValueError(f"scenario {self.name!r} uses attitude control ({self.control}), but bus.fixed = "
                             f"true (a ground test: the bus is clamped); allowed: "
                             f"{', '.join(uncontrolled_scenarios(config))}")
        if any(release_delays(config)) and not self.friction:
            raise ValueError(f"scenario {self.name!r} has no friction, and wings.release_delay holds a root "
                             f"hinge by its friction: choose a scenario with friction or set the delays to 0")
        if self.lagging_wing and config.wings.count < 2:
            raise ValueError(f"scenario {self.name!r} scales one wing's friction: it needs two wings "
                             f"(wings.count = {config.wings.count}; use --wings 2)")

    def check_friction(self, config: Config) -> None:
        """ConfigError naming the keys when the scenario has hinge friction but the law's levels are
        all zero (e.g. ``friction.law = "torque"`` with no torque levels set): the run would be
        frictionless without a word. A frictionless run is asked for by a scenario without
        friction (``free``, or a ``[[scenario.extra]]`` with ``friction = false``)."""
        if not self.friction:
            return
        law = friction_law(config.friction.law)
        values = {name: getattr(config.section(name.split(".")[0]), name.split(".")[1])
                  for name in law.zero_friction}
        if all(_all_zero(v) for v in values.values()):
            shown = ", ".join(f"{n} = {_shown(v)}" for n, v in values.items())
            raise ConfigError(f"scenario {self.name!r} has hinge friction, but friction.law = "
                              f"{config.friction.law!r} has every level zero ({shown}): the run would be "
                              "frictionless; set the levels (e.g. --set friction.static_torque=0.05), or run a "
                              "scenario without friction (free, or a [[scenario.extra]] with friction = false)")

    def setup(self, config: Config, model: GeneratedModel) -> RunSetup:
        """p with the friction switched off when the scenario says so, the initial state (the
        scenario's angles or the configuration's), the duration and sample time, and this scenario's
        control mode; ValueError where the configuration cannot run it (:meth:`check`)."""
        self.check(config)
        self.check_friction(config)
        x0 = initial_state(config, model, self.initial_angles)
        duration = config.scenario.duration if self.duration is None else self.duration
        p = scenario_parameters(config, model, self)
        return RunSetup(p, x0, duration, self.control, config.control.sample_time,
                        release_schedule(config, model, p, duration))


#: every built-in scenario by name (the rows of modeling/name_tables.py BUILT_IN_SCENARIOS)
SCENARIOS: dict[str, Scenario] = {row.name: Scenario(row.name, row.title, row.friction, row.control,
                                                     row.lagging_wing) for row in BUILT_IN_SCENARIOS}


def scenarios_of(config: Config | None) -> dict[str, Scenario]:
    """The built-in scenarios and the configuration's own (``[[scenario.extra]]``), by name."""
    out = dict(SCENARIOS)
    for extra in config.scenario.extra if config is not None else ():
        title = (f"(user) {extra.name}: friction {'on' if extra.friction else 'off'}, control {extra.control}")
        out[extra.name] = Scenario(extra.name, title, extra.friction, extra.control, False,
                                   extra.initial_angles, extra.duration)
    return out


def _runnable(sc: Scenario, config: Config) -> bool:
    try:
        sc.check(config)
    except ValueError:
        return False
    return True


def uncontrolled_scenarios(config: Config) -> list[str]:
    """The scenarios without attitude control (all that a clamped bus can run)."""
    return [name for name, sc in scenarios_of(config).items()
            if sc.control == "none" and (config.wings.count > 1 or not sc.lagging_wing)]


def left_out_scenarios(config: Config) -> dict[str, str]:
    """The configuration's own scenarios (``[[scenario.extra]]``) that the default run leaves out,
    each with the reason (e.g. attitude control on a clamped bus)."""
    own = scenarios_of(config)
    out = {}
    for extra in config.scenario.extra:
        try:
            own[extra.name].check(config)
        except ValueError as exc:
            out[extra.name] = str(exc)
    return out


def default_scenarios(config: Config) -> list[str]:
    """What ``simulate`` runs without --scenario: the built-in defaults (those without control for a
    clamped bus), then the configuration's own scenarios."""
    defaults = DEFAULT_SCENARIOS + (TWO_WING_SCENARIOS if config.wings.count > 1 else ())
    built_in = [n for n in defaults if _runnable(SCENARIOS[n], config)]
    own = scenarios_of(config)
    return built_in + [e.name for e in config.scenario.extra if _runnable(own[e.name], config)]


def scenario(name: str, config: Config | None = None) -> Scenario:
    """The scenario called ``name`` (built in, or declared in ``config``); a clear error naming the
    allowed ones otherwise."""
    known = scenarios_of(config)
    if name not in known:
        raise ValueError(f"scenario = {name!r}: allowed {', '.join(known)}")
    return known[name]


#: a stuck root hinge's friction, times its own (wings.release_delay): a seized hinge creeps at about
#: 1e-4 of its stick creep (tanh regularisation), 1e-7 rad/s at the reference values
STUCK_FRICTION_FACTOR = 1e4


def _all_zero(value: object) -> bool:
    return all(float(v) == 0.0 for v in value) if isinstance(value, tuple | list) else float(value) == 0.0


def _shown(value: object) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in value) + "]" if isinstance(value, tuple | list) else \
        f"{float(value):g}"


def release_delays(config: Config) -> list[float]:
    """wings.release_delay as one value per wing, s."""
    value = config.wings.release_delay
    return list(value) if isinstance(value, tuple | list) else [float(value)] * config.wings.count


def release_schedule(config: Config, model: GeneratedModel, p: np.ndarray, duration: float
                     ) -> tuple[tuple[float, np.ndarray], ...]:
    """The p schedule of the stuck root hinges (:class:`RunSetup`): until each wing's release
    delay its root hinge's friction.factor times STUCK_FRICTION_FACTOR."""
    delays = release_delays(config)
    roots = model.structure.root_hinges
    out = []
    for t in sorted({d for d in delays if 0.0 < d < duration}):
        held = p.copy()
        for w, d in enumerate(delays):
            if d >= t:  # still stuck in the interval that ends at t
                held[model.parameter_position(f"friction.factor[{roots[w]}]")] *= STUCK_FRICTION_FACTOR
        out.append((t, held))
    return tuple(out)


def scenario_parameters(config: Config, model: GeneratedModel, sc: Scenario) -> np.ndarray:
    """p of the configuration, with the friction switched off when the scenario says so, and for a
    lagging wing the last wing's ``friction.factor`` entries times scenario.lagging_friction_factor."""
    p = parameter_vector(config, model).copy()
    if sc.lagging_wing:
        structure = model.structure
        for k in structure.hinges(structure.wings - 1):
            p[model.parameter_position(f"friction.factor[{k}]")] *= config.scenario.lagging_friction_factor
    if not sc.friction:
        # the law's own list of entries that, all zero, make its friction torque vanish
        for name in friction_law(config.friction.law).zero_friction:
            for entry in model.parameter_names:  # a name, or an array's name: each of its entries
                if entry == name or entry.startswith(f"{name}["):
                    p[model.parameter_position(entry)] = 0.0
    return p


def initial_state(config: Config, model: GeneratedModel,
                  initial_angles: tuple[float, ...] | None = None) -> np.ndarray:
    """Bus at rest at the origin with identity attitude (a clamped bus has no such states), hinges
    at ``initial_angles`` (rad; default the configuration's scenario.initial_angles)."""
    angles = config.scenario.initial_angles if initial_angles is None else initial_angles
    return np.array(model.structure.start_state(model.block_ranges, angles))


def simulate_setup(model: GeneratedModel, setup: RunSetup, options: IntegratorOptions | None = None,
                   monitor: RunMonitor | None = None) -> Trajectory:
    """Simulate one :class:`RunSetup` (``monitor``: progress and cancellation, see :class:`RunMonitor`)."""
    return simulate(model, setup.p, setup.x0, setup.duration, setup.control, setup.sample_time, options,
                    monitor, setup.schedule)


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
    summary: RunSummary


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
