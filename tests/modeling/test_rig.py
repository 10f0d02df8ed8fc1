"""The ground rig (docs/model.md "The rig"): gravity, offload supports with their offset, moving mass
and friction, on a clamped bus. Facts: an ideal offload is the gravity-free run exactly; a support off
the centre of mass gives the hand-computed couple at t = 0; the generated functions equal the
Newton-Euler reference (which shares no code with them) with every rig term on; the energy balance
closes with the supports' friction work; the pads' mass changes the mass matrix by the hand tensor;
a support off the CoM makes a torsion pendulum of the hand formula; rig values on a free-floating
bus are refused by name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solardeploy.codegen.functions import build_functions
from solardeploy.modeling.checks import ConfigError
from solardeploy.modeling.config import load_config_for
from solardeploy.modeling.model import derive_cached
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenarios import scenario, simulate_setup
from solardeploy.validation.newton_euler import BruteForceDynamics, NewtonEuler

G = [0.0, 0.0, -9.80665]  #: down along -z: the hinge axes (+-z) vertical
RIG = [f"rig.gravity={G}", "rig.support.offset=[[0.02, -0.03, 0.0], [0.05, 0.1, 0.01], [-0.04, 0.0, 0.0], "
       "[0.0, -0.2, 0.02]]", "rig.support.mass=[1.5, 0.8, 0.8, 2.0]", "rig.support.friction=0.002",
       "rig.support.viscous=0.3", "air.density=1.225"]


def _rig(*sets: str, panels: int | None = None):
    return load_config_for(None, panels=panels, sets=["bus.fixed=true", *sets])


def _run(generated_model, config, rtol: float = 1e-9):
    model = generated_model(config)
    setup = scenario("friction", config).setup(config, model)
    return model, simulate_setup(model, setup, IntegratorOptions(rtol=rtol, atol=rtol * 1e-2))


def test_an_ideal_offload_is_the_gravity_free_deployment(generated_model):
    """Gravity with every support at its body's CoM: the weight and the support cancel exactly, so
    the whole deployment equals the gravity-free one (to 1e-10 rad; measured: identical)."""
    _, free = _run(generated_model, _rig())
    _, ideal = _run(generated_model, _rig(f"rig.gravity={G}"))
    assert np.max(np.abs(ideal.x - free.x)) <= 1e-10
    assert np.array_equal(np.isfinite(free.latch_time), np.isfinite(ideal.latch_time)) and free.latch_time.all()


def test_a_support_off_the_centre_of_mass_gives_the_hand_couple_at_the_start(generated_model):
    """The yoke's support moved by r (body axes) with gravity along the hinge axes: its weight and
    the support leave the couple r x (-m g); at rest in the stowed state the hinge-0 wrench (parent
    on child) then differs from the ideal offload's by -(r x (-m g)) = m r x g, nothing else moving
    (the couple is normal to the axis: a constraint load)."""
    r = np.array([0.07, -0.02, 0.0])
    wrench = {}
    for name, offset in (("ideal", [0.0, 0.0, 0.0]), ("offset", r.tolist())):
        config = _rig(f"rig.gravity={G}", f"rig.support.offset=[{offset}, [0, 0, 0], [0, 0, 0], [0, 0, 0]]")
        model = generated_model(config)
        p = parameter_vector(config, model)
        x0 = np.array(model.structure.start_state(model.block_ranges, config.scenario.initial_angles))
        out = model.function("forward_dynamics")(x0, np.zeros(3), p)
        wrench[name] = np.asarray(out[1])[:, 0]
        accelerations = np.asarray(out[0]).ravel()
        wrench[name + "_acc"] = accelerations
    yoke_mass = load_config_for(None).yoke.mass
    # stowed (theta_0 = 0): the yoke's axes are R(a_0, -deployed_0) from the bus's; g along a_0 is the same
    hand = yoke_mass * np.cross(r, np.array(G))
    assert np.allclose(wrench["offset"][3:] - wrench["ideal"][3:], hand, rtol=1e-12, atol=1e-12)
    assert np.allclose(wrench["offset"][:3], wrench["ideal"][:3], rtol=1e-12, atol=1e-12)
    assert np.array_equal(wrench["offset_acc"], wrench["ideal_acc"])


@pytest.mark.parametrize("panels, joints", [(1, 0), (3, 0), (1, 2)], ids=["1-panel", "3-panel", "flexible-M2"])
def test_the_generated_functions_equal_the_newton_euler_reference_on_the_rig(panels, joints):
    """forward_dynamics with gravity tilted from the axes, supports off the CoM (on a flexible
    panel, on the piece that holds the point), pads and friction, and the air's drag on the panels,
    against the brute-force Newton-Euler reference at random states: accelerations and hinge
    wrenches to 1e-10."""
    n_h = panels + 1
    sets = ["rig.gravity=[0.4, -0.3, -9.80665]", f"panel.flex.joints={joints}", "air.density=1.225",
            f"rig.support.offset={[[0.03 * k, 0.05 - 0.04 * k, 0.01] for k in range(n_h)]}",
            f"rig.support.mass={[1.0 + k for k in range(n_h)]}", "rig.support.friction=0.01",
            "rig.support.viscous=0.5"]
    config = _rig(*sets, panels=panels)
    model = derive_cached(config.model_spec)
    fns = build_functions(model)
    p = model.params.values(config)
    reference = BruteForceDynamics(config)
    n_q = n_h + model.spec.n_flex
    rng = np.random.default_rng(panels + joints)
    for _ in range(4):
        x = np.concatenate([rng.uniform(0.2, 1.4, n_h), rng.normal(0, 0.01, n_q - n_h),
                            rng.normal(0, 0.3, n_q)])
        x_dot, wrench = (np.asarray(v) for v in fns["forward_dynamics"](x, np.zeros(3), p)[:2])
        u_dot, wrench_ref, _ = reference.accelerations(x[:n_q], np.concatenate([np.zeros(6), x[n_q:]]),
                                                       np.zeros(3))
        assert np.max(np.abs(x_dot[n_q:].ravel() - u_dot[6:])) <= 1e-10 * np.max(np.abs(u_dot[6:]))
        assert np.max(np.abs(wrench - wrench_ref.T)) <= 1e-10 * np.max(np.abs(wrench_ref))


def test_the_energy_balance_closes_with_the_supports_friction_work(generated_model):
    """Over the 40 s deployment with pads, offsets, support friction and drag, and air at sea
    level: kinetic + potential (springs, cable loops, gravity and the supports' weight) changes by
    the friction work (hinges, supports and the air's drag: the core's quadrature) plus the latch
    work, to 1e-6 J; and the power the core books equals the reference's at a state of the run."""
    config = _rig(*RIG)
    model, tr = _run(generated_model, config)
    energy = (tr["kinetic_energy"] + tr["potential_energy"]).ravel()
    q = tr["quadratures"]
    names = model.quadrature_names
    work = q[:, names.index("friction_work")] + q[:, names.index("latch_work")]
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-6
    assert np.all(np.isfinite(tr.latch_time))
    _, free = _run(generated_model, _rig(f"rig.gravity={G}"))
    assert np.all(tr.latch_time > free.latch_time)  # the supports' friction slows the deployment
    i = int(np.searchsorted(tr.t, 3.0))
    x = tr.x[i]
    n = model.n_hinges
    p = parameter_vector(config, model)
    rig_power = float(np.asarray(model.function("forward_dynamics")(x, np.zeros(3), p)[5]).item())
    reference = NewtonEuler(config).rig_power(x[:n], np.concatenate([np.zeros(6), x[n:]]))
    assert rig_power < 0 and rig_power == pytest.approx(reference, rel=1e-12)


def test_the_air_on_a_panel_turning_about_its_hinge_dissipates_the_hand_integral(generated_model):
    """The tip panel turning alone at theta_dot (every other rate zero): its surface moves along its
    normal at theta_dot s (s from the hinge line), so the drag's power is -1/2 rho C_d w |theta_dot|^3
    integral_0^L s^3 ds = -1/2 rho C_d w |theta_dot|^3 L^4 / 4 (4-point Gauss-Legendre integrates
    the cubic exactly; the smoothing moves it by (v_eps / v)^2 / 2 < 1e-6 here)."""
    config = _rig("air.density=1.225", "air.drag_coefficient=1.17")
    model = generated_model(config)
    p = parameter_vector(config, model)
    rate = 5.0
    x = np.concatenate([[0.3, 1.1, 2.0, 2.7], [0.0, 0.0, 0.0, rate]])
    power = float(np.asarray(model.function("forward_dynamics")(x, np.zeros(3), p)[5]).item())
    width, length = float(p[model.parameter_position("panel.width[2]")]), float(p[model.parameter_position(
        "panel.length[2]")])
    hand = -0.5 * 1.225 * 1.17 * width * rate**3 * length**4 / 4
    assert power == pytest.approx(hand, rel=1e-6)


def test_the_air_adds_the_strip_theory_mass_to_the_mass_matrix(generated_model):
    """With the air, the tip panel's hinge row of M gains the added mass of its strips: each moves
    along the normal at theta_dot s (s from the hinge line), so M_33 grows by c_a rho pi w^2 / 4
    integral_0^L s^2 ds = c_a rho pi w^2 L^3 / 12; the yoke (no air) and every row without a panel
    turning keep theirs where no panel moves (M_00 grows by the panels' strips about hinge 0's line)."""
    vacuum, air = _rig(), _rig("air.density=1.225", "air.added_mass_coefficient=0.9")
    model = generated_model(vacuum)
    theta = np.array(load_config_for(None).hinges.deployed_angle)
    mass = {name: np.asarray(model.function("mass_matrix")(theta, parameter_vector(cfg, model)))
            for name, cfg in (("vacuum", vacuum), ("air", air))}
    p = parameter_vector(air, model)
    width, length = (float(p[model.parameter_position(f"panel.{key}[2]")]) for key in ("width", "length"))
    hand = 0.9 * 1.225 * math.pi * width**2 * length**3 / 12
    assert mass["air"][3, 3] - mass["vacuum"][3, 3] == pytest.approx(hand, rel=1e-12)
    assert mass["air"][0, 0] > mass["vacuum"][0, 0]


def test_the_pads_change_the_mass_matrix_by_their_point_masses(generated_model):
    """A pad of mass m_s at each support point S adds m_s J_S^T J_S to M, with J_S's column i the
    velocity of S from hinge i's rate, a_i x (S - H_i) (bus axes; the Newton-Euler reference's poses,
    independent of the generated code)."""
    pads = [0.5, 1.0, 2.0, 4.0]
    offset = [[0.02, -0.03, 0.0], [0.05, 0.1, 0.01], [-0.04, 0.0, 0.0], [0.0, -0.2, 0.02]]
    bare = _rig(f"rig.support.offset={offset}")
    loaded = _rig(f"rig.support.offset={offset}", f"rig.support.mass={pads}")
    model = generated_model(bare)
    theta = np.array([0.3, 1.1, 2.0, 2.7])
    mass = {name: np.asarray(model.function("mass_matrix")(theta, parameter_vector(cfg, model)))
            for name, cfg in (("bare", bare), ("loaded", loaded))}
    chain = NewtonEuler(bare)
    rots, coms, hinges = chain.poses(theta)
    hand = np.zeros((4, 4))
    for k in range(4):  # the pad under hinge k's child, body k + 1 of the chain
        point = coms[k + 1] + rots[k + 1] @ np.array(offset[k])
        jac = np.zeros((3, 4))
        for i in range(k + 1):  # the hinges inboard of it (one chain)
            jac[:, i] = np.cross(rots[i + 1] @ chain.axes[i], point - hinges[i])
        hand += pads[k] * jac.T @ jac
    assert np.allclose(mass["loaded"] - mass["bare"], hand, rtol=1e-12, atol=1e-12)


def test_a_support_off_the_centre_of_mass_is_a_torsion_pendulum(generated_model, tmp_path):
    """One panel on the rig, gravity along -y (the span, at the deployed angle) normal to the
    horizontal hinge axes, the panel's support a distance d beyond its CoM along the span (above
    it): hinge 1 free, hinge 0 locked, no cable loop. The panel is a pendulum on its torsion
    spring: w^2 = (k + m g d) / I_h, I_h = I_zz + m (L/2)^2 + m_s (L/2 + d)^2 (the pad at S); with
    the support below the CoM (d < 0) the gravity stiffness changes sign, and here, larger than the
    spring's, the rest is unstable: a divergent mode at the rate sqrt(|w^2|)."""
    from solardeploy.runtime.studies.linearize import LinearizeRequest, linearize_into_folder

    g, d, m_s = 9.80665, 0.08, 0.7
    for sign in (1, -1):
        config = load_config_for(None, panels=1, sets=[
            "bus.fixed=true", "ccl.cable_stiffness=0.0", f"rig.gravity=[0.0, {-g}, 0.0]",
            f"rig.support.offset=[[0, 0, 0], [0, {sign * d}, 0]]", f"rig.support.mass=[0.0, {m_s}]"])
        result = linearize_into_folder(LinearizeRequest(config, tmp_path / f"lin{sign}", free="1",
                                                        model_provider=generated_model))
        (mode,) = result.linear.modes
        model = generated_model(config)
        p = parameter_vector(config, model)
        value = {name: float(p[model.parameter_position(name)]) for name in (
            "panel.mass[0]", "panel.length[0]", "panel.inertia[0,2,2]", "springs.k_drive[1]")}
        m, length = value["panel.mass[0]"], value["panel.length[0]"]
        i_hinge = value["panel.inertia[0,2,2]"] + m * (length / 2) ** 2 + m_s * (length / 2 + sign * d) ** 2
        omega2 = (value["springs.k_drive[1]"] + sign * m * g * d) / i_hinge
        assert mode.kind == ("elastic" if omega2 > 0 else "divergent")  # below the CoM: m g d beats k
        assert mode.frequency_hz == pytest.approx(math.sqrt(abs(omega2)) / (2 * math.pi), rel=1e-10)


def test_rig_values_on_a_free_floating_bus_are_refused_by_name():
    for item in (f"rig.gravity={G}", "rig.support.mass=1.0", "rig.support.offset=[0.1, 0, 0]",
                 "air.density=1.2"):
        with pytest.raises(ConfigError, match=r"(rig|air)\..*clamped bus \(bus.fixed = true\)"):
            load_config_for(None, sets=[item])
    load_config_for(None, sets=["rig.support.mass=0.0"])  # the default is no rig at all
