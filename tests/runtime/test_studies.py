"""The use-cases as the Python API calls them: typed requests, typed results equal to what the
folder holds, refusals as ValueError before anything is written."""

from __future__ import annotations

import json

import pytest

from solardeploy.modeling.config import load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.run_folder import read_run
from solardeploy.runtime.studies.montecarlo import MonteCarloRequest, run_study
from solardeploy.runtime.studies.report import rebuild_report
from solardeploy.runtime.studies.simulate import SimulateRequest, simulate_into_folder


def test_a_simulation_study_returns_what_its_folder_holds(tmp_path):
    cfg = load_config()
    result = simulate_into_folder(SimulateRequest(cfg, tmp_path / "run", ("free", "friction"), plots=False,
                                                  model_provider=ensure_model))
    assert result.complete and list(result.titles) == ["free", "friction"]
    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())["scenarios"]
    assert on_disk["friction"] == json.loads(json.dumps(result.summaries["friction"].to_json()))
    record = read_run(tmp_path / "run")
    assert {p.name for p in result.written} <= set(record["files"]) and record["status"] == "complete"
    assert result.structure.hinge_names[0] == "hinge 0 (bus-yoke)"
    report = rebuild_report(tmp_path / "run")
    assert report.path.name == "report.html" and report.record["command"] == "simulate"


def test_a_refused_request_writes_nothing(tmp_path):
    cfg = load_config()
    with pytest.raises(ValueError, match="scenario = 'nope'"):
        simulate_into_folder(SimulateRequest(cfg, tmp_path / "run", ("nope",)))
    with pytest.raises(ValueError, match="--max-wall = 0"):
        simulate_into_folder(SimulateRequest(cfg, tmp_path / "run", max_wall=0))
    with pytest.raises(ValueError, match="--runs = 0"):
        run_study(MonteCarloRequest(cfg, tmp_path / "mc", runs=0, scheduler="serial"))
    assert list(tmp_path.iterdir()) == []


def test_a_monte_carlo_study_returns_its_statistics(tmp_path):
    cfg = load_config()
    result = run_study(MonteCarloRequest(cfg, tmp_path / "mc", runs=2, seed=3, scheduler="serial", plots=False,
                                         model_provider=ensure_model))
    stats = json.loads((tmp_path / "mc" / "statistics.json").read_text())
    assert result.statistics["runs"] == stats["runs"] == 2 and result.incomplete == 0
    assert stats["all_latched"] == json.loads(json.dumps(result.statistics["all_latched"]))
