"""The results table (modeling/results.py) is the one owner of every result: a time series added to
it, in the test alone, reaches the C core's outputs, the trajectory, the CSV, the summary and the
FMU's variables; the summary, its schema, the console rows and the Monte Carlo outcomes all come
from the same table."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from solardeploy.codegen.fmu import FmuLayout, fmu_sources
from solardeploy.codegen.generate import render_tree, write_tree
from solardeploy.modeling import results
from solardeploy.modeling.config import load_config
from solardeploy.modeling.results import SUMMARY_VALUES, RunSummary, TimeSeries
from solardeploy.runtime import strict_json
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.metrics import derived_series, summary
from solardeploy.runtime.model_store import read_tree
from solardeploy.runtime.montecarlo.runs import HINGE_OUTCOMES, SCALAR_OUTCOMES
from solardeploy.runtime.report.record_schemas import SUMMARY, parse_json
from solardeploy.runtime.report.run_outputs import summary_rows, write_trajectory
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario, scenario_parameters, simulate_setup

#: a time series of the test alone: an output slot the core does not fill (its entries stay 0),
#: put first so that every other slot's offset moves
THROWAWAY = TimeSeries("throwaway", "hinges", "N", "a throwaway output of the test")


@dataclasses.dataclass(frozen=True, kw_only=True)
class _SummaryWithThrowaway(RunSummary):
    peak_throwaway: list = results._value(  # noqa: RUF009 (a dataclasses.field)
        "N", "largest |throwaway| per hinge", "numbers", per="hinges", peak_of="throwaway")


@pytest.fixture(scope="module")
def default_result():
    cfg = load_config()
    return cfg, evaluate_scenario(cfg, SCENARIOS["friction"])


def test_a_throwaway_output_reaches_the_trajectory_the_csv_the_summary_and_the_fmu(tmp_path: Path, monkeypatch,
                                                                                   default_result):
    cfg, reference = default_result
    monkeypatch.setattr(results, "TIME_SERIES", (THROWAWAY, *results.TIME_SERIES))
    monkeypatch.setattr(results, "RunSummary", _SummaryWithThrowaway)
    files, _ = render_tree([cfg])
    write_tree(files, tmp_path / "tree")
    model = read_tree(tmp_path / "tree", cfg.model_name)
    assert model.output_names[0] == "throwaway"
    header = (model.folder / f"{model.name}_sim.h").read_text()
    assert f"#define {model.name.upper()}_SIM_OUT_THROWAWAY 0" in header

    sc = SCENARIOS["friction"]
    setup = sc.setup(cfg, model)
    tr = simulate_setup(model, setup)
    assert "throwaway" in tr.variables() and tr["throwaway"].shape == (len(tr.t), model.n_hinges)
    assert np.all(tr["throwaway"] == 0.0)
    # every other slot moved by n_hinges and still reads what the committed model's core writes
    for name in ("radial_load", "tau_friction", "kinetic_energy", "quadratures"):
        assert np.array_equal(tr[name], reference.trajectory[name]), name

    folder = Folder.open(tmp_path / "out", create=True)
    csv_path, _ = write_trajectory(folder, "trajectory", model, tr)
    header = csv_path.read_text().splitlines()[0].split(",")
    wanted = [f"throwaway[{k}] [N]" for k in range(model.n_hinges)]
    assert [h for h in header if h.startswith("throwaway")] == wanted

    p = scenario_parameters(cfg, model, sc)
    s = summary(model, p, tr, derived_series(model, p, tr), cfg.margins)
    assert isinstance(s, _SummaryWithThrowaway)
    assert s.to_json()["peak_throwaway"] == [0.0] * model.n_hinges
    assert s.peak_radial_load == reference.summary.peak_radial_load

    fmu_files, _ = fmu_sources(model.name, tmp_path / "tree", model.entry, list(setup.x0), list(p), "test")
    xml = fmu_files["modelDescription.xml"].decode()
    layout = FmuLayout(model.entry)
    names = [o.name for o in layout.outputs()]
    assert names[:model.n_hinges] == [f"throwaway[{k}]" for k in range(model.n_hinges)]
    assert all(f'name="throwaway[{k}]"' in xml for k in range(model.n_hinges))
    # the FMU reads each output at its slot of the core's vector: the throwaway at 0.., the rest after
    index = layout.output_index()
    assert index[:model.n_hinges] == list(range(model.n_hinges))
    assert index[names.index("radial_load[0]")] == model.output_slice("radial_load").start


def test_the_summary_round_trips_through_summary_json_and_its_schema(default_result):
    _, result = default_result
    s = result.summary
    text = strict_json.dumps({"scenarios": {"friction": s.to_json()}})
    back = parse_json(Path("summary.json"), text.encode(), SUMMARY)["scenarios"]["friction"]
    assert RunSummary.from_json(back) == s
    # today's key names, units in the suffix, are the serialised names
    assert s["peak_radial_load_N"] == s.peak_radial_load and s["deployment_time_s"] == s.deployment_time
    # the peaks are the table's: the core's peak over every step, never below a sample
    assert s.peak_radial_load == np.maximum(result.trajectory.step_peaks["radial_load"],
                                            result.trajectory["radial_load"].max(axis=0)).tolist()


def test_every_summary_row_and_outcome_names_fields_of_the_table(default_result):
    _, result = default_result
    names = {v.name for v in SUMMARY_VALUES}
    for row in summary_rows():
        assert set(row.fields) <= names, row.label
        assert row.show(result.summary)  # every row reads on the default run (margins included)
    # units come from the table: the bending row says N m, the latch row s
    titles = {r.title() for r in summary_rows()}
    assert "peak bending moment per hinge [N m]" in titles and "deployment time [s]" in titles
    assert dict(HINGE_OUTCOMES)["peak_bending_moment"] == "N*m"
    assert dict(SCALAR_OUTCOMES)["peak_attitude"] == "deg"
    out = results.outcomes_of(result.summary)
    assert out["peak_attitude"] == max(result.summary.peak_attitude)
    assert math.isclose(out["final_attitude"], float(np.linalg.norm(result.summary.final_attitude)))
    assert len(out["peak_radial_load"]) == result.summary.hinges


def test_a_clamped_bus_run_has_no_bus_rows_and_keeps_the_bus_keys():
    s = RunSummary.from_json({**_minimal(), "bus_fixed": True, "rig_peak_force_N": 10.0,
                              "rig_peak_moment_Nm": 1.0})
    assert "bus" not in s.sections() and "rig" in s.sections()
    shown = [r.title() for r in summary_rows() if r.applies(s)]
    assert not any(t.startswith(("peak attitude", "bus position")) for t in shown)
    assert "rig_peak_force_N" in s.to_json() and "peak_attitude_deg" in s.to_json()


def _minimal() -> dict:
    """A summary.json object with every required key (a 2-hinge run)."""
    out = {}
    for v in SUMMARY_VALUES:
        if not v.required:
            continue
        n = {"hinges": 2, "axes": 3}.get(v.per or "", 1)
        out[v.key] = {"numbers": [0.0] * n, "number_or_null": 0.0, "integer": 0, "count": 2, "boolean": True,
                      "string_or_null": None, "objects": []}[v.kind]
    return out


def test_the_exported_hinge_loads_are_the_wrench_split_an_independent_formula_gives(default_result):
    """hinge_loads (modeling/loads.py's one split, which the C core calls): |F_r| = |a x F|,
    |F_a| = |a . F|, |M_b| = |a x M| for the unit axis a, at every sample of the friction run."""
    _, result = default_result
    model = result.model
    p = result.setup.p
    wrench = result.trajectory["wrench"]  # (n, 6, n_h)
    loads = model.function("hinge_loads")
    for i in range(0, len(result.trajectory.t), 97):
        radial, axial, bending = (np.asarray(v).ravel() for v in loads(wrench[i], p))
        for k in range(model.n_hinges):
            a = np.array([p[model.parameter_position(f"hinges.axes[{k},{j}]")] for j in range(3)])
            f, m = wrench[i, :3, k], wrench[i, 3:, k]
            scale = 1.0 + np.linalg.norm(f) + np.linalg.norm(m)
            assert abs(radial[k] - np.linalg.norm(np.cross(a, f))) < 1e-12 * scale
            assert abs(axial[k] - abs(a @ f)) < 1e-12 * scale
            assert abs(bending[k] - np.linalg.norm(np.cross(a, m))) < 1e-12 * scale
        # and the core's sampled loads are these
        assert np.allclose(result.trajectory["radial_load"][i], radial, rtol=1e-14, atol=1e-9)
