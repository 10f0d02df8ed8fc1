"""Controller tuning: AD gradient vs central differences, the optimiser lowers the cost, the
simulate path reproduces the cost, bad input is named."""

from __future__ import annotations

import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from solardeploy.modeling.config import ConfigError, config_from_dict, load_config
from solardeploy.runtime.tuning.graph import ClosedLoop
from solardeploy.runtime.tuning.optimiser import tune
from solardeploy.runtime.tuning.spec import TuningSpec, load_tuning_spec
from solardeploy.runtime.tuning.toml_output import controller_toml

PARAMS = ("control.kp[0]", "control.kd[2]", "control.dkp_scale", "control.error_scale",
          "control.rate_scale")


def _short_config(duration: float = 2.0):
    """The reference array started 0.25 rad short of deployed: the latch impacts happen early."""
    d = load_config().to_dict()
    d["scenario"]["initial_angles"] = [a - 0.25 for a in d["hinges"]["deployed_angle"]]
    d["scenario"]["duration"] = duration
    return config_from_dict(d)


#: the cost of these tests: its weights are those the finite-difference checks were set for (central
#: differences meet the fuzzy memberships' kinks; the adjoint itself is exact for any weights)
SPEC = TuningSpec(params=PARAMS, step=2.5e-4, w_torque=1e-2, w_peak=10.0, w_final=1e5)


@cache
def _loop() -> ClosedLoop:
    return ClosedLoop(_short_config(), SPEC)  # compiled step + adjoint (cached on disk)


@pytest.mark.parametrize("point", [0, 1])
def test_gradient_matches_central_differences(point):
    loop = _loop()
    theta = loop.gains0() * (1.0 if point == 0 else np.array([1.5, 0.7, 1.3, 0.8, 1.2]))
    cost, grad = loop.evaluate(theta)
    assert cost > 0
    scale = np.max(np.abs(grad))
    for i in range(len(theta)):
        # 1e-5 relative: at 1e-6 the differences of the pawl's step-end engagement (a kink at each
        # engagement step) and rounding reach 1e-5 of some components (measured: error_scale's
        # central difference 1.4e-7, 1.0e-6, 1.0e-5, 2.5e-5 off the adjoint at 1e-4 .. 1e-7)
        d = 1e-5 * abs(theta[i])
        up, down = theta.copy(), theta.copy()
        up[i] += d
        down[i] -= d
        fd = (float(loop.cost(up)) - float(loop.cost(down))) / (2 * d)
        # relative to the component, or to the gradient's largest component when this one is
        # tiny (kp[0] barely matters over 2 s and central differences then see membership kinks)
        assert abs(grad[i] - fd) <= 1e-5 * max(abs(fd), 1e-3 * scale), (PARAMS[i], grad[i], fd)


def test_tuning_lowers_cost_and_simulate_path_reproduces_it():
    cfg = _short_config()
    spec = SPEC
    result = tune(cfg, spec, "lbfgs", max_iter=3, progress=lambda m: None)
    assert result["cost"] < 0.9 * result["cost0"]
    loop = result["loop"]
    theta = np.array(result["gains"])
    assert loop.simulated_cost(theta) == pytest.approx(result["cost"], rel=1e-6)
    # the written section is accepted by the configuration loader and holds the tuned values
    import tomllib
    tuned = load_config(None, tomllib.loads(controller_toml(cfg, list(spec.params), theta)))
    assert tuned.control.kp[0] == pytest.approx(theta[0], rel=1e-15)
    assert tuned.control.error_scale == pytest.approx(theta[3], rel=1e-15)


def test_bad_tuning_input_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"tuning.params = 'control\.kq\[0\]'"):
        TuningSpec(params=("control.kq[0]",)).check()
    with pytest.raises(ConfigError, match=r"tuning.bounds.control.kp\[0\] = \[5.0, 1.0\]"):
        TuningSpec(bounds={"control.kp[0]": (5.0, 1.0)}).check()
    with pytest.raises(ConfigError, match=r"tuning\.w_torque = -1"):
        TuningSpec(w_torque=-1.0).check()
    with pytest.raises(ConfigError, match=r"tuning\.w_peak = nan: must be a finite number >= 0"):
        TuningSpec(w_peak=float("nan")).check()
    with pytest.raises(ConfigError, match="every cost weight is 0"):
        TuningSpec(w_error=0.0, w_torque=0.0, w_peak=0.0, w_final=0.0).check()
    f = tmp_path / "t.toml"
    f.write_text("[tuning]\nweights = 3\n")
    with pytest.raises(ConfigError, match=r"tuning\.weights: unknown key"):
        load_tuning_spec(str(f))


def test_ipopt_gradient_is_the_adjoint():
    """The Function handed to IPOPT differentiates to the hand-swept adjoint gradient."""
    import casadi as ca

    from solardeploy.runtime.tuning.graph import ClosedLoop
    from solardeploy.runtime.tuning.optimiser import AdjointCost

    loop = ClosedLoop(_short_config(), SPEC)
    fn = AdjointCost(loop)
    theta = loop.gains0() * 1.1
    z = ca.MX.sym("z", len(theta))
    grad = ca.Function("g", [z], [ca.gradient(fn(z), z)])
    cost, expected = loop.evaluate(theta)
    assert float(fn(theta)) == pytest.approx(cost, rel=1e-14)
    assert np.max(np.abs(np.asarray(grad(theta)).ravel() - expected)) <= 1e-14 * np.max(np.abs(expected))


def test_ipopt_lowers_cost_too():
    result = tune(_short_config(), SPEC, "ipopt", max_iter=2, progress=lambda m: None)
    assert result["cost"] < 0.95 * result["cost0"]
    lo, hi = SPEC.bound("control.kd[2]")
    assert lo <= result["gains"][1] <= hi


def test_cli_default_ftol_is_the_tuning_default_and_help_loads_no_casadi():
    """--ftol's default is the tuning spec's own, and reading it does not load CasADi."""
    code = ("import sys; from solardeploy import cli; p = cli.build_parser(); "
            "a = p.parse_args(['tune']); from solardeploy.runtime.tuning.spec import DEFAULT_FTOL; "
            "print(a.ftol == DEFAULT_FTOL, 'casadi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "False"]


def test_a_non_finite_gradient_stops_tuning_and_names_the_point(monkeypatch):
    """The reported case: |grad| nan at one evaluation and the optimiser went on."""
    from solardeploy.runtime.tuning import spec as tuning

    real = ClosedLoop.evaluate
    calls = {"n": 0}

    def sometimes_nan(self, gains):
        calls["n"] += 1
        cost, grad = real(self, gains)
        return (cost, grad * np.nan) if calls["n"] == 2 else (cost, grad)

    monkeypatch.setattr(ClosedLoop, "evaluate", sometimes_nan)
    with pytest.raises(tuning.TuningError, match=r"evaluation 2: .* not finite at control\.kp\[0\] = "):
        tune(_short_config(), SPEC, "lbfgs", max_iter=3, progress=lambda m: None)


def test_a_parameter_that_ends_at_a_bound_is_flagged():
    """kd[2] boxed tightly around its start: the optimiser ends on a bound, and the flag says which
    and what to do; values far inside their bounds are not flagged."""
    from solardeploy.runtime.tuning.optimiser import bound_flags

    spec = TuningSpec(params=PARAMS, step=2.5e-4, bounds={"control.kd[2]": (399.0, 401.0)})
    result = tune(_short_config(), spec, "lbfgs", max_iter=3, progress=lambda m: None)
    flags = bound_flags(spec, result["gains"])
    assert "control.kd[2]" in flags, (result["gains"], flags)
    assert "BOUND" in flags["control.kd[2]"] and "widen tuning.bounds.control.kd[2]" in flags["control.kd[2]"]
    assert bound_flags(spec, [40.0, 400.0, 20.0, 0.05, 0.005]) == {}


def test_a_bound_over_decades_is_judged_in_log10():
    """control.rate_scale in [1e-5, 0.05]: 4.68e-4 lies 45 % of the way up in log10 (a linear 1 %
    of the range, 5e-4, would flag it); 1.05e-5 is within 1 % of the lower bound and flagged with
    the value as written."""
    from solardeploy.runtime.tuning.optimiser import bound_flags

    spec = TuningSpec(params=("control.rate_scale",), bounds={"control.rate_scale": (1e-5, 0.05)})
    assert bound_flags(spec, [4.68e-4]) == {}
    flag = bound_flags(spec, [1.05e-5])["control.rate_scale"]
    assert flag.startswith("= 1.05e-05 AT ITS LOWER BOUND 1e-05") and "in log10" in flag


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_cost_and_gradient_are_finite_at_every_corner_of_the_bounds():
    """The reported non-finite cost inside the bounds came from the smooth gain floor: a base gain
    of 0 (a lower bound) gave it a transition width of 0 and 0/0, and large gains overflowed its
    exp. At every corner of the default bounds of the tuned parameters both are finite now."""
    import itertools

    loop = _loop()
    bounds = [loop.spec.bound(n) for n in PARAMS]
    for corner in itertools.product(*bounds):
        cost, grad = loop.evaluate(np.array(corner))
        assert np.isfinite(cost) and np.all(np.isfinite(grad)), dict(zip(PARAMS, corner, strict=True))


def test_compare_tunes_both_laws_under_one_cost_and_reports_what_simulation_gives():
    """tune --compare on the shortened scenario: each law's reported cost equals the re-simulation
    of its tuned gains (simulate's path, that law) to 1e-6; the PD law tuned its own gains only;
    a bound made tight on purpose is flagged; the exact-law metrics are those of a fresh run."""
    from solardeploy.runtime.tuning.compare import compare, comparison_table, exact_metrics, with_tuned

    cfg = _short_config()
    spec = TuningSpec(params=PARAMS, step=2.5e-4, bounds={"control.pd_kd[2]": (399.0, 401.0)})
    results = compare(cfg, spec, "lbfgs", 2, PARAMS, progress=lambda m: None)
    assert set(results) == {"pd", "fuzzy_smooth"}
    for law, r in results.items():
        assert r["simulated_cost"] == pytest.approx(r["cost"], rel=1e-6), law
        assert r["cost"] < r["cost0"], law
    pd = results["pd"]
    assert pd["params"] == [f"control.pd_{g}[{i}]" for g in ("kp", "kd") for i in range(3)]
    assert "control.pd_kd[2]" in pd["at_bound"]
    tuned = with_tuned(cfg, pd["params"], pd["gains"])
    assert tuned.control.kp == cfg.control.kp and tuned.control.kd == cfg.control.kd  # the fuzzy gains stay
    assert exact_metrics(tuned, "pd") == pd["after"]
    table = comparison_table(results)
    assert "PD after" in table and "fuzzy after" in table and "  term final" in table
    winner = min(results, key=lambda law: results[law]["simulated_cost"])
    first = table.splitlines()[0]
    assert first.startswith(f"VERDICT: the {'PD' if winner == 'pd' else 'fuzzy'} law wins: J = "), first
    exact, smooth = table.index("exact laws, re-simulated"), table.index("tuning laws (smooth fuzzy)")
    assert exact < table.index("peak attitude error") < smooth < table.index("  term final")


MECHANISM = ("springs.k_drive", "ccl.cable_stiffness")
MECHANISM_BOUNDS = {"springs.k_drive": (0.1, 1.0), "ccl.cable_stiffness": (1000.0, 20000.0)}


@cache
def _mechanism_loop() -> ClosedLoop:
    from solardeploy.runtime.tuning.spec import mechanism_spec

    return ClosedLoop(_short_config(), mechanism_spec(params=MECHANISM, step=2.5e-4, bounds=MECHANISM_BOUNDS))


@pytest.mark.slow  # builds the mechanism's tuning graph (about 25 s), shared by the three points
@pytest.mark.parametrize("point", [(0.3, 4500.0), (0.45, 3000.0), (0.2, 8000.0)])
def test_the_mechanism_gradient_matches_central_differences(point):
    """The adjoint through the whole closed loop for mechanism parameters (drive spring and cable
    loop stiffness) against central differences of the same discrete cost, at three points (the
    gradient/cost time ratio is a bench figure: solardeploy bench --section tuning)."""
    loop = _mechanism_loop()
    theta = np.array(point)
    cost, grad = loop.evaluate(theta)
    terms = loop.graph_terms(theta)
    assert cost == pytest.approx(sum(v for k, v in terms.items() if k != "smooth_load_peak_N"), rel=1e-12)
    assert terms["load"] > 0 and terms["margin"] > 0 and terms["deploy"] > 0
    scale = np.max(np.abs(grad))
    for i in range(len(theta)):
        d = 1e-6 * abs(theta[i])

        def at(step: float, i: int = i) -> float:
            shifted = theta.copy()
            shifted[i] += step
            return float(loop.cost(shifted))
        # fourth-order central differences: the plain ones' truncation error (1.5e-5 here at d =
        # 1e-6) and round-off (4e-5 at d = 1e-7, over 8000 steps) both exceed the tolerance
        fd = (8 * (at(d) - at(-d)) - (at(2 * d) - at(-2 * d))) / (12 * d)
        # relative to the component, or to the largest one when this one is tiny
        assert abs(grad[i] - fd) <= 1e-5 * max(abs(fd), 1e-3 * scale), (MECHANISM[i], point, grad[i], fd)


def test_structural_and_switching_entries_are_refused_by_name():
    from solardeploy.runtime.tuning.spec import mechanism_spec

    for name, words in (("hinges.axes[1,2]", "structural"), ("latch.x1_offset", "not differentiable"),
                        ("panel.inertia[0,0]", "symmetric positive definite")):
        with pytest.raises(ConfigError, match=words):
            mechanism_spec(params=(name,), bounds={name: (0.0, 1.0)}).check()
    with pytest.raises(ConfigError, match=r"tuning\.bounds\.springs\.k_drive is missing"):
        ClosedLoop(_short_config(), mechanism_spec(params=("springs.k_drive",)))
    with pytest.raises(ConfigError, match="--objective mechanism tunes other entries"):
        TuningSpec(params=("springs.k_drive",)).check()


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_a_mechanism_tune_lowers_the_load_peak_confirmed_by_simulate():
    """Sizing the drive spring and the cable loops on the shortened scenario lowers the smooth load
    peak of the tuning graph, and a full simulation of the result lowers the largest peak radial
    load without lowering any hinge's minimum motorization ratio below the lesser of the required
    ratio and what it was."""
    from solardeploy.modeling.config import apply_sets
    from solardeploy.runtime.tuning.compare import mechanism_metrics
    from solardeploy.runtime.tuning.spec import mechanism_spec

    cfg = _short_config()
    spec = mechanism_spec(params=MECHANISM, step=2.5e-4, bounds=MECHANISM_BOUNDS, w_margin=5e-2)
    result = tune(cfg, spec, "lbfgs", max_iter=4, progress=lambda m: None)
    loop = result["loop"]
    before, after = loop.graph_terms(np.array(result["gains0"])), loop.graph_terms(np.array(result["gains"]))
    assert after["smooth_load_peak_N"] < before["smooth_load_peak_N"]
    # the point returned is the best the optimiser evaluated (all its evaluations are within the bounds)
    assert result["cost"] <= min(h["cost"] for h in result["history"])
    sized = config_from_dict(apply_sets(cfg.to_dict(), [f"{n}={float(v)!r}" for n, v in
                                                        zip(MECHANISM, result["gains"], strict=True)]))
    m0, m1 = mechanism_metrics(cfg), mechanism_metrics(sized)
    key = "peak radial load per hinge [N]"
    assert max(m1[key]) < max(m0[key])
    required = cfg.margins.required_ratio
    ratios = "min motorization ratio per hinge"
    for r0, r1 in zip(m0[ratios], m1[ratios], strict=True):
        assert r1 >= min(required, r0) * (1 - 1e-9)


@pytest.mark.parametrize("law, function", [("pd", "pd_controller"), ("fuzzy_smooth", "controller_smooth")])
def test_each_law_tunes_exactly_the_gains_its_generated_controller_reads(law, function):
    """The tunable parameters come from the schema (a field's ``tuning``): they must be the entries
    of p the law's generated function depends on (its torque limit aside, which is not tuned)."""
    import casadi as ca

    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.model_store import parameter_vector
    from solardeploy.runtime.tuning.spec import DEFAULT_BOUNDS, LAW_PARAMETERS

    cfg = load_config()
    model = ensure_model(cfg)
    f = model.function(function)
    e, e_dot, p = ca.SX.sym("e", 3), ca.SX.sym("e_dot", 3), ca.SX.sym("p", len(model.parameter_names))
    jac = ca.Function("j", [e, e_dot, p], [ca.jacobian(f(e, e_dot, p), p)])
    p0 = parameter_vector(cfg, model)
    reads = set()
    rng = np.random.default_rng(3)
    for _ in range(5):  # small errors (inside the saturation) at a few points
        j = np.asarray(jac(rng.normal(0, 1e-3, 3), rng.normal(0, 1e-4, 3), p0))
        reads |= {model.parameter_names[i] for i in np.flatnonzero(np.any(j != 0.0, axis=0))}
    assert reads - {"control.torque_limit"} == set(LAW_PARAMETERS[law])
    for name in LAW_PARAMETERS[law]:
        lo, hi = DEFAULT_BOUNDS[name.split("[")[0]]
        assert lo <= p0[model.parameter_position(name)] <= hi


def test_a_step_above_rk4s_limit_in_the_stiffest_stop_contact_is_refused_by_name():
    """The reference's stiffest contact (hinge 1 against its latch's overtravel stop) decays at
    about latch.cmax over the hinge's effective inertia (1/(M^-1)_kk, from the mass matrix; the
    friction adds up to a quarter): RK4 is stable there up to ~1.1 ms, so the default 1 ms passes
    and 2 ms is refused, naming the step, the contact and a step that holds."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.model_store import parameter_vector
    from solardeploy.runtime.tuning.contact_step_limit import contact_step_limit, rk4_stable_step

    assert rk4_stable_step(-1.0 + 0j) == pytest.approx(2.785, abs=1e-3)  # RK4 on the real axis
    assert rk4_stable_step(1j) == pytest.approx(2 * np.sqrt(2), abs=1e-3)  # and on the imaginary one
    cfg = load_config()
    model = ensure_model(cfg)
    p = parameter_vector(cfg, model)
    limit = contact_step_limit(model, p)
    mass_matrix = model.function("mass_matrix")
    q = np.zeros(mass_matrix.size1_in(0))
    q[:model.n_hinges] = cfg.hinges.deployed_angle
    inverse = np.linalg.inv(np.array(mass_matrix(q, p)))
    rate = cfg.latch.cmax * inverse[6 + limit.hinge, 6 + limit.hinge]
    assert limit.stop == "latch overtravel stop" and 1.0 <= -limit.eigenvalue.real / rate <= 1.25
    assert 1e-3 < limit.step < 1.2e-3
    ClosedLoop(cfg, TuningSpec(step=1e-3), compiled=False)
    refused = (r"tuning\.step = 0\.002: above the RK4 stability limit 0\.00111 s .*hinge 1 in its latch "
               r"overtravel stop.*set tuning\.step <= 0\.0011 s")
    with pytest.raises(ConfigError, match=refused):
        ClosedLoop(cfg, TuningSpec(step=2e-3), compiled=False)


@pytest.mark.slow  # a flexible model's tuning graph (about 40 s to compile)
def test_the_gradient_in_a_panels_bending_stiffness_matches_central_differences():
    """Tuning with EI as a parameter (one flexible joint per panel, 2 s from 0.25 rad short of
    deployed, the latch impacts inside): the adjoint against fourth-order central differences, for
    EI and the drive spring, at the step the contact limit allows (2e-4 s; 2.5e-4 is refused)."""
    from solardeploy.runtime.tuning.spec import mechanism_spec

    d = load_config().to_dict()
    d["panel.flex"]["joints"] = 1
    d["scenario"]["initial_angles"] = [a - 0.25 for a in d["hinges"]["deployed_angle"]]
    d["scenario"]["duration"] = 2.0
    cfg = config_from_dict(d)
    from solardeploy.pipeline import ensure_model

    ensure_model(cfg)  # the flexible model, generated on first use (ClosedLoop only looks it up)
    params = ("panel.flex.bending_stiffness", "springs.k_drive")
    bounds = {params[0]: (1000.0, 50000.0), params[1]: (0.1, 1.0)}
    with pytest.raises(ConfigError, match=r"tuning\.step = 0\.00025: above the RK4 stability limit"):
        ClosedLoop(cfg, mechanism_spec(params=params, step=2.5e-4, bounds=bounds), compiled=False)
    loop = ClosedLoop(cfg, mechanism_spec(params=params, step=2e-4, bounds=bounds))
    theta = np.array([7200.0, 0.3])
    cost, grad = loop.evaluate(theta)
    assert np.isfinite(cost) and np.all(np.isfinite(grad))
    for i in range(len(theta)):
        d_i = 1e-6 * theta[i]

        def at(step: float, i: int = i) -> float:
            shifted = theta.copy()
            shifted[i] += step
            return float(loop.cost(shifted))
        fd = (8 * (at(d_i) - at(-d_i)) - (at(2 * d_i) - at(-2 * d_i))) / (12 * d_i)
        # 1e-4: the cost moves by 7e-3 of itself over the whole EI, so EI's difference quotient keeps
        # 2.6e-5 of round-off (k_drive's agrees to 2e-7); larger steps meet the contacts' kinks
        assert abs(grad[i] - fd) <= 1e-4 * abs(fd), (params[i], grad[i], fd)


def test_a_new_parameter_selection_or_start_compiles_nothing(capfd):
    """The compiled step takes p, the start attitude and the step as inputs (issue 48): after the
    tests' loop, a different selection, a different step and a different configuration value build
    their loops from the same library (no compile message, no new cache folder), and the new
    selection's adjoint gradient still equals central differences."""
    from solardeploy.modeling.cache import cache_dir

    _loop()
    capfd.readouterr()
    folders = sorted((cache_dir() / "lib").glob("tuning_step-*"))
    d = _short_config().to_dict()
    d["panel"]["mass"] = 12.5
    params = ("control.kd[2]", "control.error_scale")
    loop = ClosedLoop(config_from_dict(d), TuningSpec(params=params, step=2e-4, w_torque=1e-2, w_peak=10.0,
                                                      w_final=1e5))
    assert "compiling tuning_step" not in capfd.readouterr().err
    assert sorted((cache_dir() / "lib").glob("tuning_step-*")) == folders
    theta = loop.gains0()
    _, grad = loop.evaluate(theta)
    for i in range(len(theta)):
        step = 1e-5 * abs(theta[i])
        up, down = theta.copy(), theta.copy()
        up[i] += step
        down[i] -= step
        fd = (float(loop.cost(up)) - float(loop.cost(down))) / (2 * step)
        assert abs(grad[i] - fd) <= 1e-5 * max(abs(fd), 1e-3 * np.max(np.abs(grad))), (params[i], grad[i], fd)


@pytest.mark.parametrize("n", [7, 800, 801, 2549, 40000])
def test_the_blocked_horizon_and_adjoint_fold_are_casadis_mapaccum_and_fold(n):
    """The tuning graph's nested blocks (runtime/tuning/graph.py BLOCK) give what CasADi's own
    mapaccum and fold give over the same steps, bit for bit (the same operations in the same order),
    for horizons shorter than a block, a block and one step more, and with a remainder."""
    import casadi as ca

    from solardeploy.runtime.tuning.graph import blocked_fold, blocked_mapaccum

    x, p = ca.MX.sym("x", 3), ca.MX.sym("p", 2)
    step = ca.Function("step", [x, p], [x * 0.999 + ca.sin(p[0]) + 1e-3 * x[[1, 2, 0]]])
    acc, y_k = ca.MX.sym("acc", 3), ca.MX.sym("y_k", 3)
    adjoint = ca.Function("adjoint", [acc, y_k, p], [acc * 0.99 + y_k * p[1] + 1e-3 * ca.cos(acc)])
    x0, p0 = np.array([1.0, 2.0, 3.0]), np.array([0.3, 0.7])
    ys = np.random.default_rng(n).normal(size=(3, n))
    flat = np.array(step.mapaccum("flat", n)(x0, p0))
    assert np.array_equal(np.array(blocked_mapaccum(step, n)(x0, p0)), flat)
    assert np.array_equal(np.array(blocked_fold(adjoint, n)(x0, ys, p0)), np.array(adjoint.fold(n)(x0, ys, p0)))
