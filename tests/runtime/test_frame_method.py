"""The fixed-frame method (options.method frame): a GNC simulator's 1 ms frame that holds through the
latch impacts, against the adaptive core at rtol 1e-8; RK4 at the same frame shown failing."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.modeling.config import load_config
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.latch_impacts import latch_impacts
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

FRAME = 1e-3


def _run(name: str, options: IntegratorOptions):
    return evaluate_scenario(load_config(), SCENARIOS[name], options, with_margins=False)


def _impulse_difference(run, reference) -> float:
    """The largest relative difference of the latch impulses, impact by impact (the same impacts,
    hinge by hinge and stop by stop, in the same order: checked)."""
    ours, theirs = (latch_impacts(r.trajectory, r.model.n_hinges) for r in (run, reference))
    assert [(i.hinge, i.stop) for i in ours] == [(i.hinge, i.stop) for i in theirs], (ours, theirs)
    assert len(theirs) >= 8  # the stowed stop's release and the latch-up's contacts at least
    return max(abs(a.impulse / b.impulse - 1.0) for a, b in zip(ours, theirs, strict=True))


def _agreement(result, reference_result) -> dict[str, float]:
    """The largest differences the accuracy test bounds: engagement times [s], peak radial load per
    hinge (relative), peak and final attitude (relative to the reference's norm), the latch impulse
    of every impact (relative)."""
    run, reference = result.summary, reference_result.summary
    peak = np.abs(np.array(run.peak_radial_load) / np.array(reference.peak_radial_load) - 1.0)
    return {"latch_s": float(np.max(np.abs(np.array(run.first_latch_time) - reference.first_latch_time))),
            "peak_radial": float(np.max(peak)),
            "peak_attitude": float(np.linalg.norm(np.subtract(run.peak_attitude, reference.peak_attitude))
                                   / np.linalg.norm(reference.peak_attitude)),
            "final_attitude": float(np.linalg.norm(np.subtract(run.final_attitude, reference.final_attitude))
                                    / np.linalg.norm(reference.final_attitude)),
            "latch_impulse": _impulse_difference(result, reference_result)}


@pytest.mark.parametrize("scenario", [pytest.param("friction", marks=pytest.mark.slow), "friction_fuzzy"])
def test_the_frame_method_at_1_ms_holds_the_latch_and_rk4_does_not(scenario):
    """Frame method at 1 ms: engagement times within 1e-4 s, every hinge's peak radial load within
    5 %, peak and final bus attitude within 2 %, the latch impulse of every impact within 2 % of the
    adaptive core at rtol 1e-8 (measured, friction / fuzzy: 8.1e-6 / 8.9e-6 s, 0.65 % / 0.03 %,
    1e-7 / 3e-7, 6e-5 / 1.4e-5, impulses 1.5 % / 0.34 % at most over the impacts). RK4 at 1 ms, past
    the explicit stability limit of the latch stop's -2000 to -4000 1/s, fails the same test: its
    engagement times are 4e-3 / 7e-4 s off, its impulses 8.7 % / 64 %, and with the fuzzy law its
    peak radial load 39 % low."""
    reference = _run(scenario, IntegratorOptions(rtol=1e-8, atol=1e-10, output_step=FRAME))
    frame = _agreement(_run(scenario, IntegratorOptions(method="frame", step=FRAME, output_step=FRAME)),
                       reference)
    assert frame["latch_s"] < 1e-4 and frame["peak_radial"] < 0.05, frame
    assert frame["peak_attitude"] < 0.02 and frame["final_attitude"] < 0.02, frame
    assert frame["latch_impulse"] < 0.02, frame
    rk4 = _agreement(_run(scenario, IntegratorOptions(method="rk4", step=FRAME, output_step=FRAME)),
                     reference)
    assert rk4["latch_s"] > 1e-4 and rk4["latch_impulse"] > 0.05, rk4  # the failure the frame method exists for
    if scenario == "friction_fuzzy":
        assert rk4["peak_radial"] > 0.3, rk4


def test_a_fixed_method_needs_its_step_and_an_adaptive_one_refuses_it():
    wanted = r"integrator.step \(--step\) = 0.0: the fixed method frame takes a step from"
    with pytest.raises(ValueError, match=wanted):
        IntegratorOptions(method="frame").check()
    with pytest.raises(ValueError, match="only the fixed methods"):
        IntegratorOptions(method="auto", step=1e-3).check()
