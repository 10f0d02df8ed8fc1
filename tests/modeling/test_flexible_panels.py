"""Flexible panels (docs/model.md "Flexible panels"): the segmented panels against the continuous
beam, against Pinocchio on the same segmented tree, the recursion against Kane's equations, the
energy balance with the structural dampers, and the refused inputs."""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from solardeploy.codegen.functions import build_functions, build_kane_forward_dynamics, build_rigid_dynamics
from solardeploy.codegen.recursive_dynamics import composite_mass_matrix
from solardeploy.codegen.sympy_to_casadi import SxTranslator
from solardeploy.modeling.checks import ConfigError
from solardeploy.modeling.config import Config, load_config_for
from solardeploy.modeling.model import derive
from solardeploy.modeling.model_spec import ModelSpec, StateLayout
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.topology import build_topology
from solardeploy.tests.numeric import blocks_of, random_x

#: beta L of the clamped-free beam's first two bending modes
BETA_L = (1.8751040687119611, 4.6940911329741746)


def _config(joints: int, panels: int = 3, sets: tuple[str, ...] = (), law: str | None = None) -> Config:
    return load_config_for(None, panels=panels, friction_law=law,
                           sets=[f"panel.flex.joints={joints}", *sets])


def _numbers(cfg: Config, params: ParameterSet) -> dict:
    return dict(zip(params.symbols, params.values(cfg), strict=True))


def clamped_panel_frequencies(joints: int, sets: tuple[str, ...] = ()) -> tuple[list[float], list[float]]:
    """(bending, torsion) natural frequencies [Hz] of one reference panel clamped at its hinge (bus
    fixed, hinges 0 and 1 locked; ``sets``: more keys, e.g. a root fitting): the generated mass
    matrix's flexible block against the joints' stiffness, each mode classed by where its
    eigenvector lives."""
    cfg = _config(joints, panels=1, sets=("bus.fixed=true", *sets))
    params = ParameterSet(cfg.model_spec)
    topo = build_topology(params)
    values = _numbers(cfg, params)
    tr = SxTranslator({s: ca.SX(v) for s, v in values.items()})
    q = ca.SX.sym("q", topo.n_joints)
    mass = ca.Function("m", [q], [composite_mass_matrix(topo, tr, q)])
    angles = np.zeros(topo.n_joints)
    angles[:2] = cfg.hinges.deployed_angle
    m_ff = np.array(mass(angles))[6 + 2:, 6 + 2:]
    stiffness = np.zeros(cfg.model_spec.n_flex)
    for f in topo.flex:
        stiffness[f.bend - 2] = float(f.k_bend.xreplace(values))
        stiffness[f.twist - 2] = float(f.k_twist.xreplace(values))
    w2, vectors = scipy.linalg.eigh(np.diag(stiffness), m_ff)
    freq = np.sqrt(w2) / (2 * np.pi)
    bending_share = np.sum(vectors[0::2] ** 2, axis=0) / np.sum(vectors**2, axis=0)
    return ([float(f) for f, s in zip(freq, bending_share, strict=True) if s > 0.5],
            [float(f) for f, s in zip(freq, bending_share, strict=True) if s <= 0.5])


def continuous_frequencies(cfg: Config) -> tuple[list[float], float]:
    """Euler-Bernoulli clamped-free bending (first two) and the first torsion frequency [Hz] of the
    reference panel (docs/model.md)."""
    m, length = float(cfg.panel.mass), float(cfg.panel.length)
    ei, gj = float(cfg.panel_flex.bending_stiffness), float(cfg.panel_flex.torsion_stiffness)
    i_span = float(np.array(cfg.panel.inertia)[1, 1])
    bending = [b**2 / (2 * np.pi) * np.sqrt(ei / (m / length * length**4)) for b in BETA_L]
    return bending, 1 / (4 * length) * np.sqrt(gj / (i_span / length))


def test_clamped_panel_frequencies_converge_to_the_continuous_beam():
    bending, torsion = continuous_frequencies(_config(0, panels=1))
    errors = {}
    for joints in (4, 8):
        b, t = clamped_panel_frequencies(joints)
        errors[joints] = (b[0] / bending[0] - 1, b[1] / bending[1] - 1, t[0] / torsion - 1)
    first, second, twist = errors[8]
    assert abs(first) < 0.005 and abs(second) < 0.015 and abs(twist) < 0.005, errors
    # the Hencky chain converges as 1/M^2: each error 3x to 5x smaller at M = 8 than at M = 4
    for at_4, at_8 in zip(errors[4], errors[8], strict=True):
        assert 3.0 < abs(at_4 / at_8) < 5.0, errors
    # the physics contract's figures for this rule: +0.35 %, +1.19 %, -0.16 %
    assert np.allclose([first, second, twist], [0.0035, 0.0119, -0.0016], atol=5e-4), errors


def test_the_straight_segmented_panel_has_the_rigid_panels_mass_and_inertia():
    for joints in (1, 3):
        cfg = _config(joints, panels=1, sets=("bus.fixed=true",))
        params = ParameterSet(cfg.model_spec)
        topo = build_topology(params)
        values = _numbers(cfg, params)
        rigid = build_topology(ParameterSet(ModelSpec.of(1, 1, cfg.friction.law, True)))
        pieces = topo.bodies[2:]
        masses = [float(b.mass.xreplace(values)) for b in pieces]
        assert np.isclose(sum(masses), float(cfg.panel.mass), rtol=1e-14)
        # straight: the pieces' CoMs along the span at their mid-lengths, the panel's centre at L/2
        lengths = [float(b.length.xreplace(values)) for b in pieces if b.mass != 0]
        ends = np.cumsum([0.0, *lengths])
        centres = (ends[:-1] + ends[1:]) / 2
        pmasses = [m for m in masses if m]
        com = np.dot(pmasses, centres) / sum(pmasses)
        assert np.isclose(com, float(cfg.panel.length) / 2, rtol=1e-14)
        inertia = sum(np.array(b.inertia.xreplace(values), dtype=float) for b in pieces if b.mass != 0)
        steiner = sum(m * (c - com) ** 2 for m, c in zip(pmasses, centres, strict=True))
        inertia = inertia + steiner * np.diag([1, 0, 1])
        rigid_params = ParameterSet(ModelSpec.of(1, 1, "stribeck", True))
        rigid_values = _numbers(_config(0, 1, ("bus.fixed=true",)), rigid_params)
        reference = np.array(rigid.bodies[2].inertia.xreplace(rigid_values), dtype=float)
        assert np.allclose(inertia, reference, rtol=1e-13, atol=1e-13)


@cache
def _flexible_model(joints: int, law: str = "stribeck"):
    cfg = _config(joints, law=law)
    model = derive(cfg.model_spec)
    return cfg, model, build_functions(model)


def _random_state(rng: np.random.Generator, lay: StateLayout, cfg: Config) -> np.ndarray:
    return random_x(blocks_of(lay), rng, cfg.hinges.deployed_angle)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["stribeck", "lugre"])
def test_recursion_with_friction_equals_kanes_equations(law):
    cfg, model, fns = _flexible_model(2, law)
    kane = build_kane_forward_dynamics(model)
    p = model.params.values(cfg)
    lay = model.spec.layout
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = _random_state(rng, lay, cfg)
        tau = rng.normal(size=3)
        x_dot, wrench, tau_f, residual = fns["forward_dynamics"](x, tau, p)[:4]
        u_dot = np.array(x_dot).ravel()[lay.n_q:lay.n_q + lay.n_u]
        k_u_dot, k_wrench, k_tau_f, _ = kane(x, tau, p)
        assert float(residual) < 1e-10
        assert np.max(np.abs(u_dot - np.array(k_u_dot).ravel())) < 1e-10 * np.max(np.abs(u_dot))
        wrench, k_wrench, tau_f, k_tau_f = map(np.array, (wrench, k_wrench, tau_f, k_tau_f))
        assert np.max(np.abs(wrench - k_wrench)) < 1e-10 * np.max(np.abs(k_wrench))
        assert np.max(np.abs(tau_f - k_tau_f)) < 1e-10 * (np.max(np.abs(tau_f)) + 1)


@pytest.mark.slow
def test_segmented_tree_matches_pinocchio():
    pin = pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
    from solardeploy.validation.pinocchio_tree import pinocchio_joint_configuration, pinocchio_tree, tree_order

    cfg, model, fns = _flexible_model(2)
    rigid_dynamics = build_rigid_dynamics(model)
    p = model.params.values(cfg)
    lay = model.spec.layout
    pm = pinocchio_tree(cfg)
    data = pm.createData()
    order = tree_order(cfg)  # the joint coordinate of each Pinocchio joint after the free flyer
    rng = np.random.default_rng(11)
    for _ in range(5):
        x = _random_state(rng, lay, cfg)
        x[lay.slice("r")] = 0.0
        x[lay.slice("quat")] = [1.0, 0.0, 0.0, 0.0]
        angles = np.concatenate([x[lay.slice("theta")], x[lay.slice("flex")]])
        rates = np.concatenate([x[lay.slice("theta_dot")], x[lay.slice("flex_rate")]])
        q = pinocchio_joint_configuration(cfg, angles)
        v = np.concatenate([x[lay.slice("v")], x[lay.slice("omega")], rates[order]])
        m_pin = pin.crba(pm, data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        m = np.array(fns["mass_matrix"](angles, p))
        perm = np.concatenate([np.arange(6), 6 + np.array(order)])
        assert np.max(np.abs(m[np.ix_(perm, perm)] - m_pin)) < 1e-12 * np.max(np.abs(m_pin))
        tau_joint = rng.normal(size=len(order))
        u_dot = np.array(rigid_dynamics(x, tau_joint, np.zeros(3), p)).ravel()
        a_pin = pin.aba(pm, data, q, v, np.concatenate([np.zeros(6), tau_joint[order]]))
        # the recursion's bus rows are v_dot (the CoM velocity in bus axes), Pinocchio's the same
        expected = np.concatenate([a_pin[:6], np.zeros(len(order))])
        expected[6 + np.array(order)] = a_pin[6:]
        assert np.max(np.abs(u_dot - expected)) < 1e-12 * np.max(np.abs(expected))


def _energy_balance_run(joints: int, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A frictionless, uncontrolled free motion of the flexible array mid-deployment (no latch or
    stop contact): (t, E_kin + E_pot, the work of the structural dampers, linear momentum)."""
    cfg = _config(joints, sets=("friction.mu_static=0.0", "friction.mu_dynamic=0.0", "friction.preload=0.0"))
    model = derive(cfg.model_spec, with_kane=False)
    fns = build_functions(model)
    p = model.params.values(cfg)
    lay = model.spec.layout
    x0 = np.zeros(lay.n_x)
    x0[lay.slice("quat")] = [1.0, 0.0, 0.0, 0.0]
    x0[lay.slice("theta")] = [0.5, 1.0, 1.0, 1.0]
    x0[lay.slice("flex")] = 0.01 * np.cos(np.arange(lay.n_flex))
    x0[lay.slice("flex_rate")] = 0.1 * np.sin(np.arange(lay.n_flex))
    topo = build_topology(model.params)
    values = dict(zip(model.params.symbols, p, strict=True))
    damping = np.zeros(lay.n_flex)
    for f in topo.flex:
        damping[f.bend - lay.n_hinges] = float(f.c_bend.xreplace(values))
        damping[f.twist - lay.n_hinges] = float(f.c_twist.xreplace(values))
    rates = lay.slice("flex_rate")

    def rhs(_t, y):
        x_dot = np.array(fns["forward_dynamics"](y[:-1], np.zeros(3), p)[0]).ravel()
        return np.concatenate([x_dot, [np.sum(damping * y[:-1][rates] ** 2)]])

    t = np.linspace(0.0, duration, 41)
    sol = solve_ivp(rhs, (0.0, duration), np.concatenate([x0, [0.0]]), method="DOP853", t_eval=t,
                    rtol=1e-11, atol=1e-12)
    assert sol.success, sol.message
    energy = np.array([sum(float(e) for e in fns["energy"](y[:-1], p)) for y in sol.y.T])
    momentum = np.array([np.array(fns["momentum"](y[:-1], p)[0]).ravel() for y in sol.y.T])
    return sol.t, energy, sol.y[-1], momentum


def test_energy_balance_with_structural_damping_closes_and_momentum_is_conserved():
    _, energy, damped, momentum = _energy_balance_run(1, 0.5)
    assert damped[-1] > 1e-4 * energy[0]  # the dampers work: the balance is not trivially closed
    assert np.max(np.abs(energy + damped - energy[0])) < 1e-6 * abs(energy[0])
    assert np.max(np.abs(momentum - momentum[0])) < 1e-9


@pytest.mark.parametrize(("item", "name"), [
    ("panel.flex.joints=-1", "panel.flex.joints"),
    ("panel.flex.joints=1.5", "panel.flex.joints"),
    ("panel.flex.joints=17", "panel.flex.joints"),
    ("panel.flex.bending_stiffness=0.0", "panel.flex.bending_stiffness"),
    ("panel.flex.torsion_stiffness=-4.0", "panel.flex.torsion_stiffness"),
    ("panel.flex.damping_ratio=-0.1", "panel.flex.damping_ratio"),
    ("panel.flex.damping_ratio=1.0", "panel.flex.damping_ratio"),
])
def test_bad_flexible_panel_input_is_refused_by_name(item, name):
    with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
        load_config_for(None, sets=[item])


def test_a_panel_inertia_thinner_than_a_rod_is_refused_with_flexible_joints():
    thin = "panel.inertia=[[1.0, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 1.6]]"  # I_xx < m L^2 / 12 = 1.63
    load_config_for(None, sets=[thin])  # a rigid panel may have it
    with pytest.raises(ConfigError, match=r"panel\.inertia"):
        load_config_for(None, sets=[thin, "panel.flex.joints=2"])


def test_flexible_state_names_follow_the_panels_hinges():
    lay = ModelSpec.of(2, 3, "stribeck", flex_joints=2).layout  # two wings of 3 panels
    names = lay.names()
    flex = names[lay.block("flex").start:lay.block("flex").stop]
    assert flex[:4] == ["flex_bend[1,0]", "flex_twist[1,0]", "flex_bend[1,1]", "flex_twist[1,1]"]
    assert flex[-2:] == ["flex_bend[7,1]", "flex_twist[7,1]"]
    assert "flex_bend_rate[5,0]" in names and len(flex) == 2 * 2 * 6
