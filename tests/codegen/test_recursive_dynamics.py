"""The O(n) recursions (forward_dynamics, implicit_dynamics, mass_matrix) against the dense Kane
form and the symbolic model, Pinocchio's aba for the bare recursion, and the linear growth of the
generated code."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from solardeploy.codegen.c_emission import emit_c
from solardeploy.codegen.functions import build_functions, build_kane_forward_dynamics, build_rigid_dynamics
from solardeploy.modeling.model import derive
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.tests.codegen.test_functions import _law_function, _rel, _state
from solardeploy.tests.conftest import config_for, model_for
from solardeploy.tests.numeric import NumericModel

REGIMES = ("random", "near_stick", "latch_impact")


@cache
def _pair(panels: int, law: str):
    model = model_for(panels, law)
    return model, build_functions(model), build_kane_forward_dynamics(model)


def _regime_state(rng, cfg, n, law, regime):
    theta = theta_dot = None
    if regime == "near_stick":  # sliding speeds around the Stribeck and tanh velocities
        theta_dot = rng.normal(0, 1e-4, n) / cfg.friction.pin_radius * 1e-3
    elif regime == "latch_impact":  # inside the latch stop, closing fast
        theta = np.array(cfg.hinges.deployed_angle) + cfg.latch.x4_offset + rng.uniform(1e-4, 5e-4, n)
        theta_dot = rng.uniform(0.01, 0.1, n)
    return _state(rng, n, law, theta, theta_dot)


@pytest.mark.parametrize("law", ["stribeck", "lugre"])
@pytest.mark.parametrize("panels", [1, 2, 3, 5])
def test_recursion_equals_kane_form(panels, law):
    """Accelerations, hinge wrenches and friction torques of the articulated-body recursion with
    the friction loop the structure takes equal the dense Kane form's (Newton on the n_h x n_h system)."""
    model = model_for(panels, law)
    _assert_equals_kane(panels, law, model.params.values(config_for(panels, law)), panels, 1e-12)


def _assert_equals_kane(panels: int, law: str, p: np.ndarray, seed: int, residual_bound: float) -> None:
    """forward_dynamics against the Kane form at four states of every regime, to 1e-10 relative."""
    model, fns, kane = _pair(panels, law)
    cfg = config_for(panels, law)
    n = model.n_hinges
    rng = np.random.default_rng(seed)
    for regime in REGIMES:
        for _ in range(4):
            x, tau_c = _regime_state(rng, cfg, n, law, regime)
            x_dot, wrench, tf, residual, _ = (np.array(v) for v in fns["forward_dynamics"](x, tau_c, p))
            u_dot_ref, wrench_ref, tf_ref, _ = (np.array(v) for v in kane(x, tau_c, p))
            assert _rel(x_dot[7 + n:13 + 2 * n].ravel(), u_dot_ref.ravel()) < 1e-10, regime
            assert _rel(wrench, wrench_ref) < 1e-10, regime
            assert _rel(tf, tf_ref) < 1e-10, regime
            assert float(residual.item()) < residual_bound, regime


@pytest.mark.parametrize("law", ["stribeck", "lugre"])
def test_implicit_residual_is_kane_rows_and_vanishes_on_the_motion(law):
    model, fns, _ = _pair(3, law)
    cfg = config_for(3, law)
    p = model.params.values(cfg)
    num = NumericModel(model, p)
    law_fn = _law_function(model)
    n = model.n_hinges
    rng = np.random.default_rng(7)
    u_rows = slice(7 + n, 13 + 2 * n)
    for regime in REGIMES:
        x, tau_c = _regime_state(rng, cfg, n, law, regime)
        x_dot = np.array(fns["forward_dynamics"](x, tau_c, p)[0]).ravel()
        at_motion = np.array(fns["implicit_dynamics"](x, x_dot, tau_c, p)).ravel()
        x_dot_off = x_dot + rng.normal(size=x_dot.size)
        off = np.array(fns["implicit_dynamics"](x, x_dot_off, tau_c, p)).ravel()
        theta, u, z = x[7:7 + n], x[u_rows], x[13 + 2 * n:]
        u_dot = x_dot_off[u_rows]
        wrench = num.wrench(theta, u, u_dot)
        tf = np.array(law_fn(*p, *wrench.T.ravel(), *u[6:], *np.concatenate([z, np.zeros(n - len(z))])))
        kane_rows = num.mass_matrix(theta) @ u_dot - num.forcing(theta, u, tau_c, tf)
        assert _rel(off[u_rows], kane_rows) < 1e-11
        # on the motion every row vanishes to rounding of the rows' own size
        assert np.max(np.abs(at_motion)) < 1e-11 * max(np.max(np.abs(off)), 1.0)
        if regime != "random":  # the tanh stick and the latch are too stiff for central differences
            continue
        # the jvp is the derivative: central differences agree
        dx, dxd = rng.normal(size=x.size), rng.normal(size=x.size)
        jvp = np.array(fns["implicit_dynamics_jvp"](x, x_dot_off, tau_c, p, dx, dxd)).ravel()
        h = 1e-6
        plus = np.array(fns["implicit_dynamics"](x + h * dx, x_dot_off + h * dxd, tau_c, p)).ravel()
        minus = np.array(fns["implicit_dynamics"](x - h * dx, x_dot_off - h * dxd, tau_c, p)).ravel()
        assert _rel(jvp, (plus - minus) / (2 * h)) < 1e-6


@pytest.mark.parametrize("panels", [1, 3, 5])
def test_composite_mass_matrix_equals_kane(panels):
    model, fns, _ = _pair(panels, "stribeck")
    p = model.params.values(config_for(panels))
    num = NumericModel(model, p)
    rng = np.random.default_rng(2)
    for _ in range(5):
        theta = rng.uniform(-0.5, 3.5, model.n_hinges)
        assert _rel(np.array(fns["mass_matrix"](theta, p)), num.mass_matrix(theta)) < 1e-13


def test_rigid_recursion_equals_pinocchio_aba():
    """The bare recursion (given hinge torques) against Pinocchio's aba, an independent code."""
    pin = pytest.importorskip("pinocchio")
    from solardeploy.validation.pinocchio_tree import pinocchio_tree

    cfg = config_for(3)
    model = model_for(3)
    rigid = build_rigid_dynamics(model)
    p = model.params.values(cfg)
    pm = pinocchio_tree(cfg)
    data = pm.createData()
    n = model.n_hinges
    rng = np.random.default_rng(9)
    for _ in range(10):
        x, tau_c = _state(rng, n, "stribeck")
        x[3:7] = [1, 0, 0, 0]  # the accelerations do not depend on the attitude (no gravity)
        tau_hinge = rng.normal(size=n)
        u_dot = np.array(rigid(x, tau_hinge, tau_c, p)).ravel()
        q = np.concatenate([x[:3], [0, 0, 0, 1], x[7:7 + n] - np.array(cfg.hinges.deployed_angle)])
        ddq = pin.aba(pm, data, q, x[7 + n:13 + 2 * n], np.concatenate([np.zeros(3), tau_c, tau_hinge]))
        assert _rel(u_dot, ddq) < 1e-11


def _c_lines(panels: int) -> int:
    return emit_c(build_functions(derive(ModelSpec.of(1, panels))), "m")[0].count("\n")


@pytest.mark.slow
def test_generated_code_grows_linearly():
    """The whole model's C at 15 panels stays under the linear extrapolation from 3 panels (by
    hinge count) times 1.1; the dense Kane forms gave 16x the lines for 4x the hinges."""
    lines_3, lines_15 = _c_lines(3), _c_lines(15)
    linear = lines_3 * 16 / 4
    assert lines_15 < 1.1 * linear, (lines_3, lines_15)
    # and it does grow: the size is not dominated by a constant part
    assert lines_15 > 0.6 * linear


def test_generation_needs_no_kane_equations():
    """A model derived without Kane's equations gives the same exported functions, bit for bit
    on the same inputs, and refuses to build the dense reference forms."""
    full, lean = derive(ModelSpec.of(law="lugre")), derive(ModelSpec.of(law="lugre"), with_kane=False)
    assert lean.mass_matrix.shape[0] == 0 and full.mass_matrix.shape == (10, 10)
    fns_full, fns_lean = build_functions(full), build_functions(lean)
    p = full.params.values(config_for(3, "lugre"))
    x, tau_c = _state(np.random.default_rng(4), 4, "lugre")
    for name in ("forward_dynamics", "mass_matrix", "implicit_dynamics", "energy", "momentum"):
        f_full, f_lean = fns_full[name], fns_lean[name]
        args = {"forward_dynamics": [x, tau_c, p], "mass_matrix": [x[7:11], p],
                "implicit_dynamics": [x, x, tau_c, p]}.get(name, [x, p])
        for a, b in zip(f_full(*args) if f_full.n_out() > 1 else [f_full(*args)],
                        f_lean(*args) if f_lean.n_out() > 1 else [f_lean(*args)], strict=True):
            assert np.array_equal(np.array(a), np.array(b)), name
    with pytest.raises(ValueError, match="without Kane"):
        build_kane_forward_dynamics(lean)


@pytest.mark.parametrize(("panels", "law"), [(3, "stribeck"), (5, "stribeck"), (5, "lugre")])
def test_friction_loops_keep_their_accuracy_with_five_times_the_friction(panels, law):
    """mu_static and mu_dynamic five times the reference's (a five times stronger loop): every
    loop forward_dynamics takes (the explicit-system Newton of small arrays at 3 panels; the
    substitution of the Stribeck law and the articulated Newton sweeps of LuGre at 5 panels, past
    RESPONSE_MATRIX_MAX_HINGES) still equals the Kane form to 1e-10 at every regime (measured
    2e-12 for the substitution, the margin its pass count was chosen for)."""
    model = model_for(panels, law)
    p = model.params.values(config_for(panels, law))
    for name in ("friction.mu_static", "friction.mu_dynamic"):
        p[model.params.index[name]] *= 5.0
    _assert_equals_kane(panels, law, p, 11, 1e-10)


def test_each_structure_takes_the_loop_chosen_for_it():
    """Small arrays close the loop on the explicit system (its n_h^2 response entries appear as
    n_h torque-only passes: more passes, fewer dependent ones); past RESPONSE_MATRIX_MAX_HINGES the
    law's registry entry decides; the Stribeck substitution has no Newton matrix and so fewer
    instructions than LuGre's sweeps at the same size."""
    from solardeploy.codegen.recursive_dynamics import RESPONSE_MATRIX_MAX_HINGES
    from solardeploy.modeling.friction_laws import friction_law

    assert friction_law("stribeck").friction_loop == "fixed_point"
    assert friction_law("lugre").friction_loop == "newton"
    assert model_for(4).n_hinges == RESPONSE_MATRIX_MAX_HINGES  # 4 panels: the largest small array
    small = {law: _pair(3, law)[1]["forward_dynamics"].n_instructions() for law in ("stribeck", "lugre")}
    large = {law: _pair(5, law)[1]["forward_dynamics"].n_instructions() for law in ("stribeck", "lugre")}
    # the same loop, LuGre with two more Newton steps on the explicit system (RESPONSE_NEWTON_STEPS)
    assert small["stribeck"] < small["lugre"] < 1.3 * small["stribeck"]
    assert large["stribeck"] < 0.95 * large["lugre"]  # substitution vs Newton sweeps


@pytest.mark.parametrize("panels", [3, 5])
def test_the_lugre_loop_converges_away_from_the_bristles_steady_state(panels):
    """An integrator's trial states: hinge rates N(0, 1 rad/s) and bristle deflections N(0, 2e-6 m)
    (up to several times mu_static / sigma0 = 1.5e-6 m, where sigma1 z_dot makes mu exceed 1). The
    loop the structure takes (4 Newton steps on the explicit system at 3 panels, 4 Newton sweeps
    past RESPONSE_MATRIX_MAX_HINGES at 5) reaches 1e-10 relative at all 100 of them (measured:
    2 steps on the explicit system reached it at 239 of 300, the 3 chord sweeps taken before at
    207 of 300)."""
    model, fns, _ = _pair(panels, "lugre")
    cfg = config_for(panels, "lugre")
    p = model.params.values(cfg)
    n = model.n_hinges
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(100):
        x, tau_c = _state(rng, n, "lugre", None, rng.normal(0, 1.0, n))
        x[x.size - n:] = rng.normal(0, 2e-6, n)
        worst = max(worst, float(fns["forward_dynamics"](x, tau_c, p)[3]))
    assert worst < 1e-10
