"""The flight prediction beside a ground test: the same array with the bus free-floating and the rig
(gravity, supports) and the air removed (modeling/config.py ``flight_configuration``), its default
scenarios run after the ground scenarios of ``simulate``, and their summaries recorded in
summary.json under ``flight_prediction`` so that the report shows the two side by side
(runtime/report/html.py): deployment time, latch times, latch-up rates, hinge loads, attitude.

A configuration is a ground test when its bus is clamped and it has a rig: gravity or air
(:func:`is_ground_test`); ``simulate`` then adds the prediction unless told not to, and adds it to
any clamped bus when asked.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping

from solardeploy.modeling.config import Config, flight_configuration
from solardeploy.modeling.results import RunSummary
from solardeploy.runtime.integrate import IntegrationError, IntegratorOptions
from solardeploy.runtime.model_store import GeneratedModel

#: what the flight configuration changes, in the words the report and the console use
CHANGES = ("the bus free-floating (it is clamped on the rig), no gravity and no supports, vacuum; "
           "everything else as the ground configuration gives it")


def is_ground_test(config: Config) -> bool:
    """The bus is clamped and the configuration has a rig: gravity, or air around the panels."""
    return bool(config.bus.fixed and (any(g != 0.0 for g in config.rig.gravity) or config.air.density > 0.0))


def check_flight_prediction(config: Config, asked: bool | None) -> bool:
    """Whether ``simulate`` adds the flight prediction: ``asked`` (None: for a ground test). Asking
    for it on a free-floating bus is refused (ValueError): that run is already the flight."""
    if asked is None:
        return is_ground_test(config)
    if asked and not config.bus.fixed:
        raise ValueError("--flight-prediction: the bus is free-floating (bus.fixed = false), so this run is "
                         "already the flight; the prediction is made of a ground test (bus.fixed = true)")
    return bool(asked)


def flight_prediction(config: Config, options: IntegratorOptions, max_wall: float,
                      model_provider: Callable[[Config], GeneratedModel],
                      on_summary: Callable[[str, str, RunSummary], None] | None = None) -> dict:
    """The flight configuration's default scenarios run side by side, as summary.json's
    ``flight_prediction`` record: the model, what changed, each scenario's title and summary, and
    the scenarios that failed (time and reason)."""
    from solardeploy.runtime.metrics import derived_series, summary
    from solardeploy.runtime.native.simulation_library import simulation_library
    from solardeploy.runtime.scenarios import default_scenarios, scenario
    from solardeploy.runtime.side_by_side import run_side_by_side

    flight = flight_configuration(config)
    scenarios = [scenario(n, flight) for n in default_scenarios(flight)]
    print(f"solardeploy: the flight prediction: {', '.join(sc.name for sc in scenarios)} with {CHANGES} "
          f"({flight.model_name})", file=sys.stderr, flush=True)
    model = model_provider(flight)
    simulation_library(model)
    summaries: dict[str, RunSummary] = {}

    def summarise(name: str, tr) -> None:
        if isinstance(tr, IntegrationError):
            return
        sc = next(s for s in scenarios if s.name == name)
        p = sc.setup(flight, model).p
        summaries[name] = summary(model, p, tr, derived_series(model, p, tr), flight.margins)
        if on_summary is not None:
            on_summary(name, f"flight prediction: {sc.title}", summaries[name])

    results = run_side_by_side(flight, scenarios, options, max_wall, on_finished=summarise)
    failed = {sc.name: {"reason": results[sc.name].reason, "t_s": results[sc.name].t}
              for sc in scenarios if isinstance(results[sc.name], IntegrationError)}
    return {"model": model.name, "changes": CHANGES,
            "titles": {sc.name: sc.title for sc in scenarios},
            "order": [sc.name for sc in scenarios],
            "scenarios": {sc.name: summaries[sc.name].to_json() for sc in scenarios if sc.name in summaries},
            "failed": failed}


def prediction_summaries(record: Mapping) -> dict[str, RunSummary]:
    """The flight prediction's summaries of a summary.json record, in the order they were run."""
    order = [n for n in record.get("order", []) if n in record["scenarios"]]
    order += [n for n in record["scenarios"] if n not in order]
    return {n: RunSummary.from_json(record["scenarios"][n]) for n in order}
