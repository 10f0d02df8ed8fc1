"""The scenario registry: one row per scenario, whose setup is all a run needs."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.modeling.config import load_config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.modeling.name_tables import BUILT_IN_SCENARIOS
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario, run_scenario


def test_every_row_is_a_scenario_of_the_models_control_modes():
    model = ensure_model(load_config())
    assert tuple(SCENARIOS) == BUILT_IN_SCENARIOS.names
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


def _with_extra(*entries: dict):
    from solardeploy.modeling.config import load_config

    return load_config(None, {"scenario": {"extra": list(entries)}})


def test_a_scenario_declared_in_the_configuration_runs_with_its_own_angles_and_duration():
    from solardeploy.runtime.scenarios import default_scenarios, scenario

    cfg = _with_extra({"name": "half_open", "friction": True, "control": "pd",
                       "initial_angles": [0.5, 1.0, 1.0, 1.0], "duration": 12.0})
    assert default_scenarios(cfg)[-1] == "half_open"
    sc = scenario("half_open", cfg)
    assert (sc.friction, sc.control) == (True, "pd")
    result = evaluate_scenario(cfg, sc)
    tr = result.trajectory
    theta = result.model.state_slice("theta")
    assert tr.t[-1] == pytest.approx(12.0, abs=1e-12)
    assert np.array_equal(tr.x[0, theta], [0.5, 1.0, 1.0, 1.0])
    assert result.summary["control_abs_integral_Nms"] > 0.0  # the PD law acted
    # the same motion as the built-in scenario of that friction and control, started there
    base = evaluate_scenario(load_config(None, {"scenario": {"initial_angles": [0.5, 1.0, 1.0, 1.0],
                                                             "duration": 12.0}}), SCENARIOS["friction_pd"])
    assert np.array_equal(base.trajectory.x[-1], tr.x[-1])
    with pytest.raises(ValueError, match=r"allowed free, friction.*half_open"):
        scenario("no_such", cfg)


@pytest.mark.parametrize("entry, message", [
    ({"name": "free", "friction": True, "control": "none"}, r"scenario\.extra\[0\]\.name = 'free'.*built-in"),
    ({"name": "x", "friction": "yes", "control": "none"}, r"scenario\.extra\[0\]\.friction = 'yes'"),
    ({"name": "x", "friction": True, "control": "lqr"}, r"scenario\.extra\[0\]\.control = 'lqr'.*none, pd"),
    ({"name": "x", "friction": True, "control": "none", "initial_angles": [0.0, 0.0]},
     r"initial_angles = \[0.0, 0.0\]: must be a list of 4"),
    ({"name": "x", "friction": True, "control": "none", "initial_angles": [0.0, 0.0, 0.0, 3.2]},
     r"scenario\.extra\[0\]\.initial_angles\[3\] = 3.2: must be within the travel"),
    ({"name": "x", "friction": True, "control": "none", "duration": -1.0}, r"scenario\.extra\[0\]\.duration"),
    ({"name": "x", "friction": True}, r"scenario\.extra\[0\]\.control.*required"),
    ({"name": "x", "friction": True, "control": "none", "speed": 2}, r"scenario\.extra\[0\]\.speed.*unknown"),
])
def test_a_bad_declared_scenario_is_refused_by_its_key(entry, message):
    from solardeploy.modeling.config import ConfigError

    with pytest.raises(ConfigError, match=message):
        _with_extra(entry)


