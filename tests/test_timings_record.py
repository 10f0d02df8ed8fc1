"""The README's timings are the record's (benchmarks/user_timings.json, made by ``solardeploy
bench --section user``): each quoted number equals the recorded one, so a stale claim fails here;
nothing is timed."""

from __future__ import annotations

import json
import re
from importlib import resources

import pytest

from solardeploy.tests.conftest import source_checkout

#: where the README quotes each timing: the record's key and the sentence around the number
QUOTES = {
    "simulate_cold_s": r"the first `solardeploy simulate` took (\S+) s",
    "simulate_integration_s": r"40 s deployments themselves (\S+) s side by side",
    "simulate_warm_s": r"a warm `solardeploy simulate` takes (\S+) s with its figures",
    "simulate_no_plots_warm_s": r"and (\S+) s with `--no-plots`",
    "my_array_first_use_s": r"caches\s+it: (\S+) s for this one",
    "animate_s": r"10 s of GIF \((\S+) s to render\)",
    "montecarlo_200_s": r"\((\S+) s for 200 runs there",
    "generate_s": r"one model per friction law \((\S+) s\)",
    "fmu_s": r"Model Exchange \+ Co-Simulation \((\S+) s\)",
}


def _record() -> dict:
    return json.loads(resources.files("solardeploy.benchmarks").joinpath("user_timings.json").read_text())


def test_the_record_says_where_and_how_it_was_measured():
    record = _record()
    assert record["command"] == "solardeploy bench --section user"
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", record["date_utc"])
    assert record["machine"]["cpus"] >= 1 and record["machine"]["system"]
    assert set(QUOTES) <= set(record["timings_s"])
    assert all(value > 0 for value in record["timings_s"].values())


def test_every_timing_the_readme_quotes_is_the_records():
    checkout = source_checkout()
    if checkout is None:
        pytest.skip("needs the source checkout's README.md (set SOLARDEPLOY_SOURCE)")
    text = " ".join((checkout / "README.md").read_text().split())  # wrapped lines joined
    timings = _record()["timings_s"]
    for key, pattern in QUOTES.items():
        found = re.search(pattern.replace(r"\s+", " "), text)
        assert found, f"README.md quotes no {key} ({pattern!r})"
        assert found.group(1) == f"{timings[key]:.1f}", (key, found.group(1), timings[key])


def test_the_fit_figures_docs_fitting_quotes_are_its_records():
    """docs/fitting.md quotes ``bench --section fit`` (benchmarks/results_fit.json): the wall time
    and the runs counted."""
    checkout = source_checkout()
    if checkout is None:
        pytest.skip("needs the source checkout's docs/fitting.md (set SOLARDEPLOY_SOURCE)")
    record = json.loads(resources.files("solardeploy.benchmarks").joinpath("results_fit.json").read_text())
    assert record["command"] == "solardeploy bench --section fit" and record["fit"]["target_s"] == 30.0
    text = " ".join((checkout / "docs" / "fitting.md").read_text().split())
    found = re.search(r"\(benchmarks/results_fit.json, 2 cores, warm\): (\S+) s, (\d+) model runs \((\d+) of "
                      r"them for (\d+) Jacobians\)", text)
    assert found, "docs/fitting.md quotes no bench --section fit figures"
    fit = record["fit"]
    assert found.groups() == (f"{fit['wall_s']:.1f}", str(fit["model_runs"]), str(fit["jacobian_runs"]),
                              str(fit["jacobians"]))
