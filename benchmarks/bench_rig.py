"""``bench --section rig``: what the ground rig costs in ``forward_dynamics`` (issue 49's target: at
most 1.3x the flight model's cost). The clamped model of examples/arrays/ground_rig.toml, its rig
terms (gravity, supports with pads and friction) on, against the flight model of the same array (the
free-floating bus, no rig), each function in its own harness (both are named forward_dynamics),
alternated and the best kept, at the same flags as the C speed section."""

from __future__ import annotations

import numpy as np

#: the ratio issue 49 asks for at most
TARGET_RATIO = 1.3


def bench_rig(results: dict, calls: int, flags) -> None:
    import tempfile
    from pathlib import Path

    from solardeploy.benchmarks.c_timing import TimedCall, time_functions
    from solardeploy.codegen.functions import build_functions
    from solardeploy.modeling.config import flight_configuration, load_config
    from solardeploy.modeling.model import derive_cached
    from solardeploy.runtime.examples import shipped_examples

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ground_rig.toml"
        path.write_bytes(shipped_examples()["arrays/ground_rig.toml"])
        rig = load_config(path)
    flight = flight_configuration(rig)
    timed_calls = {}
    for name, cfg in (("rig", rig), ("flight", flight)):
        model = derive_cached(cfg.model_spec, with_kane=False)
        fd = build_functions(model)["forward_dynamics"]
        layout = model.spec.layout
        rng = np.random.default_rng(1)
        x = np.zeros(layout.n_x)
        theta = layout.block("theta")
        x[theta.start:theta.stop] = rng.uniform(0.3, 1.3, model.n_hinges)
        rates = layout.block("theta_dot")
        x[rates.start:rates.stop] = rng.normal(0, 0.2, model.n_hinges)
        quat = layout.block("quat")
        if quat.stop > quat.start:  # a free bus: identity attitude
            x[quat.start] = 1.0
        timed_calls[name] = TimedCall(fd, [x, np.zeros(3), model.params.values(cfg)], theta.start)
    best: dict[str, float] = {}
    for _ in range(2):
        for name, call in timed_calls.items():
            ns = time_functions({"forward_dynamics": call}, calls, flags)["forward_dynamics"]
            best[name] = min(best.get(name, float("inf")), ns)
    results["rig"] = {"c_forward_dynamics_rig_ns": best["rig"], "c_forward_dynamics_flight_ns": best["flight"],
                      "ratio_rig_over_flight": best["rig"] / best["flight"], "target_ratio": TARGET_RATIO}
