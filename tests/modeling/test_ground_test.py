"""The ground-test configuration (``bus.fixed``): the bus clamped to the inertial frame, as on a
deployment rig. Its own model (q = theta, u = theta_dot) against independent codes with a fixed
base, the rig's load, the energy balance, and attitude control refused."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from solardeploy.modeling.config import config_from_dict, with_wing_count
from solardeploy.modeling.schema import default_data
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.metrics import derived_series
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenarios import SCENARIOS, default_scenarios, evaluate_scenario, initial_state
from solardeploy.validation.validate import brute_force_state_comparison


def _ground_test(law: str = "stribeck") -> dict:
    data = default_data()
    data["bus"]["fixed"] = True
    data["friction"]["law"] = law
    data["springs"]["k_drive"] = [0.45, 0.30, 0.25, 0.20]
    data["springs"]["residual_torque"] = [0.08, 0.05, 0.04, 0.03]
    data["friction"]["viscous"] = [0.4, 0.0, 0.0, 0.05]  # a rotary damper on the root hinge
    if law == "torque":
        data["friction"]["static_torque"] = [0.05, 0.03, 0.03, 0.02]
        data["friction"]["dynamic_torque"] = [0.03, 0.02, 0.02, 0.015]
    return data


def test_the_clamped_bus_is_a_model_of_its_own_with_hinge_states_only(generated_model):
    cfg = config_from_dict(_ground_test())
    model = generated_model(cfg)
    assert cfg.model_name == model.name == "array3_stribeck_fixed"
    assert model.fixed_base
    n = model.n_hinges
    assert model.state_names == [f"theta[{k}]" for k in range(n)] + [f"theta_dot[{k}]" for k in range(n)]
    assert list(model.control_modes) == ["none"]


@pytest.mark.parametrize("law", ["stribeck", "torque", pytest.param("lugre", marks=pytest.mark.slow)])
def test_fixed_base_matches_pinocchio_and_newton_euler(law, generated_model):
    """Mass matrix, accelerations and hinge wrenches against Pinocchio's fixed-base tree (crba,
    aba, rnea) to 1e-12, and forward dynamics with friction, residual torques and dampers against
    the Newton-Euler reference with its bus held, to 1e-10, at random stick and slip states."""
    pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
    from solardeploy.validation.validate import pinocchio_comparison

    cfg = config_from_dict(_ground_test(law))
    generated_model(cfg)
    for row in pinocchio_comparison(cfg, samples=10, seed=3):
        assert row["max_relative_difference"] < 1e-12, row
    for row in brute_force_state_comparison(cfg, samples=15, seed=4):
        assert row["max_relative_difference"] < 1e-10, row


def test_the_fixed_mass_matrix_is_the_hinge_block_of_the_free_one(generated_model):
    fixed_cfg = config_from_dict(_ground_test())
    free_data = _ground_test()
    free_data["bus"]["fixed"] = False
    free_cfg = config_from_dict(free_data)
    fixed, free = generated_model(fixed_cfg), generated_model(free_cfg)
    p_fixed, p_free = parameter_vector(fixed_cfg, fixed), parameter_vector(free_cfg, free)
    rng = np.random.default_rng(7)
    for _ in range(5):
        theta = rng.uniform(0.0, 3.0, 4)
        m_fixed = np.asarray(fixed.function("mass_matrix")(theta, p_fixed))
        m_free = np.asarray(free.function("mass_matrix")(theta, p_free))
        assert m_fixed.shape == (4, 4)
        assert np.max(np.abs(m_fixed - m_free[6:, 6:])) <= 1e-14 * np.max(np.abs(m_free))


def test_the_rig_takes_the_hinge_0_wrench(generated_model):
    """With the bus clamped, the only external force on the array is hinge 0's: the rate of change
    of the system's linear momentum (exact, by the chain rule through ``momentum``) equals the
    hinge 0 force turned from yoke axes into the (bus = inertial) axes, at random states."""
    cfg = config_from_dict(_ground_test())
    model = generated_model(cfg)
    p = parameter_vector(cfg, model)
    x = ca.SX.sym("x", model.n_x)
    linear = model.function("momentum")(x, p)[0]
    momentum_rate = ca.Function("rate", [x], [ca.jacobian(linear, x)])
    fd = model.function("forward_dynamics")
    axis, deployed = np.array(cfg.hinges.axes[0], float), cfg.hinges.deployed_angle[0]
    rng = np.random.default_rng(11)
    for _ in range(10):
        state = np.concatenate([np.array(cfg.hinges.deployed_angle) + rng.uniform(-2.5, 0.0, 4),
                                rng.normal(scale=0.3, size=4)])
        x_dot, wrench = (np.asarray(v) for v in fd(state, np.zeros(3), p)[:2])
        rate = np.asarray(momentum_rate(state)) @ x_dot.ravel()
        phi = state[0] - deployed
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(phi) * k + (1 - np.cos(phi)) * k @ k  # yoke axes -> bus (= N) axes
        force = rot @ wrench[:3, 0]
        assert np.max(np.abs(rate - force)) <= 1e-10 * max(1.0, np.max(np.abs(force)))


def test_ground_test_energy_balance_books_dampers_and_torque_law_friction():
    """T + V changes by the friction work (dampers included) and the latch work, to 1e-6, over a
    ground deployment with torque-law friction; the summary reports the rig's load."""
    cfg = config_from_dict(_ground_test("torque"))
    result = evaluate_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(rtol=1e-9, atol=1e-11))
    tr, s = result.trajectory, derived_series(result.model, result.setup.p, result.trajectory)
    names = result.model.quadrature_names
    work = tr.quadratures[:, names.index("friction_work")] + tr.quadratures[:, names.index("latch_work")]
    energy = s.kinetic + s.potential
    assert np.all(np.isfinite(tr.latch_time))
    assert np.max(np.abs(energy - energy[0] - work)) / abs(energy[0]) < 1e-6
    assert tr.quadratures[-1, names.index("friction_work")] < -1e-3
    d = result.summary
    assert d["bus_fixed"] and d["rig_peak_force_N"] >= d["peak_radial_load_N"][0] > 0.0
    assert d["peak_attitude_deg"] == [0.0, 0.0, 0.0] and d["max_bus_position_drift_m"] == 0.0


def test_attitude_control_on_a_clamped_bus_is_refused_by_name(generated_model):
    cfg = config_from_dict(_ground_test())
    model = generated_model(cfg)
    for name in ("friction_pd", "friction_fuzzy", "friction_fuzzy_smooth"):
        with pytest.raises(ValueError, match=f"{name}.*bus.fixed"):
            SCENARIOS[name].setup(cfg, model)
    assert default_scenarios(cfg) == ["free", "friction"]
    # the core itself refuses a control mode (a C user calling create)
    with pytest.raises(Exception, match="clamped"):
        simulate(model, parameter_vector(cfg, model), initial_state(cfg, model), 1.0, "pd", 0.0)


@pytest.mark.slow
def test_the_ground_test_fmu_has_no_bus_and_matches_simulate(tmp_path):
    """The FMU of the clamped-bus model: hinge states only, no torque inputs, valid, and its
    co-simulation ends where solardeploy's does (the same core)."""
    fmpy = pytest.importorskip("fmpy")
    from fmpy.validation import validate_fmu

    from solardeploy.pipeline import FmuRequest, build_fmu
    from solardeploy.runtime.scenarios import run_scenario

    cfg = config_from_dict(_ground_test())
    fmu = build_fmu(FmuRequest(cfg, tmp_path / "ground.fmu")).path
    assert validate_fmu(str(fmu)) == []
    names = [v.name for v in fmpy.read_model_description(str(fmu)).modelVariables]
    assert "theta[0]" in names and not any(n.startswith(("quat", "tau_c", "omega", "r[")) for n in names)
    angles = [f"theta[{k}]" for k in range(4)]
    result = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=15.0, output_interval=1e-2,
                               output=angles)
    tr = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions())
    end = int(np.searchsorted(tr.t, 15.0))
    theta_fmu = np.array([result[a][-1] for a in angles])
    assert np.max(np.abs(theta_fmu - tr.x[end, :4])) < 1e-6


@pytest.mark.slow
def test_the_rig_reaction_of_two_wings_is_both_roots_together(generated_model):
    """A two-wing ground test: the whole load the clamped bus puts on the array (both roots' forces
    in bus axes, summed: metrics.rig_load) equals the rate of change of the array's linear momentum
    (the chain rule through ``momentum`` and ``forward_dynamics``) at the run's samples, and the
    summary's per-root peaks are the two roots' own."""
    from solardeploy.runtime.metrics import rig_load

    cfg = config_from_dict(with_wing_count(_ground_test(), 2))
    generated_model(cfg)  # generated on first use
    result = evaluate_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=0.05))
    model, tr, p = result.model, result.trajectory, result.setup.p
    force, _ = rig_load(tr, model.structure, model, p)
    x = ca.SX.sym("x", model.n_x)
    momentum_rate = ca.Function("rate", [x], [ca.jacobian(model.function("momentum")(x, p)[0], x)])
    fd = model.function("forward_dynamics")
    rows = np.linspace(0, len(tr.t) - 1, 40).astype(int)
    for i in rows:
        p_now = p.copy()  # the pawls engaged by then (the core's discrete latch states)
        for k in np.flatnonzero(tr.latch_time <= tr.t[i]):
            p_now[model.parameter_position(f"latch.engaged[{k}]")] = 1.0
        x_dot = np.asarray(fd(tr.x[i], np.zeros(3), p_now)[0]).ravel()
        rate = np.asarray(momentum_rate(tr.x[i])) @ x_dot
        assert np.max(np.abs(rate - force[i])) <= 1e-8 * max(1.0, np.max(np.abs(force[i]))), tr.t[i]
    d = result.summary
    assert len(d["rig_root_peak_force_N"]) == 2 and d["rig_peak_force_N"] == max(d["rig_root_peak_force_N"])
    assert d["rig_total_peak_force_N"] > 0.0
