"""The flight prediction beside a ground test (runtime/flight_prediction.py) and the latch-up rate
of the summary (runtime/metrics.py latch_up_rates)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import pytest

import solardeploy
from solardeploy.modeling.config import flight_configuration, load_config, load_config_for
from solardeploy.runtime.flight_prediction import check_flight_prediction, is_ground_test
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.metrics import latch_up_rates
from solardeploy.runtime.scenarios import evaluate_scenario, scenario
from solardeploy.runtime.studies.simulate import SimulateRequest, simulate_into_folder

GROUND_RIG = Path(solardeploy.__file__).parent / "examples" / "arrays" / "ground_rig.toml"


def test_a_ground_run_records_the_flight_prediction_and_the_report_shows_both(generated_model, tmp_path):
    """simulate of the shipped rig (gravity, pads, air) also runs the flight configuration's default
    scenarios; each recorded flight summary is the one a run of the flight configuration gives (the
    same model and options: the same numbers), and the report's section shows ground and flight values
    side by side."""
    config = load_config(GROUND_RIG)
    assert is_ground_test(config)
    result = simulate_into_folder(SimulateRequest(config, tmp_path / "run", ("friction",), plots=False,
                                                  model_provider=generated_model))
    record = json.loads((tmp_path / "run" / "summary.json").read_text())["flight_prediction"]
    assert result.flight_prediction["model"] == record["model"]
    flight = flight_configuration(config)
    assert not flight.bus.fixed and not is_ground_test(flight)
    assert set(record["scenarios"]) == {"free", "friction", "friction_pd", "friction_fuzzy"}
    direct = evaluate_scenario(flight, scenario("friction_fuzzy", flight)).summary
    recorded = record["scenarios"]["friction_fuzzy"]
    for key in ("deployment_time_s", "first_latch_time_s", "latch_up_rate_deg_s", "peak_radial_load_N",
                "peak_attitude_deg"):
        assert recorded[key] == direct[key], key
    ground = json.loads((tmp_path / "run" / "summary.json").read_text())["scenarios"]["friction"]
    # the rig slows the deployment (pads, air) and the free bus recoils: the two differ
    assert recorded["deployment_time_s"] < ground["deployment_time_s"]
    report = (tmp_path / "run" / "report.html").read_text()
    section = report[report.index('id="ground-and-flight"'):]
    section = section[:section.index("<h2", 10)]
    for value in (ground["deployment_time_s"], recorded["deployment_time_s"]):
        assert f">{value:.3f}<" in section
    assert html.escape("flight: (4) friction + fuzzy adaptive PD [friction_fuzzy]") in section
    assert ">clamped<" in section  # the ground run's attitude row


def test_the_prediction_is_off_where_not_asked_and_refused_in_flight(generated_model, tmp_path):
    """A clamped bus without gravity or air is no ground test (no prediction unless asked); asking
    for it on a free-floating bus is refused by name before anything is written."""
    clamped = load_config_for(None, sets=["bus.fixed=true"])
    assert not is_ground_test(clamped) and check_flight_prediction(clamped, True)
    result = simulate_into_folder(SimulateRequest(load_config(GROUND_RIG), tmp_path / "off", ("friction",),
                                                  plots=False, model_provider=generated_model,
                                                  flight_prediction=False))
    assert result.flight_prediction is None
    assert "flight_prediction" not in json.loads((tmp_path / "off" / "summary.json").read_text())
    assert 'id="ground-and-flight"' not in (tmp_path / "off" / "report.html").read_text()
    with pytest.raises(ValueError, match="--flight-prediction: the bus is free-floating"):
        simulate_into_folder(SimulateRequest(load_config_for(None), tmp_path / "free", flight_prediction=True,
                                             model_provider=generated_model))
    assert not (tmp_path / "free").exists()


def test_the_latch_up_rate_is_the_rate_at_engagement_at_any_output_step(generated_model):
    """The rate interpolated from 10 ms samples equals the one from 0.1 ms samples within 1 % (the
    hinge rate is smooth at the pawl's engagement), each equals theta_dot there, and a hinge that
    never engages has none."""
    config = load_config_for(None)
    model = generated_model(config)
    setup = scenario("friction", config).setup(config, model)

    def rates(step: float, duration: float = setup.duration):
        tr = simulate(model, setup.p, setup.x0, duration, setup.control, setup.sample_time,
                      IntegratorOptions(output_step=step))
        return tr, latch_up_rates(model, tr)

    coarse_tr, coarse = rates(0.01)
    fine_tr, fine = rates(1e-4)
    assert np.allclose(coarse, fine, rtol=1e-2)
    theta_dot = fine_tr.x[:, model.state_slice("theta_dot")]
    for k, t_e in enumerate(fine_tr.latch_time):
        i = int(np.searchsorted(fine_tr.t, t_e))  # the samples beside the engagement, 0.1 ms apart
        assert min(theta_dot[i - 1, k], theta_dot[i, k]) - 1e-3 <= np.radians(fine[k]) \
            <= max(theta_dot[i - 1, k], theta_dot[i, k]) + 1e-3
    early = float(np.min(coarse_tr.latch_time)) - 0.05
    _, before = rates(0.01, early)
    assert before == [None] * model.n_hinges
