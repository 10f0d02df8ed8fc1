"""Monte Carlo sweeps: the same records whatever the scheduler, batch size or interruption; zero
dispersion equals the nominal run; margins against the hand formula; statistics against
independent scipy/numpy; failing runs recorded; bad dispersion files refused by name."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as scipy_stats

from solardeploy.modeling.config import ConfigError, load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.margins import hinge_margins, margin_summary, motorization_ratio
from solardeploy.runtime.metrics import derived_series, summary
from solardeploy.runtime.montecarlo.dispersions import check_support, load_dispersions, parse_dispersions
from solardeploy.runtime.montecarlo.runs import SweepSpec, nominal_values
from solardeploy.runtime.montecarlo.statistics import clopper_pearson, statistics, write_runs_csv
from solardeploy.runtime.montecarlo.sweep import run_sweep
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario, scenario_parameters

FRICTION_ONLY = """
[dispersions."friction.mu_dynamic"]
distribution = "uniform"
low = -0.2
high = 0.0
relative = true

[dispersions."panel.mass"]
distribution = "normal"
sigma = 1e-6
truncate = 3.0
relative = true
"""


def _spec(cfg, text: str | None = None, tmp_path: Path | None = None, seed: int = 3, max_wall: float = 60.0,
          options: IntegratorOptions | None = None):
    model = ensure_model(cfg)
    if text is None:
        dispersions = load_dispersions(None, model.parameter_names)
    else:
        path = tmp_path / "d.toml"
        path.write_text(text)
        dispersions = load_dispersions(path, model.parameter_names)
    spec = SweepSpec(cfg.to_dict(), tuple(dispersions), "friction", options or IntegratorOptions(), seed,
                     max_wall, ensure_model)
    return spec, model


def _csv(path: Path, spec, model, records) -> list[list[str]]:
    path.parent.mkdir(parents=True, exist_ok=True)
    with Folder.open(path.parent) as folder:
        written = write_runs_csv(folder, [records[i] for i in sorted(records)], spec.dispersions,
                                 model.n_hinges)
    return list(csv.reader(written.open()))


def test_serial_dask_and_batch_sizes_give_identical_rows(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask distributed is not installed")
    cfg = load_config()
    spec, model = _spec(cfg)
    serial = run_sweep(spec, 10, tmp_path / "serial", "serial", batch_size=3)
    rebatched = run_sweep(spec, 10, tmp_path / "rebatched", "serial", batch_size=7)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cl:
        dask = run_sweep(spec, 10, tmp_path / "dask", cl.scheduler_address, workers=2, batch_size=2)
    rows = _csv(tmp_path / "a.csv", spec, model, serial)
    assert rows == _csv(tmp_path / "b.csv", spec, model, rebatched)
    assert rows == _csv(tmp_path / "c.csv", spec, model, dask)
    assert len(rows) == 11 and len({r[3] for r in rows[1:]}) == 10  # and the samples do differ


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_resume_after_a_kill_gives_the_uninterrupted_file(tmp_path):
    args = ["--runs", "12", "--scheduler", "serial", "--batch-size", "2", "--no-plots", "--seed", "5"]
    full = subprocess.run([sys.executable, "-m", "solardeploy", "montecarlo", *args, "--out", "full"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    proc = subprocess.Popen([sys.executable, "-m", "solardeploy", "montecarlo", *args, "--out", "cut"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    records = tmp_path / "cut" / "runs.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not records.exists() or records.read_text().count("\n") < 4):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = records.read_text().count("\n")
    assert 4 <= done < 12
    again = subprocess.run([sys.executable, "-m", "solardeploy", "montecarlo", *args, "--out", "cut",
                            "--resume"],
                           cwd=tmp_path, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "cut" / "runs.csv").read_text() == (tmp_path / "full" / "runs.csv").read_text()
    # without --resume the folder is refused, not overwritten
    refused = subprocess.run([sys.executable, "-m", "solardeploy", "montecarlo", *args, "--out", "cut"],
                             cwd=tmp_path, capture_output=True, text=True)
    assert refused.returncode == 2 and "--resume" in refused.stderr


def test_zero_dispersion_runs_equal_the_nominal_simulation(tmp_path):
    cfg = load_config()
    zero = '[dispersions."friction.mu_static"]\ndistribution = "normal"\nsigma = 0.0\n'
    spec, model = _spec(cfg, zero, tmp_path)
    records = run_sweep(spec, 3, tmp_path / "mc", "serial")
    tr = run_scenario(cfg, SCENARIOS["friction"])
    p = scenario_parameters(cfg, model, SCENARIOS["friction"])
    nominal = summary(model, p, tr, derived_series(model, p, tr), cfg.margins)
    for r in records.values():
        out = r["outcomes"]
        assert out["deployment_time"] == nominal["deployment_time_s"]
        assert out["peak_radial_load"] == nominal["peak_radial_load_N"]
        assert out["first_latch_time"] == nominal["first_latch_time_s"]
        assert out["min_motorization_ratio"] == nominal["min_motorization_ratio"]
        assert out["friction_work"] == nominal["friction_work_J"]


def test_margin_equals_the_hand_formula_on_one_hinge():
    """A linear spring k (theta_d - theta) against a constant friction torque T_f and harness T_h:
    ratio = k (theta_d - theta) / (f_f T_f + f_h T_h)."""
    cfg = load_config()
    m = cfg.margins
    k, theta_d, t_f, t_h = 0.7, 2.0, 0.013, 0.002
    theta = np.linspace(0.0, 1.9, 200)[:, None]
    t = np.linspace(0.0, 10.0, 200)
    drive = k * (theta_d - theta)
    friction = -t_f * np.ones_like(theta)
    zero = np.zeros_like(theta)
    harnessed = type(m)(m.friction_factor, m.spring_factor, m.harness_factor, t_h, m.required_ratio)
    ratio = motorization_ratio(drive, friction, zero, zero, harnessed)
    expected = k * (theta_d - theta) / (m.friction_factor * t_f + m.harness_factor * t_h)
    assert np.max(np.abs(ratio - expected) / expected) < 1e-12
    (found,) = hinge_margins(t, theta, drive, friction, zero, zero, np.array([1.9]), harnessed)
    assert found.minimum == pytest.approx(float(expected[-2, 0]), rel=1e-12)  # the last sample before 1.9
    # with these numbers the drive falls below twice the factored friction near the end of travel
    assert found.minimum < m.required_ratio < float(expected[0, 0])
    assert margin_summary([found], harnessed)["motorization_ok"] is False


def test_tripled_friction_lowers_the_margin_and_is_flagged(tmp_path):
    cfg = load_config()
    (tmp_path / "f3.toml").write_text(f"[friction]\nmu_static = {3 * cfg.friction.mu_static!r}\n"
                                      f"mu_dynamic = {3 * cfg.friction.mu_dynamic!r}\n")
    results = []
    for c in (cfg, load_config(tmp_path / "f3.toml")):
        model = ensure_model(c)
        tr = run_scenario(c, SCENARIOS["friction"])
        p = scenario_parameters(c, model, SCENARIOS["friction"])
        results.append(summary(model, p, tr, derived_series(model, p, tr), c.margins))
    nominal, tripled = results
    assert max(tripled["min_motorization_ratio"]) < cfg.margins.required_ratio
    assert tripled["motorization_ok"] is False
    assert min(tripled["min_motorization_ratio"][:1]) < nominal["min_motorization_ratio"][0]


def test_statistics_equal_independent_computations(tmp_path):
    cfg = load_config()
    spec, model = _spec(cfg, FRICTION_ONLY, tmp_path, seed=11)
    records = run_sweep(spec, 30, tmp_path / "mc", "serial")
    ordered = [records[i] for i in sorted(records)]
    stats = statistics(ordered, spec.dispersions, model.n_hinges, cfg.margins.required_ratio)
    rows = _csv(tmp_path / "runs.csv", spec, model, records)
    head = rows[0]
    column = np.array([float(r[head.index("deployment_time [s]")]) for r in rows[1:]])
    column = column[np.isfinite(column)]
    got = stats["outcomes"]["deployment_time"]
    for q in (1, 5, 50, 95, 99):
        assert got[f"p{q}"] == pytest.approx(float(np.percentile(column, q)), rel=1e-12)
    assert got["std"] == pytest.approx(float(np.std(column, ddof=1)), rel=1e-12)
    latched = int(sum(float(r[head.index("all_latched [1]")]) == 1.0 for r in rows[1:] if r[1] != "failed"))
    ci = scipy_stats.binomtest(latched, len(rows) - 1).proportion_ci(confidence_level=0.95, method="exact")
    assert stats["all_latched"]["clopper_pearson"] == pytest.approx([ci.low, ci.high], abs=1e-12)
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    sens = stats["sensitivity_spearman"]
    mu = abs(sens["friction.mu_dynamic"]["deployment_time"])
    mass = max(abs(sens[f"panel.mass[{j}]"]["deployment_time"] or 0.0) for j in range(cfg.panel.count))
    assert mu > 0.5 and mu > mass  # friction ranks first for the deployment time (each panel's mass apart)


def test_runs_that_cannot_latch_are_recorded_and_the_sweep_goes_on(tmp_path):
    """Hinges that never break away: DOPRI5 crawls at its stability limit through the stick
    (1e5 steps a second of deployment), so every run meets its wall-clock budget and is recorded
    as incomplete, with where the hinges stood; the sweep goes on, and the statistics count the
    runs apart instead of calling them deployments that failed to latch. (The default integrator takes the
    stick implicitly and finishes such a run in milliseconds: test_stuck_runs_complete_unlatched.)"""
    (tmp_path / "stuck.toml").write_text("[friction]\nmu_static = 1000.0\nmu_dynamic = 1000.0\n")
    cfg = load_config(tmp_path / "stuck.toml")
    spec, model = _spec(cfg, '[dispersions."panel.mass"]\ndistribution = "uniform"\nlow = -0.01\nhigh = 0.01\n'
                        'relative = true\n', tmp_path, max_wall=1.0, options=IntegratorOptions(method="dopri5"))
    records = run_sweep(spec, 3, tmp_path / "mc", "serial")
    assert sorted(records) == [0, 1, 2]
    for r in records.values():
        assert r["status"] == "incomplete"
        assert "wall-clock budget of 1 s exceeded" in r["reason"] and "had not latched" in r["reason"]
    stats = statistics(list(records.values()), spec.dispersions, model.n_hinges, 2.0)
    assert stats["status"] == {"incomplete": 3} and stats["incomplete_runs"] == 3
    assert stats["completed_runs"] == 0 and stats["all_latched"]["probability"] is None


def test_stuck_runs_complete_unlatched(tmp_path):
    """The same stuck hinges under the default integrator: the runs complete (ROS34PW2 through the
    stick), recorded as "not latched", and the statistics say that no hinge latched."""
    (tmp_path / "stuck.toml").write_text("[friction]\nmu_static = 1000.0\nmu_dynamic = 1000.0\n")
    cfg = load_config(tmp_path / "stuck.toml")
    spec, model = _spec(cfg, '[dispersions."panel.mass"]\ndistribution = "uniform"\nlow = -0.01\nhigh = 0.01\n'
                        'relative = true\n', tmp_path, max_wall=10.0)
    records = run_sweep(spec, 3, tmp_path / "mc", "serial")
    assert sorted(records) == [0, 1, 2]
    stats = statistics(list(records.values()), spec.dispersions, model.n_hinges, 2.0)
    assert stats["status"] == {"not latched": 3}  # complete runs, recorded as such
    assert stats["all_latched"]["count"] == 0 and stats["all_latched"]["probability"] == 0.0
    for r in records.values():
        assert all(np.isnan(t) for t in r["outcomes"]["first_latch_time"])


@pytest.mark.parametrize(("text", "message"), [
    ('[dispersions."friction.mu_statc"]\ndistribution = "normal"\nsigma = 0.1\n', "friction.mu_statc"),
    ('[dispersions."friction.mu_static"]\ndistribution = "cauchy"\n', "distribution = 'cauchy'"),
    ('[dispersions."friction.mu_static"]\ndistribution = "uniform"\nlow = 0.1\nhigh = -0.1\n', "low = 0.1"),
    ('[dispersions."friction.mu_static"]\ndistribution = "normal"\nsigma = -1.0\n', "sigma = -1.0"),
    ('[dispersions."friction.mu_static"]\ndistribution = "normal"\nsigma = 0.1\nspread = 2\n', "spread"),
    ('[dispersions."panel.mass"]\ndistribution = "normal"\nsigma = 0.5\nrelative = true\n',
     "can produce panel.mass"),  # untruncated: a negative mass
    ('[dispersions."friction.mu_static"]\ndistribution = "uniform"\nlow = -0.6\nhigh = 0.0\nrelative = true\n',
     "can produce friction.mu_static"),  # below mu_dynamic
])
def test_bad_dispersion_files_are_refused_by_name(tmp_path, text, message):
    cfg = load_config()
    model = ensure_model(cfg)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        dispersions = parse_dispersions(tomllib.loads(text), model.parameter_names)
        spec = SweepSpec(cfg.to_dict(), tuple(dispersions), "friction", IntegratorOptions(), 0, 60.0,
                         ensure_model)
        check_support(cfg, dispersions, nominal_values(spec))


def test_the_shipped_default_dispersions_are_valid():
    cfg = load_config()
    spec, _ = _spec(cfg)
    check_support(cfg, spec.dispersions, nominal_values(spec))
    names = {d.name for d in spec.dispersions}
    assert "friction.mu_static" in names and {"panel.mass[0]", "panel.mass[2]"} <= names
    assert {f"springs.k_drive[{k}]" for k in range(cfg.hinge_count)} <= names  # each hinge's spring
