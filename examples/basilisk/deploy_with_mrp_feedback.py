"""Basilisk's flight software holds the bus inertially while solardeploy's array deploys (40 s).

    pip install bsk      # Basilisk (checked with bsk 2.12.1), beside solardeploy
    python deploy_with_mrp_feedback.py [--config array.toml] [--rate 0.01] [--out DIR]

The chain is Basilisk's usual one: the array module's SCStatesMsg -> simpleNav -> inertial3D
(the start attitude as reference) -> attTrackingError -> mrpFeedback -> CmdTorqueBodyMsg -> the
array module, which clips the torque at control.torque_limit (the actuator) and holds it over the
next task interval. mrpFeedback's gains are the project's PD gains mapped as for an MRP law
(K = 4 pd_kp, since sigma ~ phi/4 for small angles; P = pd_kd), its integral term off (Ki = -1)
and its inertia the bus's (used by its gyroscopic term only). Prints, beside the project's own
PD (scenario 3) and fuzzy PD (scenario 4) sampled at the same rate, the peak and final attitude
error, the peak torque, the integral of |tau|^2 and the latch times, and writes
deploy_with_mrp_feedback.png (attitude error and commanded torque).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from Basilisk.architecture import messaging
from Basilisk.fswAlgorithms import attTrackingError, inertial3D, mrpFeedback
from Basilisk.simulation import simpleNav
from Basilisk.utilities import SimulationBaseClass, macros

from solardeploy.basilisk import DeployingArray
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.scenarios import SCENARIOS


def fly(array: DeployingArray, rate: float, duration: float) -> dict[str, np.ndarray]:
    """The closed loop for ``duration`` [s] at the task rate ``rate`` [s]: time, attitude error
    (rotation vector from sigma_BR, rad) and commanded torque (N m, after the actuator limit)."""
    cfg = array.config
    sim = SimulationBaseClass.SimBaseClass()
    process = sim.CreateNewProcess("spacecraft")
    process.addTask(sim.CreateNewTask("dynamics", macros.sec2nano(rate)), 100)
    process.addTask(sim.CreateNewTask("fsw", macros.sec2nano(rate)), 50)  # after the dynamics each tick
    array.ModelTag = "deploying_array"
    sim.AddModelToTask("dynamics", array, 100)
    nav = simpleNav.SimpleNav()
    nav.ModelTag = "simpleNav"
    nav.scStateInMsg.subscribeTo(array.scStateOutMsg)
    sim.AddModelToTask("dynamics", nav, 90)
    reference = inertial3D.inertial3D()
    reference.ModelTag, reference.sigma_R0N = "inertial3D", [0.0, 0.0, 0.0]
    tracking = attTrackingError.attTrackingError()
    tracking.ModelTag = "attTrackingError"
    tracking.attNavInMsg.subscribeTo(nav.attOutMsg)
    tracking.attRefInMsg.subscribeTo(reference.attRefOutMsg)
    control = mrpFeedback.mrpFeedback()
    control.ModelTag = "mrpFeedback"
    control.K, control.P, control.Ki = 4.0 * cfg.control.pd_kp[0], cfg.control.pd_kd[0], -1.0
    vehicle = messaging.VehicleConfigMsgPayload()
    vehicle.ISCPntB_B = [float(v) for row in cfg.bus.inertia for v in row]
    vehicle_msg = messaging.VehicleConfigMsg().write(vehicle)
    control.vehConfigInMsg.subscribeTo(vehicle_msg)
    control.guidInMsg.subscribeTo(tracking.attGuidOutMsg)
    array.cmdTorqueInMsg.subscribeTo(control.cmdTorqueOutMsg)
    for module in (reference, tracking, control):
        sim.AddModelToTask("fsw", module)
    guidance = tracking.attGuidOutMsg.recorder()
    sim.AddModelToTask("fsw", guidance)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(duration))
    sim.ExecuteSimulation()
    sigma = np.array(guidance.sigma_BR)
    norm = np.linalg.norm(sigma, axis=1, keepdims=True)
    error = 4.0 * np.arctan(norm) * sigma / np.where(norm > 0.0, norm, 1.0)
    history = array.history()
    return {"t": history["t"], "error": error, "torque": history["torque"]}


def metrics(t: np.ndarray, error: np.ndarray, torque: np.ndarray, latch: np.ndarray) -> dict[str, float | str]:
    angle = np.degrees(np.linalg.norm(error, axis=1))
    power = np.sum(torque ** 2, axis=1)
    return {"peak attitude error [deg]": float(angle.max()), "final attitude error [deg]": float(angle[-1]),
            "peak |tau| per axis [N m]": float(np.abs(torque).max()),
            "int |tau|^2 dt [N^2 m^2 s]": float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))),
            "latch times [s]": " ".join(f"{v:.4f}" for v in latch)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", help="TOML configuration read over the default (as solardeploy --config)")
    parser.add_argument("--rate", type=float, default=0.01,
                        help="task rate of dynamics and flight software [s]")
    parser.add_argument("--duration", type=float, default=40.0, help="s")
    parser.add_argument("--out", default=".", help="folder for deploy_with_mrp_feedback.png")
    args = parser.parse_args()
    array = DeployingArray(args.config, duration=args.duration)
    run = fly(array, args.rate, args.duration)
    table = {"Basilisk mrpFeedback": metrics(run["t"], run["error"], run["torque"], array.latch_times())}
    for name in ("friction_pd", "friction_fuzzy"):
        setup = SCENARIOS[name].setup(array.config, array.model)
        tr = simulate(array.model, setup.p, setup.x0, args.duration, setup.control, args.rate,
                      IntegratorOptions(output_step=args.rate))
        label = f"solardeploy {name} (sampled {args.rate:g} s)"
        table[label] = metrics(tr.t, tr["e"], tr["tau_c"], tr.latch_time)
    rows = list(next(iter(table.values())))
    width = max(map(len, rows)) + 2
    print(" " * width + " | ".join(f"{name:>40}" for name in table))
    for row in rows:
        cells = [table[name][row] for name in table]
        shown = (f"{c:>40.4g}" if isinstance(c, float) else f"{c:>40}" for c in cells)
        print(f"{row:<{width}}" + " | ".join(shown))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for i, axis in enumerate("xyz"):
        top.plot(run["t"], np.degrees(run["error"][:, i]), label=f"attitude error {axis}")
        bottom.plot(run["t"], run["torque"][:, i], label=f"commanded torque {axis}")
    top.set_ylabel("deg")
    bottom.set_ylabel("N m")
    bottom.set_xlabel("t [s]")
    top.set_title(f"Basilisk mrpFeedback around the deploying array ({args.rate:g} s task rate)")
    top.legend(fontsize=8)
    bottom.legend(fontsize=8)
    out = Path(args.out) / "deploy_with_mrp_feedback.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    return 0 if math.isfinite(table["Basilisk mrpFeedback"]["final attitude error [deg]"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
