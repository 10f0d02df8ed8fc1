"""Whole deployments through the C integrator: invariants, energy balance, latching, step-size
independence, the controllers' targets, failure reporting."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from solardeploy.modeling.config import load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegrationError, IntegratorOptions, simulate
from solardeploy.runtime.metrics import derived_series, parameter, summary
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, run_scenario, scenario, scenario_parameters

TIGHT = IntegratorOptions(rtol=1e-10, atol=1e-12)


@cache
def _run(name: str, rtol: float = 1e-10):
    cfg = load_config()
    model = ensure_model(cfg)
    sc = SCENARIOS[name]
    tr = run_scenario(cfg, sc, IntegratorOptions(rtol=rtol, atol=rtol * 1e-2))
    p = scenario_parameters(cfg, model, sc)
    series = derived_series(model, p, tr)
    return model, p, tr, series, summary(model, p, tr, series)


def _bus_scales(model, p, tr) -> tuple[float, float]:
    """Peak magnitude of the bus's own linear and angular momentum: the scale the system
    momentum (zero at rest) is compared with."""
    n = model.n_hinges
    inertia = np.array([[parameter(model, p, f"bus.inertia[{i},{j}]") for j in range(3)] for i in range(3)])
    v, omega = tr.x[:, 7 + n:10 + n], tr.x[:, 10 + n:13 + n]
    return (parameter(model, p, "bus.mass") * float(np.max(np.linalg.norm(v, axis=1))),
            float(np.max(np.linalg.norm(omega @ inertia, axis=1))))


@pytest.mark.parametrize("name", ["free", "friction"])
def test_momentum_conserved_without_control(name):
    model, p, tr, s, _ = _run(name)
    lin_scale, ang_scale = _bus_scales(model, p, tr)
    assert lin_scale > 1.0 and ang_scale > 1.0  # the deployment does move the bus
    lin_drift = np.max(np.linalg.norm(s.linear_momentum - s.linear_momentum[0], axis=1))
    ang_drift = np.max(np.linalg.norm(s.angular_momentum - s.angular_momentum[0], axis=1))
    assert lin_drift / lin_scale < 1e-9
    assert ang_drift / ang_scale < 1e-9
    assert tr.t[-1] == pytest.approx(40.0)


def _first_contact_index(model, p, tr) -> int:
    n = model.n_hinges
    deployed = np.array([parameter(model, p, f"hinges.deployed_angle[{k}]") for k in range(n)])
    start = deployed + parameter(model, p, "latch.x1_offset")
    return int(np.argmax(np.any(tr.x[:, 7:7 + n] >= start, axis=1)))


def test_frictionless_energy_conserved_until_latch_contact():
    """Before the latches only the stowed stops act (a hinge pressed back onto the stack): T + V
    changes by exactly their work, booked with the latch's; between contacts it is conserved."""
    model, p, tr, s, _ = _run("free")
    energy = s.kinetic + s.potential
    contact = _first_contact_index(model, p, tr)
    assert tr.t[contact] > 5.0
    stop_work = tr.quadratures[:contact, 1]
    assert stop_work[-1] < 0.0  # the stowed stop did act (and dissipated)
    assert np.max(np.abs(energy[:contact] - energy[0] - stop_work)) / energy[0] < 1e-7
    theta = tr.x[:contact, model.state_slice("theta")]
    stowed = np.array([parameter(model, p, f"hinges.stowed_angle[{k}]") for k in range(model.n_hinges)])
    assert np.min(theta - stowed) > -1e-3  # and held the panels at the stack (penetration < d)
    assert np.all(tr.quadratures[:, 0] == 0.0)  # no friction work at all
    # after contact the latch dissipates: T + V drops by exactly the latch work
    assert energy[-1] < 0.9 * energy[0]
    assert np.max(np.abs(energy - energy[0] - tr.quadratures[:, 1])) / energy[0] < 1e-7


def test_friction_energy_balance():
    _, _, tr, s, _ = _run("friction")
    energy = s.kinetic + s.potential
    friction_work, latch_work = tr.quadratures[:, 0], tr.quadratures[:, 1]
    assert friction_work[-1] < -0.1  # friction dissipates measurably
    assert np.all(np.diff(friction_work) <= 1e-12)  # and never feeds energy in
    balance = energy - energy[0] - friction_work - latch_work
    assert np.max(np.abs(balance)) / energy[0] < 1e-6


@pytest.mark.parametrize("name", [n for n, sc in SCENARIOS.items() if not sc.lagging_wing])  # one wing
def test_all_hinges_latch_and_stay_latched(name):
    *_, d = _run(name)
    assert all(t is not None for t in d["first_latch_time_s"])
    assert d["all_latched_and_stay_latched"]


def test_friction_slows_the_deployment():
    free = _run("free")[-1]["deployment_time_s"]
    friction = _run("friction")[-1]["deployment_time_s"]
    assert friction > free + 0.3


def test_results_independent_of_tolerance():
    """Halving the tolerance moves latch times by < 1 ms and the peak attitude by < 1e-4 deg."""
    default = IntegratorOptions().rtol
    for name in ("friction", "friction_fuzzy"):
        a = _run(name, default)[-1]
        b = _run(name, default / 2)[-1]
        assert np.max(np.abs(np.subtract(a["first_latch_time_s"], b["first_latch_time_s"]))) < 1e-3
        assert np.max(np.abs(np.subtract(a["peak_attitude_deg"], b["peak_attitude_deg"]))) < 1e-4


def test_pd_brings_attitude_below_0p05_deg():
    *_, d = _run("friction_pd")
    assert max(abs(v) for v in d["final_attitude_deg"]) < 0.05
    assert max(d["peak_attitude_deg"]) < 0.5  # vs 1.64 deg without control


def test_settling_time_is_where_the_error_enters_the_band_for_good():
    _, _, tr, s, d = _run("friction_pd")
    t_settle = d["settling_time_s"]
    assert t_settle is not None and 12.0 < t_settle < 40.0  # after the latch impacts, before the end
    err_deg = np.degrees(np.linalg.norm(s.attitude_error, axis=1))
    assert np.all(err_deg[tr.t >= t_settle] <= 0.05)
    assert err_deg[tr.t < t_settle][-1] > 0.05
    assert _run("free")[4]["settling_time_s"] is None  # uncontrolled: 1.6 deg at the end


@pytest.mark.parametrize("name", ["friction_pd", "friction_fuzzy"])
def test_the_reported_settling_time_is_the_one_in_the_trajectory(name):
    """What the summary claims: the settling time (|e| within 0.05 deg from then to the end) equals
    the one found independently from the bus quaternions (scipy's rotations, not the model's
    attitude_error), over a run long enough for both laws to settle (the fuzzy law of the
    reference settles after 40 s, so 60 s)."""
    from scipy.spatial.transform import Rotation

    from solardeploy.modeling.config import load_config_for
    from solardeploy.runtime.metrics import SETTLING_BAND_DEG

    cfg = load_config_for(sets=["scenario.duration=60"])
    model = ensure_model(cfg)
    sc = SCENARIOS[name]
    tr = run_scenario(cfg, sc)
    p = scenario_parameters(cfg, model, sc)
    reported = summary(model, p, tr, derived_series(model, p, tr))["settling_time_s"]
    q = tr.x[:, model.state_slice("quat")]  # (w, x, y, z), bus -> N
    bus = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    error = np.degrees((bus[0].inv() * bus).magnitude())
    outside = np.flatnonzero(error > SETTLING_BAND_DEG)
    assert outside.size and outside[-1] < len(tr.t) - 1, "the run must leave the band and settle"
    assert reported == tr.t[outside[-1] + 1]
    assert 0.0 < reported < 60.0


def test_controllers_respect_torque_limit():
    for name in ("friction_pd", "friction_fuzzy"):
        model, p, tr, *_ = _run(name)
        limit = parameter(model, p, "control.torque_limit")
        assert np.max(np.abs(tr["tau_c"])) <= limit + 1e-12
        assert np.max(np.abs(tr["tau_c"])) == pytest.approx(limit)  # the deployment saturates it


@pytest.mark.parametrize("control, function", [("pd", "pd_controller"), ("fuzzy", "controller")])
def test_zero_order_hold_holds_the_torque_computed_at_each_sample(control, function):
    """sample_time = output_step = 0.02 s: the output at t_k = k T shows the torque held over
    [t_k, t_k+1) (a right-continuous zero-order hold), which must be the controller evaluated
    (independently, in CasADi) at the state sampled at t_k; and it must change only at sample instants."""
    cfg = load_config()
    model = ensure_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["friction_fuzzy"])
    x0 = initial_state(cfg, model)
    sample = 0.02
    tr = simulate(model, p, x0, 14.0, control, sample,
                  IntegratorOptions(rtol=1e-9, atol=1e-11, output_step=sample))
    n = model.n_hinges
    e = np.asarray(model.function("attitude_error").map(len(tr.t))(tr.x[:, 3:7].T, x0[3:7][:, None])).T
    tau = np.asarray(model.function(function).map(len(tr.t))(e.T, tr.x[:, 10 + n:13 + n].T, p[:, None])).T
    assert np.max(np.abs(tau)) > 0.1  # the deployment disturbs the bus: the check is not vacuous
    assert np.max(np.abs(tr["tau_c"] - tau)) < 1e-12
    # between samples: the same held value at finer outputs
    fine = simulate(model, p, x0, 2.0, control, sample, IntegratorOptions(rtol=1e-9, atol=1e-11,
                                                                           output_step=0.005))
    held = fine["tau_c"][:-1].reshape(-1, 4, 3)  # outputs [k T, k T + 5 ms, ..., (k+1) T)
    assert np.max(np.abs(held - held[:, :1])) == 0.0


def test_zero_order_hold_converges_to_continuous_control():
    """Holding the PD torque for 1 ms instead of evaluating it continuously changes the 40 s
    deployment's peak attitude by less than 0.1 % and the final error by < 1e-3 deg."""
    cfg = load_config()
    model = ensure_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["friction_pd"])
    x0 = initial_state(cfg, model)
    continuous = simulate(model, p, x0, 40.0, "pd", 0.0)
    held = simulate(model, p, x0, 40.0, "pd", 1e-3)
    peak_held, peak_continuous = held.step_peaks["e"], continuous.step_peaks["e"]
    assert np.max(np.abs(peak_held - peak_continuous)) < 1e-3 * np.max(peak_continuous)
    e_c = np.asarray(model.function("attitude_error")(continuous.x[-1, 3:7], x0[3:7])).ravel()
    e_h = np.asarray(model.function("attitude_error")(held.x[-1, 3:7], x0[3:7])).ravel()
    assert np.degrees(np.max(np.abs(e_c - e_h))) < 1e-3
    assert held.steps > 40.0 / 1e-3  # the steps did end on every sample instant


def test_failure_reports_time_and_state():
    cfg = load_config()
    model = ensure_model(cfg)
    p = scenario_parameters(cfg, model, scenario("friction"))
    # the run stops at its step budget, after the first latch impacts (a negative latch exponent,
    # which blew up at contact, is refused before the run now: modeling/physical_checks.py)
    with pytest.raises(IntegrationError) as info:
        simulate(model, p, initial_state(cfg, model), 40.0, "none",
                 options=IntegratorOptions(rtol=1e-9, atol=1e-11, max_steps=3000))
    err = info.value
    assert "maximum number of steps" in str(err)
    assert 5.0 < err.t < 40.0
    assert np.all(np.isfinite(err.state)) and err.state.shape == (model.n_x,)
    assert "t = " in str(err) and "theta[0]=" in str(err)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="scenario = 'nope'"):
        scenario("nope")
    cfg = load_config()
    model = ensure_model(cfg)
    p = scenario_parameters(cfg, model, scenario("free"))
    with pytest.raises(ValueError, match=r"integrator\.rtol"):
        simulate(model, p, initial_state(cfg, model), 1.0, options=IntegratorOptions(rtol=-1.0))
    with pytest.raises(ValueError, match="control = 'lqr'"):
        simulate(model, p, initial_state(cfg, model), 1.0, control="lqr")


def test_derived_series_in_c_equal_the_casadi_functions():
    """The series computed by the simulation library's loop over the samples (sd_series) equal
    the model's saved CasADi functions evaluated at the same samples, every output, to rounding."""
    model, p, tr, s, _ = _run("friction")
    rows = np.linspace(0, tr.x.shape[0] - 1, 40).astype(int)  # through deployment and the latch impacts
    xs = tr.x[rows].T
    quat = model.state_slice("quat")
    err = model.function("attitude_error").map(len(rows))(xs[quat], tr.x[0, quat][:, None])
    kin, pot = model.function("energy").map(len(rows))(xs, p[:, None])
    lin, ang = model.function("momentum").map(len(rows))(xs, p[:, None])
    drive, cable_loop, _ = model.function("hinge_torques").map(len(rows))(xs, p[:, None])
    linear_scale, angular_scale = _bus_scales(model, p, tr)  # the system momentum itself is ~0
    checks = [(s.attitude_error[rows], err.full().T, None), (s.kinetic[rows], kin.full().ravel(), None),
              (s.potential[rows], pot.full().ravel(), None),
              (s.linear_momentum[rows], lin.full().T, linear_scale),
              (s.angular_momentum[rows], ang.full().T, angular_scale),
              (s.drive_torque[rows], drive.full().T, None),
              (s.cable_loop_torque[rows], cable_loop.full().T, None)]
    for got, expected, scale in checks:
        assert got.shape == expected.shape
        scale = np.max(np.abs(expected)) if scale is None else scale
        assert np.max(np.abs(got - expected)) <= 1e-12 * scale
    assert np.max(np.abs(s.kinetic)) > 0 and np.max(np.abs(s.drive_torque)) > 0  # not trivially zero


@pytest.mark.parametrize("name", ["free", "friction"])
def test_trajectory_loads_hold_the_latch_peaks(name):
    """The latch impacts last milliseconds: the sampled loads miss them, the held peaks do not, and
    their maximum is the summary's peak exactly."""
    model, _, tr, s, d = _run(name)
    for k in range(model.n_hinges):
        assert np.max(tr["radial_load_peak"][:, k]) == d["peak_radial_load_N"][k]
        assert np.max(tr["axial_load_peak"][:, k]) == d["peak_axial_load_N"][k]
        assert np.max(tr["bending_moment_peak"][:, k]) == d["peak_bending_moment_Nm"][k]
        # a held peak never below the sample (to rounding: the runtime C fuses multiply-adds in its
        # norm of the same wrench, NumPy does not)
        assert np.all(tr["radial_load_peak"][:, k] >= s.radial_load[:, k] * (1 - 4 * np.finfo(float).eps))
    missed = {"free": 10.0, "friction": 1.1}[name]  # measured 46x and 1.2x: what the samples missed
    assert np.max(tr["radial_load_peak"][:, 0]) > missed * np.max(s.radial_load[:, 0])
