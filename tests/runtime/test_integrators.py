"""The integration methods of the C runtime: ROS34PW2's tableau, the auto switch against DOPRI5
at a tight tolerance, and the W-method alone held to the conservation bounds of DOPRI5."""

from __future__ import annotations

import re
from functools import cache
from importlib import resources

import numpy as np
import pytest
import scipy.integrate

from solardeploy.modeling.config import load_config
from solardeploy.modeling.name_tables import INTEGRATOR_METHODS
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.metrics import derived_series, parameter, summary
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario, scenario_parameters

#: the bounds tests/runtime/test_simulation.py holds a change of tolerance to
LATCH_TIME_BOUND = 1e-3  # s
PEAK_ATTITUDE_BOUND = 1e-4  # deg


def _c_tableau() -> dict[str, np.ndarray]:
    """RG, RA, RGAM, RB, RBH as written in the installed simulation core (sim_steppers.c)."""
    text = resources.files("solardeploy.codegen").joinpath("sim_core", "sim_steppers.c").read_text()
    out = {}
    for name in ("RG", "RA", "RGAM", "RB", "RBH"):
        match = re.search(rf"static const double {name}(?:\[\d+\])*\s*=\s*([^;]*);", text)
        assert match, f"{name} not found in sim_steppers.c"
        out[name] = np.array([float(v) for v in re.findall(r"[-+]?\d+\.\d*(?:[eE][-+]?\d+)?", match.group(1))])
    out["RA"] = out["RA"].reshape(4, 3)
    out["RGAM"] = out["RGAM"].reshape(4, 3)
    return out


def _rosw_step(tab, f, y, h, w):
    """One step of the tableau (as sim_steppers.c forms it) with the matrix w: (solution, embedded)."""
    e = np.eye(y.size) - h * tab["RG"][0] * w
    k = []
    for s in range(4):
        stage = y + sum(tab["RA"][s, j] * k[j] for j in range(s))
        g = sum((tab["RGAM"][s, j] * k[j] for j in range(s)), np.zeros_like(y))
        k.append(np.linalg.solve(e, h * f(stage) + h * w @ g))
    return y + sum(tab["RB"][i] * k[i] for i in range(4)), y + sum(tab["RBH"][i] * k[i] for i in range(4))


def test_ros34pw2_tableau_is_a_third_order_w_method():
    """The C tableau's local error falls as h^4 (order 3) and its embedded solution's as h^3
    (order 2) with W the exact Jacobian, W = 0 and a perturbed W: the W-method property the
    runtime's reuse of W relies on (a plain Rosenbrock method drops to order 1 or 2 with W != J)."""
    tab = _c_tableau()

    def f(y):
        return np.array([y[1], (1 - y[0] ** 2) * y[1] - y[0] + 0.3 * np.sin(y[2]), y[0] - 0.5 * y[2]])

    def jac(y):
        return np.array([[0, 1, 0], [-2 * y[0] * y[1] - 1, 1 - y[0] ** 2, 0.3 * np.cos(y[2])], [1, 0, -0.5]])

    y0 = np.array([1.0, 0.5, 0.2])
    perturbation = np.random.default_rng(1).normal(size=(3, 3))
    for w in (jac(y0), np.zeros((3, 3)), jac(y0) + perturbation):
        errors = []
        for h in (0.05, 0.025, 0.0125):
            exact = scipy.integrate.solve_ivp(lambda t, y: f(y), (0, h), y0, rtol=1e-13, atol=1e-15).y[:, -1]
            main, embedded = _rosw_step(tab, f, y0, h, w)
            errors.append((np.linalg.norm(main - exact), np.linalg.norm(embedded - exact)))
        errors = np.array(errors)
        orders = np.log2(errors[:-1] / errors[1:])
        assert np.all(orders[:, 0] > 3.8), orders  # local error O(h^4)
        assert np.all(np.abs(orders[:, 1] - 3.0) < 0.2), orders  # embedded O(h^3)


@cache
def _scenario(name: str, method: str, rtol: float):
    cfg = load_config()
    model = ensure_model(cfg)
    sc = SCENARIOS[name]
    tr = run_scenario(cfg, sc, IntegratorOptions(rtol=rtol, atol=rtol * 1e-2, method=method))
    p = scenario_parameters(cfg, model, sc)
    series = derived_series(model, p, tr)
    return model, p, tr, series, summary(model, p, tr, series)


@pytest.mark.parametrize("name", ["free", "friction", "friction_fuzzy"])
def test_auto_at_the_default_tolerance_equals_tight_dopri5(name):
    """The default (auto at rtol 1e-6) against DOPRI5 at rtol 1e-10: latch times and peak
    attitudes within the tolerance-independence bounds (measured 2e-6 s and 2e-7 deg at most),
    with the latch and latched phases taken by ROS34PW2."""
    default = IntegratorOptions()
    assert default.method == "auto"
    *_, tr, _, d = _scenario(name, default.method, default.rtol)
    *_, ref = _scenario(name, "dopri5", 1e-10)
    assert tr.steps_stiff > 100 and tr.switches >= 2  # into the W-method and out again
    assert tr.steps_stiff < tr.steps
    assert np.max(np.abs(np.subtract(d["first_latch_time_s"], ref["first_latch_time_s"]))) < LATCH_TIME_BOUND
    assert np.max(np.abs(np.subtract(d["peak_attitude_deg"], ref["peak_attitude_deg"]))) < PEAK_ATTITUDE_BOUND
    assert d["all_latched_and_stay_latched"] == ref["all_latched_and_stay_latched"] is True
    # and the W-method's steps are not bound by the stiffness: fewer right-hand sides than DOPRI5's
    *_, explicit, _, _ = _scenario(name, "dopri5", default.rtol)
    assert tr.evaluations < 0.6 * explicit.evaluations


def test_ros34pw2_alone_holds_the_conservation_bounds():
    """The W-method over the whole friction deployment at rtol 1e-10: momentum drift below 1e-9 of
    the bus's momentum and the energy balance (T + V - friction work - latch work) below 1e-6 of
    the initial energy, the bounds DOPRI5 is held to in test_simulation.py (measured 3e-10 both);
    latch times within 1e-6 s of DOPRI5's at the same tolerance."""
    model, p, tr, s, d = _scenario("friction", "ros34pw2", 1e-10)
    *_, ref = _scenario("friction", "dopri5", 1e-10)
    assert tr.steps_stiff == tr.steps and tr.jacobians > 0
    n = model.n_hinges
    inertia = np.array([[parameter(model, p, f"bus.inertia[{i},{j}]") for j in range(3)] for i in range(3)])
    v, omega = tr.x[:, 7 + n:10 + n], tr.x[:, 10 + n:13 + n]
    lin_scale = parameter(model, p, "bus.mass") * float(np.max(np.linalg.norm(v, axis=1)))
    ang_scale = float(np.max(np.linalg.norm(omega @ inertia, axis=1)))
    assert np.max(np.linalg.norm(s.linear_momentum - s.linear_momentum[0], axis=1)) / lin_scale < 1e-9
    assert np.max(np.linalg.norm(s.angular_momentum - s.angular_momentum[0], axis=1)) / ang_scale < 1e-9
    energy = s.kinetic + s.potential
    balance = energy - energy[0] - tr.quadratures[:, 0] - tr.quadratures[:, 1]
    assert np.max(np.abs(balance)) / energy[0] < 1e-6
    assert np.max(np.abs(np.subtract(d["first_latch_time_s"], ref["first_latch_time_s"]))) < 1e-6


def test_unknown_method_is_named():
    with pytest.raises(ValueError,
                       match=r"integrator\.method = 'rk45': allowed dopri5, ros34pw2, auto, rk4, frame"):
        IntegratorOptions(method="rk45").check()
    assert set(INTEGRATOR_METHODS.names) == {"dopri5", "ros34pw2", "auto", "rk4", "frame"}
    assert ensure_model(load_config()).simulation["methods"] == {m.name: m.number for m in INTEGRATOR_METHODS}


def test_unconverged_friction_loop_fails_the_run_by_name(tmp_path):
    """mu_static = 3 (twenty times the reference's) with a drive spring strong enough to slide
    against it: the generated loop's steps no longer bring the residual below 1e-6 (at 20 s, when
    the latched hinges stick), and the run fails naming the friction loop and its parameters
    instead of integrating an unconverged friction torque."""
    from solardeploy.runtime.integrate import IntegrationError

    # the paper's latch law: its hinges fall back and stick at 20 s, where the loop fails (the pawl
    # holds them in the latch's dead band, where the loop converges)
    (tmp_path / "strong.toml").write_text("[friction]\nmu_static = 3.0\nmu_dynamic = 2.4\n"
                                          "[springs]\nk_drive = 100.0\n[latch]\nmodel = \"paper\"\n")
    cfg = load_config(tmp_path / "strong.toml")
    with pytest.raises(IntegrationError, match=r"friction loop did not converge.*friction\.mu_static"):
        run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(max_steps=100_000))
    # the reference parameters stay far inside the bound
    *_, tr, _, _ = _scenario("friction", "auto", IntegratorOptions().rtol)
    assert tr.peak_friction_residual < 1e-12


@pytest.mark.parametrize("name", ["free", "friction"])
def test_latch_load_peaks_do_not_depend_on_the_step_spacing(name):
    """The latch impacts peak between step ends; the runtime refines every local maximum of the
    step-end loads on the dense output, so the peak radial load, axial load and bending moment per
    hinge at the default tolerance equal DOPRI5's at rtol 1e-10 to 0.05 % (measured 2e-5; the
    step-end values alone were 0.6 % low at rtol 1e-6 and 0.1 % low at 1e-8)."""
    default = IntegratorOptions()
    *_, tr, _, _ = _scenario(name, default.method, default.rtol)
    *_, ref, _, _ = _scenario(name, "dopri5", 1e-10)
    for peak in ("radial_load", "axial_load", "bending_moment"):
        a, b = tr.step_peaks[peak], ref.step_peaks[peak]
        assert np.max(np.abs(a - b) / b) < 5e-4, (peak, a, b)
    # the held peaks of the samples carry the refined values: their maximum is the run's peak
    assert np.array_equal(tr["radial_load_peak"].max(axis=0), tr.step_peaks["radial_load"])


def test_error_control_is_checked_by_name_and_the_core_refuses_a_number_outside_its_table():
    """integrator.error_control: one of ERROR_CONTROLS (ValueError naming the option and the allowed
    names); the core's options.error_control outside 0/1 is refused at create by name."""
    import ctypes

    from solardeploy.modeling.name_tables import ERROR_CONTROLS
    from solardeploy.runtime.integrate import core_options
    from solardeploy.runtime.model_store import parameter_vector
    from solardeploy.runtime.native.simulation_library import double_pointer, simulation_library

    assert IntegratorOptions().error_control == "all" == ERROR_CONTROLS.entries[0].name
    with pytest.raises(ValueError,
                       match=r"integrator.error_control \(--error-control\) = 'rates': allowed all, positions"):
        IntegratorOptions(error_control="rates").check()
    cfg = load_config()
    model = ensure_model(cfg)
    library = simulation_library(model)
    opts = core_options(model, library, IntegratorOptions(error_control="positions"), 1.0, "none", 0.0)
    assert opts.error_control == 1
    opts.error_control = 2
    p = np.ascontiguousarray(parameter_vector(cfg, model), dtype=float)
    x0 = np.ascontiguousarray(model.structure.start_state(model.block_ranges, cfg.hinges.stowed_angle),
                              dtype=float)
    handle, msg = ctypes.c_void_p(), ctypes.create_string_buffer(512)
    status = library.symbol("create")(double_pointer(p), double_pointer(x0), ctypes.byref(opts),
                                      ctypes.byref(handle), msg, len(msg))
    assert library.status_name(status) == "bad_argument"
    assert "options.error_control = 2: allowed 0 (every state) or 1 (not the rates)" in msg.value.decode()
