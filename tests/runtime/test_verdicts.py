"""Verdicts a reviewer can trust: limits with an owner (the user's or the standard's, no project
placeholder), the worst row ranked by one rule for both directions, no silent frictionless run, the
Monte Carlo verdict with its interval, and prose that counts hinges from 0."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import solardeploy
from solardeploy.modeling.config import load_config, load_config_for
from solardeploy.modeling.schema import LIMIT_SHAPES, section_fields
from solardeploy.runtime.montecarlo.statistics import clopper_pearson
from solardeploy.runtime.report.requirements import (
    STANDARDS,
    YOURS,
    RequirementRow,
    verdict_line,
    worst_row,
)
from solardeploy.tests.conftest import solardeploy_cli, source_checkout

PACKAGE = Path(solardeploy.__file__).parent


def test_the_worst_row_is_ranked_by_the_factor_beyond_its_limit_in_both_directions():
    """An upper limit 5x exceeded against a lower limit 640x short: the lower one is worst (the old
    rule, % beyond the limit, could not pass 100 % for a lower limit and ranked the upper one first)."""
    attitude = RequirementRow("friction_pd", "peak bus attitude error", 0.5, 0.1, "deg", "max", "yours")
    ratio = RequirementRow("friction", "hinge 2 (panel 1-panel 2): min motorization ratio", 2 / 640, 2.0, "1",
                           "min", "yours", YOURS, 2)
    assert attitude.factor == pytest.approx(5.0) and ratio.factor == pytest.approx(640.0)
    assert worst_row([attitude, ratio]) is ratio
    line = verdict_line([attitude, ratio])
    assert line.startswith("FAIL: 2 of 2 of yours fail")
    assert "worst: hinge 2 (panel 1-panel 2): min motorization ratio in friction" in line
    assert "640x short" in line
    # nothing resists: an infinite ratio passes and is said in words, never as drive / rounding noise
    free = RequirementRow("free", "hinge 0 (bus-yoke): static ratio", float("inf"), 2.0, "1", "min", "ECSS",
                          STANDARDS, 0)
    assert free.passed and free.factor == 0.0
    assert "PASS: motorization margin (ECSS-E-ST-33-01C) at every hinge" in verdict_line([free])


def test_no_requirement_of_yours_is_set_by_default():
    """[requirements] invents no limit: every key is unset ([]) in the default configuration."""
    cfg = load_config()
    for f in section_fields("requirements"):
        assert f.shape in LIMIT_SHAPES and f.default == []
        assert getattr(cfg.requirements, f.key) == ()
    per_hinge = load_config_for(sets=["requirements.peak_radial_load=[6000, 3000, 3000, 2000]"])
    assert per_hinge.requirements.peak_radial_load == (6000.0, 3000.0, 3000.0, 2000.0)
    refused = r"requirements.peak_radial_load.*a list of 4 .*or \[\] \(no requirement\)"
    with pytest.raises(ValueError, match=refused):
        load_config_for(sets=["requirements.peak_radial_load=[6000, 3000]"])


@pytest.fixture(scope="module")
def placeholder_free_run(tmp_path_factory) -> tuple[Path, str]:
    folder = tmp_path_factory.mktemp("verdict")
    proc = solardeploy_cli("simulate", "--no-plots", "--scenario", "free", "friction", "--out", "run",
                           cwd=folder)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return folder / "run", proc.stdout


def test_a_default_run_judges_only_the_standards_margin(placeholder_free_run):
    """With no requirement set, the report and the console say so, judge only the ECSS margin (the
    reference's springs miss it at every hinge), and summary.json carries no pass/fail of an unset
    limit; the console prints the report's verdict line."""
    folder, stdout = placeholder_free_run
    text = (folder / "report.html").read_text()
    verdict = re.search(r'<p class="verdict (\w+)" id="verdict">([^<]*)</p>', text)
    assert verdict is not None and verdict[1] == "fail"
    words = verdict[2].replace("&gt;", ">")
    assert words.startswith("none of yours set ([requirements]); FAIL: motorization margin (ECSS-E-ST-33-01C) "
                            "at hinges 0-3; worst: "), words
    assert "static (ECSS-E-ST-33-01C) motorization ratio in friction" in words  # not the frictionless run
    assert f"verdict: {words}" in stdout
    items = re.findall(r'data-item="([^"]*)"', text)
    assert items and all("ECSS" in item for item in items)
    assert "Not set, no requirement" in text and "requirements.peak_radial_load" in text
    summary = json.loads((folder / "summary.json").read_text())
    keys = {k for s in summary["scenarios"].values() for k in s}
    assert not {k for k in keys if "requirement" in k or k.endswith("_passed")}
    # the frictionless scenario prints no ratio of drive over rounding noise
    start = stdout.index("[free]")  # its block, up to the next one (they print as each ends)
    end = stdout.find("\n== ", start)
    free_block = stdout[start:end if end >= 0 else None]
    assert "no resistance at any hinge" in free_block


def test_a_friction_law_with_every_level_zero_is_refused_by_name(tmp_path):
    """--friction torque with no torque levels would run frictionless without a word: refused, naming
    the keys; the frictionless scenario is the explicit way to ask for no friction."""
    proc = solardeploy_cli("simulate", "--friction", "torque", "--scenario", "friction", "--no-plots", "--out",
                           "run", cwd=tmp_path)
    assert proc.returncode == 2
    message = proc.stderr.strip().splitlines()[-1]
    assert "friction.static_torque = 0" in message and "friction.dynamic_torque = 0" in message
    assert "friction.viscous = 0" in message and "free" in message
    assert not (tmp_path / "run").exists()


def test_the_monte_carlo_verdict_names_the_latch_probability_and_each_pass_rate(tmp_path):
    """The sweep's verdict line comes first on the console and in the report; its intervals equal
    statistics.json's (and the Clopper-Pearson interval of the counts)."""
    proc = solardeploy_cli("montecarlo", "--runs", "4", "--scheduler", "serial", "--no-plots", "--out", "mc",
                           "--set", "requirements.latch_probability=0.5",
                           "--set", "requirements.peak_radial_load=4500", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    stats = json.loads((tmp_path / "mc" / "statistics.json").read_text())
    lo, hi = stats["all_latched"]["clopper_pearson"]
    assert stats["latch_requirement"] == {"required": 0.5, "shown": lo >= 0.5, "clopper_pearson": [lo, hi]}
    (rate,) = stats["requirements"]
    assert rate["requirement"] == "requirements.peak_radial_load" and rate["runs"] == 4
    assert rate["clopper_pearson"] == pytest.approx(list(clopper_pearson(rate["passed_runs"], 4)), abs=0)
    line = next(x for x in proc.stdout.splitlines() if x.startswith("verdict: "))
    assert line == f"verdict: {stats['verdict']}"
    assert f"[{lo:.4f}, {hi:.4f}]" in line and f"{rate['passed_runs']} of 4 runs pass" in line
    assert proc.stdout.splitlines().index(line) <= 1  # first, after the sweep's own header
    report = (tmp_path / "mc" / "report.html").read_text()
    assert report.index('id="verdict"') < report.index("<h2>Statistics")


def _prose_files() -> list[Path]:
    """What a user reads: the docs, the README, the examples and the package's sources (messages,
    docstrings, help)."""
    root = source_checkout() or PACKAGE
    out = [p for p in root.rglob("*") if p.suffix in (".md", ".py", ".toml", ".j2") and p.is_file()]
    skipped = {"tests", "generated", "build", ".git"}
    return [p for p in out if not skipped & set(p.relative_to(root).parts[:1])
            and not any(part.endswith(".egg-info") for part in p.parts)]


def test_prose_counts_hinges_from_0_and_points_to_what_users_have():
    """No pointer to MODEL.md (users have docs/model.md); no 'hinge 1' for the bus-yoke hinge; no
    1-based hinge range."""
    wrong = []
    for path in _prose_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for pattern in (r"\bMODEL\.md\b", r"hinge 1 wrench", r"hinge 1 \(bus", r"k = 1\.\.N\+1",
                        r"hinge 1 hangs from", r"theta\[0\]` is hinge 1"):
            if re.search(pattern, text):
                wrong.append(f"{path}: {pattern}")
    assert not wrong, wrong
