"""Two wings on one bus (docs/model.md "Wings"): a tree of two chains, wing 2 the mirror image of
wing 1 through the bus x-z plane unless per-hinge lists make them differ."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from solardeploy.modeling.config import ConfigError, load_config, load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.metrics import derived_series
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario
from solardeploy.validation.validate import brute_force_state_comparison

#: a bus inertia without xy and yz products: mirror-symmetric through its x-z plane
SYMMETRIC_BUS = "bus.inertia=[[700.0, 0.0, -8.0], [0.0, 650.0, 0.0], [-8.0, 0.0, 720.0]]"
TORQUE_LEVELS = ["friction.law=\"torque\"", "friction.static_torque=0.05", "friction.dynamic_torque=0.03"]


def test_wing_2_is_wing_1_mirrored_unless_the_lists_say_otherwise():
    one, two = load_config_for(), load_config_for(wings=2)
    assert two.model_name == "array3x2_stribeck" and two.hinge_count == 8 and two.hinges_per_wing == 4
    for a, b in zip(one.hinges.axes, two.hinges.axes[4:], strict=True):
        assert b == (-a[0], a[1], -a[2])  # an axial vector through the x-z plane
    assert two.hinges.axes[:4] == one.hinges.axes
    assert two.hinges.deployed_angle == one.hinges.deployed_angle * 2
    assert load_config_for(path=None, wings=1).to_dict() == one.to_dict()


def test_a_per_hinge_list_of_the_wrong_length_for_two_wings_is_refused(tmp_path):
    path = tmp_path / "pair.toml"
    path.write_text("[wings]\ncount = 2\n[springs]\nk_drive = [0.3, 0.3, 0.3, 0.3]\n")
    with pytest.raises(ConfigError, match=r"springs\.k_drive = .*list of 8 entries .*for each of the 2 wings"):
        load_config(path)
    path.write_text("[wings]\ncount = 3\n")
    with pytest.raises(ConfigError, match=r"wings\.count = 3: must be 1 or 2"):
        load_config(path)


def test_every_command_that_takes_a_configuration_takes_wings(tmp_path):
    """--wings sits beside --panels on every subcommand (derive, generate, fmu, simulate,
    montecarlo, tune, validate), and a count other than 1 or 2 is refused by the command line
    before anything is written."""
    import argparse

    from solardeploy.cli import build_parser
    from solardeploy.tests.conftest import solardeploy_cli

    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    with_panels = [name for name, sub in commands.choices.items()
                   if "--panels" in {o for a in sub._actions for o in a.option_strings}]
    assert {"derive", "generate", "fmu", "simulate", "montecarlo", "tune", "validate"} <= set(with_panels)
    required = {"fit": ["--data", "m.csv", "--params", "friction.mu_static"]}  # the options a command needs
    for name in with_panels:
        assert parser.parse_args([name, *required.get(name, []), "--wings", "2"]).wings == 2, name
    proc = solardeploy_cli("simulate", "--wings", "3", "--scenario", "free", "--out", "w3", cwd=tmp_path)
    assert proc.returncode == 2 and "--wings = 3: must be 1 or 2" in proc.stderr
    assert not (tmp_path / "w3").exists()


def test_each_wing_owns_its_run_of_every_per_hinge_state_block():
    """Wing w's part of theta, theta_dot and LuGre's z is the w-th run of n / wings entries: the
    parts tile each block without overlap, and a memoryless law (no z) has no z part."""
    from solardeploy.modeling.model_spec import ModelSpec

    layout = ModelSpec.of(2, 3, "lugre").layout
    lugre = layout.wing_blocks()
    for block in ("theta", "theta_dot", "z"):
        per_hinge = layout.block(block)
        one, two = lugre["wing1"][block], lugre["wing2"][block]
        assert (one.start, one.stop, two.start, two.stop) == (
            per_hinge.start, per_hinge.start + 4, per_hinge.start + 4, per_hinge.stop)
        assert one.unit == per_hinge.unit and two.doc.endswith("of wing 2")
    assert set(ModelSpec.of(2, 3).layout.wing_blocks()["wing1"]) == {"theta", "theta_dot"}
    fixed = ModelSpec.of(2, 3, fixed_base=True).layout.wing_blocks()
    assert (fixed["wing2"]["theta"].start, fixed["wing2"]["theta_dot"].start) == (4, 12)
    with pytest.raises(ValueError, match=r"n_hinges = 8: must be wings = 3 times"):
        ModelSpec.from_hinges(8, "stribeck", wings=3)


@pytest.mark.slow  # each law's two-wing model is generated and compiled here (about 15 s each)
@pytest.mark.parametrize("law", ["stribeck", "torque"])
def test_two_wings_match_pinocchio_and_newton_euler_trees(law):
    """forward_dynamics, the mass matrix and the hinge wrenches of the two-wing tree against
    Pinocchio's (crba, aba, rnea) to 1e-12 and against the Newton-Euler tree with friction to
    1e-10 at random stick and slip states."""
    pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
    from solardeploy.validation.validate import pinocchio_comparison

    sets = TORQUE_LEVELS if law == "torque" else []
    cfg = load_config_for(wings=2, sets=sets)
    ensure_model(cfg)
    for row in pinocchio_comparison(cfg, samples=10, seed=8):
        assert row["max_relative_difference"] < 1e-12, row
    for row in brute_force_state_comparison(cfg, samples=10, seed=9):
        assert row["max_relative_difference"] < 1e-10, row


def _pair(asymmetric: bool):
    """The mirror pair on a mirror-symmetric bus; ``asymmetric``: the lagging_wing scenario (wing 2's
    friction times scenario.lagging_friction_factor, 3)."""
    cfg = load_config_for(wings=2, sets=[SYMMETRIC_BUS, *TORQUE_LEVELS])
    scenario = SCENARIOS["lagging_wing" if asymmetric else "friction"]
    result = evaluate_scenario(cfg, scenario, IntegratorOptions(rtol=1e-9, atol=1e-11))
    return cfg, result


@pytest.mark.slow
def test_a_mirror_pair_deploys_mirror_symmetric_and_a_lagging_wing_does_not():
    """Mirror-image wings on a mirror-symmetric bus, from stowed with friction and no control:
    through the latch impacts both wings' angles agree to 1e-9 rad, the bus turns about y only
    (|omega_x|, |omega_z| < 1e-9 rad/s) and its CoM does not move along y (< 1e-9 m/s); momentum
    stays zero and the energy balance closes. With wing 2's friction tripled, none of that holds."""
    _, result = _pair(asymmetric=False)
    model, tr = result.model, result.trajectory
    theta = tr.x[:, model.state_slice("theta")]
    omega, v = tr.x[:, model.state_slice("omega")], tr.x[:, model.state_slice("v")]
    assert result.summary["all_latched_and_stay_latched"]
    assert np.max(np.abs(theta[:, :4] - theta[:, 4:])) < 1e-9
    assert np.max(np.abs(omega[:, [0, 2]])) < 1e-9 and np.max(np.abs(v[:, 1])) < 1e-9
    assert np.max(np.abs(omega[:, 1])) > 1e-4  # it does turn about y
    s = derived_series(model, result.setup.p, tr)
    # from rest, no control: zero, to the integration tolerance (rtol 1e-9) of momenta that the
    # wings' own reach tens of kg m/s (measured drift 4e-9 kg m/s, 1e-8 kg m^2/s)
    assert np.max(np.abs(s.linear_momentum)) < 1e-7 and np.max(np.abs(s.angular_momentum)) < 1e-6
    names = model.quadrature_names
    work = tr.quadratures[:, names.index("friction_work")] + tr.quadratures[:, names.index("latch_work")]
    energy = s.kinetic + s.potential
    assert np.max(np.abs(energy - energy[0] - work)) / abs(energy[0]) < 1e-6

    cfg, lagging = _pair(asymmetric=True)
    factors = [lagging.setup.p[model.parameter_position(f"friction.factor[{k}]")] for k in range(8)]
    assert factors == [1.0] * 4 + [cfg.scenario.lagging_friction_factor] * 4 == [1.0] * 4 + [3.0] * 4
    tr2 = lagging.trajectory
    theta2 = tr2.x[:, model.state_slice("theta")]
    assert np.max(np.abs(theta2[:, :4] - theta2[:, 4:])) > 1e-2
    assert np.max(np.abs(tr2.x[:, model.state_slice("omega")][:, [0, 2]])) > 1e-5
    latch = np.array(lagging.summary["first_latch_time_s"])
    assert np.all(latch[4:] > latch[:4])  # the wing with more friction latches later
    assert lagging.summary["wing_deployment_spread_s"] == pytest.approx(latch[4:].max() - latch[:4].max())
    assert result.summary["wing_deployment_spread_s"] < 1e-9


def test_the_lagging_wing_scenarios_need_two_wings():
    with pytest.raises(ValueError, match=r"lagging_wing.*needs two wings"):
        SCENARIOS["lagging_wing"].check(load_config())


@pytest.mark.slow
def test_a_release_delay_holds_the_root_hinge_until_its_time():
    """wings.release_delay = [0, 4] s: wing 2's root hinge does not turn before 4 s (it is held by
    its friction times 1e4: creep below 1e-5 rad) and deploys after it; wing 1 deploys as usual,
    so the wings deploy out of step; a scenario without friction cannot hold it and is refused."""
    cfg = load_config_for(wings=2, sets=["wings.release_delay=[0.0, 4.0]"])
    result = evaluate_scenario(cfg, SCENARIOS["friction"])
    tr, model = result.trajectory, result.model
    theta = tr.x[:, model.state_slice("theta")]
    held = tr.t <= 4.0
    assert np.max(np.abs(theta[held, 4] - theta[0, 4])) < 1e-5
    assert theta[tr.t >= 6.0, 4][0] - theta[0, 4] > 0.05
    assert np.max(np.abs(theta[held, 0] - theta[0, 0])) > 0.05  # wing 1 is not held
    assert result.summary["wing_deployment_spread_s"] > 1.0
    assert len(result.setup.schedule) == 1 and result.setup.schedule[0][0] == 4.0
    with pytest.raises(ValueError, match=r"'free' has no friction.*release_delay"):
        SCENARIOS["free"].check(cfg)


@pytest.mark.slow
def test_the_two_wing_friction_deployment_matches_the_newton_euler_tree():
    """15 s of the friction deployment of two wings (wing 2's friction x 3, so the wings differ)
    against the Newton-Euler tree integrated by scipy's DOP853, both at rtol 1e-12 (at 1e-11 the
    stick-slip of the slow wing leaves 3e-8): hinge angles to 1e-8 rad (measured 1.1e-9)."""
    from solardeploy.validation.validate import brute_force_comparison

    cfg = load_config_for(wings=2, sets=["friction.factor=[1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0, 3.0]"])
    ensure_model(cfg)
    (row,) = brute_force_comparison(cfg, None, duration=15.0, rtol=1e-12)
    assert row["max_difference"] < 1e-8, row


@pytest.mark.slow
def test_the_two_wing_monte_carlo_disperses_each_wing_on_its_own(tmp_path):
    """The two-wing default dispersions name only per-hinge and per-panel entries (each wing's
    drawn on its own), and a sweep reports the residual disturbance about x and z and the
    wing-to-wing spread per run."""
    import json

    from solardeploy.runtime.montecarlo.dispersions import load_dispersions
    from solardeploy.tests.conftest import solardeploy_cli

    cfg = load_config_for(wings=2)
    model = ensure_model(cfg)
    names = {d.name for d in load_dispersions(None, model.parameter_names, wings=2)}
    assert {f"friction.factor[{k}]" for k in range(8)} <= names
    assert {f"panel.mass[{j}]" for j in range(6)} <= names
    assert not any(n.startswith(("friction.mu_", "friction.preload", "ccl.cable")) for n in names)
    proc = solardeploy_cli("montecarlo", "--wings", "2", "--runs", "4", "--scheduler", "serial", "--out", "mc",
                           cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "wing-to-wing deployment spread [s]" in proc.stdout
    outcomes = json.loads((tmp_path / "mc" / "statistics.json").read_text())["outcomes"]
    assert outcomes["wing_deployment_spread"]["count"] >= 1 and outcomes["peak_attitude_xz"]["p50"] > 0.0
    # per wing: each wing's deployment time, and the spread is their difference, run by run
    rows = list(csv.DictReader((tmp_path / "mc" / "runs.csv").open()))
    deployed = [r for r in rows if r["wing_deployment_spread [s]"] not in ("", "nan")]
    assert deployed and "wing 2 deployment time [s]" in proc.stdout
    for r in deployed:
        t1, t2 = float(r["deployment_time_wing1 [s]"]), float(r["deployment_time_wing2 [s]"])
        assert abs(abs(t1 - t2) - float(r["wing_deployment_spread [s]"])) < 1e-12
        assert max(t1, t2) == pytest.approx(float(r["deployment_time [s]"]), abs=1e-12)


@pytest.mark.slow  # MuJoCo steps the two-wing tree at 1e-4 s
def test_the_two_wing_tree_deploys_as_mujoco_does(tmp_path):
    """Frictionless deployment of the two-wing tree against MuJoCo's nested chains (the validate
    rows: hinge angles, bus attitude and position within their tolerances) over 15 s."""
    pytest.importorskip("mujoco", reason="mujoco (test extra) is not installed")
    from solardeploy.validation.validate import mujoco_comparison

    cfg = load_config_for(wings=2)
    ensure_model(cfg)
    rows = mujoco_comparison(cfg, None, duration=15.0)
    assert len(rows) == 4
    for row in rows:
        assert row["pass"], row


@pytest.mark.slow  # the two-wing FMU's binary is compiled here
def test_the_two_wing_fmu_validates_and_deploys_as_solardeploy_does(tmp_path):
    """The FMU of two wings passes FMPy's validator, and its co-simulation of the friction
    scenario ends where solardeploy's does (every hinge of both wings) and latches at the same
    times."""
    fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) is not installed")
    from fmpy.validation import validate_fmu

    from solardeploy.pipeline import FmuRequest, build_fmu
    from solardeploy.runtime.scenarios import run_scenario

    cfg = load_config_for(wings=2)
    fmu = build_fmu(FmuRequest(cfg, tmp_path / "two_wings.fmu")).path
    assert validate_fmu(str(fmu)) == []
    model = ensure_model(cfg)
    angles = [f"theta[{k}]" for k in range(model.n_hinges)]
    assert len(angles) == 8
    tr = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=1e-3))
    result = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=15.0, output_interval=1e-3,
                               relative_tolerance=1e-9, output=angles)
    theta_fmu = np.column_stack([result[a] for a in angles])
    end = int(np.searchsorted(tr.t, 15.0))
    assert np.max(np.abs(theta_fmu[-1] - tr.x[end, model.state_slice("theta")])) < 1e-4
    latch_on = np.array(cfg.hinges.deployed_angle) + cfg.latch.x2_offset
    crossed = np.argmax(theta_fmu >= latch_on, axis=0)
    assert np.all(theta_fmu[crossed, range(len(angles))] >= latch_on)  # every hinge latched
    assert np.max(np.abs(result["time"][crossed] - tr.latch_time)) < 2e-3


@pytest.mark.slow  # the two-wing model is generated and compiled here
def test_the_per_hinge_figures_put_the_wings_side_by_side():
    """With two wings the per-hinge figures have a row per hinge position and each wing's two
    columns beside the other's: every axis shows its own hinge (wing 2 lags, so a swapped or
    repeated wing fails), titled with its wing."""
    from solardeploy.modeling.structure import Structure
    from solardeploy.runtime.model_store import parameter_vector
    from solardeploy.runtime.report.figures import FIGURES
    from solardeploy.runtime.scenarios import run_scenario

    cfg = load_config_for(wings=2)
    model = ensure_model(cfg)
    tr = run_scenario(cfg, SCENARIOS["lagging_wing"], IntegratorOptions(output_step=1e-2))
    series = derived_series(model, parameter_vector(cfg, model), tr)
    fig = FIGURES["hinge_angles.png"]({"lagging_wing": (tr, series)}, cfg.margins)
    n_h, per_wing = model.n_hinges, model.n_hinges // 2
    assert len(fig.axes) == per_wing * 4
    theta = np.degrees(tr.x[:, model.state_slice("theta")])
    assert np.max(np.abs(theta[:, :per_wing] - theta[:, per_wing:])) > 1.0  # the wings differ
    for k in range(n_h):
        wing, row = divmod(k, per_wing)
        for col in (2 * wing, 2 * wing + 1):  # the whole run (decimated) and its latch window
            line = fig.axes[row * 4 + col].get_lines()[0]
            at = np.searchsorted(tr.t, np.asarray(line.get_xdata()))
            np.testing.assert_array_equal(line.get_ydata(), theta[at, k])  # this hinge's own samples
        whole = fig.axes[row * 4 + 2 * wing].get_lines()[0].get_ydata()
        assert whole.max() == theta[:, k].max() and whole.min() == theta[:, k].min()
        assert fig.axes[row * 4 + 2 * wing].get_title() == Structure.from_hinges(n_h, 2).label(k)
        assert f"wing {wing + 1}" in Structure.from_hinges(n_h, 2).label(k)
