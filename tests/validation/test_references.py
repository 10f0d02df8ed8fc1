"""The production model against two independent symbolic derivations:
sympy.physics.mechanics.KanesMethod with auxiliary speeds, and Lagrange (Kirchhoff) equations.

The reference derivations are fully expanded, so they are run with the parameters of the
configuration substituted as numbers (random inertias and geometry for one case) to stay small.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from solardeploy.modeling.config import config_from_dict, load_config_for
from solardeploy.modeling.topology import build_topology, substitute
from solardeploy.tests.conftest import config_for, model_for
from solardeploy.tests.numeric import NumericModel, random_state
from solardeploy.validation.kanes_method import auxiliary_leaks, kanes_method
from solardeploy.validation.lagrange import lagrange


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def _numeric_topology(model, p_values):
    values = dict(zip(model.params.symbols, [sp.Float(x, 30) for x in p_values], strict=True))
    return substitute(build_topology(model.params), values)


def random_geometry_config(rng):
    """Panel count 1 with random inertias (full, SPD), random hinge axes and root point."""
    data = load_config_for(panels=1).to_dict()

    def spd(scale):
        # a rotated solid box: principal moments satisfy the triangle inequality
        x, y, z = rng.uniform(0.5, 2.0, 3) ** 2
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        i = q @ np.diag([y + z, x + z, x + y]) @ q.T
        return (scale * (i + i.T) / 2).tolist()

    data["bus"]["inertia"] = spd(100.0)
    data["yoke"]["inertia"] = spd(0.1)
    data["panel"]["inertia"] = spd(0.5)
    axes = rng.normal(size=(2, 3))
    data["hinges"]["axes"] = (axes / np.linalg.norm(axes, axis=1, keepdims=True)).tolist()
    data["hinges"]["root_point"] = rng.normal(size=3).tolist()
    return config_from_dict(data)


def two_wing_config():
    """Two wings of one panel, wing 2 not wing 1's mirror image: its panel heavier and longer, its
    hinge axes tilted, on a bus with products of inertia (so no symmetry hides a wrong sign)."""
    data = load_config_for(panels=1, wings=2).to_dict()
    data["panel"]["mass"] = [5.0, 6.5]
    data["panel"]["length"] = [1.0, 1.3]
    tilted = np.array([[0.1, 0.0, -1.0], [0.0, 0.2, 1.0]])
    data["hinges"]["axes"][2:] = (tilted / np.linalg.norm(tilted, axis=1, keepdims=True)).tolist()
    return config_from_dict(data)


CASES = [(1, "reference"), pytest.param(2, "reference", marks=pytest.mark.slow),
         pytest.param(3, "reference", marks=pytest.mark.slow),
         pytest.param(1, "random", marks=pytest.mark.slow),
         pytest.param(1, "two_wings", marks=pytest.mark.slow)]  # slow: run by .ci/run's slow step


def _case(panels: int, kind: str, rng: np.random.Generator):
    """The configuration and symbolic model of one cross-check case."""
    if kind == "two_wings":
        return two_wing_config(), model_for(panels, wings=2)
    cfg = config_for(panels) if kind == "reference" else random_geometry_config(rng)
    return cfg, model_for(panels)


@pytest.mark.parametrize(("panels", "kind"), CASES)
def test_kane_matches_lagrange(panels, kind):
    rng = np.random.default_rng(100 + panels)
    cfg, model = _case(panels, kind, rng)
    num = NumericModel(model, model.params.values(cfg))
    s = model.states
    lag = lagrange(_numeric_topology(model, num.p), model.params, s)
    args = list(model.params.symbols) + list(s.theta) + list(s.u) + list(s.tau_c)
    fn = sp.lambdify(args, [list(lag.mass_matrix), list(lag.forcing)], "math")
    for _ in range(20):
        theta, u, tau_c, _ = random_state(rng, num.n)
        m_lag, f_lag = fn(*num.p, *theta, *u, *tau_c)
        m = num.mass_matrix(theta)
        f = num.forcing(theta, u, tau_c, np.zeros(num.n))
        assert _rel(m, np.reshape(m_lag, m.shape)) < 1e-10
        assert _rel(f, np.asarray(f_lag)) < 1e-10


@pytest.mark.parametrize(("panels", "kind"), [(1, "reference"),
                                              pytest.param(2, "reference", marks=pytest.mark.slow),
                                              pytest.param(1, "two_wings", marks=pytest.mark.slow)])
def test_kane_matches_kanesmethod_with_auxiliary_speeds(panels, kind):
    """2 panels: about 23 s; two wings of one panel (a tree of four hinges): about 10 s."""
    cfg, model = _case(panels, kind, np.random.default_rng(0))
    num = NumericModel(model, model.params.values(cfg))
    s = model.states
    ref = kanes_method(_numeric_topology(model, num.p), model.params, s)
    # sympy issue 13635: auxiliary speeds must not leak into the equations
    assert auxiliary_leaks(ref) == set()
    args = list(model.params.symbols) + list(s.theta) + list(s.u) + list(s.tau_c) + list(
        s.tau_f) + list(s.u_dot)
    fn = sp.lambdify(args, [list(ref.mass_matrix), list(ref.forcing), list(ref.wrench)], "math")
    rng = np.random.default_rng(200 + panels)
    for _ in range(20):
        theta, u, tau_c, tau_f = random_state(rng, num.n)
        u_dot = num.accelerations(theta, u, tau_c, tau_f)
        m_ref, f_ref, w_ref = fn(*num.p, *theta, *u, *tau_c, *tau_f, *u_dot)
        m = num.mass_matrix(theta)
        assert _rel(m, np.reshape(m_ref, m.shape)) < 1e-10
        assert _rel(num.forcing(theta, u, tau_c, tau_f), np.asarray(f_ref)) < 1e-10
        w = num.wrench(theta, u, u_dot)
        assert _rel(w, np.reshape(w_ref, (num.n, 6)).T) < 1e-10
