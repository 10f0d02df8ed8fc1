"""``solardeploy simulate`` end to end: the scenarios run side by side in threads and the files are
written by forked workers; what lands on disk must equal a direct serial run of each scenario."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from solardeploy.cli import main
from solardeploy.modeling.config import load_config
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

FIGURES = ("hinge_angles", "bus_attitude", "control_torque", "friction_torque", "hinge_radial_load",
           "hinge_bending_moment", "energy_momentum")


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("simulate")
    assert main(["simulate", "--scenario", "free", "friction_pd", "--png", "--out", str(out)]) == 0
    return out


def test_summary_and_trajectories_equal_a_serial_run(out_dir):
    summary = json.loads((out_dir / "summary.json").read_text())["scenarios"]
    assert set(summary) == {"free", "friction_pd"}
    cfg = load_config()
    for name in ("free", "friction_pd"):
        tr = run_scenario(cfg, SCENARIOS[name], IntegratorOptions())
        # the threaded run is the same computation: bit-identical latch times and states
        assert summary[name]["first_latch_time_s"] == tr.latch_time.tolist()
        assert summary[name]["integrator_steps"] == tr.steps
        assert summary[name]["ros34pw2_steps"] == tr.steps_stiff and summary[name]["w_matrices"] == tr.jacobians
        npz = np.load(out_dir / f"trajectory_{name}.npz")
        columns = [str(c) for c in npz["columns"]]
        data = npz["data"]
        assert np.array_equal(data[:, 0], tr.t)
        first_state = columns.index("r[0] [m]")
        assert np.array_equal(data[:, first_state:first_state + tr.x.shape[1]], tr.x)
        csv = out_dir / f"trajectory_{name}.csv"
        header = csv.read_text().split("\n", 1)[0].split(",")
        assert header == columns
        assert all(h.endswith("]") and " [" in h for h in header)  # every column names its unit
        assert np.allclose(np.loadtxt(csv, delimiter=",", skiprows=1), data, rtol=1e-9, atol=1e-300)


def test_every_figure_is_an_svg_and_with_png_a_png_too(out_dir):
    """The report's figures are SVG documents (XML that parses, a line per scenario and panel); --png
    writes each as a PNG file too (matplotlib, for slides)."""
    import xml.etree.ElementTree as ElementTree

    for name in FIGURES:
        root = ElementTree.fromstring((out_dir / f"{name}.svg").read_text())
        assert root.tag.endswith("svg"), name
        assert len(root.findall(".//{http://www.w3.org/2000/svg}polyline")) >= 2, name
        data = (out_dir / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", name
        assert len(data) > 20_000, name  # axes, lines and labels were drawn, not an empty canvas
    record = json.loads((out_dir / "run.json").read_text())["files"]
    assert {f"{n}.svg" for n in FIGURES} <= set(record) and {f"{n}.png" for n in FIGURES} <= set(record)
    report = (out_dir / "report.html").read_text()  # each figure once, as its SVG
    assert report.count("data:image/svg+xml;base64,") == len(list(out_dir.glob("*.svg")))
    assert "data:image/png;base64," not in report


def test_unknown_scenario_is_named(tmp_path, capsys):
    assert main(["simulate", "--scenario", "frictionless", "--out", str(tmp_path)]) == 2
    assert "scenario = 'frictionless': allowed free, friction" in capsys.readouterr().err


@pytest.mark.parametrize("command", [("simulate", "--scenario", "free"),
                                     ("montecarlo", "--scheduler", "serial", "--runs", "2")],
                         ids=["simulate", "montecarlo"])
def test_no_plots_loads_no_plotting_library(tmp_path, command):
    """--no-plots (issue 48): the run is written without importing matplotlib at all (it took 2 s of
    imports under load)."""
    code = ("import sys; from solardeploy.cli import main; "
            f"rc = main({[*command, '--no-plots', '--out', 'out']!r}); "
            "print('RESULT', rc, sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')[:3])")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert "RESULT 0 []" in proc.stdout, proc.stdout[-1000:] + proc.stderr[-2000:]


def test_the_figures_and_report_of_a_run_load_no_plotting_library(tmp_path):
    """The default simulate draws its figures as SVG without matplotlib (issue 48: the nine PNGs took
    2.7 of the 3.9 s of a warm run): none of it is imported, and the report embeds every figure."""
    code = ("import sys; from solardeploy.cli import main; "
            "rc = main(['simulate', '--scenario', 'free', 'friction', '--out', 'out']); "
            "print('RESULT', rc, sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')[:3])")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert "RESULT 0 []" in proc.stdout, proc.stdout[-1000:] + proc.stderr[-2000:]
    report = (tmp_path / "out" / "report.html").read_text()
    assert report.count("data:image/svg+xml;base64,") == len(list((tmp_path / "out").glob("*.svg"))) == 9


@pytest.mark.slow  # 20 s: 4000 s of deployments and their 100k-row trajectories
def test_each_summary_is_printed_as_soon_as_its_scenario_is_integrated(tmp_path):
    """The four default scenarios over 1000 s (about 1 s of integration each) on this machine's
    cores, read from the pipe as they come: with fewer cores than scenarios they run in waves, and
    the first summary arrives while the last wave still integrates, at least 0.4 s before the last
    summary (printed together at the end they came within milliseconds); every summary comes before
    the closing 'wrote ...' line."""
    import os
    import time

    from solardeploy.modeling.name_tables import DEFAULT_SCENARIOS

    proc = subprocess.Popen([sys.executable, "-m", "solardeploy", "simulate", "--set", "scenario.duration=1000",
                             "--no-plots", "--out", "run"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, bufsize=1)
    arrivals = {}
    for line in proc.stdout:
        for name in DEFAULT_SCENARIOS:
            if line.startswith("== ") and line.rstrip().endswith(f"[{name}]"):
                arrivals[name] = time.perf_counter()
        if line.startswith("wrote "):
            arrivals["wrote"] = time.perf_counter()
    assert proc.wait(timeout=600) == 0
    assert set(arrivals) == {*DEFAULT_SCENARIOS, "wrote"}, arrivals
    summaries = sorted(arrivals[n] for n in DEFAULT_SCENARIOS)
    assert arrivals["wrote"] >= summaries[-1]
    if (os.cpu_count() or 1) >= len(DEFAULT_SCENARIOS):
        pytest.skip("as many cores as scenarios: they all end together (the order is checked above)")
    assert summaries[-1] - summaries[0] > 0.4, arrivals
