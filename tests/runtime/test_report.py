"""The design-review report: provenance, requirements equal to summary.json, a rebuild that gives the
same bytes, rendering in a real browser; --set equal to a TOML file; figures whose labels are
inside the canvas and that have legends; failures named by hinge, time and angle."""

from __future__ import annotations

import html
import json
import math
import re
import shutil
import subprocess
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from solardeploy import __version__
from solardeploy.modeling.config import load_config, load_config_for
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.margins import CURVE_POINTS
from solardeploy.runtime.metrics import derived_series
from solardeploy.runtime.model_store import find_model
from solardeploy.runtime.montecarlo.dispersions import Dispersion
from solardeploy.runtime.montecarlo.statistics import SweepColumns, figures, statistics
from solardeploy.runtime.report.deployment_view import (
    body_poses,
    box_corners,
    columns_of,
    drawn_bodies,
)
from solardeploy.runtime.report.figures import FIGURES, PANEL_FIGURES, overlapping_labels, text_outside_canvas
from solardeploy.runtime.scenarios import DEFAULT_SCENARIOS, SCENARIOS, run_scenario, scenario_parameters
from solardeploy.tests.conftest import solardeploy_cli
from solardeploy.validation.validate import brute_force_figure, mujoco_figure


class _Rows(HTMLParser):
    """The data-* attributes of the requirements table's value cells."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, str]] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "td" and "data-item" in a:
            self.rows.append(a)


#: a reviewer's requirements (the default sets none)
REQUIREMENTS = ("--set", "requirements.peak_radial_load=5000.0", "--set", "requirements.peak_axial_load=2000",
                "--set", "requirements.peak_bending_moment=[500, 400, 300, 200]", "--set",
                "requirements.deployment_time=30", "--set", "requirements.peak_attitude=5", "--set",
                "requirements.final_attitude=0.1", "--set", "requirements.min_motorization_ratio=2")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report")
    proc = solardeploy_cli("simulate", "--out", "run", *REQUIREMENTS, cwd=folder)
    assert proc.returncode == 0, proc.stderr
    return folder / "run"


def test_the_report_holds_what_was_run_and_requirements_equal_to_the_summary(default_run):
    text = (default_run / "report.html").read_text()
    record = json.loads((default_run / "run.json").read_text())
    origin = record["provenance"]
    assert origin["solardeploy_version"] == __version__ and f"<td>{__version__}</td>" in text
    assert origin["structure_hash"] in text and len(origin["structure_hash"]) == 16
    assert "solardeploy simulate --out run" in text
    config_text = (default_run / "config.toml").read_text()
    as_run = load_config_for(sets=[REQUIREMENTS[i + 1] for i in range(0, len(REQUIREMENTS), 2)])
    assert load_config(default_run / "config.toml") == as_run  # the configuration as run
    assert "[requirements]" in config_text and "peak_radial_load = 5000.0" in text
    summary = json.loads((default_run / "summary.json").read_text())["scenarios"]
    parser = _Rows()
    parser.feed(text)
    assert len(parser.rows) > 4 * len(DEFAULT_SCENARIOS)
    keys = {"peak radial load": "peak_radial_load_N", "peak axial load": "peak_axial_load_N",
            "peak bending moment": "peak_bending_moment_Nm",
            "min motorization ratio along the travel": "min_motorization_ratio",
            "static (ECSS-E-ST-33-01C) motorization ratio": "static_motorization_ratio"}
    checked = 0
    for row in parser.rows:
        d = summary[row["data-scenario"]]
        item = row["data-item"]
        value = None if row["data-value"] == "None" else float(row["data-value"])
        for label, key in keys.items():
            if item.endswith(label):
                k = int(item.split()[1])
                assert value == d[key][k], (item, value)
                checked += 1
        if item.startswith("deployment time"):
            assert value == d["deployment_time_s"]
            checked += 1
        if item.startswith("peak bus attitude"):
            assert value == max(d["peak_attitude_deg"])
            assert SCENARIOS[row["data-scenario"]].control != "none"
            checked += 1
        if item.startswith("final bus attitude"):
            assert value == math.sqrt(sum(v * v for v in d["final_attitude_deg"]))
            checked += 1
    assert checked == len(parser.rows)


def test_the_report_opens_with_its_verdict_and_the_worst_requirement(default_run):
    """The verdict is the first thing after the title: pass or fail, how many, and the worst row
    (the one furthest beyond, or closest to, its limit) with its value and limit; the scenarios
    come in the order they were run; the configuration in full is at the end, folded."""
    text = (default_run / "report.html").read_text()
    record = json.loads((default_run / "run.json").read_text())
    verdict = re.search(r'<p class="verdict (pass|fail)" id="verdict">([^<]*)</p>', text)
    assert verdict and text.index('id="verdict"') < text.index("<h2>Requirements")
    assert text.index("<h2>") > text.index('id="verdict"')  # nothing precedes it but the title
    parser = _Rows()
    parser.feed(text)
    words = html.unescape(verdict[2])
    yours = [r for r in parser.rows if "ECSS" not in r["data-item"]]
    standard = [r for r in parser.rows if "ECSS" in r["data-item"]]
    assert yours and standard

    def factor(row: dict) -> float:  # beyond the limit as a factor: the ratio rows are minima
        value, limit = float(row["data-value"]), float(row["data-limit"])
        return limit / value if "motorization" in row["data-item"] else value / limit

    def passes(row: dict) -> bool:
        return factor(row) <= 1.0

    failed = sum(not passes(r) for r in yours)
    n = len(yours)
    head = f"FAIL: {failed} of {n} of yours fail" if failed else f"PASS: {n} of {n} of yours"
    standard_fails = "; FAIL: motorization margin (ECSS-E-ST-33-01C) at hinges 0-3; worst: "
    assert words.startswith(head + standard_fails), words
    assert verdict[1] == "fail"
    worst = max(parser.rows, key=factor)  # the row named is the one furthest beyond its limit
    assert f"worst: {worst['data-item']} in {worst['data-scenario']}" in words
    # the default bending limits are per hinge: each hinge's row carries its own
    limits = {r["data-item"].split(":")[0]: float(r["data-limit"]) for r in parser.rows
              if r["data-item"].endswith("peak bending moment")}
    assert list(limits.values()) == [500.0, 400.0, 300.0, 200.0]
    heads = re.findall(r"<th>([^<]*)</th>", text[text.index("<h2>Summary"):])
    order = [h.rsplit("[", 1)[1].rstrip("]") for h in heads if h.endswith("]")]
    assert order == record["scenarios"]
    assert text.index("<h2>Configuration") > text.index("<h2>Summary")
    assert "<details><summary>The configuration in full" in text


def test_rebuilding_the_report_gives_the_same_file(default_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(default_run, copy)
    before = (copy / "report.html").read_bytes()
    proc = solardeploy_cli("report", str(copy), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "structure_hash" in proc.stdout and "solardeploy simulate --out run" in proc.stdout
    assert (copy / "report.html").read_bytes() == before


_CHECK = """<script>
window.addEventListener("load", () => {
  const images = [...document.images];
  const broken = images.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const wide = [...document.querySelectorAll("body *")].filter(e => {
    const r = e.getBoundingClientRect();
    return r.right > document.documentElement.clientWidth + 1 || e.scrollWidth > e.clientWidth + 1 &&
           getComputedStyle(e).overflowX !== "visible" && e.tagName !== "PRE";
  }).map(e => e.tagName + "." + e.className);
  const verdict = document.getElementById("verdict").getBoundingClientRect();
  const matrix = document.querySelectorAll("table.requirements tr").length - 1;
  const view = window.deploymentView, canvas = document.getElementById("deployment-view");
  const scenario = Object.keys(view.data.scenarios)[0], frames = view.data.scenarios[scenario].t.length;
  const pixels = () => Array.from(canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data);
  const first = pixels();
  const background = first.slice(0, 4).join(",");
  let drawn = 0;
  for (let i = 0; i < first.length; i += 4) if (first.slice(i, i + 4).join(",") !== background) drawn++;
  view.setFrame(frames - 1);
  const last = pixels();
  view.setFrame(Math.floor(frames / 3));
  const middle = pixels();
  const differs = (a, b) => a.some((v, i) => v !== b[i]);
  const probe = Math.floor(frames / 2), body = view.data.bodies.length - 1;
  const out = document.createElement("pre");
  out.id = "check";
  out.textContent = JSON.stringify({images: images.length, broken: broken, wide: wide,
                                    page: document.documentElement.scrollWidth,
                                    view: document.documentElement.clientWidth,
                                    verdict_bottom: verdict.bottom, viewport: window.innerHeight,
                                    matrix_rows: matrix, drawn: drawn, end_differs: differs(first, last),
                                    slider_differs: differs(last, middle), scenario: scenario,
                                    probe_t: view.data.scenarios[scenario].t[probe], probe_body: body,
                                    corner: view.corner(scenario, probe, body, 7)});
  document.body.appendChild(out);
});
</script>"""


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


@pytest.mark.skipif(_chromium() is None,
                    reason="no headless Chromium here (.ci/run installs Debian's chromium)")
def test_the_report_renders_in_a_browser_with_every_figure_and_nothing_overflowing(default_run, tmp_path):
    page = tmp_path / "page.html"
    page.write_text((default_run / "report.html").read_text().replace("</body>", _CHECK + "</body>"))
    browser = [_chromium(), "--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1280,900",
               f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([*browser, "--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    start = dom.stdout.index('<pre id="check">') + len('<pre id="check">')
    result = json.loads(dom.stdout[start:dom.stdout.index("</pre>", start)].replace("&quot;", '"'))
    figures_written = sorted(p.name for p in default_run.glob("*.svg"))
    assert result["images"] == len(figures_written) == 9
    assert result["broken"] == [] and result["wide"] == [], result
    assert result["page"] <= result["view"]
    assert result["verdict_bottom"] <= result["viewport"]  # the verdict is read without scrolling
    rows = _Rows()
    rows.feed((default_run / "report.html").read_text())
    assert result["matrix_rows"] == len({r["data-item"] for r in rows.rows})  # one row per requirement
    # the 3-D view: drawn, moved by the time line, and its boxes where the trajectory puts them
    assert result["drawn"] > 10_000 and result["end_differs"] and result["slider_differs"], result
    cfg = load_config()
    table = np.load(default_run / f"trajectory_{result['scenario']}.npz")
    run = columns_of(list(table["columns"]), table["data"], cfg.hinge_count)
    row = int(np.flatnonzero(run["t"] == result["probe_t"])[0])
    bodies = drawn_bodies(cfg)
    poses = body_poses(bodies, run["r"][row], run["quat"][row], run["theta"][row])
    expected = box_corners(bodies[result["probe_body"]], poses[result["probe_body"]])[7]
    assert np.max(np.abs(np.array(result["corner"]) - expected)) < 1e-9
    shot = tmp_path / "report.png"
    subprocess.run([*browser, f"--screenshot={shot}", (default_run / "report.html").as_uri()],
                   capture_output=True, timeout=120, check=True)
    assert shot.stat().st_size > 10_000


@pytest.mark.skipif(_chromium() is None,
                    reason="no headless Chromium here (.ci/run installs Debian's chromium)")
def test_the_report_prints_to_a_recorded_pdf(default_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(default_run, copy)
    proc = solardeploy_cli("report", str(copy), "--pdf", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = (copy / "report.pdf").read_bytes()
    assert data.startswith(b"%PDF-") and len(data) > 50_000
    assert "report.pdf" in json.loads((copy / "run.json").read_text())["files"]


def test_without_chromium_the_pdf_is_refused_saying_what_to_install(default_run, tmp_path):
    import os

    copy = tmp_path / "run"
    shutil.copytree(default_run, copy)
    env = {**os.environ, "SOLARDEPLOY_CHROMIUM": str(tmp_path / "no-such-browser")}
    proc = solardeploy_cli("report", str(copy), "--pdf", cwd=tmp_path, env=env)
    assert proc.returncode != 0 and "the PDF needs headless Chromium" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (copy / "report.pdf").exists()
    assert (copy / "report.html").is_file()


def test_set_equals_the_same_values_in_a_file(tmp_path):
    (tmp_path / "c.toml").write_text("[springs]\nk_drive = 0.36\n[scenario]\nduration = 20.0\n")
    common = ("simulate", "--scenario", "friction", "--no-plots")
    by_set = solardeploy_cli(*common, "--set", "springs.k_drive=0.36", "--set", "scenario.duration=20",
                             "--out", "a", cwd=tmp_path)
    by_file = solardeploy_cli(*common, "--config", "c.toml", "--out", "b", cwd=tmp_path)
    assert by_set.returncode == 0 and by_file.returncode == 0, by_set.stderr + by_file.stderr
    a = json.loads((tmp_path / "a" / "summary.json").read_text())["scenarios"]["friction"]
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["scenarios"]["friction"]
    for d in (a, b):
        d.pop("wall_time_s")
    assert a == b
    assert tomllib.loads((tmp_path / "a" / "config.toml").read_text())["springs"]["k_drive"] == 0.36
    bad = solardeploy_cli(*common, "--set", "springs.preload=0.5", "--out", "c", cwd=tmp_path)
    assert bad.returncode == 2 and "springs.preload" in bad.stderr
    assert "allowed: k_drive, residual_torque" in bad.stderr


@pytest.fixture(scope="module")
def runs():
    cfg = load_config()
    model = find_model(cfg)
    out = {}
    for name in DEFAULT_SCENARIOS:
        sc = SCENARIOS[name]
        tr = run_scenario(cfg, sc, IntegratorOptions())
        out[sc.title] = (tr, derived_series(model, scenario_parameters(cfg, model, sc), tr))
    return cfg, out


def _without_legend(fig) -> bool:
    """A figure that draws more than one labelled line (scenarios, codes, components) and has no
    legend to tell them apart (one legend serves the panels of a figure that share their lines)."""
    labels = {line.get_label() for ax in fig.axes for line in ax.get_lines()
              if not line.get_label().startswith("_")}
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    return len(labels) > 1 and not legends


@pytest.mark.slow
def test_the_panel_figures_of_a_flexible_run_have_their_labels_inside_and_a_legend():
    """One flexible joint per panel, the friction scenario: the panel deflection and root bending
    moment figures, per panel, keep their text on the canvas, unlabelled by overlap, with a legend."""
    from solardeploy.pipeline import ensure_model

    cfg = load_config_for(sets=["panel.flex.joints=1"])
    model = ensure_model(cfg)
    sc = SCENARIOS["friction"]
    tr = run_scenario(cfg, sc, IntegratorOptions())
    data = {sc.title: (tr, derived_series(model, scenario_parameters(cfg, model, sc), tr))}
    for name in PANEL_FIGURES:
        fig = FIGURES[name](data, cfg.margins)
        assert len(fig.axes) >= 2 * 3, name  # a row (whole run, latch window) per panel of the array
        assert text_outside_canvas(fig) == [], name
        assert overlapping_labels(fig) == [], name


def test_line_markers_sit_at_tenths_of_the_time_axis_and_a_chattering_curve_draws_in_little_memory():
    """Markers are sample indices at every tenth of the abscissa, staggered per scenario; a curve
    that chatters (40 s, 4001 samples, +-1e4) draws within 200 MB. matplotlib's fractional
    markevery measured the path instead and took samples x markers of memory: a 4-panel friction
    run (springs.k_drive = 0.36) asked for 22.6 GiB in one hinge figure and was OOM-killed."""
    import io
    import tracemalloc

    from matplotlib.figure import Figure

    from solardeploy.runtime.report.figures import _style

    t = np.linspace(0.0, 40.0, 4001)
    for i in range(4):
        marks = _style(i, t)["markevery"]
        assert np.allclose(t[marks], 40.0 * np.arange(0.02 + 0.023 * i, 1.0, 0.1), atol=0.01), i
    fig = Figure()
    fig.add_subplot().plot(t, 1e4 * (-1.0) ** np.arange(t.size), **_style(0, t))
    tracemalloc.start()
    try:
        fig.savefig(io.BytesIO(), format="png")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200e6, peak


def test_every_svg_figure_keeps_its_labels_inside_plots_the_data_and_has_a_legend(runs):
    """The report's SVG figures (runtime/report/svg_figure.py) of the four default scenarios: XML
    that parses, no label leaving the canvas (the estimated text boxes), a legend naming every
    scenario (the motorization figure: those with friction), and the motorization axis holding every
    plotted value (tests/runtime/test_decimate.py: the plotted peaks are the data's)."""
    import xml.etree.ElementTree as ElementTree

    from solardeploy.runtime.report.svg_figure import new_svg_figure

    cfg, data = runs
    for name, make in FIGURES.items():
        if name in PANEL_FIGURES:
            continue
        fig = make(data, cfg.margins, new_svg_figure)
        ElementTree.fromstring(fig.to_svg())
        assert fig.text_outside() == [], name
        labels = [label for _, label in fig.legend_entries]
        assert set(data) <= set(labels) or name == "motorization_margin.png", (name, labels)
        if name == "motorization_margin.png":
            for ax in fig.axes:
                if ax.get_visible() and ax.get_lines():
                    low, high = ax.get_ylim()
                    values = np.concatenate([line.get_ydata() for line in ax.get_lines()
                                             if len(line.get_ydata()) > 2])
                    assert low <= float(np.min(values)) and float(np.max(values)) <= high


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_every_figure_has_its_labels_inside_and_a_legend(runs, tmp_path):
    cfg, data = runs
    # rigid panels: the figures a run writes (figure_jobs leaves the panel figures to flexible ones)
    made = [(name, make(data, cfg.margins)) for name, make in FIGURES.items() if name not in PANEL_FIGURES]
    assert len(made) == 9
    t = np.linspace(0.0, 10.0, 50)
    th = np.outer(t, np.ones(4)) * 0.1
    vec = np.outer(t, np.ones(3)) * 1e-3
    made.append(("validate_mujoco.png", mujoco_figure(t, th, th + 1e-9, vec, vec, vec, vec)))
    made.append(("validate_friction.png", brute_force_figure(t, th, th + 1e-9)))
    for name, fig in made:
        assert text_outside_canvas(fig) == [], name
        assert not _without_legend(fig), name
        assert overlapping_labels(fig) == [], name
    # the motorization axis holds every plotted value up to its cap, the smallest ones included
    motorization = dict(made)["motorization_margin.png"]
    for ax in motorization.axes:
        if ax.get_visible():
            low, high = ax.get_ylim()
            values = np.concatenate([line.get_ydata() for line in ax.get_lines() if len(line.get_ydata()) > 2])
            assert low <= float(np.min(values)) and float(np.max(values)) <= high
    # the Monte Carlo figures, from a small synthetic sweep
    records = [{"run": i, "status": "ok", "reason": "", "samples": {"panel.mass": 10.0 + i},
                "outcomes": {"all_latched": 1.0, "deployment_time": 10.0 + 0.1 * i, "peak_attitude": 1.0,
                             "final_attitude": 0.1, "friction_work": 1.0, "latch_work": 1.0,
                             "first_latch_time": [9.0] * 4, "peak_radial_load": [100.0 + i] * 4,
                             "peak_axial_load": [1.0] * 4, "peak_bending_moment": [1.0] * 4,
                             "min_motorization_ratio": [2.0 + i] * 4, "min_motorization_at": [1.0] * 4},
                "margin_curves": [[2.0 + i] * CURVE_POINTS] * 4} for i in range(8)]
    disp = [Dispersion("panel.mass", "normal", False, sigma=1.0)]
    cols = SweepColumns(records, disp, 4, 8)
    with Folder.open(tmp_path) as folder:
        written = figures(folder, cols, disp, Structure(), 2.0, statistics(cols, disp, 4, 2.0))
    assert len(written) == 3


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_the_hinge_that_did_not_stay_latched_is_named_with_its_time(tmp_path):
    """Under the paper's latch law (the 5-panel array's hinge 1 falls back; the pawl, the default,
    holds it: the pawl run reports every latch held)."""
    proc = solardeploy_cli("simulate", "--panels", "5", "--scenario", "free", "--no-plots", "--out", "p5",
                           "--set", 'latch.model="paper"', cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if "all latched, stay latched" in x)
    assert "NO: hinge 1 (yoke-panel 1) fell back below its latch release angle" in line and "at t = " in line
    summary = json.loads((tmp_path / "p5" / "summary.json").read_text())["scenarios"]["free"]
    (failure,) = summary["latch_failures"]
    assert failure["hinge"] == 1 and failure["theta_deg"] < failure["limit_deg"]
    assert 0.0 < failure["t_s"] <= 40.0


def test_a_sweep_report_holds_its_statistics_and_rebuilds_the_same(tmp_path):
    proc = solardeploy_cli("montecarlo", "--scheduler", "serial", "--runs", "6", "--seed", "4", "--out", "mc",
                           cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((tmp_path / "mc" / "statistics.json").read_text())
    text = (tmp_path / "mc" / "report.html").read_text()
    lo, hi = stats["all_latched"]["clopper_pearson"]
    assert f"Clopper-Pearson CI [{lo:.4f}, {hi:.4f}]" in text
    assert f"<td>runs</td><td>{stats['runs']}</td>" in text
    assert text.count("data:image/png;base64,") == 3  # the sweep's figures, embedded
    before = (tmp_path / "mc" / "report.html").read_bytes()
    assert solardeploy_cli("report", "mc", cwd=tmp_path).returncode == 0
    assert (tmp_path / "mc" / "report.html").read_bytes() == before
