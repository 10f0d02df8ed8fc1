"""solardeploy.basilisk: the deploying array as a Basilisk module, against solardeploy simulate and
Basilisk's own kinematics and flight software."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("Basilisk", reason="Basilisk (the bsk wheel: basilisk and test extras) is not installed")
from Basilisk.architecture import messaging
from Basilisk.fswAlgorithms import attTrackingError, inertial3D, mrpPD
from Basilisk.simulation import simpleNav
from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, macros

from solardeploy.basilisk import DeployingArray, mrp_to_quaternion
from solardeploy.modeling.config import load_config
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

DEPLOYED_BY = 20.0  #: s: every hinge has latched (11.07-11.40 s)


def _run(array: DeployingArray, rate: float, stop: float, fsw=None):
    """The array at ``rate`` [s] in a dynamics task (priority 100); ``fsw(sim, array)`` adds flight
    software to a task "fsw" at the same rate (priority 50: after the dynamics in each tick)."""
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("process")
    proc.addTask(sim.CreateNewTask("dynamics", macros.sec2nano(rate)), 100)
    array.ModelTag = "array"
    sim.AddModelToTask("dynamics", array, 100)
    keep = fsw(sim, array) if fsw else None
    if fsw:
        proc.addTask(sim.CreateNewTask("fsw", macros.sec2nano(rate)), 50)
        for module in keep["fsw"]:
            sim.AddModelToTask("fsw", module)
    recorder = array.scStateOutMsg.recorder()
    sim.AddModelToTask("dynamics", recorder, 1)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(stop))
    sim.ExecuteSimulation()
    return recorder, keep


@pytest.fixture(scope="module")
def reference():
    """solardeploy simulate --scenario friction, sampled every 0.1 s (its default tolerance)."""
    return run_scenario(load_config(), SCENARIOS["friction"], IntegratorOptions(output_step=0.1))


@pytest.mark.parametrize("rate", [0.1, 0.01])
def test_with_no_torque_the_basilisk_run_is_simulate_whatever_the_task_rate(reference, rate):
    """Zero commanded torque (cmdTorqueInMsg unlinked): the module's hinge angles and latch times
    equal solardeploy simulate --scenario friction (latch times to 1e-9 s, angles and the attitude
    to 1e-9 rad) at 10 Hz and 100 Hz: the core's advance ends on each update from its dense output."""
    array = DeployingArray(duration=DEPLOYED_BY)
    recorder, _ = _run(array, rate, DEPLOYED_BY)
    history = array.history()
    rows = np.round(history["t"] / 0.1).astype(int)  # the 0.1 s grid's rows
    on_grid = np.abs(history["t"] - rows * 0.1) < 1e-9
    assert np.max(np.abs(array.latch_times() - reference.latch_time)) < 1e-9
    assert np.max(np.abs(history["theta"][on_grid] - reference["theta"][rows[on_grid]])) < 1e-9
    quat = reference.x[rows[on_grid], 3:7]
    sigma = np.array([RigidBodyKinematics.EP2MRP(q) for q in quat])
    assert np.max(np.abs(np.array(recorder.sigma_BN)[on_grid] - sigma)) < 1e-9
    assert np.all(history["latch_engaged"][-1] == 1.0)


@pytest.mark.slow
def test_with_no_torque_a_1_khz_task_gives_simulate_too(reference):
    array = DeployingArray(duration=DEPLOYED_BY)
    _run(array, 0.001, DEPLOYED_BY)
    assert np.max(np.abs(array.latch_times() - reference.latch_time)) < 1e-9
    row = int(np.searchsorted(reference.t, DEPLOYED_BY - 1e-9))
    assert abs(array.history()["t"][-1] - reference.t[row]) < 1e-12
    assert np.max(np.abs(array.history()["theta"][-1] - reference["theta"][row])) < 1e-9


def test_the_state_message_is_basilisks_conversion_of_the_projects_state_across_a_shadow_switch():
    """A tumbling start (sigma_BN = (0.3, -0.2, 0.5), omega_BN_B = (0.4, -0.3, 0.6) rad/s) passes
    |sigma| = 1 within 6 s: the message's sigma_BN is Basilisk's EP2MRP of the quaternion that
    simulate integrates from the same start, its omega_BN_B simulate's omega, v_BN_N simulate's v
    turned into N by Basilisk's EP2C, to 1e-9; MRPSwitchCount counts the switches."""
    sigma0, omega0 = [0.3, -0.2, 0.5], [0.4, -0.3, 0.6]
    array = DeployingArray(duration=6.0, initial_sigma_BN=sigma0, initial_omega_BN_B=omega0)
    recorder, _ = _run(array, 0.05, 6.0)
    x0 = array.setup.x0.copy()
    x0[3:7], x0[14:17] = mrp_to_quaternion(sigma0), omega0
    tr = simulate(array.model, array.setup.p, x0, 6.0, options=IntegratorOptions(output_step=0.05))
    assert len(recorder.times()) == len(tr.t)
    quat = tr.x[:, 3:7]
    sigma = np.array([RigidBodyKinematics.EP2MRP(q) for q in quat])
    assert np.max(np.abs(np.array(recorder.sigma_BN) - sigma)) < 1e-9
    assert np.max(np.abs(np.array(recorder.omega_BN_B) - tr.x[:, 14:17])) < 1e-9
    v_n = np.array([np.array(RigidBodyKinematics.EP2C(q)).T @ v
                    for q, v in zip(quat, tr.x[:, 11:14], strict=True)])
    assert np.max(np.abs(np.array(recorder.v_BN_N) - v_n)) < 1e-9
    assert np.max(np.linalg.norm(np.array(recorder.sigma_BN), axis=1)) <= 1.0 + 1e-12
    switches = int(np.sum(np.diff(np.sign(quat[:, 0])) != 0))
    assert switches >= 1 and recorder.MRPSwitchCount[-1] == switches


def _mrp_pd(kp: float, kd: float):
    def build(sim, array):
        nav = simpleNav.SimpleNav()
        nav.ModelTag = "nav"
        nav.scStateInMsg.subscribeTo(array.scStateOutMsg)
        ref = inertial3D.inertial3D()
        ref.ModelTag, ref.sigma_R0N = "inertial3D", [0.0, 0.0, 0.0]
        err = attTrackingError.attTrackingError()
        err.ModelTag = "attTrackingError"
        err.attNavInMsg.subscribeTo(nav.attOutMsg)
        err.attRefInMsg.subscribeTo(ref.attRefOutMsg)
        pd = mrpPD.mrpPD()
        pd.ModelTag, pd.K, pd.P = "mrpPD", 4.0 * kp, kd
        vehicle = messaging.VehicleConfigMsgPayload()
        vehicle.ISCPntB_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]  # mrpPD uses it for no term here
        config_msg = messaging.VehicleConfigMsg().write(vehicle)
        pd.guidInMsg.subscribeTo(err.attGuidOutMsg)
        pd.vehConfigInMsg.subscribeTo(config_msg)
        array.cmdTorqueInMsg.subscribeTo(pd.cmdTorqueOutMsg)
        sim.AddModelToTask("dynamics", nav, 90)
        return {"fsw": [ref, err, pd], "keep": [config_msg]}
    return build


@pytest.mark.slow
def test_basilisk_mrp_pd_flies_the_deployment_as_the_projects_pd_sampled_at_100_hz():
    """Basilisk's mrpPD (L = -K sigma - P omega) with K = 4 kp, P = kd at 100 Hz, the module clipping
    at control.torque_limit, against simulate --scenario friction_pd with control.sample_time = 0.01
    (the same ordering: the law at the state of t_k, held to t_(k+1)). The laws differ by
    kp (4 tan(phi/4) - phi) = kp phi^3/48 + O(phi^5) in the torque, 1.3e-6 of kp phi at this run's
    largest phi (7.8e-3 rad, 0.44 deg), so the rotation vectors (4 atan|sigma| sigma/|sigma|) agree
    to 1e-6 rad (measured 4.8e-7) and the final attitude to 1e-4 deg (measured 9e-7 deg)."""
    cfg = load_config()
    kp, kd = cfg.control.pd_kp[0], cfg.control.pd_kd[0]
    assert list(cfg.control.pd_kp) == [kp] * 3 and list(cfg.control.pd_kd) == [kd] * 3
    array = DeployingArray(duration=40.0)
    recorder, _ = _run(array, 0.01, 40.0, _mrp_pd(kp, kd))
    sc = SCENARIOS["friction_pd"]
    setup = sc.setup(cfg, array.model)
    tr = simulate(array.model, setup.p, setup.x0, 40.0, "pd", 0.01, IntegratorOptions(output_step=0.01))
    sigma = np.array(recorder.sigma_BN)
    norm = np.linalg.norm(sigma, axis=1, keepdims=True)
    rotation = np.where(norm > 0, 4.0 * np.arctan(norm) * sigma / np.where(norm > 0, norm, 1.0), 0.0)
    e = tr["e"]
    assert rotation.shape == e.shape
    assert np.max(np.abs(rotation - e)) < 1e-6
    assert abs(math.degrees(np.linalg.norm(rotation[-1]) - np.linalg.norm(e[-1]))) < 1e-4
    assert np.max(np.abs(e)) > 1e-4  # the deployment did turn the bus


def test_a_bad_configuration_is_refused_at_construction_with_the_projects_messages(tmp_path):
    with pytest.raises(ValueError, match="--friction"):
        DeployingArray(friction="glue")
    with pytest.raises(ValueError, match=r"bus\.fixed = true"):
        DeployingArray(sets=["bus.fixed=true"])
    with pytest.raises(ValueError, match="friction_fuzzy"):
        DeployingArray(scenario="friction_fuzzy")
    (tmp_path / "bad.toml").write_text("[springs]\nk_drive = -1.0\n")
    with pytest.raises(ValueError, match="k_drive"):
        DeployingArray(tmp_path / "bad.toml")


@pytest.mark.slow
def test_the_mrp_feedback_example_holds_the_bus_as_the_projects_pd_does(tmp_path):
    """examples/basilisk/deploy_with_mrp_feedback.py (source checkout): mrpFeedback with K = 4
    pd_kp, P = pd_kd, no integral term, flies the 40 s deployment like the project's PD sampled at
    the same 100 Hz: peak attitude error within 1 % (its gyroscopic term is the only difference),
    and every hinge latched."""
    import runpy
    from pathlib import Path

    import solardeploy

    script = Path(solardeploy.__file__).parent / "examples" / "basilisk" / "deploy_with_mrp_feedback.py"
    if not script.is_file():
        pytest.skip("examples/ is in the source checkout only")
    example = runpy.run_path(str(script))
    array = DeployingArray(duration=40.0)
    run = example["fly"](array, 0.01, 40.0)
    cfg = array.config
    setup = SCENARIOS["friction_pd"].setup(cfg, array.model)
    tr = simulate(array.model, setup.p, setup.x0, 40.0, "pd", 0.01, IntegratorOptions(output_step=0.01))
    peak = np.max(np.linalg.norm(run["error"], axis=1))
    assert abs(peak / np.max(np.linalg.norm(tr["e"], axis=1)) - 1.0) < 1e-2
    assert np.all(np.isfinite(array.latch_times()))


@pytest.mark.parametrize("friction, sets", [("lugre", ()), pytest.param(None, ("wings.count=2",),
                                                                         marks=pytest.mark.slow)],
                         ids=["lugre", "two_wings"])
def test_another_friction_law_or_two_wings_fly_as_simulate(friction, sets):
    """The LuGre law (bristle states) and two wings (eight hinges, one message each): 3 s at 20 Hz
    give simulate's hinge angles and attitude to 1e-9."""
    array = DeployingArray(friction=friction, sets=list(sets), duration=3.0)
    recorder, _ = _run(array, 0.05, 3.0)
    tr = simulate(array.model, array.setup.p, array.setup.x0, 3.0, options=IntegratorOptions(output_step=0.05))
    theta = tr["theta"]
    assert array.history()["theta"].shape == theta.shape == (61, array.model.n_hinges)
    assert np.max(np.abs(array.history()["theta"] - theta)) < 1e-9
    quat = tr.x[:, slice(*array.model.block_ranges["quat"])]
    sigma = np.array([RigidBodyKinematics.EP2MRP(q) for q in quat])
    assert np.max(np.abs(np.array(recorder.sigma_BN) - sigma)) < 1e-9
    assert len(array.hingeOutMsgs) == array.model.n_hinges
    assert array.hingeOutMsgs[-1].read().theta == theta[-1, -1]
