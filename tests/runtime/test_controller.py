"""The fuzzy adaptive PD: memberships, rule tables, defuzzification against hand-computed values and
a brute-force centroid, gain floor and saturation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from solardeploy.codegen.control_laws import DKD_RULES, DKP_RULES, fuzzy_gain_changes, membership
from solardeploy.modeling.config import load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.model_store import parameter_vector

_E = ca.SX.sym("E")
_R = ca.SX.sym("R")
_GAINS = ca.Function("gains", [_E, _R], list(fuzzy_gain_changes(_E, _R)))


def _gains(e: float, r: float) -> tuple[float, float]:
    dkp, dkd = _GAINS(e, r)
    return float(dkp), float(dkd)


def _brute_force_centroid(e: float, r: float, rules) -> float:
    """Mamdani min/max/centroid on a fine grid of the output universe, in plain numpy."""
    tri = lambda x, c: np.maximum(0.0, 1.0 - np.abs(x - c))  # noqa: E731
    y = np.linspace(-3.0, 3.0, 600_001)
    agg = np.zeros_like(y)
    for i in range(7):
        for j in range(7):
            w = min(tri(e, i - 3), tri(r, j - 3))
            if w > 0:
                agg = np.maximum(agg, np.minimum(w, tri(y, rules[i][j])))
    return float(np.sum(agg * y) / np.sum(agg))


def test_rule_tables_are_liu_jinkuns():
    # spot checks against the printed tables (rows E, columns R, NB..PB = -3..3)
    assert DKP_RULES[0] == (3, 3, 2, 2, 1, 0, 0)
    assert DKP_RULES[3] == (2, 2, 1, 0, -1, -2, -2)
    assert DKP_RULES[6] == (0, 0, -2, -2, -2, -3, -3)
    assert DKD_RULES[0] == (1, -1, -3, -3, -3, -2, 1)
    assert DKD_RULES[4] == (0,) * 7
    assert DKD_RULES[6] == (3, 2, 2, 2, 1, 1, 3)
    # the (ZO, ZO) cell leaves kp alone and lowers kd
    assert DKP_RULES[3][3] == 0 and DKD_RULES[3][3] == -1


def test_memberships_are_unit_triangles_summing_to_one():
    x = ca.SX.sym("x")
    mu = ca.Function("mu", [x], [ca.vertcat(*(membership(x, c) for c in range(-3, 4)))])
    for v in np.linspace(-3, 3, 61):
        m = np.array(mu(v)).ravel()
        assert m.sum() == pytest.approx(1.0, abs=1e-15)
        assert np.count_nonzero(m) <= 2
    assert np.array(mu(-2.0)).ravel().tolist() == [0, 1, 0, 0, 0, 0, 0]
    assert np.array(mu(0.25)).ravel()[3:5].tolist() == [0.75, 0.25]


def test_hand_computed_defuzzification():
    # (0, 0): only rule (ZO, ZO) fires: dKp -> ZO (centroid 0), dKd -> NS (centroid -1)
    assert _gains(0.0, 0.0) == pytest.approx((0.0, -1.0), abs=1e-14)
    # (-3, -3): only (NB, NB): dKp -> PB cut at the universe edge, a right triangle on [2, 3]
    # with centroid 3 - 1/3; dKd -> PS, centroid 1
    assert _gains(-3.0, -3.0) == pytest.approx((8.0 / 3.0, 1.0), abs=1e-14)
    # (0.5, 0): (ZO, ZO) and (PS, ZO) fire at 0.5 each. dKp: ZO and NS clipped at 0.5, the union is
    # a trapezoid on [-2, 1] with top [-1.5, 0.5]: area 1.25, moment -0.625, centroid -0.5.
    # dKd: NS and ZO clipped at 0.5: the same trapezoid, centroid -0.5.
    assert _gains(0.5, 0.0) == pytest.approx((-0.5, -0.5), abs=1e-14)


@pytest.mark.parametrize("seed", range(3))
def test_exact_centroid_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    for e, r in rng.uniform(-3, 3, size=(8, 2)):
        dkp, dkd = _gains(e, r)
        assert dkp == pytest.approx(_brute_force_centroid(e, r, DKP_RULES), abs=2e-5)
        assert dkd == pytest.approx(_brute_force_centroid(e, r, DKD_RULES), abs=2e-5)


def _controller_and_p():
    cfg = load_config()
    model = ensure_model(cfg)
    return model.function("controller"), model.function("pd_controller"), parameter_vector(cfg, model), model


def test_fuzzy_law_assembles_gains_as_model_says():
    fuzzy, _, p, model = _controller_and_p()
    names = model.parameter_names
    kp, kd = p[names.index("control.kp[0]")], p[names.index("control.kd[0]")]
    e_scale, r_scale = p[names.index("control.error_scale")], p[names.index("control.rate_scale")]
    dkp_s, dkd_s = p[names.index("control.dkp_scale")], p[names.index("control.dkd_scale")]
    e = np.array([0.004, -0.01, 0.0])
    e_dot = np.array([-0.0003, 0.001, 0.0])
    tau = np.array(fuzzy(e, e_dot, p)).ravel()
    for axis in range(3):
        big_e = np.clip(-3 * e[axis] / e_scale, -3, 3)
        big_r = np.clip(-3 * e_dot[axis] / r_scale, -3, 3)
        dkp = _brute_force_centroid(big_e, big_r, DKP_RULES)
        dkd = _brute_force_centroid(big_e, big_r, DKD_RULES)
        expected = -(max(kp + dkp_s * dkp, 0) * e[axis] + max(kd + dkd_s * dkd, 0) * e_dot[axis])
        assert tau[axis] == pytest.approx(expected, rel=1e-5, abs=1e-12)


def test_saturation_and_gain_floor():
    fuzzy, pd, p, model = _controller_and_p()
    names = model.parameter_names
    limit = p[names.index("control.torque_limit")]
    big = np.array([0.3, 0.2, 0.1])  # E = NB on every axis: kp grows, the raw torque is -8..-24 N m
    assert np.array(fuzzy(big, np.zeros(3), p)).ravel() == pytest.approx([-limit] * 3)
    assert np.array(pd(-big, np.zeros(3), p)).ravel() == pytest.approx([limit] * 3)
    # at E = PB, R = ZO the table says NM: kp + dKp = 40 - 20 * 2 = 0, the floor holds it at zero
    assert np.array(fuzzy(-big, np.zeros(3), p)).ravel() == pytest.approx([0.0] * 3, abs=1e-12)
    # an enormous dkd_scale would make kd + dKd negative at (ZO, ZO) (dKd = -1 there): the floor
    # keeps kd_eff = 0, so a pure rate gives no torque instead of an anti-damping one
    q = p.copy()
    q[names.index("control.dkd_scale")] = 1e6
    q[names.index("control.dkp_scale")] = 0.0
    tau = np.array(fuzzy(np.zeros(3), np.array([1e-6, -1e-6, 0.0]), q)).ravel()
    assert tau == pytest.approx([0.0, 0.0, 0.0], abs=1e-15)


def test_the_pd_and_fuzzy_laws_have_their_own_gains():
    """Changing the fuzzy law's base gains leaves the PD scenario (3) bit-identical, and changing the
    PD gains leaves the fuzzy scenario (4) bit-identical; each change does move its own scenario."""
    from solardeploy.modeling.config import load_config_for
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    base = load_config_for()
    fuzzy_changed = load_config_for(sets=["control.kp[0]=80", "control.kd[1]=900"])
    pd_changed = load_config_for(sets=["control.pd_kp[0]=80", "control.pd_kd[1]=900"])
    runs = {name: {label: run_scenario(cfg, SCENARIOS[name]).x for label, cfg in
                   (("base", base), ("fuzzy", fuzzy_changed), ("pd", pd_changed))}
            for name in ("friction_pd", "friction_fuzzy")}
    np.testing.assert_array_equal(runs["friction_pd"]["fuzzy"], runs["friction_pd"]["base"])
    np.testing.assert_array_equal(runs["friction_fuzzy"]["pd"], runs["friction_fuzzy"]["base"])
    assert np.max(np.abs(runs["friction_pd"]["pd"] - runs["friction_pd"]["base"])) > 1e-6
    assert np.max(np.abs(runs["friction_fuzzy"]["fuzzy"] - runs["friction_fuzzy"]["base"])) > 1e-6
