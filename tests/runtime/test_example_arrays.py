"""The example arrays (examples/arrays/, shipped with the package: solardeploy examples writes them
out): each is a configuration that simulate --config runs, and each deploys."""

from __future__ import annotations

import html
import json
from pathlib import Path

import pytest

import solardeploy
from solardeploy.modeling.config import load_config
from solardeploy.tests.conftest import solardeploy_cli

#: the shipped examples of the installed package (the checkout's examples/ in an editable install)
EXAMPLES = Path(solardeploy.__file__).parent / "examples" / "arrays"


def _examples():
    return sorted(EXAMPLES.glob("*.toml"))


#: examples whose CLI run is in the slow set (flexible panels: a model of their own, generated on first use;
#: the clamped bus and the torque law too)
SLOW_EXAMPLES = ("flexible", "ground_test", "ground_rig", "hinge_specification")


def stated_verdict(path: Path) -> str:
    """The verdict an example's header states (the line after '# Verdict (...):')."""
    lines = path.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("# Verdict ("))
    return lines[at + 1].removeprefix("#").strip()


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_EXAMPLES else p
                                  for p in _examples()], ids=lambda p: p.stem)
def test_an_example_array_deploys_and_gets_the_verdict_its_header_states(path, tmp_path):
    """Each shipped example runs as written (its default scenarios), every hinge latches in the
    friction scenario, and the verdict line (console and report) begins as its header says."""
    cfg = load_config(path)  # valid as written
    # the flexible example's stated verdict counts nothing per scenario: its friction run alone (CI time)
    only = ("--scenario", "friction") if path.stem == "flexible" else ()
    proc = solardeploy_cli("simulate", "--config", str(path), "--no-plots", *only, "--out", "run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())["scenarios"]["friction"]
    assert summary["all_latched_and_stay_latched"], (cfg.model_name, summary["latch_failure"])
    verdict = next(line for line in proc.stdout.splitlines() if line.startswith("verdict: "))
    stated = stated_verdict(path)
    assert verdict.removeprefix("verdict: ").startswith(stated + ";"), (verdict, stated)
    report = (tmp_path / "run" / "report.html").read_text()
    assert html.escape(stated, quote=True) in report


def test_the_examples_are_found():
    assert {p.stem for p in _examples()} >= {"reference", "hinge_specification", "margin_compliant",
                                                 "ground_test", "ground_rig", "flexible"}


def test_the_ground_test_is_the_margin_compliant_array_on_its_rig():
    """ground_test.toml is margin_compliant.toml with the bus clamped, and nothing else changed."""
    folder = EXAMPLES
    ground = load_config(folder / "ground_test.toml").to_dict()
    flight = load_config(folder / "margin_compliant.toml").to_dict()
    assert ground["bus"].pop("fixed") is True and flight["bus"].pop("fixed") is False
    assert ground == flight


def test_the_ground_rig_is_the_ground_test_with_gravity_and_pads_and_its_flight_is_the_free_array(tmp_path):
    """ground_rig.toml is ground_test.toml plus [rig], [rig.support] and [air]; `simulate --flight` of it runs
    the free-floating array without a rig (margin_compliant.toml's), its controlled scenarios too, and
    records that configuration."""
    rig = load_config(EXAMPLES / "ground_rig.toml").to_dict()
    ground = load_config(EXAMPLES / "ground_test.toml").to_dict()
    assert rig["rig"]["gravity"] != ground["rig"]["gravity"] and rig["rig.support"] != ground["rig.support"]
    assert rig["air"]["density"] == 1.225 and ground["air"]["density"] == 0.0
    for section in ("rig", "rig.support", "air"):
        rig.pop(section), ground.pop(section)
    assert rig == ground
    proc = solardeploy_cli("simulate", "--config", str(EXAMPLES / "ground_rig.toml"), "--flight", "--no-plots",
                           "--scenario", "friction", "friction_fuzzy", "--out", "flight", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("flight prediction of ")
    recorded = load_config(tmp_path / "flight" / "config.toml").to_dict()
    assert recorded == load_config(EXAMPLES / "margin_compliant.toml").to_dict()
    summary = json.loads((tmp_path / "flight" / "summary.json").read_text())["scenarios"]
    assert summary["friction_fuzzy"]["all_latched_and_stay_latched"] and not summary["friction"]["bus_fixed"]


def test_the_margin_compliant_array_meets_the_ratio_and_the_reference_reports_as_before():
    """Every hinge of margin_compliant.toml at or above the required ratio (the quasi-static ECSS
    ratio it was sized by: (1.0 * 0.01 + 0.90) / 0.45), its latches holding; the reference array still
    below on both ratios, its simulated minima what they were before the static ratio existed."""
    from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

    folder = EXAMPLES
    compliant = evaluate_scenario(load_config(folder / "margin_compliant.toml"), SCENARIOS["friction"]).summary
    assert compliant["static_motorization_ok"] and compliant["all_latched_and_stay_latched"]
    assert compliant["static_motorization_ratio"] == pytest.approx([0.91 / 0.45] * 4, rel=1e-12)
    assert min(compliant["static_motorization_ratio"]) >= compliant["required_motorization_ratio"]
    reference = evaluate_scenario(load_config(folder / "reference.toml"), SCENARIOS["friction"]).summary
    assert not reference["static_motorization_ok"] and not reference["motorization_ok"]
    assert reference["static_motorization_ratio"] == pytest.approx([0.003 / 0.45] * 4, rel=1e-12)
    assert max(reference["min_motorization_ratio"]) < 0.02  # 0.01 / 0.00 / 0.00 / 0.01, as before
