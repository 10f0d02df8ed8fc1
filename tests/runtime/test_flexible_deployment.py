"""Flexible panels through the C core (docs/model.md "Flexible panels"): the panel series the core
outputs against independent computations from the state, the rigid limit, the held peaks, the
FMU's flexible states and outputs. Each builds a flexible model on first use: the slow set."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.config import Config, load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.rotations import axis_rotation
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

pytestmark = pytest.mark.slow


def _config(*sets: str) -> Config:
    return load_config_for(None, sets=list(sets))


@cache
def _run(*sets: str, scenario: str = "friction"):
    cfg = _config(*sets)
    ensure_model(cfg)  # generated on first use, as every command does
    return evaluate_scenario(cfg, SCENARIOS[scenario], IntegratorOptions(), with_margins=False)


def _columns(result, name: str) -> np.ndarray:
    return result.trajectory[name]


def test_the_cores_panel_series_equal_the_state_and_the_joint_laws():
    """At every sample: each flexible joint's bending and torsion moments are its spring + damper
    torque, -k q - c q_dot with k = EI / (L/M) and c = (2 zeta / omega_1) k (docs/model.md); each tip's
    deflection and twist are the pieces' kinematics from the flexible angles (array_tree's pieces,
    numpy rotations); held peaks never fall below the samples."""
    cfg = _config("panel.flex.joints=2")
    result = _run("panel.flex.joints=2")
    tr = result.trajectory
    x = tr.x
    blocks = tr.state_blocks
    flex = x[:, blocks["flex"].start:blocks["flex"].stop]
    rate = x[:, blocks["flex_rate"].start:blocks["flex_rate"].stop]
    m, length = float(cfg.panel.mass), float(cfg.panel.length)
    ei, gj = float(cfg.panel_flex.bending_stiffness), float(cfg.panel_flex.torsion_stiffness)
    omega_1 = 1.8751040687119611**2 * np.sqrt(ei / (m / length * length**4))
    factor = 2 * float(cfg.panel_flex.damping_ratio) / omega_1
    k_b, k_t = ei * 2 / length, gj * 2 / length
    bending = _columns(result, "panel_bending_moment").reshape(len(tr.t), 3, 3)  # panels x sections
    torsion = _columns(result, "panel_torsion_moment").reshape(len(tr.t), 3, 3)
    for panel in range(3):
        for j in range(2):
            q_b, q_t = flex[:, 4 * panel + 2 * j], flex[:, 4 * panel + 2 * j + 1]
            r_b, r_t = rate[:, 4 * panel + 2 * j], rate[:, 4 * panel + 2 * j + 1]
            assert np.allclose(bending[:, panel, j + 1], -k_b * (q_b + factor * r_b), rtol=1e-9, atol=1e-9)
            assert np.allclose(torsion[:, panel, j + 1], -k_t * (q_t + factor * r_t), rtol=1e-9, atol=1e-9)
    # the tips from the pieces: rotate each piece by its joints' rotations, in the root piece's axes
    tree = array_tree(cfg)
    deflection = _columns(result, "panel_tip_deflection")
    twist = _columns(result, "panel_tip_twist")
    for panel, k in enumerate((1, 2, 3)):
        at = next(i for i, j in enumerate(tree) if j.kind == "hinge" and j.index == k)
        hinge, pieces = tree[at], [tree[at], tree[at + 2], tree[at + 4]]  # hinge, bend, twist, bend, twist
        assert [j.kind for j in tree[at:at + 5]] == ["hinge", "bend", "twist", "bend", "twist"]
        axis = hinge.axis
        normal = np.cross(axis, [0.0, 1.0, 0.0])
        for i in range(0, len(tr.t), 97):
            rot, tip = np.eye(3), 2 * hinge.com
            for j in range(2):
                rot = rot @ axis_rotation(axis, flex[i, 4 * panel + 2 * j]) @ axis_rotation(
                    np.array([0.0, 1.0, 0.0]), flex[i, 4 * panel + 2 * j + 1])
                tip = tip + 2 * rot @ pieces[j + 1].com
            assert abs(deflection[i, panel] - normal @ tip) < 1e-12
            assert abs(twist[i, panel] - np.arctan2(rot[0, 2] - rot[2, 0], rot[0, 0] + rot[2, 2])) < 1e-12
    for name in ("panel_bending_moment", "panel_torsion_moment", "panel_tip_deflection", "panel_tip_twist"):
        assert np.all(_columns(result, f"{name}_peak") >= np.abs(_columns(result, name)) * (1 - 1e-12))
    s = result.summary
    assert s.flex_joints == 2
    assert s.peak_panel_root_bending_moment == np.max(_columns(result, "panel_bending_moment_peak"),
                                                      axis=0).reshape(3, 3)[:, 0].tolist()
    # the latch shock rings the panels: tip deflections of millimetres, the root moment past the joints'
    assert all(1e-3 < d < 0.1 for d in s.peak_panel_tip_deflection)
    assert s.peak_panel_root_bending_moment[0] > s.peak_panel_joint_bending_moment[0]


def test_very_stiff_flexible_panels_deploy_as_the_rigid_ones():
    """EI and GJ x 1e4: the latch times within 1e-3 s of the rigid array's."""
    rigid = _run().summary
    stiff = _run("panel.flex.joints=2", "panel.flex.bending_stiffness=7.2e7",
                 "panel.flex.torsion_stiffness=4.0e7").summary
    assert np.max(np.abs(np.subtract(stiff.first_latch_time, rigid.first_latch_time))) < 1e-3
    assert stiff.all_latched_and_stay_latched
    assert max(stiff.peak_panel_tip_deflection) < 1e-4  # 1e4 times stiffer: micrometres, not millimetres


def test_the_fmu_carries_the_flexible_states_and_panel_outputs(tmp_path):
    fmpy = pytest.importorskip("fmpy", reason="fmpy is not installed")
    from solardeploy.pipeline import FmuRequest, build_fmu

    path = build_fmu(FmuRequest(_config("panel.flex.joints=1"), tmp_path / "flex.fmu")).path
    names = {v.name for v in fmpy.read_model_description(str(path)).modelVariables}
    assert {"flex_bend[1,0]", "flex_twist[3,0]", "panel_tip_deflection[1]",
            "panel_bending_moment_peak[2,1]"} <= names
    result = fmpy.simulate_fmu(str(path), stop_time=12.5, fmi_type="CoSimulation", output_interval=0.01,
                               output=["latch_time[1]", "panel_tip_deflection_peak[1]"])
    reference = _run("panel.flex.joints=1").summary
    assert abs(result["latch_time[1]"][-1] - reference.first_latch_time[1]) < 1e-5
    peak = np.max(result["panel_tip_deflection_peak[1]"])
    assert peak == pytest.approx(reference.peak_panel_tip_deflection[0], rel=0.02)


def test_the_cores_energy_balance_books_the_structural_damping_and_momentum_is_conserved():
    """Scenario free (no friction, no control), M = 1: T + V changes by exactly the latch and stop
    work and the flexible joints' damper work (both quadratures of the core), to 1e-6 of the energy
    moved; the linear momentum stays that of the start (zero) to the integrator's error."""
    result = _run("panel.flex.joints=1", scenario="free")
    tr = result.trajectory
    names = list(result.model.quadrature_names)
    energy = tr["kinetic_energy"][:, 0] + tr["potential_energy"][:, 0]
    latch = tr.quadratures[:, names.index("latch_work")]
    damping = tr.quadratures[:, names.index("structural_damping_work")]
    assert damping[-1] < -1e-3 and np.all(np.diff(damping) <= 1e-12)  # the dampers only dissipate
    balance = energy - energy[0] - latch - damping
    assert np.max(np.abs(balance)) < 1e-6 * np.max(np.abs(energy - energy[0]))
    assert result.summary.structural_damping_work == pytest.approx(damping[-1])
    momentum = np.linalg.norm(tr["linear_momentum"], axis=1)
    assert np.max(momentum) < 1e-6


def test_derive_with_flexible_joints_derives_the_flexible_model(tmp_path):
    """``derive --set panel.flex.joints=2`` derives the flexible model (it once derived the rigid one,
    10 speeds and 151 parameters): its speeds and parameter count are the generated flexible tree's."""
    import re

    from solardeploy.tests.conftest import solardeploy_cli

    tree = ensure_model(_config("panel.flex.joints=2"))
    proc = solardeploy_cli("derive", "--set", "panel.flex.joints=2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "deriving array3_stribeck_flex2" in proc.stderr
    found = re.search(r"(\d+) generalized speeds, \d+ named intermediates, (\d+) parameters", proc.stdout)
    assert found, proc.stdout
    blocks = tree.block_ranges
    speeds = sum(stop - start for name, (start, stop) in blocks.items()
                 if name in ("v", "omega", "theta_dot", "flex_rate"))
    assert (int(found[1]), int(found[2])) == (speeds, len(tree.parameter_names))
    assert speeds == 6 + 4 + 2 * 2 * 3 and len(tree.parameter_names) > 151  # the rigid model's 151


def test_a_flexible_runs_trajectory_csv_reads_as_csv(tmp_path):
    """The panel series' names hold commas (flex_bend[1,0], panel_bending[1,0]): the header is quoted
    by RFC 4180, so csv.reader gives as many fields in the header as in every row, and pandas reads
    the npz's column names."""
    import csv

    from solardeploy.runtime.folder_files import Folder
    from solardeploy.runtime.report.run_outputs import write_trajectory

    pandas = pytest.importorskip("pandas", reason="pandas is not installed")
    result = _run("panel.flex.joints=2")
    csv_path, npz_path = write_trajectory(Folder.open(tmp_path / "out", create=True), "trajectory",
                                          result.model, result.trajectory)
    with open(csv_path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert "flex_bend[1,0] [rad]" in rows[0] and len(rows) > 100
    assert {len(r) for r in rows} == {len(rows[0])}
    columns = list(np.load(npz_path)["columns"])
    assert list(pandas.read_csv(csv_path).columns) == columns == rows[0]


@pytest.mark.parametrize("sets", [("--set", "panel.flex.joints=2"), ("--wings", "2")],
                         ids=["flexible", "two_wings"])
def test_every_csv_of_a_run_reads_as_csv(tmp_path, sets):
    """Every CSV simulate writes (the trajectories, events.csv) of a flexible and a two-wing run:
    csv.reader gives as many fields in the header as in every row (RFC 4180 quoting), and pandas
    reads each trajectory's names as its npz records them."""
    import csv

    from solardeploy.tests.conftest import solardeploy_cli

    pandas = pytest.importorskip("pandas", reason="pandas is not installed")
    proc = solardeploy_cli("simulate", *sets, "--scenario", "friction", "--no-plots", "--out", "run",
                           cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    files = sorted((tmp_path / "run").glob("*.csv"))
    assert {f.name for f in files} >= {"events.csv", "trajectory_friction.csv"}
    for path in files:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) > 1 and {len(r) for r in rows} == {len(rows[0])}, path.name
        if path.name.startswith("trajectory_"):
            columns = list(np.load(path.with_suffix(".npz"))["columns"])
            assert list(pandas.read_csv(path).columns) == columns == rows[0]


def test_error_control_on_the_positions_takes_fewer_steps_and_moves_the_loads_as_measured():
    """M = 1, the friction scenario, rtol 1e-6: --error-control positions (the rates out of the
    error norm, as ADAMS' GSTIFF/I3) takes under half the accepted steps of the default full norm
    (measured 5.9k against 14.7k); the latch times stay within 1e-4 s and the peak radial loads
    within 1e-3 relative of the full norm's (measured 3e-5 s, 7e-4), but the panel root bending
    moments move by more than 1e-3 (measured 2.6e-2 against a run at rtol 1e-9, where the full
    norm is within 1.7e-4): why it is not the default (docs/measured.md)."""
    cfg = _config("panel.flex.joints=1")
    ensure_model(cfg)
    full, positions = (evaluate_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(error_control=ec),
                                         with_margins=False).summary for ec in ("all", "positions"))
    assert positions.integrator_steps < 0.5 * full.integrator_steps
    assert np.max(np.abs(np.subtract(positions.first_latch_time, full.first_latch_time))) < 1e-4
    radial = np.asarray(full.peak_radial_load)
    assert np.max(np.abs(np.asarray(positions.peak_radial_load) - radial) / radial) < 1e-3
    root = np.asarray(full.peak_panel_root_bending_moment)
    assert np.max(np.abs(np.asarray(positions.peak_panel_root_bending_moment) - root) / root) > 1e-3
