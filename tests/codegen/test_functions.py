"""The exported CasADi functions against the symbolic model, the friction loop against a
brute-force solve, and parameters against an independent Newton-Euler with changed values."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import scipy.optimize
import sympy as sp

from solardeploy.codegen.functions import build_functions
from solardeploy.modeling.config import config_from_dict
from solardeploy.tests.conftest import config_for, model_for
from solardeploy.tests.numeric import NewtonEuler, NumericModel, hinge_torques, random_state


@cache
def _functions(panels: int, law: str):
    model = model_for(panels, law)
    return model, build_functions(model)


def _law_function(model):
    """T_f (and z_dot) as a numeric function of (p, W, theta_dot, z), straight from sympy."""
    s = model.states
    args = list(model.params.symbols) + list(model.wrench_symbols.T) + list(s.theta_dot) + list(s.z)
    return sp.lambdify(args, list(model.friction_torque), "math")


def _state(rng, n, law, theta=None, theta_dot=None):
    theta_r, u, tau_c, _ = random_state(rng, n)
    theta = theta_r if theta is None else theta
    if theta_dot is not None:
        u[6:] = theta_dot
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    z = rng.normal(0, 1e-7, n) if law == "lugre" else np.zeros(0)
    return np.concatenate([rng.normal(size=3), quat, theta, u, z]), tau_c


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("law", ["stribeck", "lugre"])
def test_functions_equal_symbolic_model(law):
    model, fns = _functions(3, law)
    cfg = config_for(3, law)
    p = model.params.values(cfg)
    num = NumericModel(model, p)
    n = model.n_hinges
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, tau_c = _state(rng, n, law)
        theta, u = x[7:7 + n], x[7 + n:13 + 2 * n]
        m = np.array(fns["mass_matrix"](theta, p))
        assert _rel(m, num.mass_matrix(theta)) < 1e-13
        x_dot, w, tf, res, _ = (np.array(v) for v in fns["forward_dynamics"](x, tau_c, p))
        tf = tf.ravel()
        u_dot = num.accelerations(theta, u, tau_c, tf)
        assert _rel(x_dot[7 + n:13 + 2 * n].ravel(), u_dot) < 1e-10
        assert _rel(x_dot[7:7 + n].ravel(), u[6:]) == 0.0
        assert _rel(w, num.wrench(theta, u, u_dot)) < 1e-10
        assert float(res.item()) < 1e-12
        kin, pot = (float(v) for v in fns["energy"](x, p))
        t_ref, v_ref = num.energy(theta, u)
        assert kin == pytest.approx(t_ref, rel=1e-13)
        assert pot == pytest.approx(v_ref, rel=1e-13)


@pytest.mark.parametrize("law", ["stribeck", "lugre"])
@pytest.mark.parametrize("regime", ["random", "near_stick", "latch_impact"])
def test_friction_loop_consistent_and_matches_brute_force(law, regime):
    model, fns = _functions(3, law)
    cfg = config_for(3, law)
    p = model.params.values(cfg)
    num = NumericModel(model, p)
    law_fn = _law_function(model)
    n, n_u = model.n_hinges, model.n_u
    rng = np.random.default_rng(["random", "near_stick", "latch_impact"].index(regime))
    dep = np.array(cfg.hinges.deployed_angle)
    for _ in range(5):
        theta = theta_dot = None
        if regime == "near_stick":
            theta_dot = rng.normal(0, 1e-4, n) / cfg.friction.pin_radius * 1e-3
        elif regime == "latch_impact":
            theta = dep + cfg.latch.x4_offset + rng.uniform(1e-4, 5e-4, n)
            theta_dot = rng.uniform(0.01, 0.1, n)
        x, tau_c = _state(rng, n, law, theta, theta_dot)
        theta, u, z = x[7:7 + n], x[7 + n:13 + 2 * n], x[13 + 2 * n:]
        z_full = np.concatenate([z, np.zeros(n - len(z))])
        x_dot, w, tf, _, _ = (np.array(v) for v in fns["forward_dynamics"](x, tau_c, p))
        u_dot, tf = x_dot[7 + n:13 + 2 * n].ravel(), tf.ravel()
        # all three relations at once
        assert _rel(w, num.wrench(theta, u, u_dot)) < 1e-10
        law_tf = np.array(law_fn(*p, *w.T.ravel(), *u[6:], *z_full))
        assert _rel(tf, law_tf) < 1e-10
        m = num.mass_matrix(theta)
        assert _rel(m @ u_dot, num.forcing(theta, u, tau_c, tf)) < 1e-10

        # brute force: solve M u_dot = f(law(W(u_dot))) for u_dot with scipy
        def residual(ud, theta=theta, u=u, tau_c=tau_c, z_full=z_full, m=m):
            wr = num.wrench(theta, u, ud)
            t = np.array(law_fn(*p, *wr.T.ravel(), *u[6:], *z_full))
            return (m @ ud - num.forcing(theta, u, tau_c, t)) / np.max(np.abs(m))

        start = num.accelerations(theta, u, tau_c, np.zeros(n))
        brute = scipy.optimize.fsolve(residual, start, xtol=1e-13, full_output=True)[0]
        assert np.max(np.abs(residual(brute))) < 1e-12
        assert _rel(u_dot, brute) < 1e-8
        assert len(u_dot) == n_u


def test_parameters_are_inputs_not_constants():
    """Change geometry and inertia in p: the result equals an independent Newton-Euler of the
    changed configuration (nothing was baked in at derivation time)."""
    model, fns = _functions(2, "stribeck")
    data = config_for(2).to_dict()
    data["panel"]["length"] = 1.7
    data["yoke"]["length"] = 0.55
    data["hinges"]["root_point"] = [0.3, 1.2, -0.2]
    data["bus"]["inertia"] = [[650.0, -20.0, 5.0], [-20.0, 700.0, 9.0], [5.0, 9.0, 690.0]]
    data["panel"]["mass"] = 13.0
    data["springs"]["k_drive"] = 0.55
    data["friction"]["preload"] = 250.0
    cfg = config_from_dict(data)
    p = model.params.values(cfg)
    assert not np.allclose(p, model.params.values(config_for(2)))
    ne = NewtonEuler(cfg)
    n = model.n_hinges
    rng = np.random.default_rng(11)
    for _ in range(5):
        x, tau_c = _state(rng, n, "stribeck")
        theta, u = x[7:7 + n], x[7 + n:13 + 2 * n]
        x_dot, w, tf, _, _ = (np.array(v) for v in fns["forward_dynamics"](x, tau_c, p))
        u_dot = x_dot[7 + n:13 + 2 * n].ravel()
        w_ne = ne.hinge_wrenches(theta, u, u_dot)
        assert _rel(w, w_ne) < 1e-9
        axial = np.array([np.array(cfg.hinges.axes[k]) @ w_ne[3:, k] for k in range(n)])
        assert _rel(axial, hinge_torques(cfg, theta, u[6:]) + tf.ravel()) < 1e-9
        assert np.max(np.abs(ne.bus_residual(theta, u, u_dot, tau_c))) < 1e-9 * np.max(np.abs(w_ne))


def test_momentum_constant_along_dynamics_without_control():
    """d/dt of the exported momentum along the exported x_dot is zero (friction included)."""
    import casadi as ca

    model, fns = _functions(3, "stribeck")
    p = model.params.values(config_for(3))
    x = ca.SX.sym("x", fns["forward_dynamics"].size1_in(0))
    lin, ang = fns["momentum"](x, p)
    x_dot = fns["forward_dynamics"](x, ca.DM.zeros(3), p)[0]
    rates = ca.Function("rates", [x], [ca.jtimes(ca.vertcat(lin, ang), x, x_dot)])
    rng = np.random.default_rng(4)
    for _ in range(10):
        xv, _ = _state(rng, model.n_hinges, "stribeck")
        wrench = np.array(fns["forward_dynamics"](xv, np.zeros(3), p)[1])
        rate = np.array(rates(xv)).ravel()
        # rates of momentum are forces and moments: compare with the internal loads' scale
        assert np.max(np.abs(rate)) < 1e-9 * np.max(np.abs(wrench))
