"""``solardeploy fit``: the model fitted to measured hinge angles.

Facts: data made from known values (runtime/fitting/synthetic.py) give those values back, to 1 %
without noise and within two standard errors with it; two parameters that enter the equations only
as a product are named by the identifiability warning; every bad-data case is refused by name
before anything is written.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import ConfigError, load_config, load_config_for
from solardeploy.runtime.fitting.least_squares import DeploymentResiduals, fit, fit_parameters
from solardeploy.runtime.fitting.measured import read_measured
from solardeploy.runtime.fitting.synthetic import synthetic_measurement, with_values
from solardeploy.runtime.scenarios import scenario
from solardeploy.runtime.studies.fit import FitRequest, fit_into_folder

from ..conftest import solardeploy_cli


def _fit(config, model, truth: dict, names: list[str], tmp_path: Path, noise_deg: float = 0.0,
         duration: float = 8.0, rate: float = 50.0):
    data = tmp_path / "data.csv"
    data.write_text(synthetic_measurement(with_values(config, truth), model, "friction", range(model.n_hinges),
                                          duration, rate, noise_deg, 0.2, 7))
    travel = list(zip(config.hinges.stowed_angle, config.hinges.deployed_angle, strict=True))
    measured = read_measured(data, model.n_hinges, travel)
    setup = scenario("friction", config).setup(config, model)
    residuals = DeploymentResiduals(model, setup, measured, fit_parameters(model, setup.p, names))
    return fit(residuals)


def test_noise_free_data_give_the_values_that_made_them_to_one_percent(generated_model, tmp_path):
    """The reference array (its committed model) deployed 8 s without attitude control: the drive
    spring of hinge 1 and the residual torque of hinge 2 fitted from 20 % and 12 % away."""
    config = load_config()
    model = generated_model(config)
    truth = {"springs.k_drive[1]": 0.36, "springs.residual_torque[2]": 0.05}
    outcome = _fit(config, model, truth, list(truth), tmp_path)
    assert outcome.cost < 1e-3 * outcome.cost_start
    for name, value in zip(truth, outcome.values, strict=True):
        assert value == pytest.approx(truth[name], rel=1e-2), name
    assert not outcome.statistics.weak_directions
    assert outcome.evaluations.runs > outcome.evaluations.jacobian_runs > 0


def test_the_standard_errors_are_calibrated_over_noise_realisations(generated_model, tmp_path):
    """Twelve noise realisations of one test: the estimate's error divided by its standard error has
    an RMS near 1 (a normal distribution's; bounds that 12 draws pass with probability > 0.999). The
    error is the Gauss-Newton step from the true values, which the fit's optimum equals to its
    tolerance (measured: the same to 3 digits on the shipped example)."""
    from solardeploy.runtime.fitting.least_squares import fit_statistics

    config = load_config()
    model = generated_model(config)
    truth = {"springs.k_drive[1]": 0.36, "springs.residual_torque[2]": 0.05}
    x = np.array(list(truth.values()))
    setup = scenario("friction", config).setup(config, model)
    travel = list(zip(config.hinges.stowed_angle, config.hinges.deployed_angle, strict=True))
    z = []
    for seed in range(12):
        data = tmp_path / f"d{seed}.csv"
        data.write_text(synthetic_measurement(with_values(config, truth), model, "friction", range(4), 8.0,
                                              50.0, 0.05, 0.2, seed))
        residuals = DeploymentResiduals(model, setup, read_measured(data, 4, travel),
                                        fit_parameters(model, setup.p, list(truth)))
        r, jac = residuals.residuals(x), residuals.jacobian(x)
        error = -np.linalg.solve(jac.T @ jac, jac.T @ r)
        z.append(error / fit_statistics(residuals.parameters, x, r, jac).standard_errors)
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all((rms > 0.45) & (rms < 1.75)), rms


def test_two_parameters_entering_as_a_product_are_named_unidentifiable(generated_model, tmp_path):
    """With friction at hinge 0 only (the others' factor 0) and mu_dynamic = 0, the Stribeck torque
    is factor[0] mu_static times a function of the state: the data fix the product, never the two."""
    base = load_config_for(None, sets=["friction.factor=[1.0, 0.0, 0.0, 0.0]", "friction.mu_dynamic=0.0"])
    model = generated_model(base)
    outcome = _fit(base, model, {"friction.factor[0]": 1.3}, ["friction.factor[0]", "friction.mu_static"],
                   tmp_path)
    weak = outcome.statistics.weak_directions
    assert len(weak) == 1 and set(weak[0]["parameters"]) == {"friction.factor[0]", "friction.mu_static"}
    product = outcome.values[0] * outcome.values[1]
    assert product == pytest.approx(1.3 * base.friction.mu_static, rel=1e-3)  # the product is fitted


def _csv(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.csv"
    path.write_text(text)
    return path


GOOD = "t [s],theta[0] [deg]\n0,0\n0.5,10\n1.0,20\n"
BAD_DATA = {
    "no time column": ("theta[0] [deg],theta[1] [deg]\n0,0\n", "the first column must be the time"),
    "duplicate column": ("t [s],theta[0] [deg],theta[0] [rad]\n0,0,0\n1,1,0\n", "appears twice"),
    "time not increasing": ("t [s],theta[0] [deg]\n0,0\n0.5,1\n0.5,2\n", "the times must increase"),
    "a NaN row": ("t [s],theta[0] [deg]\n0,0\n0.5,nan\n1,2\n", "pass --drop-nan"),
    "an empty cell": ("t [s],theta[0] [deg]\n0,0\n0.5,\n1,2\n", "row 3, column 'theta[0]'"),
    "unit that does not parse": ("t [s],theta[0] [furlongs]\n0,0\n1,1\n", "allowed units: rad, deg"),
    "header without a unit": ("t [s],theta[0]\n0,0\n1,1\n", "each column is named 'name [unit]'"),
    "hinge the model lacks": ("t [s],theta[9] [deg]\n0,0\n1,1\n", "the model has 4 hinges"),
    "unknown signal": ("t [s],omega[0] [rad/s]\n0,0\n1,1\n", "unknown signal"),
    "degrees labelled radians": ("t [s],theta[1] [rad]\n0,0\n1,90\n", "outside hinge 1's travel"),
    "text in a cell": ("t [s],theta[0] [deg]\n0,0\n1,ten\n", "'ten' is not a number"),
    "a short row": ("t [s],theta[0] [deg]\n0,0\n1\n", "row 3 has 1 fields"),
    "infinite value": ("t [s],theta[0] [deg]\n0,0\n1,1e400\n", "is not finite"),
    "negative time": ("t [s],theta[0] [deg]\n-1,0\n1,1\n", "t >= 0"),
    "empty file": ("", "empty"),
    "a latch time given twice": ("t [s],theta[0] [deg],latch_time[3] [s]\n0,0,4.9\n1,1,5.0\n",
                                 "holds 2 values (rows 2, 3)"),
    "a latch time given nowhere": ("t [s],theta[0] [deg],latch_time[3] [s]\n0,0,\n1,1,\n", "holds 0 values"),
    "a peak load in a unit that does not parse": (
        "t [s],theta[0] [deg],peak_radial_load[0] [lbf]\n0,0,9\n1,1,\n", "allowed units: N, kN"),
    "a negative peak load": ("t [s],theta[0] [deg],peak_bending_moment[1] [N m]\n0,0,-3\n1,1,\n",
                             "a peak load is the largest magnitude"),
    "a latch at the release": ("t [s],theta[0] [deg],latch_time[2] [ms]\n0,0,0\n1,1,\n", "after the release"),
    "events without a time series": ("t [s],latch_time[3] [s]\n0,4.9\n1,\n", "no measured time series"),
}


@pytest.mark.parametrize("case", sorted(BAD_DATA))
def test_bad_data_is_refused_by_name_and_nothing_is_written(case, tmp_path):
    text, message = BAD_DATA[case]
    out = tmp_path / "fit"
    request = FitRequest(load_config(), _csv(tmp_path, text), ("springs.k_drive[1]",), out,
                         model_provider=_no_model)
    with pytest.raises(ConfigError, match=_escaped(message)):
        fit_into_folder(request)
    assert not out.exists()


def _escaped(message: str) -> str:
    import re

    return re.escape(message)


def _no_model(config):
    raise AssertionError("the data must be refused before any model is loaded")


def test_drop_nan_drops_and_counts_the_rows(tmp_path):
    path = _csv(tmp_path, "t [s],theta[0] [deg]\n0,0\n0.5,nan\n1,2\n1.5,\n2,3\n")
    data = read_measured(path, 4, [(0.0, 1.6)] * 4, drop_nan=True)
    assert data.dropped_rows == 2 and data.t.tolist() == [0.0, 1.0, 2.0]
    assert data.signals["theta[0]"][-1] == pytest.approx(math.radians(3.0), rel=1e-15)


def test_a_fifo_as_data_is_refused_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        read_measured(fifo, 4, [(0.0, 1.6)] * 4)


def test_bad_parameters_and_bounds_are_refused_by_name(generated_model, tmp_path):
    config = load_config()
    model = generated_model(config)
    p = scenario("friction", config).setup(config, model).p
    for names, bounds, message in (
            (["springs.k_drive[9]"], {}, "not an entry of the model's p"),
            (["bus.inertia[0,0]"], {}, "cannot be fitted"),
            (["friction.mu_static", "friction.mu_static"], {}, "listed twice"),
            (["friction.mu_static"], {"friction.mu_static": (0.2, 0.5)}, "must hold the start value"),
            (["friction.mu_static"], {"springs.k_drive[0]": (0.0, 1.0)}, "not one of the fitted")):
        with pytest.raises(ValueError, match=_escaped(message)):
            fit_parameters(model, p, names, bounds)
    lower, upper = fit_parameters(model, p, ["friction.mu_static"])[0].lower, math.inf
    assert lower == 0.0 and fit_parameters(model, p, ["friction.mu_static"])[0].upper == upper  # the schema's


@pytest.mark.slow  # the clamped-bus model is generated on first use, and 40 s of 4 angles are fitted (~15 s)
def test_the_shipped_example_fit_recovers_its_true_values_within_two_standard_errors(tmp_path):
    """`solardeploy fit` on examples/ground/measured_deployment.csv (made on the rig of
    arrays/ground_rig.toml from known values with 0.05 deg noise): every true value within two
    standard errors, the residual RMS the noise's, and the fitted.toml that simulate reads holds
    the fitted values."""
    from solardeploy.runtime.examples import shipped_examples

    for rel, data in shipped_examples().items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(data)
    script = tmp_path / "ground" / "make_measured_deployment.py"
    namespace: dict = {}
    exec(compile(script.read_text().split('if __name__ == "__main__":')[0], str(script), "exec"), namespace)
    truth = namespace["TRUE_VALUES"]
    out = solardeploy_cli("fit", "--config", "arrays/ground_rig.toml", "--data",
                          "ground/measured_deployment.csv", "--params", ",".join(truth), "--out", "fit",
                          cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    document = json.loads((tmp_path / "fit" / "fit.json").read_text())
    for entry in document["parameters"]:
        assert abs(entry["value"] - truth[entry["name"]]) <= 2.0 * entry["standard_error"], entry
    assert math.degrees(document["residual_rms"]) == pytest.approx(namespace["NOISE_DEG"], rel=0.05)
    assert not document["identifiability"]["weak_directions"]
    fitted = tomllib.loads((tmp_path / "fit" / "fitted.toml").read_text())
    assert fitted["friction"]["mu_static"] == pytest.approx(document["parameters"][0]["value"], rel=1e-12)
    config = load_config(tmp_path / "fit" / "fitted.toml")
    assert config.springs.k_drive[1] == pytest.approx(document["parameters"][1]["value"], rel=1e-12)
    assert config.rig_support.friction[2] == pytest.approx(document["parameters"][2]["value"], rel=1e-12)
    record = json.loads((tmp_path / "fit" / "run.json").read_text())
    assert record["status"] == "complete" and set(record["files"]) >= {"fitted.toml", "fit.json", "report.html"}
    assert np.isfinite(document["correlation"]).all()


def test_latch_times_and_a_peak_load_are_fitted_beside_the_angles(generated_model, tmp_path):
    """Noise-free data (13 s: the reference array latches after 11 s) of one hinge angle, hinge 3's
    latch time and hinge 0's peak radial load, each
    weighted by its sigma: the drive spring of hinge 1 comes back to 1 %, the fitted model's latch
    time and peak match the measured ones, and fit.json and the report list them."""
    config = load_config()
    model = generated_model(config)
    truth = {"springs.k_drive[1]": 0.36}
    data = tmp_path / "data.csv"
    data.write_text(synthetic_measurement(with_values(config, truth), model, "friction", [0], 13.0, 20.0, 0.0,
                                          0.2, 7, scalars=("latch_time[3]", "peak_radial_load[0]")))
    measured = read_measured(data, model.n_hinges, list(zip(config.hinges.stowed_angle,
                                                            config.hinges.deployed_angle, strict=True)))
    assert list(measured.scalars) == ["latch_time[3]", "peak_radial_load[0]"] and measured.names == ["theta[0]"]
    sigma = ("theta[0]=0.05", "latch_time[3]=0.002", "peak_radial_load[0]=5")
    result = fit_into_folder(FitRequest(config, data, tuple(truth), tmp_path / "fit", sigma=sigma,
                                        model_provider=generated_model, progress=lambda _: None))
    outcome = result.outcome
    assert outcome.values[0] == pytest.approx(0.36, rel=1e-2)
    assert outcome.predicted.scalars == pytest.approx([measured.scalars["latch_time[3]"],
                                                       measured.scalars["peak_radial_load[0]"]], rel=1e-3)
    # the start model (k_drive 0.30) latches hinge 3 at another time: the latch time carried information
    assert abs(outcome.start_predicted.scalars[0] - measured.scalars["latch_time[3]"]) > 0.01
    document = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert document["events_and_peaks"]["latch_time[3]"]["sigma"] == 0.002
    assert document["sigma"]["theta[0]"] == pytest.approx(math.radians(0.05), rel=1e-15)
    assert "Latch times and peak loads" in (tmp_path / "fit" / "report.html").read_text()


def test_events_and_peaks_need_every_sigma_and_bad_sigmas_are_refused(tmp_path):
    path = _csv(tmp_path, "t [s],theta[0] [deg],latch_time[3] [s]\n0,0,4.9\n1,1,\n")
    for sigma, message in (((), "--sigma: give the standard deviation of every measured signal"),
                           (("latch_time[3]=0.01",), "missing: theta[0]"),
                           (("theta[0]=zero",), "must be NAME=VALUE with VALUE > 0"),
                           (("theta[0]=-1",), "must be NAME=VALUE with VALUE > 0"),
                           (("theta[5]=1",), "'theta[5]' is not a measured column")):
        request = FitRequest(load_config(), path, ("springs.k_drive[1]",), tmp_path / "fit", sigma=sigma,
                             model_provider=_no_model)
        with pytest.raises(ValueError, match=_escaped(message)):
            fit_into_folder(request)
        assert not (tmp_path / "fit").exists()
