"""Flexible panels in ``solardeploy bench`` (section ``flexible``; docs/model.md "Flexible panels").

- Convergence: the reference array, friction scenario, for M = 0 (rigid), 1, 2, 4, 8 flexible joints
  per panel, and the same with EI and GJ x 100: latch times, peak radial load per hinge, peak panel
  root bending moment, peak bus attitude, the integration's wall time.
- Speed, side by side in one run, at M = 4 (4 hinges + 12 flexible joints x 2 rotations = 28 joint
  coordinates): first use (generation and compile, a fresh cache, in a subprocess);
  ``forward_dynamics`` with the friction loop against Pinocchio's ``aba`` on the same frictionless
  tree (both at the bench's flags); scenario (4) against the rigid array's, interleaved; scenario
  (4) with the error norm on every state and on the positions only, against rtol 1e-9.
- Code growth: SX instructions and C lines of forward_dynamics per joint coordinate, M = 0, 1, 2, 4.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from solardeploy.codegen.c_emission import emit_c_files
from solardeploy.codegen.functions import build_functions
from solardeploy.modeling.config import Config, load_config_for
from solardeploy.modeling.model import derive_cached
from solardeploy.modeling.model_spec import StateLayout

#: flexible joints per panel of the convergence study (--quick: the first three)
CONVERGENCE_JOINTS = (0, 1, 2, 4, 8)
#: the joints of the speed figures (the issue's 28 joint coordinates)
SPEED_JOINTS = 4


def flexible_config(joints: int, stiffness_factor: float = 1.0) -> Config:
    """The reference with ``joints`` flexible joints per panel, EI and GJ times ``stiffness_factor``."""
    sets = [f"panel.flex.joints={joints}"]
    if stiffness_factor != 1.0:
        sets += [f"panel.flex.bending_stiffness={7200.0 * stiffness_factor!r}",
                 f"panel.flex.torsion_stiffness={4000.0 * stiffness_factor!r}"]
    return load_config_for(None, sets=sets)


def convergence_row(cfg: Config) -> dict:
    """The friction scenario's figures of one configuration."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

    ensure_model(cfg)
    result = evaluate_scenario(cfg, SCENARIOS["friction"], with_margins=False)
    s = result.summary
    return {"latch_time_s": s.first_latch_time, "peak_radial_load_N": s.peak_radial_load,
            "peak_panel_root_bending_moment_Nm": s.peak_panel_root_bending_moment,
            "peak_panel_tip_deflection_m": s.peak_panel_tip_deflection,
            "peak_attitude_deg": s.peak_attitude, "steps": s.integrator_steps, "wall_s": s.wall_time}


def bench_convergence(results: dict, quick: bool) -> None:
    joints = CONVERGENCE_JOINTS[:3] if quick else CONVERGENCE_JOINTS
    for factor, label in ((1.0, "reference_EI"), (100.0, "EI_x100")):
        results[f"convergence_{label}"] = {f"M{m}": convergence_row(flexible_config(m, factor if m else 1.0))
                                           for m in joints}


def _state(layout: StateLayout, seed: int = 0) -> np.ndarray:
    """A state of moderate rates with the bus at the origin, identity attitude (Pinocchio's q)."""
    rng = np.random.default_rng(seed)
    x = np.zeros(layout.n_x)
    x[layout.block("quat").start] = 1.0
    x[layout.slice("theta")] = rng.uniform(0.3, 1.2, layout.n_hinges)
    x[layout.slice("flex")] = rng.normal(scale=0.01, size=layout.n_flex)
    x[layout.n_q:] = rng.normal(scale=0.05, size=layout.n_x - layout.n_q)
    return x


def bench_speed(results: dict, calls: int, flags: tuple[str, ...]) -> None:
    """forward_dynamics (friction loop) at M = SPEED_JOINTS against Pinocchio's aba on its tree."""
    from solardeploy.benchmarks.bench import aba_inputs
    from solardeploy.benchmarks.c_timing import TimedCall, time_functions
    from solardeploy.benchmarks.pinocchio_harness import time_pinocchio_aba

    cfg = flexible_config(SPEED_JOINTS)
    model = derive_cached(cfg.model_spec, with_kane=False)
    fns = build_functions(model)
    layout = model.spec.layout
    x = _state(layout)
    tau_c = np.array([0.1, -0.2, 0.05])
    call = TimedCall(fns["forward_dynamics"], [x, tau_c, model.params.values(cfg)], layout.block("theta").start)
    ns = time_functions({"forward_dynamics": call}, calls, flags)["forward_dynamics"]
    tau_joint = np.random.default_rng(1).normal(size=model.n_hinges + layout.n_flex)
    aba = time_pinocchio_aba(cfg, *aba_inputs(cfg, layout, x, tau_c, tau_joint), calls, flags)
    results[f"M{SPEED_JOINTS}_joint_coordinates"] = model.n_hinges + layout.n_flex
    results[f"M{SPEED_JOINTS}_c_forward_dynamics_ns"] = ns
    results[f"M{SPEED_JOINTS}_pinocchio_aba_cpp_ns"] = aba
    results[f"M{SPEED_JOINTS}_ratio_forward_dynamics_over_pinocchio_aba"] = ns / aba


def bench_scenario4(results: dict, quick: bool) -> None:
    """Scenario (4), 40 s, rigid and M = SPEED_JOINTS interleaved, best of 2 or 3."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    configs = {"rigid": flexible_config(0), f"M{SPEED_JOINTS}": flexible_config(SPEED_JOINTS)}
    for cfg in configs.values():
        ensure_model(cfg)
        run_scenario(cfg, SCENARIOS["free"])  # the libraries built or loaded outside the timing
    walls: dict[str, list[float]] = {k: [] for k in configs}
    for _ in range(2 if quick else 3):
        for k, cfg in configs.items():
            walls[k].append(run_scenario(cfg, SCENARIOS["friction_fuzzy"]).wall_time)
    for k, w in walls.items():
        results[f"scenario4_{k}_wall_s"] = min(w)
    flexible, rigid = min(walls[f"M{SPEED_JOINTS}"]), min(walls["rigid"])
    results[f"ratio_scenario4_M{SPEED_JOINTS}_over_rigid"] = flexible / rigid
    results[f"scenario4_M{SPEED_JOINTS}_error_control"] = error_control_table(configs[f"M{SPEED_JOINTS}"])


#: the peaks the error-control table compares (summary fields, one entry per hinge or panel)
ERROR_CONTROL_FIGURES = ("first_latch_time", "peak_radial_load", "peak_axial_load", "peak_bending_moment",
                         "peak_panel_root_bending_moment", "peak_panel_tip_deflection")


def error_control_table(cfg: Config) -> dict:
    """Scenario (4) with --error-control all and positions (rtol 1e-6) against a full-norm run at
    rtol 1e-9: steps, wall time and, per figure, the largest difference over hinges or panels
    (seconds for the latch times, relative for the peaks)."""
    from solardeploy.runtime.integrator_options import IntegratorOptions
    from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

    def run(options: IntegratorOptions):
        return evaluate_scenario(cfg, SCENARIOS["friction_fuzzy"], options, with_margins=False).summary

    reference = run(IntegratorOptions(rtol=1e-9, atol=1e-11))
    table = {}
    for control in ("all", "positions"):
        s = run(IntegratorOptions(error_control=control))
        row = {"steps": s.integrator_steps, "wall_s": s.wall_time}
        for name in ERROR_CONTROL_FIGURES:
            got = np.asarray(getattr(s, name), dtype=float)
            want = np.asarray(getattr(reference, name), dtype=float)
            diff = np.abs(got - want)
            row[name] = float(np.nanmax(diff if name.endswith("time") else diff / np.abs(want)))
        table[control] = row
    return table


def bench_first_use(results: dict) -> None:
    """Generation and compile of the M = SPEED_JOINTS model in a fresh cache (the whole simulate
    command of a 1 s free run, as a user's first use)."""
    from solardeploy.benchmarks.bench import timed_run

    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SOLARDEPLOY_CACHE": tmp}
        seconds, stderr = timed_run(
            [sys.executable, "-m", "solardeploy", "simulate", "--set", f"panel.flex.joints={SPEED_JOINTS}",
             "--scenario", "free", "--set", "scenario.duration=1", "--no-plots", "--out",
             str(Path(tmp) / "run")], env)
        results[f"M{SPEED_JOINTS}_first_use_generate_and_compile_s"] = seconds
        compiled = re.search(r"compiled in ([0-9.]+) s", stderr)
        results[f"M{SPEED_JOINTS}_first_use_compile_s"] = float(compiled.group(1)) if compiled else None


def bench_code_growth(results: dict, joints: tuple[int, ...] = (0, 1, 2, 4)) -> None:
    """SX instructions and C lines of forward_dynamics per joint coordinate."""
    for m in joints:
        cfg = flexible_config(m)
        model = derive_cached(cfg.model_spec, with_kane=False)
        fns = build_functions(model)
        coordinates = model.n_hinges + model.spec.n_flex
        c_text = emit_c_files({"forward_dynamics": fns["forward_dynamics"]}, cfg.model_name)[0]
        results[f"M{m}_forward_dynamics_sx_instructions_per_coordinate"] = (
            fns["forward_dynamics"].n_instructions() / coordinates)
        results[f"M{m}_forward_dynamics_c_lines_per_coordinate"] = (
            sum(t.count("\n") for t in c_text.values()) / coordinates)


def bench_flexible(results: dict, calls: int, flags: tuple[str, ...], quick: bool) -> None:
    """The section: convergence, code growth; without --quick the speed figures at M = 4 too (its
    model's first use, the C and Pinocchio harnesses' builds: a few minutes the first time)."""
    out: dict = {}
    bench_convergence(out, quick)
    if quick:
        out["speed"] = ("not run with --quick (first use, forward_dynamics against Pinocchio's aba and "
                        "scenario (4) at M = 4)")
        bench_code_growth(out, (0, 1, 2))
    else:
        bench_first_use(out)
        bench_speed(out, calls, flags)
        bench_scenario4(out, quick)
        bench_code_growth(out)
    results["flexible"] = out
