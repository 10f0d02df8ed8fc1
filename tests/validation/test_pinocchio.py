"""Second, independent multibody code: Pinocchio's crba, nle and rnea on the same tree.

Pinocchio's free-flyer velocity is the bus body velocity (v, omega) in bus axes at the joint
origin, placed at the bus CoM, and its acceleration their time derivative: exactly u and u_dot.
Each revolute joint sits at H_k with identity placement rotation and joint angle
theta_k - deployed_k. rnea's data.f[k] is the spatial force that the parent transmits to the
subtree of joint k, at the joint origin, in joint axes: docs/model.md's W_k.
"""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.tests.conftest import config_for, model_for
from solardeploy.tests.numeric import NumericModel, hinge_torques, random_state

pin = pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
from solardeploy.validation.pinocchio_tree import pinocchio_tree  # noqa: E402


@pytest.mark.parametrize("panels", [1, 3])
def test_mass_matrix_bias_and_wrenches_match_pinocchio(panels):
    cfg = config_for(panels)
    model = model_for(panels)
    num = NumericModel(model, model.params.values(cfg))
    pm = pinocchio_tree(cfg)
    data = pm.createData()
    n = cfg.hinge_count
    dep = np.array(cfg.hinges.deployed_angle)
    rng = np.random.default_rng(50 + panels)
    for _ in range(20):
        theta, u, _, _ = random_state(rng, n)
        q = np.concatenate([np.zeros(3), [0, 0, 0, 1], theta - dep])
        m_pin = pin.crba(pm, data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        m = num.mass_matrix(theta)
        assert np.max(np.abs(m - m_pin)) < 1e-9 * np.max(np.abs(m))
        bias = pin.nle(pm, data, q, u)
        inertial = num.forcing(theta, u, np.zeros(3), np.zeros(n))
        inertial[6:] -= hinge_torques(cfg, theta, u[6:])
        assert np.max(np.abs(-inertial - bias)) < 1e-9 * max(np.max(np.abs(bias)), 1.0)
        u_dot = rng.normal(size=6 + n)
        pin.rnea(pm, data, q, u, u_dot)
        w = num.wrench(theta, u, u_dot)
        w_pin = np.column_stack([data.f[2 + k].vector for k in range(n)])
        assert np.max(np.abs(w - w_pin)) < 1e-9 * np.max(np.abs(w_pin))
