"""The per-hinge drive springs with residual torque, per-hinge dampers and the yoke's pulley ratio
(issue: your own array): each changes forward_dynamics as its formula says, and the energy
balance books it."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.modeling.config import config_from_dict, load_config_for
from solardeploy.modeling.schema import default_data
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.metrics import derived_series
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario
from solardeploy.validation.hinge_torques import cable_loop_torques, drive_torques
from solardeploy.validation.validate import brute_force_state_comparison


def _own_array(law: str = "stribeck", yoke_ratio: float = 1.8) -> dict:
    data = default_data()
    data["friction"]["law"] = law
    data["springs"]["k_drive"] = [0.45, 0.30, 0.25, 0.20]
    data["springs"]["residual_torque"] = [0.08, 0.05, 0.04, 0.03]
    data["friction"]["viscous"] = [0.4, 0.0, 0.0, 0.05]  # a rotary damper on the root hinge
    data["ccl"]["yoke_ratio"] = yoke_ratio
    data["ccl"]["loop_stiffness"] = [18.0, 3.0, 5.0]  # N m/rad, per loop (the rule: 16.2, 4.05, 4.05)
    return data


@pytest.mark.parametrize("law, tolerance", [("stribeck", 1e-10), ("lugre", 1e-9)])
def test_forward_dynamics_with_the_new_keys_matches_newton_euler(law, tolerance):
    """Accelerations, wrenches and friction torques against the numpy Newton-Euler reference (its
    own drive, cable-loop and damper formulas) at random stick and slip states (LuGre: the
    generated loop's accuracy for that law, as for the reference array)."""
    cfg = config_from_dict(_own_array(law))
    rows = brute_force_state_comparison(cfg, samples=20, seed=3)
    for row in rows:
        assert row["max_relative_difference"] < tolerance, row


def test_hinge_torques_follow_their_formulas():
    """drive = k_k (deployed_k - theta_k) + residual_k and the cable loops with the yoke ratio, at
    random angles, against the numpy formulas; and the new keys really enter p."""
    cfg = config_from_dict(_own_array())
    model = ensure_model(cfg)
    p = parameter_vector(cfg, model)
    torques = model.function("hinge_torques")
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.zeros(model.n_x)
        x[3] = 1.0
        theta = rng.uniform(0.0, 3.1, model.n_hinges)
        x[model.state_slice("theta")] = theta
        drive, cable, _ = (np.asarray(v).ravel() for v in torques(x, p))
        assert np.max(np.abs(drive - drive_torques(cfg, theta))) < 1e-13
        assert np.max(np.abs(cable - cable_loop_torques(cfg, theta))) < 1e-9
    default = parameter_vector(load_config_for(), model)
    changed = {n.split("[")[0] for n, a, b in zip(model.parameter_names, p, default, strict=True) if a != b}
    assert changed == {"springs.k_drive", "springs.residual_torque", "friction.viscous", "ccl.yoke_ratio",
                       "ccl.loop_stiffness"}


def test_an_empty_loop_stiffness_is_the_rule():
    """ccl.loop_stiffness = [] (p: -1, the rule) and the rule's values given explicitly give the
    same dynamics; a wrong length is refused naming the expected one."""
    model = ensure_model(load_config_for())
    rule = default_data()
    explicit = default_data()
    k1 = 4500.0 * 0.06**2
    explicit["ccl"]["loop_stiffness"] = [k1, k1 / 4, k1 / 4]
    p_rule, p_explicit = (parameter_vector(config_from_dict(d), model) for d in (rule, explicit))
    assert p_rule[model.parameter_position("ccl.loop_stiffness[0]")] == -1.0
    fd = model.function("forward_dynamics")
    x = np.zeros(model.n_x)
    x[3] = 1.0
    x[model.state_slice("theta")] = [0.4, 1.1, 0.9, 1.3]
    a, b = (np.asarray(fd(x, np.zeros(3), p)[0]).ravel() for p in (p_rule, p_explicit))
    assert np.max(np.abs(a - b)) <= 1e-14 * np.max(np.abs(a)) and np.max(np.abs(a)) > 0
    explicit["ccl"]["loop_stiffness"] = [1.0, 2.0]
    with pytest.raises(ValueError, match=r"must be \[\] \(the rule\) or a list of 3 entries"):
        config_from_dict(explicit)


def test_a_scalar_is_every_hinges_value():
    data = default_data()
    data["springs"]["k_drive"] = [0.30] * 4
    model = ensure_model(load_config_for())
    assert np.array_equal(parameter_vector(config_from_dict(data), model),
                          parameter_vector(load_config_for(), model))
    data["springs"]["k_drive"] = [0.30] * 3
    with pytest.raises(ValueError, match=r"springs\.k_drive = \[0\.3, 0\.3, 0\.3\]: must be a number \(every "
                                         r"hinge\) or a list of 4 entries"):
        config_from_dict(data)


def test_energy_balance_books_residual_torques_and_dampers():
    """T + V changes by the friction work (the dampers' included) and the latch work, to 1e-6 of
    the initial energy, over a deployment with residual torques and a damper."""
    cfg = config_from_dict(_own_array(yoke_ratio=2.0))  # 2: the loops synchronise the deployed array
    result = evaluate_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(rtol=1e-9, atol=1e-11))
    tr, s = result.trajectory, derived_series(result.model, result.setup.p, result.trajectory)
    names = result.model.quadrature_names
    work = tr.quadratures[:, names.index("friction_work")] + tr.quadratures[:, names.index("latch_work")]
    energy = s.kinetic + s.potential
    assert np.all(np.isfinite(tr.latch_time))  # it deployed
    assert np.max(np.abs(energy - energy[0] - work)) / abs(energy[0]) < 1e-6
    assert abs(tr.quadratures[-1, names.index("friction_work")]) > 1e-3  # the damper and friction did work


def test_panels_of_their_own_mass_length_and_inertia_match_the_references():
    """A root panel with the harness and a shorter outer panel: forward_dynamics against the
    Newton-Euler reference to 1e-10 and mass matrix, accelerations and wrenches against Pinocchio
    to 1e-12, at random states."""
    pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin', the test extra) is not installed")
    from solardeploy.validation.validate import pinocchio_comparison

    data = default_data()
    data["panel"]["mass"] = [14.0, 10.0, 8.0]
    data["panel"]["length"] = [1.4, 1.4, 1.1]
    data["panel"]["inertia"] = [[[3.5, 0.0, 0.0], [0.0, 1.3, 0.0], [0.0, 0.0, 2.2]],
                                [[2.6, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.6]],
                                [[1.6, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 0.8]]]
    cfg = config_from_dict(data)
    model = ensure_model(cfg)
    assert parameter_vector(cfg, model)[model.parameter_position("panel.inertia[2,1,1]")] == 0.8
    for row in brute_force_state_comparison(cfg, samples=10, seed=4):
        assert row["max_relative_difference"] < 1e-10, row
    for row in pinocchio_comparison(cfg, samples=10):
        assert row["max_relative_difference"] < 1e-12, row
    data["panel"]["mass"] = [14.0, 10.0]
    wrong = r"panel\.mass = \[14\.0, 10\.0\]: must be a number \(every panel\) or a list of 3"
    with pytest.raises(ValueError, match=wrong):
        config_from_dict(data)


def test_the_potential_energy_is_the_integral_of_the_drive_and_cable_loop_laws():
    """Laws once: the energy function's potential is the drive spring's and the cable loops', so
    -dV/dtheta_k is exactly the drive torque (modeling/motorization.py's law) plus the cable-loop
    torque the dynamics apply, symbolically, and V vanishes with the drive at the deployed angles."""
    import sympy as sp

    from solardeploy.modeling import loads
    from solardeploy.modeling.model import derive_cached
    from solardeploy.modeling.model_spec import ModelSpec
    from solardeploy.modeling.motorization import drive_spring_potential, drive_spring_torque

    th, dep, k, r = sp.symbols("theta deployed k r", real=True)
    potential = drive_spring_potential(th, dep, k, r)
    assert sp.expand(-sp.diff(potential, th) - drive_spring_torque(th, dep, k, r)) == 0
    model = derive_cached(ModelSpec.of(1, 2), with_kane=False)
    theta = list(model.states.theta)
    ccl = loads.all_ccl_torques(theta, model.params)
    for i, angle in enumerate(theta):
        applied = model.drive_torque[i] + ccl[i]
        assert sp.expand(-sp.diff(model.potential_energy, angle) - applied) == 0, i
