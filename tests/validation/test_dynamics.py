"""The recursive Kane model against independent numpy kinematics and Newton-Euler."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.tests.conftest import config_for, model_for
from solardeploy.tests.numeric import NewtonEuler, NumericModel, hinge_torques, random_state
from solardeploy.tests.validation.test_references import random_geometry_config


def _setup(panels: int, random_geometry: bool = False):
    cfg = random_geometry_config(np.random.default_rng(7)) if random_geometry else config_for(panels)
    model = model_for(panels)
    return cfg, model, NumericModel(model, model.params.values(cfg)), NewtonEuler(cfg)


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("panels", [1, 3])
def test_mass_matrix_spd_and_kinetic_energy(panels):
    _cfg, _model, num, ne = _setup(panels)
    rng = np.random.default_rng(panels)
    for _ in range(20):
        theta, u, _, _ = random_state(rng, num.n)
        m = num.mass_matrix(theta)
        assert np.array_equal(m, m.T)
        assert np.linalg.eigvalsh(m)[0] > 0
        t_quadratic = 0.5 * u @ m @ u
        assert t_quadratic == pytest.approx(ne.kinetic_energy(theta, u), rel=1e-12)
        assert num.energy(theta, u)[0] == pytest.approx(t_quadratic, rel=1e-12)


@pytest.mark.parametrize(("panels", "random_geometry"), [(1, False), (2, False), (3, False),
                                                         (1, True)])
def test_wrenches_and_accelerations_match_newton_euler(panels, random_geometry):
    """random_geometry: full inertias, general hinge axes and root point."""
    cfg, _model, num, ne = _setup(panels, random_geometry)
    rng = np.random.default_rng(10 + panels)
    for _ in range(20):
        theta, u, tau_c, tau_f = random_state(rng, num.n)
        u_dot = num.accelerations(theta, u, tau_c, tau_f)
        w_model = num.wrench(theta, u, u_dot)
        w_ne = ne.hinge_wrenches(theta, u, u_dot)
        assert _rel(w_model, w_ne) < 1e-9
        # forward accelerations: the transmitted axial torque at every hinge equals the
        # applied hinge torque, and the bus obeys Newton-Euler under -W_1 and tau_c
        axial = np.array([np.array(cfg.hinges.axes[k]) @ w_ne[3:, k] for k in range(num.n)])
        applied = hinge_torques(cfg, theta, u[6:]) + tau_f
        assert _rel(axial, applied) < 1e-9
        residual = ne.bus_residual(theta, u, u_dot, tau_c)
        assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(w_ne))


@pytest.mark.parametrize("panels", [1, 3])
def test_momentum_rates_vanish_without_control(panels):
    _cfg, _model, num, ne = _setup(panels)
    rng = np.random.default_rng(20 + panels)
    for _ in range(20):
        theta, u, _, tau_f = random_state(rng, num.n)
        u_dot = num.accelerations(theta, u, np.zeros(3), tau_f)
        lin, ang = ne.momentum_rates(theta, u, u_dot)
        scale = max(np.max(np.abs(ne.hinge_wrenches(theta, u, u_dot))), 1.0)
        assert np.max(np.abs(lin)) < 1e-9 * scale
        assert np.max(np.abs(ang)) < 1e-9 * scale
        # and with a control torque the angular momentum changes by exactly tau_c
        tau_c = rng.normal(size=3)
        u_dot = num.accelerations(theta, u, tau_c, tau_f)
        _, ang = ne.momentum_rates(theta, u, u_dot)
        assert np.allclose(ang, tau_c, rtol=0, atol=1e-9 * scale)


def _pose_functions(model, p):
    s = model.states
    args = list(model.params.symbols) + list(s.r) + list(s.quat) + list(s.theta)
    return model.lambdify(args, list(model.com_positions) + list(model.hinge_positions))


def test_poses_deployed_and_stowed():
    cfg, model, num, _ = _setup(3)
    fn = _pose_functions(model, num.p)
    quat = (1.0, 0.0, 0.0, 0.0)
    r = (0.0, 0.0, 0.0)
    out = fn(*num.p, *r, *quat, *cfg.hinges.deployed_angle)
    coms = out[:15].reshape(3, 5).T
    hinges = out[15:].reshape(3, 4).T
    # docs/model.md's listed points
    assert np.allclose(hinges, [[-0.40, 1.00, 0.30], [-0.40, 1.80, 0.30], [-0.40, 3.20, 0.30],
                                [-0.40, 4.60, 0.30]], atol=1e-14)
    assert np.allclose(coms[1:], [[-0.40, 1.40, 0.30], [-0.40, 2.50, 0.30], [-0.40, 3.90, 0.30],
                                  [-0.40, 5.30, 0.30]], atol=1e-14)
    assert np.allclose(coms[0], 0.0)
    # stowed (theta = 0): yoke along +x on the +y face, panels folded back and forth over it
    out = fn(*num.p, *r, *quat, 0.0, 0.0, 0.0, 0.0)
    coms = out[:15].reshape(3, 5).T
    hinges = out[15:].reshape(3, 4).T
    assert np.allclose(hinges, [[-0.40, 1.0, 0.3], [0.40, 1.0, 0.3], [-1.00, 1.0, 0.3],
                                [0.40, 1.0, 0.3]], atol=1e-14)
    assert np.allclose(coms[1:], [[0.0, 1.0, 0.3], [-0.30, 1.0, 0.3], [-0.30, 1.0, 0.3],
                                  [-0.30, 1.0, 0.3]], atol=1e-14)
    # a translated and rotated bus moves every point rigidly
    quat = np.array([0.9, 0.1, -0.3, 0.2])
    quat /= np.linalg.norm(quat)
    r = np.array([1.0, -2.0, 0.5])
    out2 = fn(*num.p, *r, *quat, 0.0, 0.0, 0.0, 0.0)
    coms2 = out2[:15].reshape(3, 5).T
    w, x, y, z = quat
    rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                   [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                   [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(coms2, r + coms @ rq.T, atol=1e-13)


def test_momentum_expression_matches_newton_euler_sum():
    """The exported momentum (N axes) equals sum m v and sum (r - r_c) x m v + R I w."""
    _cfg, model, num, ne = _setup(2)
    s = model.states
    args = list(model.params.symbols) + list(s.quat) + list(s.theta) + list(s.u)
    fn = model.lambdify(args, list(model.linear_momentum) + list(model.angular_momentum))
    rng = np.random.default_rng(5)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(10):
        theta, u, _, _ = random_state(rng, num.n)
        out = fn(*num.p, *quat, *theta, *u)
        rots, coms, _, w_b, _, v_b, _ = ne.motion(theta, u, np.zeros_like(u))
        m = np.array(ne.masses)
        cm = sum(mj * c for mj, c in zip(m, coms, strict=True)) / m.sum()
        lin = sum(mj * v for mj, v in zip(m, v_b, strict=True))
        ang = sum(mj * np.cross(c - cm, v) + r @ i @ r.T @ w
                  for mj, c, v, r, i, w in zip(m, coms, v_b, rots, ne.inertias, w_b, strict=True))
        assert np.allclose(out[:3], lin, rtol=1e-12, atol=1e-12)
        assert np.allclose(out[3:], ang, rtol=1e-12, atol=1e-12)
