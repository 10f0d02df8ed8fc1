"""The torque friction law (load-independent levels per hinge, as hinge tests specify friction) and
the friction-law registry: a law is one registry entry."""

from __future__ import annotations

import numpy as np

from solardeploy.codegen.functions import build_functions
from solardeploy.modeling import loads
from solardeploy.modeling.config import config_from_dict
from solardeploy.modeling.friction_laws import FRICTION_LAWS, FrictionLaw
from solardeploy.modeling.model import derive
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.schema import default_data, value_at
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario
from solardeploy.tests.numeric import random_x
from solardeploy.validation.validate import brute_force_state_comparison


def _torque_array() -> dict:
    data = default_data()
    data["friction"]["law"] = "torque"
    data["friction"]["static_torque"] = [0.05, 0.03, 0.03, 0.02]
    data["friction"]["dynamic_torque"] = [0.03, 0.02, 0.02, 0.015]
    data["friction"]["viscous"] = [0.3, 0.0, 0.0, 0.0]  # a damper on the root hinge
    return data


def _random_states(model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    deployed = np.array([1.5707963267948966, 3.141592653589793, 3.141592653589793, 3.141592653589793])
    for _ in range(n):
        x = random_x(model.block_ranges, rng, deployed, angles=(-2.5, 0.008), position=0.0, velocity=1.0,
                     rate=1.0, hinge_rates=1.0, bristles=0.0)
        yield x, rng.normal(size=3)


def test_torque_law_matches_newton_euler_and_emits_no_friction_loop():
    """forward_dynamics with per-hinge levels and a damper against the Newton-Euler reference to
    1e-10 at random stick and slip states; its loop residual is exactly 0 and the function is
    smaller than the Stribeck model's, whose loop it does not emit."""
    cfg = config_from_dict(_torque_array())
    model = ensure_model(cfg)
    for row in brute_force_state_comparison(cfg, samples=20, seed=5):
        assert row["max_relative_difference"] < 1e-10, row
    fd = model.function("forward_dynamics")
    p = parameter_vector(cfg, model)
    for x, tau in _random_states(model, 5, 1):
        assert float(fd(x, tau, p)[3]) == 0.0
    stribeck = ensure_model(config_from_dict(default_data())).function("forward_dynamics")
    assert fd.n_instructions() < 0.85 * stribeck.n_instructions()


def test_torque_law_deploys_and_books_its_work():
    cfg = config_from_dict(_torque_array())
    result = evaluate_scenario(cfg, SCENARIOS["friction_fuzzy"])
    tr = result.trajectory
    assert np.all(np.isfinite(tr.latch_time)) and result.summary["all_latched_and_stay_latched"]
    work = tr.quadratures[-1, result.model.quadrature_names.index("friction_work")]
    assert work < -1e-3  # friction takes energy out
    # the quasi-static (ECSS) ratio: the drive at the travel's end against 3 x the static level
    static = np.array([0.05, 0.03, 0.03, 0.02])
    expected = 0.30 * 0.010 / (3.0 * static)
    assert np.allclose(result.summary["static_motorization_ratio"], expected, rtol=1e-12, atol=0)


def test_a_law_added_through_the_registry_alone_runs_forward_dynamics(monkeypatch):
    """A throwaway law (a pure damper, no loop) registered in the test only: derived, translated and
    evaluated, it gives the accelerations of the Stribeck model with its Coulomb part switched off."""
    def damper(k, theta_dot, wrench, axis, z, params):
        return -params[f"friction.viscous[{k}]"] * theta_dot, None

    monkeypatch.setattr(loads, "damper_only_torque", damper, raising=False)
    monkeypatch.setitem(FRICTION_LAWS, "damper_only", FrictionLaw(
        "damper_only", "viscous damping alone", False, (), ("friction.viscous",), "damper_only_torque",
        lambda k, value: 0.0, friction_loop="none"))
    model = derive(ModelSpec.of(law="damper_only"), with_kane=False)
    fd = build_functions(model)["forward_dynamics"]
    data = default_data()
    data["friction"]["viscous"] = [0.4, 0.2, 0.1, 0.05]
    data["friction"]["mu_static"] = data["friction"]["mu_dynamic"] = 0.0
    p = np.array([value_at(data, n) for n in model.params.names])
    reference = ensure_model(config_from_dict(data))
    p_ref = parameter_vector(config_from_dict(data), reference)
    fd_ref = reference.function("forward_dynamics")
    for x, tau in _random_states(reference, 5, 2):
        a, b = (np.asarray(f(x, tau, q)[0]).ravel() for f, q in ((fd, p), (fd_ref, p_ref)))
        assert np.max(np.abs(a - b)) <= 1e-12 * (1 + np.max(np.abs(b)))
