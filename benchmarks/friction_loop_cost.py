"""What the friction loop costs in forward_dynamics: the default model's forward dynamics timed in
one C harness (the bench's SPEED_FLAGS: -O3 -march=native -ffp-contract=fast) with the loop as
generated, with one friction evaluation and no loop, and with the friction switched off
(everything else the same), next to the bare
articulated-body recursion (rigid_dynamics) and Pinocchio's aba:

    python -m solardeploy.benchmarks.friction_loop_cost [--calls 1000000]

The two reduced variants are not models anyone should integrate (the first lags the friction,
the second has none): they bound what any friction loop can save.
"""

from __future__ import annotations

import argparse
import json

import casadi as ca
import numpy as np

from solardeploy.benchmarks.bench import SPEED_FLAGS
from solardeploy.benchmarks.c_timing import TimedCall, time_functions
from solardeploy.benchmarks.pinocchio_harness import time_pinocchio_aba
from solardeploy.codegen import functions
from solardeploy.codegen import recursive_dynamics as rd
from solardeploy.codegen.functions import build_functions, build_rigid_dynamics
from solardeploy.modeling.config import load_config
from solardeploy.modeling.model import derive_cached


def _one_evaluation(chain, rigid, law, scale):
    """T = law(W0) and its motion: one friction evaluation, no loop."""
    tf = law.torque(rigid.wrench)
    response = chain.solve(tf, None, with_velocity_terms=False)
    return rd.FrictionLoopSolution(rigid.u_dot + response.u_dot, rigid.wrench + response.wrench, tf, ca.SX(0))


def _no_friction(chain, rigid, law, scale):
    return rd.FrictionLoopSolution(rigid.u_dot, rigid.wrench, ca.SX.zeros(chain.n_h), ca.SX(0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=1_000_000)
    args = parser.parse_args()
    cfg = load_config()
    model = derive_cached(cfg.model_spec, with_kane=False)
    p = model.params.values(cfg)
    n = model.n_hinges
    layout = model.spec.layout
    rng = np.random.default_rng(0)
    x = np.zeros(layout.n_x)
    x[layout.block("quat").start] = 1.0
    x[layout.slice("theta")] = rng.uniform(0.3, 1.2, n)
    x[layout.n_q:] = rng.normal(scale=0.05, size=layout.n_x - layout.n_q)
    tau_c = np.array([0.1, -0.2, 0.05])
    nudge = layout.block("theta").start
    calls = {}
    chosen = functions.friction_loop_of
    for name, loop in (("loop", None), ("one_evaluation", _one_evaluation), ("no_friction", _no_friction)):
        if loop is not None:
            functions.friction_loop_of = lambda model, loop=loop: loop
        try:
            fd = build_functions(model)["forward_dynamics"]
        finally:
            functions.friction_loop_of = chosen
        inputs = fd.sx_in()
        calls[name] = TimedCall(ca.Function(name, inputs, fd.call(inputs)), [x, tau_c, p], nudge)
    tau_hinge = rng.normal(size=n)
    calls["rigid_dynamics"] = TimedCall(build_rigid_dynamics(model), [x, tau_hinge, tau_c, p], nudge)
    ns = time_functions(calls, args.calls, SPEED_FLAGS)
    theta = x[layout.slice("theta")] - np.array(cfg.hinges.deployed_angle)
    q = np.concatenate([np.zeros(3), [0, 0, 0, 1], theta])  # Pinocchio: free flyer (x, y, z, w), joints
    v = x[layout.n_q:layout.n_q + layout.n_u]
    tau = np.concatenate([np.zeros(3), tau_c, tau_hinge])  # as the bench's c_speed section
    aba = time_pinocchio_aba(cfg, q, v, tau, args.calls, SPEED_FLAGS)
    out = {name: {"ns": ns[name], "sx_instructions": call.function.n_instructions(),
                  "ratio_to_aba": ns[name] / aba} for name, call in calls.items()}
    out["pinocchio_aba_ns"] = aba
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
