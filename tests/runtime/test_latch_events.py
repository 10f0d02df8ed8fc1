"""The latch as latches are built (docs/model.md "Latch model", "Latch strength"): a pawl that
engages once and holds, a latch that can be overloaded, and the events located on the dense output,
independent of where the outputs fall."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario, run_scenario


def _run(sets=(), scenario="friction", options=None):
    cfg = load_config_for(sets=list(sets))
    ensure_model(cfg)
    return cfg, evaluate_scenario(cfg, SCENARIOS[scenario], options)


@pytest.fixture(scope="module")
def both_laws():
    return {law: _run([f'latch.model="{law}"']) for law in ("pawl", "paper")}


def test_pawl_and_paper_agree_exactly_until_the_first_dip_below_x2_and_differ_after(both_laws):
    """Until an engaged hinge first goes back below x2 the two laws are the same equations and
    stop at the same events: the same samples bit for bit; after it they part."""
    (_, pawl), (_, paper) = both_laws["pawl"], both_laws["paper"]
    dips = [t for t, _, kind in paper.trajectory.events if kind == "fell_back"]
    assert dips, "the reference deployment falls back below x2 under the paper law"
    t_dip = dips[0]
    before = paper.trajectory.t < t_dip
    assert np.max(np.abs(paper.trajectory.x[before] - pawl.trajectory.x[before])) <= 1e-12
    engaged = lambda r: [(t, k) for t, k, kind in r.trajectory.events if kind == "engaged" and t < t_dip]  # noqa: E731
    assert engaged(paper) == engaged(pawl)
    assert np.max(np.abs(paper.trajectory.x[~before] - pawl.trajectory.x[~before])) > 1e-9
    # the paper law logs each fall-back and re-latch; the pawl holds: no such event
    assert not [e for e in pawl.trajectory.events if e[2] in ("fell_back", "relatched")]
    assert [o["outcome"] for o in pawl.summary.latch_outcomes] == ["held"] * 4


def test_the_pawl_state_is_an_output_and_the_engagement_the_first_crossing_of_x2(both_laws):
    cfg, pawl = both_laws["pawl"]
    tr = pawl.trajectory
    x2 = np.asarray(cfg.hinges.deployed_angle) + cfg.latch.x2_offset
    theta = tr["theta"]
    for k in range(4):
        t_engage = next(t for t, hinge, kind in tr.events if hinge == k and kind == "engaged")
        assert t_engage == tr.latch_time[k]
        first = int(np.argmax(theta[:, k] >= x2[k]))  # the first sample past x2 comes after it
        assert tr.t[first - 1] <= t_engage <= tr.t[first]
        assert np.all(tr["latch_engaged"][tr.t < t_engage, k] == 0.0)
        assert np.all(tr["latch_engaged"][tr.t > t_engage, k] == 1.0)


def test_a_weak_latch_is_overloaded_where_its_restoring_torque_reaches_the_hold_torque():
    """latch.hold_torque below hinge 1's peak restoring torque: the overload is located where the
    unbroken latch's restoring torque first reaches it (found here on a 1 us grid of a run with an
    unbreakable latch restarted from the last sample before it, the same equations until then),
    to 1e-6 s; the hinge then swings below x3 with no latch torque there, and the run counts a
    latch failure."""
    from solardeploy.runtime.integrate import simulate

    hold, tight = 5.0, IntegratorOptions(rtol=1e-10, atol=1e-12)
    cfg, weak = _run([f"latch.hold_torque=[1e6, {hold}, 1e6, 1e6]"], options=tight)
    tr, model = weak.trajectory, weak.model
    t_over = tr.overload_time[1]
    assert np.isfinite(t_over) and np.all(np.isnan(np.delete(tr.overload_time, 1)))
    i0 = int(np.flatnonzero(tr.t < t_over)[-1])
    p = weak.setup.p.copy()
    p[model.parameter_position("latch.hold_torque[1]")] = 1e6
    for k in range(4):  # the pawls engaged by then start engaged
        p[model.parameter_position(f"latch.engaged[{k}]")] = 1.0 if tr.latch_time[k] <= tr.t[i0] else 0.0
    window = simulate(model, p, tr.x[i0], 0.02, "none",
                      options=IntegratorOptions(rtol=1e-10, atol=1e-12, output_step=1e-6))
    crossed = np.flatnonzero(window["tau_latch"][:, 1] >= hold)
    assert crossed.size
    t_cross = tr.t[i0] + window.t[crossed[0]]
    assert t_cross - 1e-6 - 1e-6 <= t_over <= t_cross + 1e-6  # within the grid spacing, plus 1e-6 s
    after = tr.t > t_over + 1e-3
    x3 = cfg.hinges.deployed_angle[1] + cfg.latch.x3_offset
    assert tr["theta"][after, 1].min() < x3 - np.radians(1.0)
    below = after & (tr["theta"][:, 1] < x3)
    assert np.max(np.abs(tr["tau_latch"][below, 1])) < 1e-9
    assert not weak.summary.all_latched_and_stay_latched
    assert "latch overloaded at t" in weak.summary.latch_failure
    assert [o["outcome"] for o in weak.summary.latch_outcomes][1] == "overloaded"


def test_event_times_do_not_depend_on_where_the_outputs_fall():
    cfg = load_config_for()
    coarse = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=1.0))
    fine = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=0.01))
    assert len(coarse.events) == len(fine.events) > 4
    for a, b in zip(coarse.events, fine.events, strict=True):
        assert a[1:] == b[1:] and abs(a[0] - b[0]) <= 1e-12


def test_an_impacts_latch_impulse_does_not_depend_on_the_output_step():
    """The latch impulse is a quadrature, constant between stop contacts: sampled every 0.1 s,
    contacts that no sample separates are one impact, whose impulse is the sum of the impulses
    the 1 ms samples give the contacts inside it: the same integration, the outputs only read it,
    so they differ by the dense output's interpolation error where a sample falls in the step
    that holds a contact's end (measured 7.8e-9 N m s at most, under the quadratures' atol 1e-8;
    bound 1e-7); the latch-up's contacts carry N m s, not round-off."""
    from solardeploy.runtime.latch_impacts import latch_impacts

    cfg = load_config_for()
    ensure_model(cfg)
    fine, coarse = (run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=step))
                    for step in (1e-3, 0.1))
    fine_impacts, coarse_impacts = latch_impacts(fine, cfg.hinge_count), latch_impacts(coarse, cfg.hinge_count)
    assert len(coarse_impacts) < len(fine_impacts)  # some contacts merged at 0.1 s
    assert max(abs(i.impulse) for i in fine_impacts) > 1.0
    for impact in coarse_impacts:
        inside = [i.impulse for i in fine_impacts
                  if i.hinge == impact.hinge and impact.begins <= i.begins and i.ends <= impact.ends]
        assert inside, impact
        assert abs(sum(inside) - impact.impulse) <= 1e-7, (impact, inside)


def test_the_fixed_step_mode_locates_the_engagement_inside_its_step():
    """The fixed-step mode: each call advances exactly dt; an engagement inside a step is located
    there (the latch time is not a step end) and the pawl's state is set at the step's end (the law
    is continuous at x2; what the tuning graph does). An overload would split the step."""
    import ctypes

    from solardeploy.runtime.native.simulation_library import double_pointer as ptr
    from solardeploy.runtime.native.simulation_library import simulation_library

    cfg = load_config_for()
    model = ensure_model(cfg)
    adaptive = run_scenario(cfg, SCENARIOS["friction"])
    lib = simulation_library(model)
    setup = SCENARIOS["friction"].setup(cfg, model)
    opts = lib.options_type()
    lib.symbol("options_default")(ctypes.byref(opts))
    handle = ctypes.c_void_p()
    msg = ctypes.create_string_buffer(256)
    p, x0 = np.ascontiguousarray(setup.p), np.ascontiguousarray(setup.x0)
    assert lib.symbol("create")(ptr(p), ptr(x0), ctypes.byref(opts), ctypes.byref(handle), msg, len(msg)) == 0
    try:
        dt, t = 2e-4, ctypes.c_double()
        state = np.zeros(model.n_x)
        for _ in range(round(12.0 / dt)):
            assert lib.symbol("step_fixed")(handle, dt) == 0
        lib.symbol("state")(handle, ctypes.byref(t), ptr(state))
        summary = lib.summary_type()
        lib.symbol("get_summary")(handle, ctypes.byref(summary))
        n = lib.symbol("events")(handle, 0, 0, None, None, None)
    finally:
        lib.symbol("free")(handle)
    assert t.value == pytest.approx(12.0, abs=1e-9)
    latch = np.array(summary.latch_time[:4])
    assert np.all(latch > 0) and n >= 4
    # the split steps land on the crossing: the engagement times of RK4 at 0.2 ms and the adaptive core
    assert np.max(np.abs(latch - adaptive.latch_time)) < 2e-3
    # and no engagement time is a multiple of the step (each lies inside a step, where it was located)
    assert np.all(np.abs(latch / dt - np.round(latch / dt)) > 1e-6)


@pytest.mark.slow  # the clamped-bus model is generated and compiled here (cold cache: about 20 s)
def test_a_ground_test_array_with_residual_torques_latches_and_holds_with_the_pawl():
    """The clamped-bus rig with residual spring torques (the case that needed a root damper): the
    pawl holds every hinge; under the paper law the root hinge rebounds out of its latch, as before."""
    sets = ["bus.fixed=true", "springs.residual_torque=[1.5, 0.45, 0.45, 0.45]"]
    _, pawl = _run(sets)
    _, paper = _run([*sets, 'latch.model="paper"'])
    assert pawl.summary.all_latched_and_stay_latched and pawl.summary.latch_failure is None
    assert [o["outcome"] for o in pawl.summary.latch_outcomes] == ["held"] * 4
    assert not paper.summary.all_latched_and_stay_latched
    assert "hinge 0 (bus-yoke) fell back below its latch release angle" in paper.summary.latch_failure


def test_the_tuning_graphs_pawl_engages_within_a_millisecond_of_the_exact_laws():
    """The tuning graph samples the pawl's engagement at its fixed step's ends (docs/model.md
    "Tuning"): on the tuning scenario its engagement times are the exact law's to 1e-3 s, and the
    graph's cost equals the exact-law re-simulation (the test_tuning suite holds that to 1e-6)."""
    from solardeploy.modeling.config import config_from_dict, load_config
    from solardeploy.runtime.tuning.graph import ClosedLoop
    from solardeploy.runtime.tuning.spec import TuningSpec

    d = load_config().to_dict()
    d["scenario"]["initial_angles"] = [a - 0.25 for a in d["hinges"]["deployed_angle"]]
    d["scenario"]["duration"] = 2.0
    cfg = config_from_dict(d)
    loop = ClosedLoop(cfg, TuningSpec(params=("control.kp[0]",), step=2.5e-4), compiled=False)
    states = np.asarray(loop._horizon(loop.y0, loop.gains0()))  # (n_y + n_hinges) x n_steps
    n_y = loop.model.n_x + loop.n_quad
    engaged = states[n_y:n_y + 4] >= 1.0
    graph = np.array([(int(np.argmax(e)) + 1) * loop.spec.step if e.any() else np.nan for e in engaged])
    exact = run_scenario(cfg, SCENARIOS["friction_fuzzy_smooth"]).latch_time  # the tuned law, exact pawl
    latched = np.isfinite(exact)
    assert latched.sum() >= 2 and np.array_equal(latched, np.isfinite(graph))  # the same hinges in 2 s
    assert np.max(np.abs(graph[latched] - exact[latched])) <= 1e-3


def _sweep(tmp_path, law: str, runs: int):
    import json

    from solardeploy.runtime.studies.montecarlo import MonteCarloRequest, run_study

    cfg = load_config_for(sets=[f'latch.model="{law}"'])
    result = run_study(MonteCarloRequest(cfg, tmp_path / law, runs=runs, scheduler="serial",
                                         model_provider=ensure_model))
    records = [json.loads(line) for line in (tmp_path / law / "runs.jsonl").read_text().splitlines()]
    return result.statistics, records


def _check_sweeps(tmp_path, runs: int) -> dict:
    """Both laws over the same dispersed runs: under the pawl every run latches and holds (no
    "failure" that ends latched: the paper law's dips below x2 are held); the paper law's failures
    are its fall-backs, each a run the pawl holds; both probabilities with their intervals."""
    out = {}
    for law in ("pawl", "paper"):
        stats, records = _sweep(tmp_path, law, runs)
        out[law] = stats["all_latched"]
        failed = [r for r in records if r["status"] == "not latched"]
        if law == "pawl":
            assert not failed and stats["all_latched"]["count"] == runs
            assert all(r["outcomes"]["latches_overloaded"] == 0 and r["outcomes"]["latches_never_engaged"] == 0
                       for r in records)
        else:
            assert all("fell back below its latch release angle" in r["reason"] for r in failed)
    lo, hi = out["pawl"]["clopper_pearson"]
    assert out["pawl"]["probability"] == 1.0 and hi == 1.0 and lo > 0.8
    return out


@pytest.mark.slow  # two sweeps (about 25 s); the default run's Monte Carlo tests cover the sweep itself
def test_a_twenty_run_study_under_both_laws(tmp_path):
    _check_sweeps(tmp_path, 20)


@pytest.mark.slow
def test_a_two_hundred_run_study_under_both_laws(tmp_path):
    """(measured: pawl 200 of 200, P = 1, 95 % CI [0.9817, 1]; paper 184 of 200, P = 0.92,
    [0.8733, 0.9536])"""
    out = _check_sweeps(tmp_path, 200)
    assert out["paper"]["probability"] < 1.0  # the paper law's fall-backs, which the pawl holds
