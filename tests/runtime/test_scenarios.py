"""The scenario registry: one row per scenario, whose setup is all a run needs."""

from __future__ import annotations

import numpy as np

from solardeploy.modeling.config import load_config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenario_table import SCENARIO_NAMES, SCENARIO_TABLE
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario, run_scenario


def test_every_row_is_a_scenario_of_the_models_control_modes():
    model = ensure_model(load_config())
    assert tuple(SCENARIOS) == SCENARIO_NAMES == tuple(row[0] for row in SCENARIO_TABLE)
    for sc in SCENARIOS.values():
        assert sc.control in model.control_modes


def test_setup_switches_off_exactly_the_laws_friction_entries():
    cfg = load_config()
    model = ensure_model(cfg)
    nominal = parameter_vector(cfg, model)
    free, friction = SCENARIOS["free"].setup(cfg, model), SCENARIOS["friction"].setup(cfg, model)
    assert np.array_equal(friction.p, nominal)
    names = friction_law(cfg.friction.law).zero_friction
    zeroed = {model.parameter_position(e) for e in model.parameter_names
              if any(e == n or e.startswith(f"{n}[") for n in names)}
    changed = set(np.nonzero(free.p != nominal)[0])
    assert changed <= zeroed and all(free.p[i] == 0.0 for i in zeroed)
    assert np.any(nominal[sorted(zeroed)] != 0.0)  # the check is not vacuous
    assert free.duration == cfg.scenario.duration and free.control == "none"
    assert np.array_equal(free.x0[model.state_slice("theta")], cfg.scenario.initial_angles)


def test_evaluate_scenario_summarises_the_run_it_made():
    cfg = load_config()
    result = evaluate_scenario(cfg, SCENARIOS["friction_pd"])
    tr = run_scenario(cfg, SCENARIOS["friction_pd"])
    assert np.array_equal(result.trajectory.x[-1], tr.x[-1])  # the same run, deterministic
    assert result.summary["first_latch_time_s"] == [float(t) for t in tr.latch_time]
    assert result.summary["min_motorization_ratio"] is not None  # with the configuration's margins
