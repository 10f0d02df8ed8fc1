"""Measured-looking data made from known parameters: the model's hinge angles at jittered sample
times plus Gaussian noise, as CSV that ``solardeploy fit --data`` reads. The shipped example
(examples/ground/) and the fit's tests are made with it, so a fit's answer can be checked against
the values that made the data."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence

import numpy as np

from solardeploy.modeling.config import Config, apply_sets, config_from_dict
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.scenarios import scenario


def with_values(config: Config, values: Mapping[str, float]) -> Config:
    """``config`` with the p entries ``values`` ({"springs.k_drive[1]": 1.1, ...}) set, validated."""
    items = [f"{name}={float(v)!r}" for name, v in values.items()]
    return config_from_dict(apply_sets(config.to_dict(), items))


def sample_times(duration: float, rate_hz: float, jitter: float, rng: np.random.Generator) -> np.ndarray:
    """Times from 0 to ``duration`` [s] at ``rate_hz``, each moved by up to ``jitter`` of a period
    (a logger's irregular clock), increasing."""
    period = 1.0 / rate_hz
    t = np.arange(0.0, duration + 0.5 * period, period)
    t = t[t <= duration]
    t[1:-1] += rng.uniform(-jitter, jitter, len(t) - 2) * period
    return t


def synthetic_measurement(config: Config, model: GeneratedModel, scenario_name: str,
                          hinges: Sequence[int], duration: float, rate_hz: float = 100.0,
                          noise_deg: float = 0.05, jitter: float = 0.2, seed: int = 1,
                          scalars: Sequence[str] = ()) -> str:
    """The CSV text of hinge angles ``hinges`` [deg] of ``scenario_name`` run on ``config`` (its
    values are the truth), sampled at ``rate_hz`` with ``jitter`` and N(0, noise_deg) noise; and the
    measured events and peaks ``scalars`` ("latch_time[3]", "peak_radial_load[0]", ...) as the run
    gives them (no noise), in SI units in the first data row."""
    from solardeploy.runtime.fitting.least_squares import run_scalar
    from solardeploy.runtime.fitting.measured import SI_UNIT, MeasuredData

    rng = np.random.default_rng(seed)
    sc = scenario(scenario_name, config)
    setup = sc.setup(config, model)
    t = sample_times(duration, rate_hz, jitter, rng)
    tr = simulate(model, setup.p, setup.x0, duration, setup.control, setup.sample_time,
                  IntegratorOptions(rtol=1e-10, atol=1e-12), None, setup.schedule, sample_times=t)
    theta = tr.x[:, model.state_slice("theta")]
    values = [run_scalar(tr, name) for name in scalars]
    for name, value in zip(scalars, values, strict=True):
        if not math.isfinite(value):
            raise ValueError(f"{name}: the hinge does not latch within the {duration:g} s of the data")
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    units = [SI_UNIT[MeasuredData.kind(name)[0]].replace("*", " ") for name in scalars]
    writer.writerow(["t [s]", *(f"theta[{k}] [deg]" for k in hinges),
                     *(f"{name} [{unit}]" for name, unit in zip(scalars, units, strict=True))])
    for i, ti in enumerate(t):
        angles = [math.degrees(theta[i, k]) + rng.normal(0.0, noise_deg) if noise_deg > 0 else
                  math.degrees(theta[i, k]) for k in hinges]
        extra = [repr(v) for v in values] if i == 0 else [""] * len(values)
        writer.writerow([f"{ti:.6f}", *(f"{a:.6f}" for a in angles), *extra])
    return out.getvalue()
