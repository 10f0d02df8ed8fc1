"""The discretisation check (simulate --check-discretisation): on constructed summaries where
doubling M changes a peak by a known amount the reported change is that amount and the verdict names
the worst output; on a real flexible run (slow) the check runs every scenario once more at 2M and
says so in the console, summary.json and the report; a rigid model has nothing to check."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from solardeploy.modeling.results import RunSummary
from solardeploy.runtime.discretisation import (
    NOTHING_TO_CHECK,
    discretisation_record,
    discretisation_rows,
    discretisation_verdict,
    refined_joints,
)
from solardeploy.tests.conftest import solardeploy_cli


def _summary(**values) -> RunSummary:
    blank = {f.name: None for f in dataclasses.fields(RunSummary)}
    base = {"hinges": 4, "wings": 1, "bus_fixed": False, "flex_joints": 2,
            "peak_radial_load": [1000.0, 800.0, 600.0, 400.0], "peak_axial_load": [30.0, 20.0, 10.0, 5.0],
            "peak_bending_moment": [90.0, 60.0, 30.0, 10.0],
            "peak_panel_root_bending_moment": [200.0, 50.0, 40.0],
            "peak_panel_tip_deflection": [0.02, 0.007, 0.007], "first_latch_time": [11.0, 11.1, 11.2, 11.3]}
    return RunSummary(**{**blank, **base, **values})


def test_a_known_change_is_reported_and_the_worst_named():
    at_m = {"friction": _summary()}
    at_2m = {"friction": _summary(peak_radial_load=[1000.0 * 1.12, 800.0 * 1.01, 600.0, 400.0],
                                  flex_joints=4, first_latch_time=[11.0, 11.1, 11.2, 11.3 * 1.001])}
    rows = discretisation_rows(at_m, at_2m)
    by_output = {r.output: r for r in rows}
    assert math.isclose(by_output["peak radial load, hinge 0 (bus-yoke)"].relative_change, 0.12, rel_tol=1e-12)
    hinge_1 = by_output["peak radial load, hinge 1 (yoke-panel 1)"]
    assert math.isclose(hinge_1.relative_change, 0.01, rel_tol=1e-12)
    assert by_output["peak root bending moment, panel 1"].relative_change == 0.0
    assert math.isclose(by_output["first latch time, hinge 3 (panel 2-panel 3)"].relative_change, 1e-3,
                        rel_tol=1e-9)
    assert len(rows) == 3 * 4 + 2 * 3 + 4  # per hinge: three loads and the latch time; per panel: two
    verdict = discretisation_verdict(rows, 5.0, 2)
    assert verdict == ("not converged: peak radial load, hinge 0 (bus-yoke) in friction changes by 12 % "
                       "(M = 2 -> 4, 1000 -> 1120 N; your tolerance 5 %)")
    converged = discretisation_verdict(rows, 15.0, 2)
    assert converged.startswith("converged within 12 % (M = 2 -> 4; your tolerance 15 %; largest: peak radial "
                                "load, hinge 0 (bus-yoke)")
    record = discretisation_record(rows, 5.0, 2)
    assert record["converged"] is False and record["refined_joints"] == 4 and len(record["rows"]) == len(rows)
    # a scenario whose run at 2M failed: never "converged", whatever the others show
    failed = discretisation_record(rows, 50.0, 2, {"friction": "at t = 11.081 s: the friction loop ..."})
    assert failed["converged"] is False
    assert failed["verdict"] == ("not checked: the run at M = 4 failed in friction (at t = 11.081 s: the "
                                 "friction loop ...)")
    # a hinge latched in one run only: no value to compare, named as such
    never = {"friction": _summary(first_latch_time=[11.0, 11.1, 11.2, None], flex_joints=4)}
    assert "first latch time, hinge 3 (panel 2-panel 3) in friction no value in one of the runs" in (
        discretisation_verdict(discretisation_rows(at_m, never), 5.0, 2))


def test_the_check_is_refused_beyond_the_joints_a_panel_takes():
    assert refined_joints(8) == 16
    with pytest.raises(ValueError, match=r"panel.flex.joints = 9; the check runs 2M = 18"):
        refined_joints(9)


def test_a_rigid_model_has_nothing_to_check(tmp_path):
    proc = solardeploy_cli("simulate", "--no-plots", "--scenario", "free", "--check-discretisation", "--out",
                           "run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"discretisation: {NOTHING_TO_CHECK}" in proc.stdout
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["discretisation"]["verdict"] == NOTHING_TO_CHECK


@pytest.mark.slow  # generates the M = 1 and M = 2 models with a root fitting on first use
def test_the_check_runs_each_scenario_once_more_at_twice_the_joints(tmp_path):
    proc = solardeploy_cli("simulate", "--no-plots", "--scenario", "friction", "--set", "panel.flex.joints=1",
                           "--set", "panel.flex.root_length=0.07", "--check-discretisation", "20", "--out",
                           "run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "array3_stribeck_flex2_root" in proc.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    check = summary["discretisation"]
    assert check["joints"] == 1 and check["refined_joints"] == 2 and check["tolerance_percent"] == 20
    line = next(x for x in proc.stdout.splitlines() if x.startswith("discretisation: "))
    assert line == f"discretisation: {check['verdict']}"
    at_m = summary["scenarios"]["friction"]
    radial = next(r for r in check["rows"] if r["output"] == "peak radial load, hinge 0 (bus-yoke)")
    assert radial["at_m"] == at_m["peak_radial_load_N"][0]
    assert math.isclose(radial["relative_change"], abs(radial["at_2m"] / radial["at_m"] - 1), rel_tol=1e-12)
    report = (tmp_path / "run" / "report.html").read_text()
    assert "<h2>Discretisation check</h2>" in report
