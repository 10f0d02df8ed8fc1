"""The adjoint gradient's cost: wall time of the tuning cost with its gradient over the cost alone,
for a few counts of tuned parameters and the mechanism objective (``solardeploy bench --section
tuning``)."""

from __future__ import annotations

import time

from solardeploy.modeling.config import Config
from solardeploy.runtime.tuning.graph import ClosedLoop, prepare_compiled_steps
from solardeploy.runtime.tuning.spec import TUNABLE, TuningSpec, mechanism_spec

#: the mechanism objective's tuned set and bounds: drive spring and cable loop stiffness
MECHANISM_SPEC = mechanism_spec(params=("springs.k_drive", "ccl.cable_stiffness"),
                                bounds={"springs.k_drive": (0.1, 1.0),
                                        "ccl.cable_stiffness": (1000.0, 20000.0)})


def gradient_cost_ratio(config: Config, repeats: int = 3, counts: tuple[int, ...] = (2, 6, 10)) -> dict:
    """Wall time of cost+gradient over cost alone, for ``counts`` tuned parameters (bench); every
    set shares one compiled step (the selection is an input of the graph, not of the C)."""
    prepare_compiled_steps(config, [TuningSpec(params=TUNABLE[:max(counts)]), MECHANISM_SPEC])
    out = {}
    for params in (TUNABLE[:n] for n in counts):
        loop = ClosedLoop(config, TuningSpec(params=params))
        gains = loop.gains0()
        t_cost = min(_timed(loop.cost, gains) for _ in range(repeats))
        t_grad = min(_timed(loop.evaluate, gains) for _ in range(repeats))
        out[f"tuning_cost_s_{len(params)}p"] = t_cost
        out[f"tuning_gradient_over_cost_{len(params)}p"] = t_grad / t_cost
    # the mechanism objective: drive spring and cable loop stiffness, its extra quadratures included
    loop = ClosedLoop(config, MECHANISM_SPEC)
    gains = loop.gains0()
    t_cost = min(_timed(loop.cost, gains) for _ in range(repeats))
    t_grad = min(_timed(loop.evaluate, gains) for _ in range(repeats))
    out["tuning_cost_s_mechanism_2p"] = t_cost
    out["tuning_gradient_over_cost_mechanism_2p"] = t_grad / t_cost
    return out


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


