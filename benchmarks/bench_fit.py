"""``bench --section fit``: ``solardeploy fit`` on the shipped ground-test example (the rig; 3 parameters,
40 s of 4 hinge angles at 100 Hz), warm (the clamped-bus model generated and compiled before the
clock starts), with the model runs counted. Target (issue 49): at most 30 s on 2 cores."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

#: the example's fitted entries (examples/ground/make_measured_deployment.py's TRUE_VALUES)
FIT_PARAMS = ("friction.mu_static", "springs.k_drive[1]", "rig.support.friction[2]")
TARGET_S = 30.0


def bench_fit(results: dict) -> None:
    from solardeploy.modeling.config import load_config
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.examples import shipped_examples
    from solardeploy.runtime.studies.fit import FitRequest, fit_into_folder

    with tempfile.TemporaryDirectory() as tmp:
        for rel, data in shipped_examples().items():
            (Path(tmp) / rel).parent.mkdir(parents=True, exist_ok=True)
            (Path(tmp) / rel).write_bytes(data)
        config = load_config(Path(tmp) / "arrays" / "ground_rig.toml")
        ensure_model(config)  # warm: generated and compiled before the clock starts
        t0 = time.perf_counter()
        result = fit_into_folder(FitRequest(config, Path(tmp) / "ground" / "measured_deployment.csv",
                                            FIT_PARAMS, Path(tmp) / "fit", progress=lambda _: None,
                                            model_provider=ensure_model))
        wall = time.perf_counter() - t0
    outcome = result.outcome
    results["fit"] = {
        "wall_s": wall, "target_s": TARGET_S, "cores": os.cpu_count(), "samples": len(result.measured.t),
        "signals": len(result.measured.names), "model_runs": outcome.evaluations.runs,
        "jacobian_runs": outcome.evaluations.jacobian_runs, "jacobians": outcome.evaluations.jacobians,
        "cost_evaluations": outcome.iterations, "seconds_per_run": wall / outcome.evaluations.runs,
        "values": dict(zip(FIT_PARAMS, outcome.values.tolist(), strict=True)),
        "standard_errors": dict(zip(FIT_PARAMS, outcome.statistics.standard_errors.tolist(), strict=True)),
    }
