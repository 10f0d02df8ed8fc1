"""Would a linearly implicit integrator shorten scenario (4)? Steps by phase, measured.

Integrates the 40 s friction + fuzzy-PD deployment of the default configuration phase by phase
(0-11 s deployment, 11-14 s latching, 14-40 s latched) with a 4th-order L-stable-type Rosenbrock
method (Kaps-Rentrop form with Shampine's coefficients, embedded 3rd order, 3 right-hand sides and
one exact Jacobian per step, the Jacobian by CasADi AD of the generated forward_dynamics), each
phase started from the DOPRI5 run's state, at the runtime's default tolerances, and prints its
step and evaluation counts next to DOPRI5's:

    python -m solardeploy.benchmarks.stiff_integrator_probe [--rtol 1e-8] [--atol 1e-10]

A probe, not a runtime integrator: Python loop, dense LU, no quadratures.
"""

from __future__ import annotations

import argparse

import casadi as ca
import numpy as np
import scipy.linalg

from solardeploy.modeling.config import load_config
from solardeploy.runtime.integrate import simulate
from solardeploy.runtime.model_store import find_model
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, run_scenario, scenario_parameters

# Kaps-Rentrop form, Shampine's parameters (gamma = 1/2); stage 4 reuses stage 3's derivative
GAMMA = 0.5
A21, A31, A32 = 2.0, 48.0 / 25.0, 6.0 / 25.0
C21, C31, C32, C41, C42, C43 = -8.0, 372.0 / 25.0, 12.0 / 5.0, -112.0 / 125.0, -54.0 / 125.0, -2.0 / 5.0
B = (19.0 / 9.0, 1.0 / 2.0, 25.0 / 108.0, 125.0 / 108.0)
E = (17.0 / 54.0, 7.0 / 36.0, 0.0, 125.0 / 108.0)
PHASES = ((0.0, 11.0), (11.0, 14.0), (14.0, 40.0))


def rosenbrock(rhs, jac, t0: float, t1: float, y: np.ndarray, rtol: float, atol: float) -> dict:
    t, h, steps, rejected, n_f = t0, 1e-4, 0, 0, 1
    f0 = rhs(y)
    while t < t1 - 1e-12:
        h = min(h, t1 - t)
        jm = jac(y)
        while True:
            lu = scipy.linalg.lu_factor(np.eye(y.size) / (GAMMA * h) - jm)
            g1 = scipy.linalg.lu_solve(lu, f0)
            f1 = rhs(y + A21 * g1)
            g2 = scipy.linalg.lu_solve(lu, f1 + C21 * g1 / h)
            f2 = rhs(y + A31 * g1 + A32 * g2)
            g3 = scipy.linalg.lu_solve(lu, f2 + (C31 * g1 + C32 * g2) / h)
            g4 = scipy.linalg.lu_solve(lu, f2 + (C41 * g1 + C42 * g2 + C43 * g3) / h)
            n_f += 2
            y1 = y + B[0] * g1 + B[1] * g2 + B[2] * g3 + B[3] * g4
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y1))
            err = float(np.sqrt(np.mean(((E[0] * g1 + E[1] * g2 + E[3] * g4) / scale) ** 2)))
            if err <= 1.0:
                break
            rejected += 1
            h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
        t, y, steps = t + h, y1, steps + 1
        f0, n_f = rhs(y), n_f + 1
        h *= min(4.0, max(0.2, 0.9 * max(err, 1e-10) ** -0.25))
    return {"y": y, "steps": steps, "rejected": rejected, "rhs": n_f, "jacobians": steps + rejected}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtol", type=float, default=1e-8)
    parser.add_argument("--atol", type=float, default=1e-10)
    args = parser.parse_args()
    cfg = load_config()
    sc = SCENARIOS["friction_fuzzy"]
    model = find_model(cfg)
    p = scenario_parameters(cfg, model, sc)
    fd, ctrl, att = (model.function(n) for n in ("forward_dynamics", "controller", "attitude_error"))
    x = ca.SX.sym("x", model.n_x)
    quat_ref = ca.DM([1.0, 0.0, 0.0, 0.0])
    tau = ctrl(att(x[model.state_slice("quat")], quat_ref), x[model.state_slice("omega")], p)
    x_dot = fd(x, tau, p)[0]
    rhs_fn, jac_fn = ca.Function("f", [x], [x_dot]), ca.Function("j", [x], [ca.jacobian(x_dot, x)])
    ref = run_scenario(cfg, sc)
    theta = model.state_slice("theta")
    # DOPRI5 by phase: the runs to each phase's end differ from the whole run's prefix by one step
    x0 = initial_state(cfg, model)
    upto = {0.0: (0, 0)} | {b: (r.steps, r.evaluations) for b in (11.0, 14.0, 40.0)
                             for r in [simulate(model, p, x0, b, control="fuzzy")]}
    for a, b in PHASES:
        print(f"DOPRI5     {a:4.0f}-{b:4.0f} s: {upto[b][0] - upto[a][0]} steps, "
              f"{upto[b][1] - upto[a][1]} right-hand sides")
    for a, b in PHASES:
        i, k = np.searchsorted(ref.t, a), np.searchsorted(ref.t, b)
        out = rosenbrock(lambda y: np.array(rhs_fn(y)).ravel(), lambda y: np.array(jac_fn(y)),
                         float(ref.t[i]), b, ref.x[i].copy(), args.rtol, args.atol)
        print(f"Rosenbrock {a:4.0f}-{b:4.0f} s: {out['steps']} steps ({out['rejected']} rejected), "
              f"{out['rhs']} right-hand sides, {out['jacobians']} Jacobians; hinge angles differ from "
              f"DOPRI5 by {np.max(np.abs(out['y'][theta] - ref.x[k][theta])):.2e} rad")


if __name__ == "__main__":
    main()
