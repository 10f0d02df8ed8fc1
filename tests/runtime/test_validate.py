"""The validation comparisons: generated functions vs Pinocchio, frictionless deployment vs MuJoCo."""

from __future__ import annotations

from pathlib import Path

import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.pipeline import ensure_model

#: one flexible joint per panel with a rigid root fitting of 5 % of the span and 0.5 kg (issue 50)
FITTED = ("panel.flex.joints=1", "panel.flex.root_length=0.07", "panel.flex.root_mass=0.5")


@pytest.mark.parametrize(("panels", "law", "flex"), [
    (1, "stribeck", 0), (3, "stribeck", 0), (3, "lugre", 0),
    pytest.param(3, "stribeck", 1, marks=pytest.mark.slow),
    pytest.param(3, "stribeck", FITTED, marks=pytest.mark.slow)])
def test_generated_functions_match_pinocchio(panels, law, flex):
    """Also LuGre, whose state carries the bristle block after the speeds, and flexible panels (one
    flexible joint per panel: the tree of hinges and panel pieces as `solardeploy validate` builds it;
    also with a rigid root fitting, its CoM off the root piece's middle)."""
    pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
    from solardeploy.validation.validate import pinocchio_comparison

    sets = list(flex) if isinstance(flex, tuple) else [f"panel.flex.joints={flex}"]
    cfg = load_config_for(panels=panels, friction_law=law, sets=sets)
    ensure_model(cfg)
    rows = pinocchio_comparison(cfg, samples=20, seed=panels)
    assert len(rows) == 3
    for row in rows:
        assert row["max_relative_difference"] < 1e-9, row


# the two whole-deployment comparisons take 40 s and 57 s: slow here; .ci/run's `solardeploy validate`
# runs both on every CI run (and fails on a comparison that fails or is skipped)
@pytest.mark.slow
def test_frictionless_deployment_matches_mujoco(tmp_path):
    """Both integrate the same 40 s deployment; MuJoCo's RK4 at 1e-4 s holds the latch torque over
    each step, so after contact the difference is O(1e-4 s) impact timing: under 1e-3 rad."""
    pytest.importorskip("mujoco", reason="mujoco is not installed")
    from solardeploy.validation.validate import mujoco_comparison

    rows = mujoco_comparison(load_config_for(), tmp_path)
    for row in rows:
        assert row["pass"], row
    assert (tmp_path / "validate_mujoco.png").exists()
    by_name = {r["comparison"].split(" [")[0]: r for r in rows}
    assert by_name["MuJoCo: hinge angles, 0-40 s"]["max_difference"] < 1e-3


@pytest.mark.slow
def test_the_ground_rig_deploys_as_mujoco_does():
    """The shipped rig (gravity, pads 6 mm off each CoM, the air film's friction, air at sea level;
    the air's added mass left out of both, MuJoCo has none) 8 s through the latch window, MuJoCo's
    RK4 at 1e-4 s with the supports' friction and the drag at every stage: hinge angles within
    1e-3 rad (measured 1.6e-4), before the first contact within 1e-5 rad (5.5e-7). About 20 s."""
    pytest.importorskip("mujoco", reason="mujoco is not installed")
    import solardeploy
    from solardeploy.modeling.config import load_config
    from solardeploy.validation.validate import mujoco_comparison

    cfg = load_config(Path(solardeploy.__file__).parent / "examples" / "arrays" / "ground_rig.toml")
    rows = mujoco_comparison(cfg, None, duration=8.0)
    assert len(rows) == 2 and all("added mass left out" in r["comparison"] for r in rows)
    for row in rows:
        assert row["pass"], row


@pytest.mark.slow
def test_a_flexible_deployment_matches_mujoco():
    """One flexible joint per panel in MuJoCo (bend and twist hinges in one body, joint springs and
    dampers), 15 s through the latch window, MuJoCo's RK4 at 2.5e-5 s (the light root pieces' stop
    contacts): hinge angles within 5e-3 rad (measured 1.7e-3), before the first contact within
    1e-5 rad (8e-7), the bus attitude within 1e-3 rad (8.8e-5). 55 s."""
    pytest.importorskip("mujoco", reason="mujoco is not installed")
    from solardeploy.validation.validate import mujoco_comparison

    cfg = load_config_for(sets=["panel.flex.joints=1"])
    ensure_model(cfg)
    rows = mujoco_comparison(cfg, None, duration=15.0)
    assert len(rows) == 4
    for row in rows:
        assert row["pass"], row


@pytest.mark.parametrize(("law", "flex"), [("stribeck", 0), ("lugre", 0),
                                           pytest.param("stribeck", 1, marks=pytest.mark.slow),
                                           pytest.param("stribeck", FITTED, marks=pytest.mark.slow)])
def test_forward_dynamics_with_friction_matches_brute_force_newton_euler(law, flex):
    """Accelerations, hinge wrenches and friction torques of the generated friction loop equal the
    numpy Newton-Euler reference's (fixed point iterated to round-off) at stick and slip states; with
    a flexible joint per panel too (its springs and dampers in the reference's tree)."""
    from solardeploy.validation.validate import brute_force_state_comparison

    sets = list(flex) if isinstance(flex, tuple) else [f"panel.flex.joints={flex}"]
    cfg = load_config_for(friction_law=law, sets=sets)
    ensure_model(cfg)
    rows = brute_force_state_comparison(cfg, samples=20, seed=7)
    assert len(rows) == 3
    for row in rows:
        assert row["max_relative_difference"] < 1e-9, row


@pytest.mark.slow
def test_friction_deployment_matches_brute_force_reference(tmp_path):
    """15 s of deployment with stick-slip friction, through the first latch impacts: solardeploy's
    DOPRI5 over the generated C against scipy DOP853 over the brute-force Newton-Euler, both at
    rtol 1e-10 (measured 8.5e-10 rad; 1.3e-9 with both at 1e-11); the hinge angles agree to 1e-6 rad."""
    from solardeploy.validation.validate import brute_force_comparison

    (row,) = brute_force_comparison(load_config_for(), tmp_path, duration=15.0, rtol=1e-10)
    assert row["max_difference"] < 1e-6, row
    assert row["friction_iterations_max"] >= 2  # the loop was iterated, not lagged
    assert (tmp_path / "validate_friction.png").exists()


@pytest.mark.slow
def test_lugre_friction_deployment_matches_brute_force_reference(tmp_path):
    """The same for LuGre (about 80 s): the reference rejects the trial stages where its plain
    fixed point diverges (measured 1.3e-10 rad over 15 s at rtol 1e-11)."""
    from solardeploy.validation.validate import brute_force_comparison

    (row,) = brute_force_comparison(load_config_for(friction_law="lugre"), tmp_path, duration=15.0,
                                    rtol=1e-10)
    assert row["max_difference"] < 1e-6, row


def test_mujoco_gives_the_rigs_hinge_accelerations(generated_model):
    """MuJoCo (its own gravity, pads as bodies, supports by gravity compensation, the supports'
    friction and the air's drag applied at its points through its Jacobians) against the generated
    forward_dynamics on the rig, at random states of a frictionless run: equal to 1e-10."""
    pytest.importorskip("mujoco", reason="mujoco is not installed")
    import numpy as np

    from solardeploy.runtime.scenarios import SCENARIOS
    from solardeploy.validation.mujoco_tree import mujoco_hinge_accelerations

    n_h = 4
    offsets = [[0.03 * k, 0.05 - 0.04 * k, 0.01] for k in range(n_h)]
    config = load_config_for(None, sets=[
        "bus.fixed=true", "rig.gravity=[0.4, -0.3, -9.80665]", "air.density=1.225",
        "air.added_mass_coefficient=0.0", f"rig.support.offset={offsets}",
        f"rig.support.mass={[1.0 + k for k in range(n_h)]}", "rig.support.friction=0.01",
        "rig.support.viscous=0.5"])
    model = generated_model(config)
    p = SCENARIOS["free"].setup(config, model).p
    rng = np.random.default_rng(3)
    for _ in range(4):
        theta, theta_dot = rng.uniform(0.2, 1.4, n_h), rng.normal(0, 0.3, n_h)
        x_dot = np.asarray(model.function("forward_dynamics")(np.concatenate([theta, theta_dot]), np.zeros(3),
                                                               p)[0]).ravel()
        ours = x_dot[model.state_slice("theta_dot")]
        theirs = mujoco_hinge_accelerations(config, theta, theta_dot, np.zeros(n_h, dtype=bool))
        assert np.max(np.abs(ours - theirs)) <= 1e-10 * np.max(np.abs(ours)), (ours, theirs)
